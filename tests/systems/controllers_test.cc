#include <cmath>
#include <limits>
#include <memory>
#include <regex>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/classical_adaptive_controller.h"
#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"
#include "tests/support/constant_inertia.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat2 = Eigen::Matrix2d;
using Mat3 = Eigen::Matrix3d;
using Mat23 = Eigen::Matrix<double, 2, 3>;

Eigen::VectorXd Flat(const Eigen::MatrixXd& m) { return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size()); }

// ---------------------------------------------------------------------------------------------------------
// The paper's arm and laws written out from docs/paper.md, independently of systems/ and models/.

struct PaperArm {
  double p1 = 3.473, p2 = 0.196, p3 = 0.242, fd1 = 5.3, fd2 = 1.1;
  Vec3 theta() const { return {p3, fd1, fd2}; }
  Mat2 M(const Vec2& q) const {
    const double c2 = std::cos(q[1]);
    Mat2 m;
    m << p1 + 2 * p3 * c2, p2 + p3 * c2, p2 + p3 * c2, p2;
    return m;
  }
  // V_m q̇ + F_d q̇ = W θ with W = [w, (q̇1, 0)ᵀ, (0, q̇2)ᵀ].
  static Mat23 W(const Vec2& q, const Vec2& qd) {
    const double s2 = std::sin(q[1]);
    Mat23 w;
    w << -s2 * (2 * qd[0] * qd[1] + qd[1] * qd[1]), qd[0], 0.0, s2 * qd[0] * qd[0], 0.0, qd[1];
    return w;
  }
};

struct Signals {
  Vec2 q, qdot, q_d, qdot_d, qddot_d, tau;
};

// A state well inside the barrier: e = [0.05, −0.1], ė = [0.1, −0.1], r = [0.13, −0.16], ‖r‖ ≈ 0.206.
Signals TestSignals() {
  Signals s;
  s.q << 0.3, 1.2;
  s.qdot << 0.2, -0.4;
  s.q_d << 0.25, 1.3;
  s.qdot_d << 0.1, -0.3;
  s.qddot_d << -0.2, 0.05;
  s.tau << 1.0, -0.5;
  return s;
}

struct PaperTerms {
  Vec2 e, edot, r, f0;
  Mat2 M, g;
  Mat23 Y;
};

PaperTerms Terms(const PaperArm& arm, double alpha, const Signals& s) {
  PaperTerms t;
  t.e = s.q - s.q_d;
  t.edot = s.qdot - s.qdot_d;
  t.r = t.edot + alpha * t.e;
  t.M = arm.M(s.q);
  t.g = t.M.inverse();
  t.Y = -t.g * PaperArm::W(s.q, s.qdot);
  t.f0 = -s.qddot_d + alpha * t.edot;
  return t;
}

// Non-default gains (symmetric positive definite, with coupling) so that a transposed or swapped gain shows.
BlfGains TestBlfGains() {
  BlfGains g;
  g.alpha = 0.5;
  g.kappa = 0.4;
  g.K1 = (Mat2() << 10.0, 1.0, 1.0, 8.0).finished();
  g.Gamma = (Mat3() << 10.0, 1.0, 0.0, 1.0, 5.0, 0.5, 0.0, 0.5, 2.0).finished();
  g.Gamma_d = (Mat2() << 5.0, 1.0, 1.0, 4.0).finished();
  g.Gamma_2 = (Mat2() << 3.0, 0.5, 0.5, 2.0).finished();
  return g;
}

void FixBlfInputs(const BlfAdaptiveController& c, Context& context, const Signals& s) {
  context.FixInputPortValue(c.get_q_input().get_index(), s.q);
  context.FixInputPortValue(c.get_qdot_input().get_index(), s.qdot);
  context.FixInputPortValue(c.get_q_d_input().get_index(), s.q_d);
  context.FixInputPortValue(c.get_qdot_d_input().get_index(), s.qdot_d);
  context.FixInputPortValue(c.get_qddot_d_input().get_index(), s.qddot_d);
  context.FixInputPortValue(c.get_tau_input().get_index(), s.tau);
}

void ExpectNear(const Eigen::MatrixXd& actual, const Eigen::MatrixXd& expected, double tolerance, const char* what) {
  ASSERT_EQ(actual.rows(), expected.rows()) << what;
  ASSERT_EQ(actual.cols(), expected.cols()) << what;
  EXPECT_LE((actual - expected).cwiseAbs().maxCoeff(), tolerance) << what << "\nactual:\n"
                                                                 << actual << "\nexpected:\n"
                                                                 << expected;
}

// ---------------------------------------------------------------------------------------------------------
// BlfAdaptiveController

TEST(BlfAdaptiveControllerTest, PortsStateAndParameters) {
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  EXPECT_EQ(c.num_dofs(), 2);
  EXPECT_EQ(c.num_parameters(), 3);
  const std::vector<std::string> inputs{"q", "qdot", "q_d", "qdot_d", "qddot_d", "tau"};
  ASSERT_EQ(c.num_input_ports(), 6);
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(c.get_input_port(i).get_name(), inputs[i]);
    EXPECT_EQ(c.get_input_port(i).size(), 2);
  }
  const std::vector<std::string> outputs{"v", "r", "e", "barrier", "theta_hat", "r1", "K_d", "K_2"};
  const std::vector<int> sizes{2, 2, 2, 1, 3, 2, 4, 4};
  ASSERT_EQ(c.num_output_ports(), 8);
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(c.get_output_port(i).get_name(), outputs[i]);
    EXPECT_EQ(c.get_output_port(i).size(), sizes[i]);
  }
  // θ̂ (3), r₁ (2), K_d (2×2), K₂ (2×2).
  EXPECT_EQ(c.num_continuous_states(), 13);
  EXPECT_EQ(c.theta_hat_offset(), 0);
  EXPECT_EQ(c.r1_offset(), 3);
  EXPECT_EQ(c.Kd_offset(), 5);
  EXPECT_EQ(c.K2_offset(), 9);
  EXPECT_EQ(c.GetContinuousStateName(0), "theta_hat[0]");
  EXPECT_EQ(c.GetContinuousStateName(4), "r1[1]");
  EXPECT_EQ(c.GetContinuousStateName(6), "K_d(1,0)");
  EXPECT_EQ(c.GetContinuousStateName(11), "K_2(0,1)");

  // The paper's gains by default (Section IV).
  auto context = c.CreateDefaultContext();
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("alpha"))[0], 0.6);
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("kappa"))[0], 0.5625);
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("K1")), Flat(10.0 * Mat2::Identity()));
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("Gamma")), Flat(10.0 * Mat3::Identity()));
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("Gamma_d")), Flat(5.0 * Mat2::Identity()));
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("Gamma_2")), Flat(5.0 * Mat2::Identity()));
  // Adaptive states start at zero.
  EXPECT_EQ(context->get_continuous_state(), Eigen::VectorXd::Zero(13));
}

// κ from the design's bounds: the paper's (κ = 0.6 · 1.5 / 1.6), one with a tighter β₁ (δ₁ = 1 < δ₂ = 1.5:
// κ = 0.6 / 1.6 = 0.375), and the refusals, each naming the field.
TEST(BlfAdaptiveControllerTest, GainsForADesignCarryItsAlphaAndKappa) {
  const BlfGains paper = BlfGains::ForDesign(ConstraintDesign{});
  EXPECT_EQ(paper.alpha, 0.6);
  EXPECT_NEAR(paper.kappa, 0.5625, 1e-15);  // 0.6 · 1.5 / 1.6 rounds 1 ulp below
  EXPECT_EQ(paper.K1.size(), 0);  // the paper's matrices, filled in by the controller
  ConstraintDesign tight;
  tight.beta1 = 3.0;
  const BlfGains gains = BlfGains::ForDesign(tight);
  EXPECT_NEAR(gains.kappa, 0.375, 1e-15);
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>(), gains);
  auto context = c.CreateDefaultContext();
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("kappa"))[0], gains.kappa);
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("alpha"))[0], 0.6);

  ConstraintDesign no_room;
  no_room.alpha2 = 2.1;  // = beta2: δ₂ = 0
  EXPECT_THAT([&] { BlfGains::ForDesign(no_room); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("BlfGains::ForDesign"), HasSubstr("delta"),
                                                         HasSubstr("alpha2 = 2.1"), HasSubstr("beta2 = 2.1"))));
  ConstraintDesign nan;
  nan.beta1 = std::nan("");
  EXPECT_THAT([&] { BlfGains::ForDesign(nan); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("BlfGains::ForDesign"), HasSubstr("'beta1'"),
                                                         HasSubstr("nan"))));
}

TEST(BlfAdaptiveControllerTest, DeclaredFeedthrough) {
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  enum { q, qdot, q_d, qdot_d, qddot_d, tau };
  const int v = c.get_v_output().get_index(), r = c.get_r_output().get_index(), e = c.get_e_output().get_index();
  const int barrier = c.get_barrier_output().get_index(), theta_hat = c.get_theta_hat_output().get_index();
  // v uses everything but the applied torque: feeding the saturated torque back is no algebraic loop.
  for (int i : {q, qdot, q_d, qdot_d, qddot_d}) EXPECT_TRUE(c.HasDirectFeedthrough(i, v)) << i;
  EXPECT_FALSE(c.HasDirectFeedthrough(tau, v));
  EXPECT_EQ(c.GetDirectFeedthroughInputs(v), (std::vector<int>{q, qdot, q_d, qdot_d, qddot_d}));
  EXPECT_EQ(c.GetDirectFeedthroughInputs(r), (std::vector<int>{q, qdot, q_d, qdot_d}));
  EXPECT_EQ(c.GetDirectFeedthroughInputs(e), (std::vector<int>{q, q_d}));
  EXPECT_EQ(c.GetDirectFeedthroughInputs(barrier), (std::vector<int>{q, qdot, q_d, qdot_d}));
  EXPECT_TRUE(c.GetDirectFeedthroughInputs(theta_hat).empty());
  for (const auto* state_copy : {&c.get_r1_output(), &c.get_K_d_output(), &c.get_K_2_output()}) {
    EXPECT_TRUE(c.GetDirectFeedthroughInputs(state_copy->get_index()).empty()) << state_copy->get_name();
  }
  for (int output = 0; output < c.num_output_ports(); ++output) EXPECT_FALSE(c.HasDirectFeedthrough(tau, output));
}

TEST(BlfAdaptiveControllerTest, OutputsAndDerivativesMatchThePapersLaws) {
  const PaperArm arm;
  const BlfGains gains = TestBlfGains();
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>(), gains);
  auto context = c.CreateDefaultContext();
  const Signals s = TestSignals();
  FixBlfInputs(c, *context, s);

  const Vec3 theta_hat(0.1, 2.0, 0.5);
  const Vec2 r1(0.01, -0.02);
  const Mat2 Kd = (Mat2() << 0.2, -0.1, 0.3, 0.05).finished();
  const Mat2 K2 = (Mat2() << 0.3, 0.1, -0.2, 0.4).finished();  // not symmetric: a transpose would show
  Eigen::VectorXd x(13);
  x << theta_hat, r1, Flat(Kd), Flat(K2);
  context->SetContinuousState(x);

  // The paper, written out.
  const PaperTerms t = Terms(arm, gains.alpha, s);
  const Vec2 v = t.g.inverse() * (-t.Y * theta_hat - t.f0 - gains.K1 * t.r);
  const Vec2 delta_tau = s.tau - v;
  const Vec2 r_d = t.r - r1;
  const double b = gains.kappa * gains.kappa - t.r.dot(t.r);
  const Vec3 theta_hat_dot = gains.Gamma * t.Y.transpose() * t.r / b + gains.Gamma * t.Y.transpose() * r_d;
  const Vec2 r1_dot = -gains.K1 * r1 + K2 * delta_tau;
  const Mat2 Kd_dot = -(gains.Gamma_d * t.r * delta_tau.transpose() / b + gains.Gamma_d * r_d * delta_tau.transpose());
  const Mat2 K2_dot = -gains.Gamma_2 * t.r * delta_tau.transpose() / b;

  // Hand check of the filtered error: e = [0.05, −0.1], ė = [0.1, −0.1], r = ė + 0.5 e.
  ExpectNear(c.get_e_output().Eval(*context), Vec2(0.05, -0.1), 1e-15, "e");
  ExpectNear(c.get_r_output().Eval(*context), Vec2(0.125, -0.15), 1e-15, "r");
  ExpectNear(c.get_barrier_output().Eval(*context), Eigen::VectorXd::Constant(1, 0.16 - 0.125 * 0.125 - 0.0225), 1e-15,
             "barrier");
  ExpectNear(c.get_theta_hat_output().Eval(*context), theta_hat, 0.0, "theta_hat");
  // The adaptive state's copies, K_d and K_2 column-major: K_d = [0.2 -0.1; 0.3 0.05] reads 0.2, 0.3, -0.1, 0.05.
  ExpectNear(c.get_r1_output().Eval(*context), Vec2(0.01, -0.02), 0.0, "r1");
  ExpectNear(c.get_K_d_output().Eval(*context), Eigen::Vector4d(0.2, 0.3, -0.1, 0.05), 0.0, "K_d");
  ExpectNear(c.get_K_2_output().Eval(*context), Eigen::Vector4d(0.3, -0.2, 0.1, 0.4), 0.0, "K_2");
  ExpectNear(c.get_v_output().Eval(*context), v, 1e-12, "v");

  Eigen::VectorXd xdot(13);
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(xdot.segment(c.theta_hat_offset(), 3), theta_hat_dot, 1e-11, "theta_hat_dot");
  ExpectNear(xdot.segment(c.r1_offset(), 2), r1_dot, 1e-11, "r1_dot");
  ExpectNear(Eigen::Map<const Eigen::MatrixXd>(xdot.data() + c.Kd_offset(), 2, 2), Kd_dot, 1e-11, "Kd_dot");
  ExpectNear(Eigen::Map<const Eigen::MatrixXd>(xdot.data() + c.K2_offset(), 2, 2), K2_dot, 1e-11, "K2_dot");
}

// ẋ of the BLF controller from the paper's laws, for state x = [θ̂, r₁, vec K_d, vec K₂].
Eigen::VectorXd PaperBlfDerivatives(const BlfGains& gains, const Signals& s, const Eigen::VectorXd& x) {
  const PaperArm arm;
  const Vec3 theta_hat = x.head(3);
  const Vec2 r1 = x.segment(3, 2);
  const Mat2 K2 = Eigen::Map<const Mat2>(x.data() + 9);
  const PaperTerms t = Terms(arm, gains.alpha, s);
  const Vec2 v = t.g.inverse() * (-t.Y * theta_hat - t.f0 - gains.K1 * t.r);
  const Vec2 delta_tau = s.tau - v;
  const Vec2 r_d = t.r - r1;
  const double b = gains.kappa * gains.kappa - t.r.dot(t.r);
  Eigen::VectorXd xdot(13);
  xdot.head(3) = gains.Gamma * t.Y.transpose() * (t.r / b + r_d);
  xdot.segment(3, 2) = -gains.K1 * r1 + K2 * delta_tau;
  const Mat2 Kd_dot = -gains.Gamma_d * (t.r / b + r_d) * delta_tau.transpose();
  const Mat2 K2_dot = -gains.Gamma_2 * t.r * delta_tau.transpose() / b;
  xdot.segment(5, 4) = Flat(Kd_dot);
  xdot.segment(9, 4) = Flat(K2_dot);
  return xdot;
}

TEST(BlfAdaptiveControllerTest, DerivativesFollowChangesMadeAfterAnOutputSweep) {
  // The derivatives may reuse what the output sweep computed: a change of state, input, time or parameter
  // after the sweep must not leave them stale.
  BlfGains gains = TestBlfGains();
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>(), gains);
  auto context = c.CreateDefaultContext();
  Signals s = TestSignals();
  FixBlfInputs(c, *context, s);
  Eigen::VectorXd x(13);
  x << 0.1, 2.0, 0.5, 0.01, -0.02, 0.2, 0.3, -0.1, 0.05, 0.3, -0.2, 0.1, 0.4;
  context->SetContinuousState(x);
  Eigen::VectorXd xdot(13);

  c.EvalAllOutputs(*context);
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(xdot, PaperBlfDerivatives(gains, s, x), 1e-10, "after a sweep");

  c.EvalAllOutputs(*context);
  x.head(3) << -0.3, 1.0, 2.0;
  context->SetContinuousState(x);
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(xdot, PaperBlfDerivatives(gains, s, x), 1e-10, "state changed after the sweep");

  c.EvalAllOutputs(*context);
  s.q << 0.28, 1.25;
  s.tau << -2.0, 0.7;
  context->FixInputPortValue(c.get_q_input().get_index(), s.q);
  context->FixInputPortValue(c.get_tau_input().get_index(), s.tau);
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(xdot, PaperBlfDerivatives(gains, s, x), 1e-10, "inputs changed after the sweep");

  c.EvalAllOutputs(*context);
  gains.K1 = (Mat2() << 7.0, 0.5, 0.5, 9.0).finished();
  context->SetNumericParameter(c.GetNumericParameterIndex("K1"), Flat(gains.K1));
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(xdot, PaperBlfDerivatives(gains, s, x), 1e-10, "K1 changed after the sweep");

  // Only v evaluated (no sweep), then the state changed.
  c.get_v_output().Eval(*context);
  x.segment(3, 2) << 0.05, 0.04;
  context->SetContinuousState(x);
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(xdot, PaperBlfDerivatives(gains, s, x), 1e-10, "state changed after evaluating v alone");
}

TEST(BlfAdaptiveControllerTest, WithTheTrueParametersVCancelsTheDynamics) {
  // With θ̂ = θ and τ = v, the closed loop is ṙ = −K₁ r (Δτ = 0): check it through the arm's own equation
  // M q̈ + W θ = τ solved by hand.
  const PaperArm arm;
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  auto context = c.CreateDefaultContext();
  Signals s = TestSignals();
  FixBlfInputs(c, *context, s);
  Eigen::VectorXd x = Eigen::VectorXd::Zero(13);
  x.head(3) = arm.theta();
  context->SetContinuousState(x);
  const Vec2 v = c.get_v_output().Eval(*context);
  const Vec2 qddot = arm.M(s.q).inverse() * (v - PaperArm::W(s.q, s.qdot) * arm.theta());
  const Vec2 r = (s.qdot - s.qdot_d) + 0.6 * (s.q - s.q_d);
  const Vec2 r_dot = (qddot - s.qddot_d) + 0.6 * (s.qdot - s.qdot_d);
  ExpectNear(r_dot, -10.0 * r, 1e-12, "r_dot");
}

TEST(BlfAdaptiveControllerTest, DefaultGainDerivatives) {
  // The paper's gains, zero adaptive state: θ̂̇ = Γ Yᵀ r (1/b + 1), ṙ₁ = 0, K̇_d = −Γ_d r Δτᵀ (1/b + 1),
  // K̇₂ = −Γ₂ r Δτᵀ / b.
  const PaperArm arm;
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  auto context = c.CreateDefaultContext();
  const Signals s = TestSignals();
  FixBlfInputs(c, *context, s);
  const PaperTerms t = Terms(arm, 0.6, s);
  const Vec2 v = t.M * (-t.f0 - 10.0 * t.r);
  const Vec2 delta_tau = s.tau - v;
  const double b = 0.5625 * 0.5625 - t.r.squaredNorm();
  Eigen::VectorXd xdot(13);
  c.CalcTimeDerivatives(*context, xdot);
  ExpectNear(c.get_v_output().Eval(*context), v, 1e-12, "v");
  ExpectNear(xdot.head(3), 10.0 * t.Y.transpose() * t.r * (1 / b + 1), 1e-11, "theta_hat_dot");
  ExpectNear(xdot.segment(3, 2), Vec2::Zero(), 0.0, "r1_dot");
  ExpectNear(Eigen::Map<const Eigen::MatrixXd>(xdot.data() + 5, 2, 2), -5.0 * t.r * delta_tau.transpose() * (1 / b + 1),
             1e-11, "Kd_dot");
  ExpectNear(Eigen::Map<const Eigen::MatrixXd>(xdot.data() + 9, 2, 2), -5.0 * t.r * delta_tau.transpose() / b, 1e-11,
             "K2_dot");
}

TEST(BlfAdaptiveControllerTest, SetNumericParameterChangesTheLaws) {
  const PaperArm arm;
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  auto context = c.CreateDefaultContext();
  const Signals s = TestSignals();
  FixBlfInputs(c, *context, s);
  context->SetNumericParameter(c.GetNumericParameterIndex("alpha"), Eigen::VectorXd::Constant(1, 0.3));
  context->SetNumericParameter(c.GetNumericParameterIndex("K1"), Flat(Mat2(Vec2(4.0, 6.0).asDiagonal())));
  const PaperTerms t = Terms(arm, 0.3, s);
  const Vec2 v = t.M * (-t.f0 - Mat2(Vec2(4.0, 6.0).asDiagonal()) * t.r);
  ExpectNear(c.get_v_output().Eval(*context), v, 1e-12, "v");
  ExpectNear(c.get_r_output().Eval(*context), t.r, 1e-15, "r");
}

TEST(BlfAdaptiveControllerTest, ClosedLoopWithSaturationFeedbackHasNoAlgebraicLoop) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem("reference", std::make_unique<TrajectorySource>(2, SinusoidalReference{}.AsFunction()));
  auto* controller = builder.AddNamedSystem("controller", std::make_unique<BlfAdaptiveController>(arm));
  auto* saturation = builder.AddNamedSystem("saturation", Saturation::PaperInput(2, 5.0));
  auto* plant = builder.AddNamedSystem("plant", std::make_unique<ManipulatorPlant>(arm, Vec2(0.2, 1.8), Vec2::Zero()));
  builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
  builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
  builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
  builder.Connect(plant->get_q_output(), controller->get_q_input());
  builder.Connect(plant->get_qdot_output(), controller->get_qdot_input());
  builder.Connect(controller->get_v_output(), saturation->get_input_port());
  builder.Connect(saturation->get_output_port(), plant->get_tau_input());
  builder.Connect(saturation->get_output_port(), controller->get_tau_input());
  std::unique_ptr<Diagram> diagram;
  ASSERT_NO_THROW(diagram = builder.Build());
  EXPECT_EQ(diagram->num_continuous_states(), 13 + 4);
  // The torque reaching the plant at t = 0 is the clipped v, worked out by hand from the paper.
  auto context = diagram->CreateDefaultContext();
  const PaperArm paper;
  Signals s;
  s.q << 0.2, 1.8;
  s.qdot << 0.0, 0.0;
  s.q_d << 0.0, 2.0;
  s.qdot_d << 0.5, 0.0;
  s.qddot_d << 0.0, -0.125;
  const PaperTerms t = Terms(paper, 0.6, s);
  const Vec2 v = t.M * (-t.f0 - 10.0 * t.r);
  const double limit = 5.0 / std::sqrt(2.0);
  const auto& tau = saturation->get_output_port().Eval(diagram->GetSubsystemContext(*saturation, *context));
  EXPECT_NEAR(tau[0], std::clamp(v[0], -limit, limit), 1e-12);
  EXPECT_NEAR(tau[1], std::clamp(v[1], -limit, limit), 1e-12);
  EXPECT_GT(std::abs(v[0]), limit) << "the first joint starts saturated";
}

TEST(BlfAdaptiveControllerTest, ATorqueLoopThroughAFeedthroughBlockIsRejected) {
  // The negative control for the test above: the saturation fed back into itself is a loop.
  DiagramBuilder builder;
  auto* saturation = builder.AddNamedSystem("saturation", Saturation::PaperInput(2, 5.0));
  builder.Connect(saturation->get_output_port(), saturation->get_input_port());
  EXPECT_THAT([&] { builder.Build(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("algebraic loop")));
}

TEST(BlfAdaptiveControllerTest, ConstructorRejectsBadParameters) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  auto make = [&](auto modify) {
    return [arm, modify] {
      BlfGains g;
      modify(g);
      BlfAdaptiveController c(arm, g);
    };
  };
  using E = std::invalid_argument;
  EXPECT_THAT([] { BlfAdaptiveController c(nullptr); },
              ThrowsMessage<E>(HasSubstr("BlfAdaptiveController: the model is null")));
  EXPECT_THAT(make([](BlfGains& g) { g.alpha = 0.7; }),
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'alpha' must lie in (0, 0.618034)"), HasSubstr("got 0.7"))));
  EXPECT_THAT(make([](BlfGains& g) { g.alpha = 0.0; }),
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'alpha'"), HasSubstr("got 0"))));
  EXPECT_THAT(make([](BlfGains& g) { g.alpha = -0.2; }),
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'alpha'"), HasSubstr("got -0.2"))));
  // Just above (√5 − 1)/2 ≈ 0.6180340.
  EXPECT_THAT(make([](BlfGains& g) { g.alpha = 0.6181; }),
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'alpha'"), HasSubstr("got 0.6181"))));
  EXPECT_NO_THROW(make([](BlfGains& g) { g.alpha = 0.618; })());
  EXPECT_THAT(make([](BlfGains& g) { g.alpha = kNaN; }), ThrowsMessage<E>(HasSubstr("parameter 'alpha' is NaN")));
  EXPECT_THAT(make([](BlfGains& g) { g.kappa = 0.0; }), ThrowsMessage<E>(HasSubstr("parameter 'kappa' must be finite and > 0, got 0")));
  EXPECT_THAT(make([](BlfGains& g) { g.kappa = -1.0; }), ThrowsMessage<E>(HasSubstr("parameter 'kappa' must be finite and > 0, got -1")));
  EXPECT_THAT(make([](BlfGains& g) { g.kappa = kNaN; }), ThrowsMessage<E>(HasSubstr("parameter 'kappa' must be finite and > 0, got nan")));
  EXPECT_THAT(make([](BlfGains& g) { g.kappa = kInf; }), ThrowsMessage<E>(HasSubstr("parameter 'kappa' must be finite and > 0, got inf")));
  EXPECT_THAT(make([](BlfGains& g) { g.K1 = Vec2(2.0, -1.0).asDiagonal(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be positive definite (smallest eigenvalue -1)")));
  // Eigenvalues 3 and −1.
  EXPECT_THAT(make([](BlfGains& g) { g.K1 = (Mat2() << 1.0, 2.0, 2.0, 1.0).finished(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be positive definite (smallest eigenvalue -")));
  EXPECT_THAT(make([](BlfGains& g) { g.K1 = (Mat2() << 1.0, 0.5, 0.0, 1.0).finished(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be symmetric")));
  EXPECT_THAT(make([](BlfGains& g) { g.K1 = 10.0 * Mat3::Identity(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be 2x2, got 3x3")));
  EXPECT_THAT(make([](BlfGains& g) { g.K1 = Eigen::MatrixXd::Constant(1, 1, 10.0); }),
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be 2x2, got 1x1")));
  EXPECT_THAT(make([](BlfGains& g) { g.Gamma = 10.0 * Mat2::Identity(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma' must be 3x3, got 2x2")));
  EXPECT_THAT(make([](BlfGains& g) { g.Gamma = -Mat3::Identity(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma' must be positive definite (smallest eigenvalue -1)")));
  EXPECT_THAT(make([](BlfGains& g) { g.Gamma_d = (Mat2() << 1.0, 0.0, 0.0, -3.0).finished(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma_d' must be positive definite (smallest eigenvalue -3)")));
  EXPECT_THAT(make([](BlfGains& g) { g.Gamma_d = Eigen::MatrixXd::Identity(2, 3); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma_d' must be 2x2, got 2x3")));
  // Four entries that would read as 5 I if reshaped: the shape itself must be refused.
  EXPECT_THAT(make([](BlfGains& g) { g.Gamma_2 = (Eigen::MatrixXd(4, 1) << 5.0, 0.0, 0.0, 5.0).finished(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma_2' must be 2x2, got 4x1")));
  EXPECT_THAT(make([](BlfGains& g) { g.Gamma_2 = (Mat2() << 1.0, 0.0, 0.0, kNaN).finished(); }),
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'Gamma_2'"), HasSubstr("nan"))));
}

TEST(BlfAdaptiveControllerTest, SetNumericParameterRejectsBadValues) {
  BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  auto context = c.CreateDefaultContext();
  using E = std::invalid_argument;
  const int alpha = c.GetNumericParameterIndex("alpha"), kappa = c.GetNumericParameterIndex("kappa");
  const int K1 = c.GetNumericParameterIndex("K1"), Gamma = c.GetNumericParameterIndex("Gamma");
  const int Gamma_d = c.GetNumericParameterIndex("Gamma_d"), Gamma_2 = c.GetNumericParameterIndex("Gamma_2");
  EXPECT_THAT([&] { context->SetNumericParameter(alpha, Eigen::VectorXd::Constant(1, 0.65)); },
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'alpha' must lie in (0, 0.618034)"), HasSubstr("got 0.65"))));
  EXPECT_THAT([&] { context->SetNumericParameter(alpha, Eigen::VectorXd::Constant(1, kNaN)); },
              ThrowsMessage<E>(AllOf(HasSubstr("parameter 'alpha'"), HasSubstr("nan"))));
  EXPECT_THAT([&] { context->SetNumericParameter(kappa, Eigen::VectorXd::Constant(1, -0.1)); },
              ThrowsMessage<E>(HasSubstr("parameter 'kappa' must be finite and > 0, got -0.1")));
  EXPECT_THAT([&] { context->SetNumericParameter(K1, Flat(Mat2(Vec2(-1.0, 2.0).asDiagonal()))); },
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be positive definite (smallest eigenvalue -1)")));
  EXPECT_THAT([&] { context->SetNumericParameter(K1, Flat(Mat3::Identity())); },
              ThrowsMessage<E>(HasSubstr("parameter 'K1' has size 4, got a value of size 9")));
  EXPECT_THAT([&] { context->SetNumericParameter(Gamma, Flat((Mat3() << 1, 0, 0, 0.5, 1, 0, 0, 0, 1).finished())); },
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma' must be symmetric")));
  EXPECT_THAT([&] { context->SetNumericParameter(Gamma_d, Flat(-Mat2::Identity())); },
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma_d' must be positive definite")));
  EXPECT_THAT([&] { context->SetNumericParameter(Gamma_2, Flat(Mat2::Zero())); },
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma_2' must be positive definite (smallest eigenvalue 0)")));
  // A refused value leaves the old one in place.
  EXPECT_EQ(context->get_numeric_parameter(alpha)[0], 0.6);
  EXPECT_EQ(context->get_numeric_parameter(kappa)[0], 0.5625);
  EXPECT_EQ(context->get_numeric_parameter(K1), Flat(10.0 * Mat2::Identity()));
}

// The BLF loop of the paper: reference, controller, saturation, plant, and a per-step logger of r.
struct BlfLoop {
  std::unique_ptr<Diagram> diagram;
  const BlfAdaptiveController* controller;
  const VectorLogger* r_log;
};

BlfLoop MakeBlfLoop(const Vec2& q0, const Vec2& qdot0, double tau_max, BlfGains gains = {}) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem("reference", std::make_unique<TrajectorySource>(2, SinusoidalReference{}.AsFunction()));
  auto* controller = builder.AddNamedSystem("controller", std::make_unique<BlfAdaptiveController>(arm, gains));
  auto* saturation = builder.AddNamedSystem("saturation", Saturation::PaperInput(2, tau_max));
  auto* plant = builder.AddNamedSystem("plant", std::make_unique<ManipulatorPlant>(arm, q0, qdot0));
  auto* r_log = builder.AddNamedSystem("r_log", std::make_unique<VectorLogger>(2));
  builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
  builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
  builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
  builder.Connect(plant->get_q_output(), controller->get_q_input());
  builder.Connect(plant->get_qdot_output(), controller->get_qdot_input());
  builder.Connect(controller->get_v_output(), saturation->get_input_port());
  builder.Connect(saturation->get_output_port(), plant->get_tau_input());
  builder.Connect(saturation->get_output_port(), controller->get_tau_input());
  builder.Connect(controller->get_r_output(), r_log->get_input_port());
  return {builder.Build(), controller, r_log};
}

TEST(BlfAdaptiveControllerTest, RefusesAnInitialStateOutsideTheBarrier) {
  // q(0) = [−0.5, 2], q̇(0) = 0 against q_d(0) = [0, 2], q̇_d(0) = [0.5, 0]: r(0) = [−0.5 − 0.3, 0], ‖r(0)‖ = 0.8.
  BlfLoop loop = MakeBlfLoop(Vec2(-0.5, 2.0), Vec2::Zero(), 5.0);
  Simulator simulator(*loop.diagram);
  EXPECT_THAT([&] { simulator.Initialize(); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'controller'"), HasSubstr("||r(0)|| = 0.8"),
                                                      HasSubstr("kappa = 0.5625"))));
  // With κ just above ‖r(0)‖ the same state is inside, and the run starts.
  BlfGains gains;
  gains.kappa = 0.8000001;
  BlfLoop inside = MakeBlfLoop(Vec2(-0.5, 2.0), Vec2::Zero(), 5.0, gains);
  Simulator ok(*inside.diagram);
  EXPECT_NO_THROW(ok.Initialize());
}

TEST(BlfAdaptiveControllerTest, ABarrierBreachDuringARunThrowsAndKeepsTheLog) {
  // With τ_max = 0.05 the arm cannot follow the reference: r leaves the barrier set ‖r‖ < κ = 0.5625 (it
  // starts at ‖r(0)‖ ≈ 0.3985).
  const double h = 1e-3;
  BlfLoop loop = MakeBlfLoop(Vec2(0.2, 1.8), Vec2::Zero(), 0.05);
  Simulator simulator(*loop.diagram);
  IntegratorConfig config;
  config.fixed_step = h;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  std::string message;
  double breach_time = 0, breach_norm_r = 0, breach_kappa = 0;
  try {
    simulator.AdvanceTo(10.0);
  } catch (const BarrierBreach& e) {
    message = e.what();
    breach_time = e.time();
    breach_norm_r = e.norm_r();
    breach_kappa = e.kappa();
  }
  ASSERT_FALSE(message.empty()) << "the run should have breached the barrier (with a BarrierBreach)";
  EXPECT_THAT(message, AllOf(HasSubstr("'controller'"), HasSubstr("the barrier is breached at t = "),
                             HasSubstr(">= kappa^2 = 0.31640625"), HasSubstr("kappa = 0.5625")));
  std::smatch match;
  ASSERT_TRUE(std::regex_search(message, match, std::regex("breached at t = ([0-9.eE+-]+) s"))) << message;
  const double t_breach = std::stod(match[1]);
  ASSERT_TRUE(std::regex_search(message, match, std::regex("\\(\\|\\|r\\|\\| = ([0-9.eE+-]+)"))) << message;
  EXPECT_GE(std::stod(match[1]), 0.5625);
  // The exception carries the values its message prints.
  EXPECT_NEAR(breach_time, t_breach, 1e-8);
  EXPECT_NEAR(breach_norm_r, std::stod(match[1]), 1e-8);
  EXPECT_GE(breach_norm_r, 0.5625);
  EXPECT_EQ(breach_kappa, 0.5625);

  // The log holds every accepted step up to the failure, all inside the barrier set.
  const auto& log_context = loop.diagram->GetSubsystemContext(*loop.r_log, simulator.get_context());
  const Eigen::VectorXd times = loop.r_log->GetTimes(log_context);
  const Eigen::MatrixXd r = loop.r_log->GetSamples(log_context);
  ASSERT_GT(times.size(), 10);
  EXPECT_NEAR(r.col(0).norm(), std::hypot(0.38, 0.12), 1e-12) << "r(0) = q̇(0) − q̇_d(0) + α e(0) = [−0.38, −0.12]";
  for (Eigen::Index k = 0; k < times.size(); ++k) EXPECT_LT(r.col(k).norm(), 0.5625) << times[k];
  const double t_last = times[times.size() - 1];
  EXPECT_GT(t_breach, t_last) << "the breach happened during the step after the last logged one";
  EXPECT_LE(t_breach, t_last + h + 1e-8);  // the message prints 9 significant digits
  // The last logged r is within one step's change of the barrier.
  EXPECT_GT(r.col(r.cols() - 1).norm(), 0.5625 - 0.05);
}

// ---------------------------------------------------------------------------------------------------------
// ClassicalAdaptiveController

TEST(ClassicalAdaptiveControllerTest, PortsFeedthroughAndState) {
  ClassicalAdaptiveController c(std::make_shared<models::TwoLinkArm>());
  const std::vector<std::string> inputs{"q", "qdot", "q_d", "qdot_d", "qddot_d"};
  ASSERT_EQ(c.num_input_ports(), 5);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(c.get_input_port(i).get_name(), inputs[i]);
    EXPECT_EQ(c.get_input_port(i).size(), 2);
  }
  const std::vector<std::string> outputs{"tau", "r", "e", "theta_hat"};
  const std::vector<int> sizes{2, 2, 2, 3};
  ASSERT_EQ(c.num_output_ports(), 4);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(c.get_output_port(i).get_name(), outputs[i]);
    EXPECT_EQ(c.get_output_port(i).size(), sizes[i]);
  }
  EXPECT_EQ(c.num_continuous_states(), 3);
  EXPECT_EQ(c.GetDirectFeedthroughInputs(c.get_tau_output().get_index()), (std::vector<int>{0, 1, 2, 3, 4}));
  EXPECT_EQ(c.GetDirectFeedthroughInputs(c.get_r_output().get_index()), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(c.GetDirectFeedthroughInputs(c.get_e_output().get_index()), (std::vector<int>{0, 2}));
  EXPECT_TRUE(c.GetDirectFeedthroughInputs(c.get_theta_hat_output().get_index()).empty());
  auto context = c.CreateDefaultContext();
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("Gamma")), Flat(100.0 * Mat3::Identity()));
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("K1")), Flat(10.0 * Mat2::Identity()));
  EXPECT_EQ(context->get_numeric_parameter(c.GetNumericParameterIndex("alpha"))[0], 0.6);
}

TEST(ClassicalAdaptiveControllerTest, OutputsAndDerivativesMatchThePapersLaws) {
  const PaperArm arm;
  for (bool default_gains : {true, false}) {
    ClassicalGains gains;
    if (!default_gains) {
      gains.alpha = 1.3;  // the classical controller has no upper limit on α
      gains.K1 = (Mat2() << 6.0, -1.0, -1.0, 9.0).finished();
      gains.Gamma = (Mat3() << 50.0, 2.0, 0.0, 2.0, 20.0, 1.0, 0.0, 1.0, 80.0).finished();
    }
    ClassicalAdaptiveController c(std::make_shared<models::TwoLinkArm>(), gains);
    auto context = c.CreateDefaultContext();
    const Signals s = TestSignals();
    for (int i = 0; i < 5; ++i) {
      const Vec2* values[] = {&s.q, &s.qdot, &s.q_d, &s.qdot_d, &s.qddot_d};
      context->FixInputPortValue(i, *values[i]);
    }
    const Vec3 theta_hat(0.3, 4.0, -0.2);
    context->SetContinuousState(theta_hat);

    const double alpha = default_gains ? 0.6 : gains.alpha;
    const Mat2 K1 = default_gains ? Mat2(10.0 * Mat2::Identity()) : Mat2(gains.K1);
    const Mat3 Gamma = default_gains ? Mat3(100.0 * Mat3::Identity()) : Mat3(gains.Gamma);
    const PaperTerms t = Terms(arm, alpha, s);
    const Vec2 tau = t.g.inverse() * (-t.Y * theta_hat - t.f0 - K1 * t.r);
    const Vec3 theta_hat_dot = Gamma * t.Y.transpose() * t.r;

    ExpectNear(c.get_tau_output().Eval(*context), tau, 1e-12, "tau");
    ExpectNear(c.get_r_output().Eval(*context), t.r, 1e-15, "r");
    ExpectNear(c.get_e_output().Eval(*context), Vec2(0.05, -0.1), 1e-15, "e");
    ExpectNear(c.get_theta_hat_output().Eval(*context), theta_hat, 0.0, "theta_hat");
    Eigen::VectorXd xdot(3);
    c.CalcTimeDerivatives(*context, xdot);
    ExpectNear(xdot, theta_hat_dot, 1e-10, "theta_hat_dot");
  }
}

// The σ-modification (not in the paper): θ̂̇ = Γ (Yᵀ (r/b + r_d) − σ θ̂) for the BLF law, Γ (Yᵀ r − σ θ̂) for the
// classical one; σ = 0 is the paper's law, and the other states' laws do not change. Written out as above.
TEST(AdaptiveControllersTest, SigmaModificationLeaksTheEstimate) {
  const PaperArm arm;
  const Signals s = TestSignals();
  const Vec3 theta_hat(0.1, 2.0, 0.5);
  BlfGains gains = TestBlfGains();
  gains.sigma = 0.25;
  BlfAdaptiveController blf(std::make_shared<models::TwoLinkArm>(), gains);
  auto context = blf.CreateDefaultContext();
  FixBlfInputs(blf, *context, s);
  const Vec2 r1(0.01, -0.02);
  const Mat2 Kd = (Mat2() << 0.2, -0.1, 0.3, 0.05).finished();
  const Mat2 K2 = (Mat2() << 0.3, 0.1, -0.2, 0.4).finished();
  Eigen::VectorXd x(13);
  x << theta_hat, r1, Flat(Kd), Flat(K2);
  context->SetContinuousState(x);
  const PaperTerms t = Terms(arm, gains.alpha, s);
  const double b = gains.kappa * gains.kappa - t.r.dot(t.r);
  const Vec3 leaked = gains.Gamma * (t.Y.transpose() * t.r / b + t.Y.transpose() * (t.r - r1) - 0.25 * theta_hat);
  Eigen::VectorXd with_sigma(13), without(13);
  blf.CalcTimeDerivatives(*context, with_sigma);
  ExpectNear(with_sigma.head(3), leaked, 1e-11, "theta_hat_dot with sigma");
  context->SetNumericParameter(blf.GetNumericParameterIndex("sigma"), Eigen::VectorXd::Constant(1, 0.0));
  blf.CalcTimeDerivatives(*context, without);
  ExpectNear(with_sigma.head(3) - without.head(3), -0.25 * (gains.Gamma * theta_hat), 1e-12, "the leak");
  EXPECT_EQ(with_sigma.tail(10), without.tail(10));

  ClassicalGains classical_gains;
  classical_gains.sigma = 0.5;
  ClassicalAdaptiveController classical(std::make_shared<models::TwoLinkArm>(), classical_gains);
  auto classical_context = classical.CreateDefaultContext();
  const Vec2* values[] = {&s.q, &s.qdot, &s.q_d, &s.qdot_d, &s.qddot_d};
  for (int i = 0; i < 5; ++i) classical_context->FixInputPortValue(i, *values[i]);
  classical_context->SetContinuousState(theta_hat);
  const PaperTerms tc = Terms(arm, 0.6, s);
  Eigen::VectorXd xdot(3);
  classical.CalcTimeDerivatives(*classical_context, xdot);
  ExpectNear(xdot, Vec3(100.0 * (tc.Y.transpose() * tc.r - 0.5 * theta_hat)), 1e-10, "classical theta_hat_dot with sigma");

  using E = std::invalid_argument;
  for (double bad : {-0.1, kNaN, std::numeric_limits<double>::infinity()}) {
    BlfGains bad_blf;
    bad_blf.sigma = bad;
    EXPECT_THAT([&] { BlfAdaptiveController c(std::make_shared<models::TwoLinkArm>(), bad_blf); },
                ThrowsMessage<E>(HasSubstr("BlfAdaptiveController: parameter 'sigma' must be >= 0 and finite (0 = the "
                                           "paper's law), got")))
        << bad;
    ClassicalGains bad_classical;
    bad_classical.sigma = bad;
    EXPECT_THAT([&] { ClassicalAdaptiveController c(std::make_shared<models::TwoLinkArm>(), bad_classical); },
                ThrowsMessage<E>(HasSubstr("ClassicalAdaptiveController: parameter 'sigma' must be >= 0 and finite")))
        << bad;
    // In a context: the framework's own finiteness check names NaN and inf first, the block's the rest.
    EXPECT_THAT([&] { context->SetNumericParameter(blf.GetNumericParameterIndex("sigma"), Eigen::VectorXd::Constant(1, bad)); },
                ThrowsMessage<E>(AllOf(HasSubstr("parameter 'sigma'"),
                                       HasSubstr(std::isfinite(bad) ? "must be >= 0 and finite" : "must be finite"))))
        << bad;
  }
}

TEST(ClassicalAdaptiveControllerTest, ConstructorRejectsBadParameters) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  auto make = [&](auto modify) {
    return [arm, modify] {
      ClassicalGains g;
      modify(g);
      ClassicalAdaptiveController c(arm, g);
    };
  };
  using E = std::invalid_argument;
  EXPECT_THAT([] { ClassicalAdaptiveController c(nullptr); },
              ThrowsMessage<E>(HasSubstr("ClassicalAdaptiveController: the model is null")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.alpha = 0.0; }),
              ThrowsMessage<E>(HasSubstr("parameter 'alpha' must be > 0, got 0")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.alpha = kNaN; }), ThrowsMessage<E>(HasSubstr("parameter 'alpha' is NaN")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.alpha = kInf; }),
              ThrowsMessage<E>(HasSubstr("parameter 'alpha' must be > 0, got inf")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.K1 = -Mat2::Identity(); }),
              ThrowsMessage<E>(HasSubstr("ClassicalAdaptiveController: parameter 'K1' must be positive definite")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.K1 = Mat3::Identity(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'K1' must be 2x2, got 3x3")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.Gamma = (Eigen::MatrixXd(9, 1) << 1, 0, 0, 0, 1, 0, 0, 0, 1).finished(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma' must be 3x3, got 9x1")));
  EXPECT_THAT(make([](ClassicalGains& g) { g.Gamma = (Mat3() << 1, 2, 0, 0, 1, 0, 0, 0, 1).finished(); }),
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma' must be symmetric")));

  ClassicalAdaptiveController c(arm);
  auto context = c.CreateDefaultContext();
  EXPECT_THAT([&] { context->SetNumericParameter(c.GetNumericParameterIndex("alpha"), Eigen::VectorXd::Constant(1, -1.0)); },
              ThrowsMessage<E>(HasSubstr("parameter 'alpha' must be > 0, got -1")));
  EXPECT_THAT([&] { context->SetNumericParameter(c.GetNumericParameterIndex("Gamma"), Flat(-Mat3::Identity())); },
              ThrowsMessage<E>(HasSubstr("parameter 'Gamma' must be positive definite (smallest eigenvalue -1)")));
}

// From a mutation review: each test below fails on a mutant of the code that every other test passed.
// The barrier set is open: ‖r(0)‖ < κ. On its edge (r(0) = [κ, 0] exactly, κ = 0.5) the BLF laws divide by
// κ² − rᵀr = 0, and the initialization event refuses the state, saying why. (Accepted there, the run failed
// instead in Initialize's first derivative, as a breach "at t = 0" of a barrier it never crossed.)
TEST(BlfAdaptiveControllerTest, AnInitialStateOnTheBarrierItselfIsRefused) {
  BlfGains gains;
  gains.kappa = 0.5;
  BlfAdaptiveController controller(std::make_shared<models::TwoLinkArm>(), gains);
  controller.set_name("controller");
  auto context = controller.CreateDefaultContext();
  context->FixInputPortValue(controller.get_q_input().get_index(), Vec2(0.3, 1.2));
  context->FixInputPortValue(controller.get_qdot_input().get_index(), Vec2(0.5, 0.0));
  context->FixInputPortValue(controller.get_q_d_input().get_index(), Vec2(0.3, 1.2));
  context->FixInputPortValue(controller.get_qdot_d_input().get_index(), Vec2::Zero());
  context->FixInputPortValue(controller.get_qddot_d_input().get_index(), Vec2::Zero());
  context->FixInputPortValue(controller.get_tau_input().get_index(), Vec2::Zero());
  Simulator simulator(controller, std::move(context));
  EXPECT_THAT([&] { simulator.Initialize(); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'controller'"), HasSubstr("||r(0)|| = 0.5"),
                                                      HasSubstr("is not inside the barrier set ||r|| < kappa = 0.5"))));
}

// α lies in the open interval (0, (√5 − 1)/2): the upper limit itself, as a double, is refused too (at
// construction and as a parameter).
TEST(BlfAdaptiveControllerTest, AlphaAtItsUpperLimitIsRefused) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  BlfGains gains;
  gains.alpha = BlfAlphaUpperLimit();
  EXPECT_THAT([&] { BlfAdaptiveController c(arm, gains); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("parameter 'alpha' must lie in (0, 0.618034)")));
  gains.alpha = std::nextafter(BlfAlphaUpperLimit(), 0.0);
  EXPECT_NO_THROW(BlfAdaptiveController(arm, gains));
  BlfAdaptiveController c(arm);
  auto context = c.CreateDefaultContext();
  EXPECT_THAT([&] { context->SetNumericParameter(c.GetNumericParameterIndex("alpha"),
                                                 Eigen::VectorXd::Constant(1, BlfAlphaUpperLimit())); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("parameter 'alpha' must lie in (0, 0.618034)")));
}

// A 2-joint model whose M(q) = −I is negative definite: its determinant is 1 > 0, so the 2x2 path's check
// needs M(0, 0) > 0 too (det > 0 alone inverted −I silently, and θ̂ adapted the wrong way).
TEST(BlfAdaptiveControllerTest, ANegativeDefiniteTwoJointMassMatrixIsRefused) {
  BlfAdaptiveController controller(
      std::make_shared<const test_support::ConstantInertia>(-Eigen::MatrixXd::Identity(2, 2), 3, "negative_definite"));
  controller.set_name("blf");
  auto context = controller.CreateDefaultContext();
  for (int i = 0; i < 6; ++i) context->FixInputPortValue(i, Vec2(0.01 * i, 0.0));
  EXPECT_THAT([&] { Simulator(controller, std::move(context)).AdvanceTo(0.1); },
              ThrowsMessage<std::runtime_error>(
                  AllOf(HasSubstr("system 'blf' failed computing its derivatives"), HasSubstr("M(q) is not positive definite"))));
}

// SetThetaHat writes θ̂ where the laws read it: v (BLF) and τ (classical) move by W(q, q̇) Δθ̂ (v = W θ̂ + …),
// and the theta_hat output shows it. A wrong size, a NaN or another system's context is refused, naming the
// controller, and leaves the context as it was.
TEST(AdaptiveControllersTest, SetThetaHatWritesTheEstimateTheLawsRead) {
  const Signals s = TestSignals();
  const Vec3 theta_hat(0.242, 5.3, 1.1);  // the arm's θ
  const Vec2 W_theta = PaperArm::W(s.q, s.qdot) * theta_hat;
  BlfAdaptiveController blf(std::make_shared<models::TwoLinkArm>());
  blf.set_name("blf");
  ClassicalAdaptiveController classical(std::make_shared<models::TwoLinkArm>());
  classical.set_name("classical");
  auto blf_context = blf.CreateDefaultContext();
  auto classical_context = classical.CreateDefaultContext();
  FixBlfInputs(blf, *blf_context, s);
  const Vec2* values[] = {&s.q, &s.qdot, &s.q_d, &s.qdot_d, &s.qddot_d};
  for (int i = 0; i < 5; ++i) classical_context->FixInputPortValue(i, *values[i]);
  const Eigen::VectorXd v0 = blf.get_v_output().Eval(*blf_context);
  const Eigen::VectorXd tau0 = classical.get_tau_output().Eval(*classical_context);

  blf.SetThetaHat(*blf_context, theta_hat);
  classical.SetThetaHat(*classical_context, theta_hat);
  EXPECT_EQ(blf.get_theta_hat_output().Eval(*blf_context), Eigen::VectorXd(theta_hat));
  EXPECT_EQ(classical.get_theta_hat_output().Eval(*classical_context), Eigen::VectorXd(theta_hat));
  ExpectNear(blf.get_v_output().Eval(*blf_context) - v0, W_theta, 1e-14, "BLF v(theta_hat) - v(0)");
  ExpectNear(classical.get_tau_output().Eval(*classical_context) - tau0, W_theta, 1e-14, "classical tau(theta_hat) - tau(0)");
  // The rest of the BLF state (r1, K_d, K_2) is untouched.
  EXPECT_EQ(blf_context->get_continuous_state().tail(10), Eigen::VectorXd::Zero(10));

  EXPECT_THAT([&] { blf.SetThetaHat(*blf_context, Vec2(1, 2)); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("BlfAdaptiveController 'blf': SetThetaHat needs 3 entries (the model's parameters), got 2")));
  EXPECT_THAT([&] { classical.SetThetaHat(*classical_context, Vec3(7, std::nan(""), 8)); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("ClassicalAdaptiveController 'classical': SetThetaHat: theta_hat[1] is nan")));
  // (Other values than the ones the contexts hold, so that a write before a refusal would show.)
  EXPECT_THAT([&] { blf.SetThetaHat(*classical_context, Vec3(9, 9, 9)); },
              ThrowsMessage<std::invalid_argument>(AllOf(
                  HasSubstr("BlfAdaptiveController 'blf': SetThetaHat was given the context of system 'classical'"),
                  HasSubstr("GetMutableSubsystemContext"))));
  EXPECT_EQ(blf_context->get_continuous_state().head(3), theta_hat);
  EXPECT_EQ(classical_context->get_continuous_state(), theta_hat);
}

}  // namespace
}  // namespace kappa::systems
