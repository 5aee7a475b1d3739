#include "kappa/models/two_link_arm.h"

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>

#include <Eigen/Dense>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace kappa::models {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;

constexpr int kSamples = 200;

// The paper's arm written out (Section IV; docs/paper.md), independently of the model.
struct Paper {
  double p1 = 3.473, p2 = 0.196, p3 = 0.242, fd1 = 5.3, fd2 = 1.1;
  Mat2 M(const Vec2& q) const {
    const double c2 = std::cos(q[1]);
    Mat2 m;
    m << p1 + 2 * p3 * c2, p2 + p3 * c2, p2 + p3 * c2, p2;
    return m;
  }
  Mat2 Vm(const Vec2& q, const Vec2& qd) const {
    const double s2 = std::sin(q[1]);
    Mat2 v;
    v << -p3 * s2 * qd[1], -p3 * s2 * (qd[0] + qd[1]), p3 * s2 * qd[0], 0.0;
    return v;
  }
  Vec2 Fd(const Vec2& qd) const { return {fd1 * qd[0], fd2 * qd[1]}; }
};

// Random states in the region the paper's constraints allow (‖q̇‖ < 2.1, ‖τ‖ ≤ 5), and somewhat beyond.
class RandomStates {
 public:
  explicit RandomStates(unsigned seed) : rng_(seed) {}
  Vec2 Uniform(double lo, double hi) {
    std::uniform_real_distribution<double> d(lo, hi);
    return {d(rng_), d(rng_)};
  }

 private:
  std::mt19937 rng_;
};

TEST(TwoLinkArmTest, SizesNameAndTrueParameters) {
  TwoLinkArm arm;
  EXPECT_EQ(arm.num_dofs(), 2);
  EXPECT_EQ(arm.num_parameters(), 3);
  EXPECT_EQ(arm.name(), "TwoLinkArm");
  // θ = [p3, fd1, fd2] of the paper.
  EXPECT_EQ(arm.true_parameters(), Eigen::Vector3d(0.242, 5.3, 1.1));
  EXPECT_EQ(arm.parameters().p1, 3.473);
  EXPECT_EQ(arm.parameters().p2, 0.196);
  Eigen::VectorXd h(2);
  h << 1.0, 1.0;
  arm.CalcKnownForces(Vec2(0.3, 0.4), Vec2(1.0, -2.0), h);
  EXPECT_EQ(h, Eigen::VectorXd::Zero(2)) << "horizontal arm, nothing known beyond M";
}

TEST(TwoLinkArmTest, MassMatrixIsThePapersClosedFormAndSymmetricPositiveDefinite) {
  const Paper paper;
  TwoLinkArm arm;
  RandomStates random(1);
  Eigen::MatrixXd M(2, 2);
  for (int k = 0; k < kSamples; ++k) {
    const Vec2 q = random.Uniform(-M_PI, M_PI);
    arm.CalcMassMatrix(q, M);
    EXPECT_LE((M - paper.M(q)).cwiseAbs().maxCoeff(), 1e-15) << q.transpose();
    EXPECT_EQ(M(0, 1), M(1, 0));
    // det M = p2 (p1 − p2) − p3² c2² > 0 and M11 > 0: positive definite.
    const double c2 = std::cos(q[1]);
    EXPECT_NEAR(M.determinant(), 0.196 * (3.473 - 0.196) - 0.242 * 0.242 * c2 * c2, 1e-14);
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(M);
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
    EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(M).info(), Eigen::Success);
  }
  // Hand values at q2 = 0 and q2 = π/2.
  arm.CalcMassMatrix(Vec2(0.7, 0.0), M);
  EXPECT_NEAR(M(0, 0), 3.473 + 0.484, 1e-15);
  EXPECT_NEAR(M(0, 1), 0.196 + 0.242, 1e-15);
  EXPECT_EQ(M(1, 1), 0.196);
  arm.CalcMassMatrix(Vec2(-1.0, M_PI / 2), M);
  EXPECT_NEAR(M(0, 0), 3.473, 1e-15);
  EXPECT_NEAR(M(0, 1), 0.196, 1e-15);
}

TEST(TwoLinkArmTest, RegressorTimesTheTrueParametersIsCoriolisPlusFriction) {
  // W θ = V_m(q, q̇) q̇ + F_d q̇ with the paper's V_m matrix.
  const Paper paper;
  TwoLinkArm arm;
  RandomStates random(2);
  Eigen::MatrixXd W(2, 3);
  for (int k = 0; k < kSamples; ++k) {
    const Vec2 q = random.Uniform(-M_PI, M_PI);
    const Vec2 qd = random.Uniform(-3.0, 3.0);
    arm.CalcForceRegressor(q, qd, W);
    const Vec2 expected = paper.Vm(q, qd) * qd + paper.Fd(qd);
    EXPECT_LE((W * arm.true_parameters() - expected).cwiseAbs().maxCoeff(), 1e-13) << q.transpose() << " " << qd.transpose();
    // The friction columns: (q̇1, 0) and (0, q̇2).
    EXPECT_EQ(W(0, 1), qd[0]);
    EXPECT_EQ(W(1, 1), 0.0);
    EXPECT_EQ(W(0, 2), 0.0);
    EXPECT_EQ(W(1, 2), qd[1]);
  }
}

TEST(TwoLinkArmTest, ForwardDynamicsSolvesThePapersEquationOfMotion) {
  // M q̈ + V_m q̇ + F_d q̇ = τ.
  const Paper paper;
  TwoLinkArm arm;
  RandomStates random(3);
  Eigen::VectorXd qddot(2);
  for (int k = 0; k < kSamples; ++k) {
    const Vec2 q = random.Uniform(-M_PI, M_PI);
    const Vec2 qd = random.Uniform(-2.1, 2.1);
    const Vec2 tau = random.Uniform(-5.0, 5.0);
    arm.CalcForwardDynamics(q, qd, tau, qddot);
    const Vec2 residual = paper.M(q) * qddot + paper.Vm(q, qd) * qd + paper.Fd(qd) - tau;
    EXPECT_LE(residual.cwiseAbs().maxCoeff(), 1e-12) << q.transpose() << " " << qd.transpose();
  }
  // At rest with τ = [0, 0]: no acceleration.
  arm.CalcForwardDynamics(Vec2(0.4, 1.1), Vec2::Zero(), Vec2::Zero(), qddot);
  EXPECT_EQ(qddot, Eigen::VectorXd::Zero(2));
}

TEST(TwoLinkArmTest, RegressorIdentityOfTheFilteredError) {
  // ṙ = f₀ + Y θ + g τ with f₀ = −q̈_d + α ė, Y = −M⁻¹ W, g = M⁻¹, where ṙ = q̈ − q̈_d + α ė and q̈ comes from
  // the forward dynamics.
  const double alpha = 0.6;
  TwoLinkArm arm;
  RandomStates random(4);
  Eigen::MatrixXd M(2, 2), W(2, 3);
  Eigen::VectorXd qddot(2);
  for (int k = 0; k < kSamples; ++k) {
    const Vec2 q = random.Uniform(-M_PI, M_PI);
    const Vec2 qd = random.Uniform(-2.1, 2.1);
    const Vec2 tau = random.Uniform(-5.0, 5.0);
    const Vec2 q_d = random.Uniform(-2.0, 2.0);
    const Vec2 qdot_d = random.Uniform(-0.6, 0.6);
    const Vec2 qddot_d = random.Uniform(-1.0, 1.0);
    arm.CalcForwardDynamics(q, qd, tau, qddot);
    arm.CalcMassMatrix(q, M);
    arm.CalcForceRegressor(q, qd, W);
    const Vec2 edot = qd - qdot_d;
    const Vec2 r_dot = qddot - qddot_d + alpha * edot;
    const Mat2 g = Mat2(M).inverse();
    const Eigen::Matrix<double, 2, 3> Y = -g * W;
    const Vec2 f0 = -qddot_d + alpha * edot;
    const Vec2 rhs = f0 + Y * arm.true_parameters() + g * tau;
    EXPECT_LE((rhs - r_dot).cwiseAbs().maxCoeff(), 1e-12)
        << "q = " << q.transpose() << ", qdot = " << qd.transpose() << ", tau = " << tau.transpose()
        << ", q_d = " << q_d.transpose();
  }
}

// Forwards everything but CalcForwardDynamics, so that the base class's generic M⁻¹(τ − h₀ − Wθ) runs.
class GenericPathArm final : public ManipulatorModel {
 public:
  explicit GenericPathArm(const TwoLinkArm& arm) : arm_(arm) {}
  int num_dofs() const override { return arm_.num_dofs(); }
  int num_parameters() const override { return arm_.num_parameters(); }
  std::string name() const override { return "GenericPathArm"; }
  const Eigen::VectorXd& true_parameters() const override { return arm_.true_parameters(); }
  void CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Ref<Eigen::MatrixXd> M) const override {
    arm_.CalcMassMatrix(q, M);
  }
  void CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                       Eigen::Ref<Eigen::VectorXd> h) const override {
    arm_.CalcKnownForces(q, qdot, h);
  }
  void CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                          Eigen::Ref<Eigen::MatrixXd> W) const override {
    arm_.CalcForceRegressor(q, qdot, W);
  }

 private:
  const TwoLinkArm& arm_;
};

TEST(TwoLinkArmTest, ClosedFormForwardDynamicsEqualsTheGenericPath) {
  TwoLinkArm::Parameters other;
  other.p1 = 2.0;
  other.p2 = 0.5;
  other.p3 = 0.6;
  other.fd1 = 0.0;
  other.fd2 = 3.0;
  for (const TwoLinkArm& arm : {TwoLinkArm(), TwoLinkArm(other)}) {
    const GenericPathArm generic(arm);
    RandomStates random(5);
    Eigen::VectorXd closed(2), general(2);
    for (int k = 0; k < kSamples; ++k) {
      const Vec2 q = random.Uniform(-M_PI, M_PI);
      const Vec2 qd = random.Uniform(-2.1, 2.1);
      const Vec2 tau = random.Uniform(-5.0, 5.0);
      arm.CalcForwardDynamics(q, qd, tau, closed);
      generic.CalcForwardDynamics(q, qd, tau, general);
      EXPECT_LE((closed - general).cwiseAbs().maxCoeff(), 1e-12) << q.transpose() << " " << qd.transpose();
      // The raw-array entry point (what a plant calls), checked against the other path: the arm's closed
      // form against the generic LLT solve, and the default (which forwards to the generic path) against
      // the closed form.
      double raw[2], raw_generic[2];
      arm.CalcJointAccelerations(q.data(), qd.data(), tau.data(), raw);
      generic.CalcJointAccelerations(q.data(), qd.data(), tau.data(), raw_generic);
      for (int i = 0; i < 2; ++i) {
        EXPECT_NEAR(raw[i], general[i], 1e-12) << q.transpose() << " " << qd.transpose();
        EXPECT_NEAR(raw_generic[i], closed[i], 1e-12) << q.transpose() << " " << qd.transpose();
      }
    }
  }
}

TEST(TwoLinkArmTest, CombinedDynamicsTermsEqualTheSeparateCallsBitForBit) {
  // CalcDynamicsTerms is the controllers' one-call path; GenericPathArm takes the base class's default,
  // which calls the three methods. Both must give exactly what the three methods give.
  const TwoLinkArm arm;
  const GenericPathArm generic(arm);
  RandomStates random(11);
  for (int k = 0; k < kSamples; ++k) {
    const Vec2 q = random.Uniform(-M_PI, M_PI);
    const Vec2 qd = random.Uniform(-2.1, 2.1);
    Eigen::MatrixXd M(2, 2), W(2, 3);
    Eigen::VectorXd h(2);
    arm.CalcMassMatrix(q, M);
    arm.CalcKnownForces(q, qd, h);
    arm.CalcForceRegressor(q, qd, W);
    for (const ManipulatorModel* model : {static_cast<const ManipulatorModel*>(&arm), static_cast<const ManipulatorModel*>(&generic)}) {
      Eigen::Matrix2d M1 = Eigen::Matrix2d::Constant(std::nan(""));
      Eigen::Vector2d h1 = Eigen::Vector2d::Constant(std::nan(""));
      Eigen::Matrix<double, 2, 3> W1 = Eigen::Matrix<double, 2, 3>::Constant(std::nan(""));
      model->CalcDynamicsTerms(q.data(), qd.data(), M1.data(), h1.data(), W1.data());
      EXPECT_EQ(Eigen::MatrixXd(M1), M) << model->name();
      EXPECT_EQ(Eigen::VectorXd(h1), h) << model->name();
      EXPECT_EQ(Eigen::MatrixXd(W1), W) << model->name();
    }
  }
  // Bit for bit, signed zeros included: +0 then -0 then +0 for q2, which are equal as numbers but have
  // sines of opposite sign (the arm memoizes sin/cos of the last q2).
  for (const double q2 : {0.0, -0.0, 0.0, -0.0}) {
    const Vec2 q(0.3, q2), qd(0.7, 1.1);
    Eigen::MatrixXd W(2, 3);
    arm.CalcForceRegressor(q, qd, W);
    Eigen::Matrix<double, 2, 3> W1;
    Eigen::Matrix2d M1;
    Eigen::Vector2d h1;
    arm.CalcDynamicsTerms(q.data(), qd.data(), M1.data(), h1.data(), W1.data());
    for (int k = 0; k < 6; ++k) {
      EXPECT_EQ(std::signbit(W1.data()[k]), std::signbit(W.data()[k])) << "q2 = " << q2 << ", W entry " << k;
      EXPECT_EQ(W1.data()[k], W.data()[k]);
    }
  }
}

TEST(TwoLinkArmTest, OtherParameters) {
  TwoLinkArm::Parameters p;
  p.p1 = 2.0;
  p.p2 = 0.5;
  p.p3 = 0.6;
  p.fd1 = 0.0;
  p.fd2 = 3.0;
  TwoLinkArm arm(p);
  EXPECT_EQ(arm.true_parameters(), Eigen::Vector3d(0.6, 0.0, 3.0));
  Eigen::MatrixXd M(2, 2);
  arm.CalcMassMatrix(Vec2(0.0, 0.0), M);
  EXPECT_NEAR(M(0, 0), 3.2, 1e-15);
  EXPECT_NEAR(M(0, 1), 1.1, 1e-15);
  EXPECT_EQ(M(1, 1), 0.5);
}

// The Eigen entry points wrote M(0,1), M(1,1) and W(·,2) past buffers of the wrong size; SimbodyManipulator
// refused the same calls, so the two models did not behave alike when swapped.
TEST(TwoLinkArmTest, WrongSizesAreRefusedLikeTheSimbodyModel) {
  const TwoLinkArm arm;
  Eigen::VectorXd q1(1), q2 = Eigen::Vector2d(0.1, 0.2), h(2), qddot(2), tau3(3);
  Eigen::MatrixXd M1(1, 1), M2(2, 2), W22(2, 2), W23(2, 3);
  EXPECT_THAT([&] { arm.CalcMassMatrix(q1, M2); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("TwoLinkArm::CalcMassMatrix: 'q' is 1x1, expected 2x1")));
  EXPECT_THAT([&] { arm.CalcMassMatrix(q2, M1); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("TwoLinkArm::CalcMassMatrix: 'M' is 1x1, expected 2x2")));
  EXPECT_THAT([&] { arm.CalcForceRegressor(q2, q2, W22); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("TwoLinkArm::CalcForceRegressor: 'W' is 2x2, expected 2x3")));
  EXPECT_THAT([&] { arm.CalcKnownForces(q2, q1, h); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("TwoLinkArm::CalcKnownForces: 'qdot' is 1x1, expected 2x1")));
  EXPECT_THAT([&] { arm.CalcForwardDynamics(q2, q2, tau3, qddot); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("TwoLinkArm::CalcForwardDynamics: 'tau' is 3x1, expected 2x1")));
  EXPECT_NO_THROW(arm.CalcForceRegressor(q2, q2, W23));
}

TEST(TwoLinkArmTest, ParameterErrors) {
  auto make = [](auto modify) {
    return [modify] {
      TwoLinkArm::Parameters p;
      modify(p);
      TwoLinkArm arm(p);
    };
  };
  using E = std::invalid_argument;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_THAT(make([nan](TwoLinkArm::Parameters& p) { p.p1 = nan; }),
              ThrowsMessage<E>(HasSubstr("TwoLinkArm: parameter 'p1' must be finite, got nan")));
  EXPECT_THAT(make([inf](TwoLinkArm::Parameters& p) { p.fd2 = inf; }),
              ThrowsMessage<E>(HasSubstr("parameter 'fd2' must be finite, got inf")));
  EXPECT_THAT(make([](TwoLinkArm::Parameters& p) { p.p2 = 0.0; }),
              ThrowsMessage<E>(HasSubstr("parameter 'p2' must be > 0, got 0")));
  EXPECT_THAT(make([](TwoLinkArm::Parameters& p) { p.p3 = -0.1; }),
              ThrowsMessage<E>(HasSubstr("parameter 'p3' must be >= 0, got -0.1")));
  EXPECT_THAT(make([](TwoLinkArm::Parameters& p) { p.fd1 = -1.0; }),
              ThrowsMessage<E>(HasSubstr("parameter 'fd1' must be >= 0, got -1")));
  EXPECT_THAT(make([](TwoLinkArm::Parameters& p) { p.fd2 = -0.5; }),
              ThrowsMessage<E>(HasSubstr("parameter 'fd2' must be >= 0, got -0.5")));
  // p2 (p1 − p2) = 0.196 · 0.104 ≈ 0.0204 < p3² ≈ 0.0586: M is singular at some q2.
  EXPECT_THAT(make([](TwoLinkArm::Parameters& p) { p.p1 = 0.3; }),
              ThrowsMessage<E>(AllOf(HasSubstr("p1=0.3, p2=0.196, p3=0.242"), HasSubstr("not positive definite"),
                                     HasSubstr("need p2 (p1 - p2) > p3^2"))));
}

// From a mutation review: each test below fails on a mutant of the code that every other test passed.
// det M = p2 (p1 − p2) − p3² c2² is smallest at c2² = 1: where p2 (p1 − p2) = p3² exactly, M is singular at
// q2 = 0 and π, and the parameters are refused (the check is strict: > p3², not >=). p1 = 2, p2 = p3 = 1
// make that difference exactly 0 in doubles.
TEST(TwoLinkArmTest, ParametersWhoseInertiaIsSingularAtSomeQAreRefused) {
  TwoLinkArm::Parameters p;
  p.p1 = 2.0;
  p.p2 = 1.0;
  p.p3 = 1.0;
  ASSERT_EQ(p.p2 * (p.p1 - p.p2) - p.p3 * p.p3, 0.0);
  EXPECT_THAT([&] { TwoLinkArm arm(p); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("p1=2, p2=1, p3=1"), HasSubstr("not positive definite"))));
  p.p1 = std::nextafter(2.0, 3.0);
  EXPECT_NO_THROW(TwoLinkArm arm(p));
}

// p3 = 0 (the second link's mass centre on the elbow's axis: no Coriolis coupling) and no friction are a
// valid arm: the bounds are p3 >= 0, fd1 >= 0, fd2 >= 0. Its M is constant and q̈ = M⁻¹ τ.
TEST(TwoLinkArmTest, NoCouplingAndNoFrictionAreAValidArm) {
  TwoLinkArm::Parameters p;
  p.p3 = 0.0;
  p.fd1 = 0.0;
  p.fd2 = 0.0;
  TwoLinkArm arm(p);
  EXPECT_EQ(arm.true_parameters(), Eigen::Vector3d::Zero());
  Eigen::MatrixXd M(2, 2);
  arm.CalcMassMatrix(Vec2(0.3, 1.1), M);
  EXPECT_EQ(M(0, 0), p.p1);
  EXPECT_EQ(M(0, 1), p.p2);
  Eigen::VectorXd qddot(2);
  const Vec2 tau(1.0, -0.5);
  arm.CalcForwardDynamics(Vec2(0.3, 1.1), Vec2(2.0, -1.0), tau, qddot);
  EXPECT_LE((M * qddot - tau).cwiseAbs().maxCoeff(), 1e-12);
}

}  // namespace
}  // namespace kappa::models
