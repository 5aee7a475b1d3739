// The paper's closed loops (Section IV) with the analytic two-link arm: reference q_d = [0.5 sin t, 2 cos(t/4)],
// paper gains, RK4 with h = 1 ms, NormMonitors on r, q, q̇ and τ. The scenario's initial state is
// q(0) = [0.2, 1.8], q̇(0) = 0 (the paper does not give one).

#include <algorithm>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include <Eigen/Dense>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/classical_adaptive_controller.h"
#include "kappa/systems/design_check.h"
#include "kappa/systems/linear_system.h"
#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/norm_monitor.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/random_source.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

// The paper's constants (Section IV) and the derived ones, worked out by hand: δ₁ = 3.6 − 2 = 1.6,
// δ₂ = 2.1 − 0.6 = 1.5, δ = 1.5, κ = 0.6 · 1.5 / 1.6 = 0.5625.
constexpr double kAlpha = 0.6;
constexpr double kKappa = 0.5625;
constexpr double kBeta1 = 3.6;
constexpr double kBeta2 = 2.1;
constexpr double kTauMax = 5.0;
constexpr double kHorizon = 30.0;
constexpr double kStep = 1e-3;

const Eigen::Vector2d kQ0(0.2, 1.8);
const Eigen::Vector2d kQdot0(0.0, 0.0);

// q_d(t) = [0.5 sin t, 2 cos(t/4)], written out here rather than taken from SinusoidalReference.
Eigen::Vector2d ReferenceAt(double t) { return {0.5 * std::sin(t), 2.0 * std::cos(t / 4)}; }

TEST(ManipulatorPlantTest, DerivativeIsTheVelocityAndThePapersAcceleration) {
  // ẋ = [q̇, q̈] with q̈ from the paper's arm, M(q) q̈ + V_m(q, q̇) q̇ + F_d q̇ = τ, written out here:
  // M = [p1 + 2 p3 c2, p2 + p3 c2; p2 + p3 c2, p2], V_m q̇ = p3 s2 [−(2 q̇1 q̇2 + q̇2²), q̇1²].
  const models::TwoLinkArm::Parameters p;
  auto arm = std::make_shared<const models::TwoLinkArm>();
  const Eigen::Vector2d q(0.4, -1.3), qdot(0.7, -0.2), tau(1.5, -0.8);
  ManipulatorPlant plant(arm, q, qdot);
  auto context = plant.CreateDefaultContext();
  context->FixInputPortValue(0, tau);
  Eigen::VectorXd xdot(4);
  plant.CalcTimeDerivatives(*context, xdot);
  const double c2 = std::cos(q[1]), s2 = std::sin(q[1]);
  Eigen::Matrix2d M;
  M << p.p1 + 2 * p.p3 * c2, p.p2 + p.p3 * c2, p.p2 + p.p3 * c2, p.p2;
  const Eigen::Vector2d coriolis(-p.p3 * s2 * (2 * qdot[0] * qdot[1] + qdot[1] * qdot[1]), p.p3 * s2 * qdot[0] * qdot[0]);
  const Eigen::Vector2d friction(p.fd1 * qdot[0], p.fd2 * qdot[1]);
  const Eigen::Vector2d qddot = M.partialPivLu().solve(tau - coriolis - friction);
  EXPECT_EQ(xdot.head(2), qdot);
  EXPECT_NEAR(xdot[2], qddot[0], 1e-12);
  EXPECT_NEAR(xdot[3], qddot[1], 1e-12);
}

enum class Kind { kBlf, kClassical };

struct Loop {
  std::unique_ptr<Diagram> diagram;
  const NormMonitor* r_monitor;
  const NormMonitor* q_monitor;
  const NormMonitor* qdot_monitor;
  const NormMonitor* tau_monitor;
  const ManipulatorPlant* plant;
  const VectorLogger* e_log;
};

Loop MakeLoop(Kind kind, const Eigen::Vector2d& q0, const Eigen::Vector2d& qdot0) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem("reference", std::make_unique<TrajectorySource>(2, SinusoidalReference{}.AsFunction()));
  auto* plant = builder.AddNamedSystem("plant", std::make_unique<ManipulatorPlant>(arm, q0, qdot0));
  auto* r_monitor = builder.AddNamedSystem("r_monitor", std::make_unique<NormMonitor>(2, kKappa, true, false, "r"));
  auto* q_monitor = builder.AddNamedSystem("q_monitor", std::make_unique<NormMonitor>(2, kBeta1, true, false, "q"));
  auto* qdot_monitor = builder.AddNamedSystem("qdot_monitor", std::make_unique<NormMonitor>(2, kBeta2, true, false, "qdot"));
  auto* tau_monitor = builder.AddNamedSystem("tau_monitor", std::make_unique<NormMonitor>(2, kTauMax, false, false, "tau"));
  auto* e_log = builder.AddNamedSystem("e_log", std::make_unique<VectorLogger>(2, 0.5));
  const OutputPort<Eigen::VectorXd>* tau = nullptr;
  const OutputPort<Eigen::VectorXd>* r = nullptr;
  const OutputPort<Eigen::VectorXd>* e = nullptr;
  if (kind == Kind::kBlf) {
    auto* controller = builder.AddNamedSystem("controller", std::make_unique<BlfAdaptiveController>(arm));
    auto* saturation = builder.AddNamedSystem("saturation", Saturation::PaperInput(2, kTauMax));
    builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
    builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
    builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
    builder.Connect(plant->get_q_output(), controller->get_q_input());
    builder.Connect(plant->get_qdot_output(), controller->get_qdot_input());
    builder.Connect(controller->get_v_output(), saturation->get_input_port());
    builder.Connect(saturation->get_output_port(), controller->get_tau_input());
    tau = &saturation->get_output_port();
    r = &controller->get_r_output();
    e = &controller->get_e_output();
  } else {
    auto* controller = builder.AddNamedSystem("controller", std::make_unique<ClassicalAdaptiveController>(arm));
    builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
    builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
    builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
    builder.Connect(plant->get_q_output(), controller->get_q_input());
    builder.Connect(plant->get_qdot_output(), controller->get_qdot_input());
    tau = &controller->get_tau_output();
    r = &controller->get_r_output();
    e = &controller->get_e_output();
  }
  builder.Connect(*tau, plant->get_tau_input());
  builder.Connect(*tau, tau_monitor->get_input_port());
  builder.Connect(*r, r_monitor->get_input_port());
  builder.Connect(*e, e_log->get_input_port());
  builder.Connect(plant->get_q_output(), q_monitor->get_input_port());
  builder.Connect(plant->get_qdot_output(), qdot_monitor->get_input_port());
  return {builder.Build(), r_monitor, q_monitor, qdot_monitor, tau_monitor, plant, e_log};
}

struct LoopRun {
  SimulatorStatus status;
  NormRecord r, q, qdot, tau;
  double final_time;
  double final_e;        // ‖q(T) − q_d(T)‖, from the plant's state and the hand-written reference
  double late_max_e;     // max ‖e‖ over the last third of the horizon, from the periodic log
};

LoopRun Simulate(Kind kind, const Eigen::Vector2d& q0, const Eigen::Vector2d& qdot0) {
  Loop loop = MakeLoop(kind, q0, qdot0);
  Simulator simulator(*loop.diagram);
  IntegratorConfig config;
  config.fixed_step = kStep;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  LoopRun run;
  run.status = simulator.AdvanceTo(kHorizon);
  const Context& root = simulator.get_context();
  auto record = [&](const NormMonitor* m) { return m->GetRecord(loop.diagram->GetSubsystemContext(*m, root)); };
  run.r = record(loop.r_monitor);
  run.q = record(loop.q_monitor);
  run.qdot = record(loop.qdot_monitor);
  run.tau = record(loop.tau_monitor);
  run.final_time = root.get_time();
  const auto x = loop.diagram->GetSubsystemContext(*loop.plant, root).get_continuous_state();
  run.final_e = (Eigen::Vector2d(x.head(2)) - ReferenceAt(run.final_time)).norm();
  const auto& log_context = loop.diagram->GetSubsystemContext(*loop.e_log, root);
  const Eigen::VectorXd times = loop.e_log->GetTimes(log_context);
  const Eigen::MatrixXd e = loop.e_log->GetSamples(log_context);
  run.late_max_e = 0;
  for (Eigen::Index k = 0; k < times.size(); ++k) {
    if (times[k] >= 2 * kHorizon / 3) run.late_max_e = std::max(run.late_max_e, e.col(k).norm());
  }
  return run;
}

const DesignCheck& CheckNamed(const DesignReport& report, const std::string& name) {
  for (const auto& check : report.checks) {
    if (check.name == name) return check;
  }
  throw std::logic_error("no design check named '" + name + "'");
}

// e(0) = [0.2, −0.2], ė(0) = q̇(0) − q̇_d(0) = [−0.5, 0], r(0) = ė(0) + 0.6 e(0) = [−0.38, −0.12].
const double kE0 = std::sqrt(0.08);
const double kEdot0 = 0.5;
const double kR0 = std::hypot(0.38, 0.12);

TEST(ClosedLoopTest, TheScenarioSatisfiesAssumption3) {
  TrajectorySource reference(2, SinusoidalReference{}.AsFunction());
  const DesignReport report = CheckDesign(ConstraintDesign{}, reference, kQ0, kQdot0, kHorizon);
  EXPECT_DOUBLE_EQ(report.delta1, 1.6);
  EXPECT_DOUBLE_EQ(report.delta2, 1.5);
  EXPECT_DOUBLE_EQ(report.delta, 1.5);
  EXPECT_DOUBLE_EQ(report.kappa, kKappa);

  const DesignCheck& e0 = CheckNamed(report, "Assumption 3: ||e(0)|| < kappa");
  EXPECT_TRUE(e0.ok);
  EXPECT_NEAR(e0.value, kE0, 1e-15);
  EXPECT_DOUBLE_EQ(e0.bound, kKappa);
  const DesignCheck& edot0 = CheckNamed(report, "Assumption 3: ||edot(0)|| < delta2");
  EXPECT_TRUE(edot0.ok);
  EXPECT_NEAR(edot0.value, kEdot0, 1e-15);
  EXPECT_DOUBLE_EQ(edot0.bound, 1.5);
  const DesignCheck& r0 = CheckNamed(report, "Lemma 1: ||r(0)|| < kappa");
  EXPECT_TRUE(r0.ok);
  EXPECT_NEAR(r0.value, kR0, 1e-15);
  EXPECT_TRUE(CheckNamed(report, "0 < alpha < (sqrt(5)-1)/2").ok);
  EXPECT_TRUE(CheckNamed(report, "alpha1 < beta1").ok);
  EXPECT_TRUE(CheckNamed(report, "alpha2 < beta2").ok);

  // Assumption 1: max ‖q_d‖ = 2 (at t = 0, 4π, 8π) meets α₁ = 2. But ‖q̇_d‖² = 0.25 cos² t + 0.25 sin²(t/4)
  // reaches 0.5 at t = 2π: the paper's α₂ = 0.6 is below its own reference's √0.5 ≈ 0.707.
  const DesignCheck& qd = CheckNamed(report, "Assumption 1: max ||q_d|| <= alpha1");
  EXPECT_NEAR(qd.value, 2.0, 1e-12);
  EXPECT_TRUE(qd.ok);
  const DesignCheck& qdotd = CheckNamed(report, "Assumption 1: max ||qdot_d|| <= alpha2");
  // Found to rounding, not to the 1 ms sampling (which gave 0.70710677, 6e-9 low).
  EXPECT_NEAR(qdotd.value, std::sqrt(0.5), 2e-16);
  EXPECT_FALSE(qdotd.ok);
}

// Peaks between samples: ‖q_d‖ = |A sin(ωt + φ)| peaks at A where ωt + φ = π/2 (mod π), and
// ‖q̇_d‖ = |Aω cos(ωt + φ)| at Aω where ωt + φ = 0 (mod π). Sampled every 0.1 s, the largest samples are
// 8e-6 (‖q_d‖) and 7e-5 (‖q̇_d‖) below the peaks; refined, the maxima are exact to rounding, and a bound
// between the sampled and the true maximum is reported as broken.
TEST(ClosedLoopTest, DesignCheckFindsAssumption1MaximaBetweenSamples) {
  const double A = 1.5, w = 0.8;
  const double t_peak = 1.25;  // ω t_peak + φ = π/2
  const double phi = M_PI / 2 - w * t_peak;
  const TrajectorySource reference(1, [&](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd,
                                          Eigen::Ref<Eigen::VectorXd> qdd) {
    q[0] = A * std::sin(w * t + phi);
    qd[0] = A * w * std::cos(w * t + phi);
    qdd[0] = -A * w * w * std::sin(w * t + phi);
  });
  ConstraintDesign design;
  design.alpha1 = A - 1e-6;  // between the sampled maximum (A − 7e-4) and the true one
  design.alpha2 = A * w - 1e-6;
  design.beta1 = 4.0;
  design.beta2 = 4.0;
  const DesignReport report = CheckDesign(design, reference, Eigen::VectorXd::Zero(1), Eigen::VectorXd::Zero(1), 10.0, 0.1);
  const DesignCheck& q_max = CheckNamed(report, "Assumption 1: max ||q_d|| <= alpha1");
  EXPECT_NEAR(q_max.value, A, 4e-16);
  EXPECT_FALSE(q_max.ok);
  const DesignCheck& qdot_max = CheckNamed(report, "Assumption 1: max ||qdot_d|| <= alpha2");
  EXPECT_NEAR(qdot_max.value, A * w, 4e-16);
  EXPECT_FALSE(qdot_max.ok);
  // A constant reference (every sample a tie) reports its value.
  const TrajectorySource constant(2, [](double, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd,
                                        Eigen::Ref<Eigen::VectorXd> qdd) {
    q << 0.3, 0.4;
    qd.setZero();
    qdd.setZero();
  });
  const DesignReport flat = CheckDesign(ConstraintDesign{}, constant, kQ0, kQdot0, 5.0);
  EXPECT_EQ(CheckNamed(flat, "Assumption 1: max ||q_d|| <= alpha1").value, 0.5);
  EXPECT_EQ(CheckNamed(flat, "Assumption 1: max ||qdot_d|| <= alpha2").value, 0.0);
}

// ‖q_d‖ = |A sin(ω (t − t_peak) + π/2)|, which peaks at A at t_peak; q̇_d its derivative.
TrajectorySource PeakAt(double A, double w, double t_peak) {
  return TrajectorySource(1, [=](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd,
                                 Eigen::Ref<Eigen::VectorXd> qdd) {
    q[0] = A * std::cos(w * (t - t_peak));
    qd[0] = -A * w * std::sin(w * (t - t_peak));
    qdd[0] = -A * w * w * std::cos(w * (t - t_peak));
  });
}

double MaxNormQd(const TrajectorySource& reference, double t_final, double sample_dt) {
  ConstraintDesign design;
  design.beta1 = design.beta2 = 4.0;
  const DesignReport report =
      CheckDesign(design, reference, Eigen::VectorXd::Zero(1), Eigen::VectorXd::Zero(1), t_final, sample_dt);
  return CheckNamed(report, "Assumption 1: max ||q_d|| <= alpha1").value;
}

// A peak in the first or the last sample interval has no sample beyond it, and was left as sampled (7.7e-4
// low here); on a long horizon Brent's tolerance, relative to t, outgrew the bracket (no refinement near
// t = 1e5 s). Both are found to rounding now.
TEST(ClosedLoopTest, DesignCheckFindsAssumption1MaximaAtTheEndsAndOnLongHorizons) {
  EXPECT_NEAR(MaxNormQd(PeakAt(1.5, 0.8, 0.04), 2.0, 0.1), 1.5, 4e-16);
  EXPECT_NEAR(MaxNormQd(PeakAt(1.5, 0.8, 1.96), 2.0, 0.1), 1.5, 4e-16);
  EXPECT_NEAR(MaxNormQd(PeakAt(1.5, 0.8, 1.9996), 2.0, 1e-3), 1.5, 4e-16);
  // Samples every 100 s over 2e5 s; the peak 37 s past one, of a sinusoid with a period of 6283 s.
  EXPECT_NEAR(MaxNormQd(PeakAt(1.5, 1e-3, 1e5 + 37), 2e5, 100.0), 1.5, 4e-16);
}

// A NaN reference was dropped by std::max and passed Assumption 1 with max 0; a sample_dt of 1e-300 made
// the sample count infinite (an undefined conversion that sampled nothing and passed).
TEST(ClosedLoopTest, DesignCheckRefusesWhatItCannotSample) {
  const TrajectorySource nan_reference(2, [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd,
                                             Eigen::Ref<Eigen::VectorXd> qdd) {
    q << 0.1, t > 1.0 ? std::nan("") : 0.2;
    qd.setZero();
    qdd.setZero();
  });
  EXPECT_THAT([&] { CheckDesign(ConstraintDesign{}, nan_reference, kQ0, kQdot0, kHorizon); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the reference is not finite at t = 1.001")));
  const TrajectorySource reference(2, SinusoidalReference{}.AsFunction());
  for (const double dt : {1e-300, 1e-12}) {
    EXPECT_THAT([&] { CheckDesign(ConstraintDesign{}, reference, kQ0, kQdot0, kHorizon, dt); },
                ThrowsMessage<std::invalid_argument>(HasSubstr("samples of the reference, more than 1e+08")));
  }
  // A NaN start was reported as rows of value nan, not an error.
  EXPECT_THAT([&] { CheckDesign(ConstraintDesign{}, reference, Eigen::Vector2d(std::nan(""), 1.8), kQdot0, kHorizon); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("design check: q0[0] = nan is not finite")));
  EXPECT_THAT([&] { CheckDesign(ConstraintDesign{}, reference, kQ0, Eigen::Vector2d(0, INFINITY), kHorizon); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("design check: qdot0[1] = inf is not finite")));
  EXPECT_THAT([&] { CheckDesign(ConstraintDesign{}, reference, kQ0, kQdot0, kHorizon, INFINITY); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("must be > 0 and finite")));
}

// paper_comparison sampled every 1 ms whatever the horizon: 2e5 s was refused for "t_final / sample_dt =
// 200000 / 0.001", a sample_dt the user never set.
TEST(ClosedLoopTest, DesignSampleStepKeepsLongHorizonsWithinTheSampleLimit) {
  EXPECT_EQ(DesignSampleStep(30.0), 1e-3);
  EXPECT_EQ(DesignSampleStep(1e5), 1e-3);
  for (const double t_final : {2e5, 1e7, 3.3e9, 1e300}) {
    const double step = DesignSampleStep(t_final);
    EXPECT_GT(step, 1e-3) << t_final;
    EXPECT_LE(t_final / step, kMaxDesignSamples) << t_final;
    EXPECT_GT(t_final / step, 0.999999 * kMaxDesignSamples) << t_final;
  }
  EXPECT_THAT([] { DesignSampleStep(0.0); }, ThrowsMessage<std::invalid_argument>(HasSubstr("t_final must be > 0")));
  EXPECT_THAT([] { DesignSampleStep(INFINITY); }, ThrowsMessage<std::invalid_argument>(HasSubstr("got inf")));
  // CheckDesign refuses more than kMaxDesignSamples (DesignCheckRefusesWhatItCannotSample): the bound
  // above is the one it accepts. (Sampling 1e8 times took 12 s under the sanitizers: not run here.)
}

TEST(ClosedLoopTest, BlfLoopKeepsEveryConstraintAndTracks) {
  const LoopRun run = Simulate(Kind::kBlf, kQ0, kQdot0);
  EXPECT_FALSE(run.status.reached_termination());
  EXPECT_EQ(run.final_time, kHorizon);
  EXPECT_EQ(run.r.samples, run.q.samples);
  EXPECT_GE(run.r.samples, static_cast<long>(kHorizon / kStep) + 1);

  EXPECT_FALSE(run.r.violated()) << "first violation at t = " << run.r.first_violation;
  EXPECT_LT(run.r.max_norm, kKappa);
  // ‖r‖ never grows above its initial value here.
  EXPECT_NEAR(run.r.max_norm, kR0, 1e-12);
  EXPECT_EQ(run.r.time_of_max, 0.0);
  EXPECT_FALSE(run.q.violated());
  EXPECT_LT(run.q.max_norm, kBeta1);
  EXPECT_FALSE(run.qdot.violated());
  EXPECT_LT(run.qdot.max_norm, kBeta2);
  EXPECT_FALSE(run.tau.violated());
  EXPECT_LE(run.tau.max_norm, kTauMax);

  // Tracking: the error left after 20 s is a small fraction of ‖e(0)‖.
  EXPECT_LT(run.final_e, 0.1 * kE0);
  EXPECT_LT(run.late_max_e, 0.15 * kE0);
}

// The BLF loop with what a bench adds: noise on the measured q (N(0, (1e-4 rad)²), drawn every ms) and an
// actuator lag of 5 ms between the saturation and the plant. The lag has no feedthrough, so the loop is not
// algebraic; the controller's tau input still takes the saturation's output, as the paper's. The applied
// torque, a lag of a signal inside the saturation's box, stays inside it, so within tau_max; the controller
// keeps its (measured) ||r|| under the barrier and tracks as without them.
TEST(ClosedLoopTest, BlfLoopKeepsItsConstraintsWithSensorNoiseAndAnActuatorLag) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem("reference", std::make_unique<TrajectorySource>(2, SinusoidalReference{}.AsFunction()));
  auto* plant = builder.AddNamedSystem("plant", std::make_unique<ManipulatorPlant>(arm, kQ0, kQdot0));
  auto* controller = builder.AddNamedSystem("controller", std::make_unique<BlfAdaptiveController>(arm));
  auto* saturation = builder.AddNamedSystem("saturation", Saturation::PaperInput(2, kTauMax));
  auto* lag = builder.AddNamedSystem("actuator", LinearSystem::FirstOrderLag(2, 0.005));
  auto* noise = builder.AddNamedSystem("noise", RandomSource::Gaussian(2, 1e-4, 1e-3, 20261218));
  auto* measured = builder.AddNamedSystem("measured_q", std::make_unique<Adder>(2, 2));
  auto* r_monitor = builder.AddNamedSystem("r_monitor", std::make_unique<NormMonitor>(2, kKappa, true, false, "r"));
  auto* tau_monitor = builder.AddNamedSystem("tau_monitor", std::make_unique<NormMonitor>(2, kTauMax, false, false, "tau"));
  builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
  builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
  builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
  builder.Connect(plant->get_q_output(), measured->get_input_port(0));
  builder.Connect(noise->get_output_port(), measured->get_input_port(1));
  builder.Connect(measured->get_output_port(), controller->get_q_input());
  builder.Connect(plant->get_qdot_output(), controller->get_qdot_input());
  builder.Connect(controller->get_v_output(), saturation->get_input_port());
  builder.Connect(saturation->get_output_port(), controller->get_tau_input());
  builder.Connect(saturation->get_output_port(), lag->get_input_port());
  builder.Connect(lag->get_output_port(), plant->get_tau_input());
  builder.Connect(lag->get_output_port(), tau_monitor->get_input_port());
  builder.Connect(controller->get_r_output(), r_monitor->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = kStep;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  const SimulatorStatus status = simulator.AdvanceTo(kHorizon);
  const Context& root = simulator.get_context();
  EXPECT_FALSE(status.reached_termination());
  const NormRecord r = r_monitor->GetRecord(diagram->GetSubsystemContext(*r_monitor, root));
  const NormRecord tau = tau_monitor->GetRecord(diagram->GetSubsystemContext(*tau_monitor, root));
  EXPECT_FALSE(r.violated()) << "first violation at t = " << r.first_violation;
  EXPECT_LT(r.max_norm, kKappa);
  EXPECT_NEAR(r.max_norm, 0.3986, 5e-5);  // the README's figure
  EXPECT_FALSE(tau.violated());
  EXPECT_LE(tau.max_norm, kTauMax);
  const auto x = diagram->GetSubsystemContext(*plant, root).get_continuous_state();
  const double final_e = (Eigen::Vector2d(x.head(2)) - ReferenceAt(kHorizon)).norm();
  EXPECT_LT(final_e, 0.1 * kE0);
  EXPECT_NEAR(final_e, 0.0135, 5e-5);  // the README's figure
  EXPECT_EQ(simulator.get_statistics().discrete_updates, static_cast<long>(kHorizon / 1e-3) + 1);
}

TEST(ClosedLoopTest, ClassicalLoopExceedsTheInputBound) {
  const LoopRun run = Simulate(Kind::kClassical, kQ0, kQdot0);
  EXPECT_FALSE(run.status.reached_termination());
  EXPECT_EQ(run.final_time, kHorizon);

  // τ(0) = M(q0) (q̈_d(0) − α ė(0) − K₁ r(0)) with θ̂(0) = 0 (h₀ = 0 for this arm), by hand:
  // q̈_d(0) = [0, −0.125], ė(0) = [−0.5, 0], r(0) = [−0.38, −0.12].
  const double c2 = std::cos(1.8);
  Eigen::Matrix2d M;
  M << 3.473 + 2 * 0.242 * c2, 0.196 + 0.242 * c2, 0.196 + 0.242 * c2, 0.196;
  const Eigen::Vector2d a(0.0 + kAlpha * 0.5 + 10 * 0.38, -0.125 + 10 * 0.12);
  const double tau0 = (M * a).norm();
  ASSERT_GT(tau0, kTauMax);

  ASSERT_TRUE(run.tau.violated());
  EXPECT_EQ(run.tau.first_violation, 0.0);
  EXPECT_GE(run.tau.max_norm, tau0 - 1e-12);
  EXPECT_GT(run.tau.violation_duration, 0.0);
  // Unsaturated, it tracks (no state bound is at stake from this start).
  EXPECT_LT(run.final_e, 0.1 * kE0);
  EXPECT_FALSE(run.q.violated());
  EXPECT_FALSE(run.qdot.violated());
}

TEST(ClosedLoopTest, BlfNeedsLessTorqueThanClassical) {
  const LoopRun blf = Simulate(Kind::kBlf, kQ0, kQdot0);
  const LoopRun classical = Simulate(Kind::kClassical, kQ0, kQdot0);
  EXPECT_LT(blf.tau.max_norm, classical.tau.max_norm);
  EXPECT_LE(blf.tau.max_norm, kTauMax);
  EXPECT_GT(classical.tau.max_norm, 2 * kTauMax);
}

TEST(ClosedLoopTest, AnInitialStateOutsideTheBarrierSetIsRefused) {
  // q(0) = [−0.5, 2]: e(0) = [−0.5, 0] and ė(0) = [−0.5, 0] meet Assumption 3 (0.5 < κ, 0.5 < δ₂), but
  // r(0) = [−0.8, 0] lies outside ‖r‖ < κ.
  const Eigen::Vector2d q0(-0.5, 2.0);
  TrajectorySource reference(2, SinusoidalReference{}.AsFunction());
  const DesignReport report = CheckDesign(ConstraintDesign{}, reference, q0, kQdot0, kHorizon);
  EXPECT_TRUE(CheckNamed(report, "Assumption 3: ||e(0)|| < kappa").ok);
  EXPECT_TRUE(CheckNamed(report, "Assumption 3: ||edot(0)|| < delta2").ok);
  const DesignCheck& r0 = CheckNamed(report, "Lemma 1: ||r(0)|| < kappa");
  EXPECT_FALSE(r0.ok);
  EXPECT_NEAR(r0.value, 0.8, 1e-15);

  Loop loop = MakeLoop(Kind::kBlf, q0, kQdot0);
  Simulator simulator(*loop.diagram);
  EXPECT_THAT([&] { simulator.AdvanceTo(kHorizon); },
              ThrowsMessage<std::runtime_error>(
                  AllOf(HasSubstr("'controller' failed at t = 0"), HasSubstr("||r(0)|| = 0.8"), HasSubstr("kappa = 0.5625"))));
  EXPECT_EQ(simulator.get_context().get_time(), 0.0);

  // The classical controller has no barrier: it starts, and r(0) is outside the set.
  const LoopRun classical = Simulate(Kind::kClassical, q0, kQdot0);
  EXPECT_TRUE(classical.r.violated());
  EXPECT_EQ(classical.r.first_violation, 0.0);
  EXPECT_NEAR(classical.r.max_norm, 0.8, 1e-12);
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// Assumption 3 is strict: ‖ė(0)‖ = δ₂ exactly (δ₂ = 2 − 0.5 = 1.5, ė(0) = [2, 0] − [0.5, 0]) fails it.
TEST(ClosedLoopTest, AnInitialVelocityErrorAtDelta2FailsAssumption3) {
  TrajectorySource reference(2, SinusoidalReference{}.AsFunction());
  ConstraintDesign design;
  design.alpha2 = 0.5;
  design.beta2 = 2.0;
  const DesignReport report = CheckDesign(design, reference, ReferenceAt(0.0), Eigen::Vector2d(2.0, 0.0), kHorizon);
  const DesignCheck& edot0 = CheckNamed(report, "Assumption 3: ||edot(0)|| < delta2");
  EXPECT_EQ(edot0.value, 1.5);
  EXPECT_EQ(edot0.bound, 1.5);
  EXPECT_FALSE(edot0.ok);
  EXPECT_FALSE(report.all_ok());
}

// Find matches the start of a check's name, not any part of it.
TEST(ClosedLoopTest, DesignReportFindMatchesTheStartOfAName) {
  TrajectorySource reference(2, SinusoidalReference{}.AsFunction());
  const DesignReport report = CheckDesign(ConstraintDesign{}, reference, kQ0, kQdot0, kHorizon);
  const DesignCheck* e0 = report.Find("Assumption 3");
  ASSERT_NE(e0, nullptr);
  EXPECT_EQ(e0->name, "Assumption 3: ||e(0)|| < kappa");
  EXPECT_EQ(report.Find("Lemma 1"), &CheckNamed(report, "Lemma 1: ||r(0)|| < kappa"));
  EXPECT_EQ(report.Find("beta1"), nullptr);          // inside "alpha1 < beta1" only
  EXPECT_EQ(report.Find("||edot(0)||"), nullptr);    // inside an Assumption 3 row only
}

}  // namespace
}  // namespace kappa::systems
