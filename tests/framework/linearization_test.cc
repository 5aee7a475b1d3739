#include "kappa/framework/linearization.h"

#include <cmath>
#include <complex>
#include <limits>
#include <stdexcept>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "tests/framework/test_systems.h"

namespace kappa {
namespace {

// An oscillator ẍ = −ω² x beside a decay ẋ = −λ x in one diagram: the Jacobian is block-diagonal,
// [[0, 1], [−ω², 0]] and −λ, to the differences' accuracy, and the context's state comes back bit for bit.
TEST(LinearizationTest, TheJacobianOfLinearBlocksIsTheirMatrix) {
  const double omega = 30, lambda = 400;
  DiagramBuilder b;
  b.AddNamedSystem("oscillator", std::make_unique<test::Oscillator>(omega, 0.3, -2.0));
  b.AddNamedSystem("decay", std::make_unique<test::Decay>(lambda, 5.0));
  auto diagram = b.Build();
  auto context = diagram->CreateDefaultContext();
  const Eigen::VectorXd x = context->get_continuous_state();
  const Eigen::MatrixXd A = CalcStateJacobian(*diagram, *context);
  Eigen::MatrixXd expected = Eigen::MatrixXd::Zero(3, 3);
  expected(0, 1) = 1;
  expected(1, 0) = -omega * omega;
  expected(2, 2) = -lambda;
  EXPECT_LT((A - expected).cwiseAbs().maxCoeff(), 1e-9 * lambda) << A;
  EXPECT_EQ(context->get_continuous_state(), x);
}

// The modes, fastest first, with rk4's amplification |R(h λ)| = |1 + z + z²/2 + z³/6 + z⁴/24|: the decay at
// h λ = 0.4 is damped, the oscillation at h ω = 0.03 nearly neutral (|R(iy)|² = 1 − y⁶/72 + y⁸/576); at
// h = 7.2 ms the decay's h λ = 2.88 is past rk4's bound 2.785 and grows. Error control has no amplification.
TEST(LinearizationTest, ModesAreRankedAndAmplifiedByTheStabilityFunction) {
  DiagramBuilder b;
  b.AddNamedSystem("oscillator", std::make_unique<test::Oscillator>(30.0));
  b.AddNamedSystem("decay", std::make_unique<test::Decay>(400.0));
  auto diagram = b.Build();
  auto context = diagram->CreateDefaultContext();
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  const auto rk4 = MakeIntegrator("rk4", config);
  const auto R = [](std::complex<double> z) { return std::abs(1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0); };
  const auto modes = CalcLinearizedModes(*diagram, *context, *rk4);
  ASSERT_EQ(modes.size(), 3u);
  EXPECT_NEAR(modes[0].eigenvalue.real(), -400, 1e-6);
  EXPECT_NEAR(modes[0].eigenvalue.imag(), 0, 1e-6);
  EXPECT_NEAR(modes[0].amplification, R(-0.4), 1e-9);
  for (int k = 1; k < 3; ++k) {
    EXPECT_NEAR(std::abs(modes[k].eigenvalue.imag()), 30, 1e-6);
    EXPECT_NEAR(modes[k].eigenvalue.real(), 0, 1e-6);
    const double y = 0.03;
    EXPECT_NEAR(modes[k].amplification, std::sqrt(1 - std::pow(y, 6) / 72 + std::pow(y, 8) / 576), 1e-9);
  }
  config.fixed_step = 7.2e-3;
  EXPECT_GT(CalcLinearizedModes(*diagram, *context, *MakeIntegrator("rk4", config))[0].amplification, 1.0);
  EXPECT_TRUE(std::isnan(CalcLinearizedModes(*diagram, *context, *MakeIntegrator("dopri5"))[0].amplification));
  EXPECT_NEAR(std::abs(rk4->StabilityFunction({-0.4, 0})), R(-0.4), 1e-15);
}

// A failing evaluation still gives the state back.
TEST(LinearizationTest, AFailedEvaluationRestoresTheState) {
  test::Decay decay(std::numeric_limits<double>::max(), 1.0);  // ẋ = −λ x overflows at x + δ
  auto context = decay.CreateDefaultContext();
  EXPECT_THROW(CalcStateJacobian(decay, *context), std::runtime_error);
  EXPECT_EQ(context->get_continuous_state()[0], 1.0);
}

}  // namespace
}  // namespace kappa
