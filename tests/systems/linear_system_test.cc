#include "kappa/systems/linear_system.h"

#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"
#include "tests/support/vectors.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;
using test_support::Vec;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::MatrixXd Rows(std::initializer_list<std::initializer_list<double>> rows) {
  Eigen::MatrixXd m(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(rows.begin()->size()));
  Eigen::Index i = 0;
  for (const auto& row : rows) {
    Eigen::Index j = 0;
    for (double v : row) m(i, j++) = v;
    ++i;
  }
  return m;
}

// A 2-state, 3-input, 1-output system with small integers: every product is exact.
//   A = [1 2; 3 4], B = [1 0 2; 0 1 -1], C = [2 -1], D = [0 0 3]
//   at x = (1, -1), u = (2, 5, 1):  ẋ = (1 - 2 + 2 + 2, 3 - 4 + 5 - 1) = (3, 3),  y = 2 + 1 + 3 = 6.
TEST(LinearSystemTest, OutputAndDerivativesOfAMimoSystem) {
  LinearSystem lti(Rows({{1, 2}, {3, 4}}), Rows({{1, 0, 2}, {0, 1, -1}}), Rows({{2, -1}}), Rows({{0, 0, 3}}));
  EXPECT_EQ(lti.get_input_port().size(), 3);
  EXPECT_EQ(lti.get_output_port().size(), 1);
  EXPECT_EQ(lti.num_continuous_states(), 2);
  EXPECT_TRUE(lti.has_direct_feedthrough());
  EXPECT_TRUE(lti.HasDirectFeedthrough(0, 0));
  auto context = lti.CreateDefaultContext();
  EXPECT_EQ(context->get_continuous_state(), Eigen::VectorXd::Zero(2));
  context->SetContinuousState(Vec({1.0, -1.0}));
  context->FixInputPortValue(0, Vec({2.0, 5.0, 1.0}));
  Eigen::VectorXd xdot(2);
  lti.CalcTimeDerivatives(*context, xdot);
  EXPECT_EQ(xdot, Vec({3.0, 3.0}));
  EXPECT_EQ(lti.get_output_port().Eval(*context), Vec({6.0}));
}

// Without D, y = C x reads no input: it is computed with the input never given a value, and the system
// declares no feedthrough.
TEST(LinearSystemTest, AStrictlyProperSystemsOutputNeedsNoInput) {
  LinearSystem lti(Rows({{0, 1}, {-2, -3}}), Rows({{0}, {1}}), Rows({{1, 0}, {0, 1}, {1, 1}}), Eigen::MatrixXd(), Vec({0.5, -2.0}));
  EXPECT_FALSE(lti.has_direct_feedthrough());
  EXPECT_FALSE(lti.HasDirectFeedthrough(0, 0));
  EXPECT_EQ(lti.D(), Eigen::MatrixXd::Zero(3, 1));
  auto context = lti.CreateDefaultContext();
  EXPECT_EQ(lti.get_output_port().Eval(*context), Vec({0.5, -2.0, -1.5}));
  // An all-zero D given explicitly is no feedthrough either.
  LinearSystem zero_d(Rows({{-1}}), Rows({{1}}), Rows({{1}}), Rows({{0}}));
  EXPECT_FALSE(zero_d.HasDirectFeedthrough(0, 0));
}

double SimulateLag(const Eigen::VectorXd& y0, double T, double t_final, const char* method) {
  DiagramBuilder builder;
  auto* one = builder.AddNamedSystem("one", std::make_unique<ConstantSource>(Vec({1.0})));
  auto* lag = builder.AddNamedSystem("lag", LinearSystem::FirstOrderLag(1, T, y0));
  builder.Connect(one->get_output_port(), lag->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  config.rtol = 1e-11;
  config.atol = 1e-13;
  simulator.set_integrator(MakeIntegrator(method, config));
  simulator.AdvanceTo(t_final);
  return diagram->GetSubsystemContext(*lag, simulator.get_context()).get_continuous_state()[0];
}

// T ẏ = 1 − y from y0: y(t) = 1 + (y0 − 1) e^(−t/T).
TEST(LinearSystemTest, FirstOrderLagFollowsItsStepResponse) {
  const double T = 0.2;
  for (double t : {0.1, 0.5, 1.0}) {
    EXPECT_NEAR(SimulateLag(Eigen::VectorXd(), T, t, "rk4"), 1 - std::exp(-t / T), 1e-11) << t;
    EXPECT_NEAR(SimulateLag(Vec({3.0}), T, t, "rk4"), 1 + 2 * std::exp(-t / T), 1e-11) << t;
    EXPECT_NEAR(SimulateLag(Vec({3.0}), T, t, "dopri5"), 1 + 2 * std::exp(-t / T), 1e-9) << t;
  }
  const auto lag = LinearSystem::FirstOrderLag(2, 0.5);
  EXPECT_EQ(lag->A(), -2 * Eigen::MatrixXd::Identity(2, 2));
  EXPECT_EQ(lag->B(), 2 * Eigen::MatrixXd::Identity(2, 2));
  EXPECT_EQ(lag->C(), Eigen::MatrixXd::Identity(2, 2));
  EXPECT_FALSE(lag->has_direct_feedthrough());
}

// ẍ = −ω² x from x(0) = 1, ẋ(0) = 0, output (x, ẋ): (cos ωt, −ω sin ωt).
TEST(LinearSystemTest, HarmonicOscillatorMatchesItsSolution) {
  const double w = 3.0;
  DiagramBuilder builder;
  auto* zero = builder.AddNamedSystem("zero", std::make_unique<ConstantSource>(Vec({0.0})));
  auto* oscillator = builder.AddNamedSystem(
      "oscillator", std::make_unique<LinearSystem>(Rows({{0, 1}, {-w * w, 0}}), Rows({{0}, {1}}),
                                                   Eigen::MatrixXd::Identity(2, 2), Eigen::MatrixXd(), Vec({1.0, 0.0})));
  auto* log = builder.AddNamedSystem("log", std::make_unique<VectorLogger>(2, 0.25));
  builder.Connect(zero->get_output_port(), oscillator->get_input_port());
  builder.Connect(oscillator->get_output_port(), log->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(2.0);
  const auto& samples = log->GetLog(diagram->GetSubsystemContext(*log, simulator.get_context()));
  ASSERT_EQ(samples.num_samples(), 9);
  for (int k = 0; k < samples.num_samples(); ++k) {
    const double t = samples.times[static_cast<size_t>(k)];
    EXPECT_NEAR(samples.sample(k)[0], std::cos(w * t), 1e-10) << t;
    EXPECT_NEAR(samples.sample(k)[1], -w * std::sin(w * t), 1e-10) << t;
  }
}

// Past 8 states the products take Eigen's general path: 10 decoupled lags ẋ_i = −λ_i x_i + u_i with
// feedthrough y_i = x_i + d_i u_i, u = 1: x_i = e^(−λ_i t) x0_i + (1 − e^(−λ_i t)) / λ_i.
TEST(LinearSystemTest, ALargeSystemMatchesItsSolution) {
  const int n = 10;
  Eigen::VectorXd lambda(n), d(n), x0(n);
  for (int i = 0; i < n; ++i) {
    lambda[i] = 0.5 + i;
    d[i] = 0.1 * i;
    x0[i] = 1.0 - 0.2 * i;
  }
  DiagramBuilder builder;
  auto* one = builder.AddNamedSystem("one", std::make_unique<ConstantSource>(Eigen::VectorXd::Ones(n)));
  auto* lti = builder.AddNamedSystem(
      "lti", std::make_unique<LinearSystem>(Eigen::MatrixXd((-lambda).asDiagonal()), Eigen::MatrixXd::Identity(n, n),
                                            Eigen::MatrixXd::Identity(n, n), Eigen::MatrixXd(d.asDiagonal()), x0));
  auto* log = builder.AddNamedSystem("log", std::make_unique<VectorLogger>(n, 0.5));
  builder.Connect(one->get_output_port(), lti->get_input_port());
  builder.Connect(lti->get_output_port(), log->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(1.0);
  const auto& samples = log->GetLog(diagram->GetSubsystemContext(*log, simulator.get_context()));
  ASSERT_EQ(samples.num_samples(), 3);
  for (int k = 0; k < samples.num_samples(); ++k) {
    const double t = samples.times[static_cast<size_t>(k)];
    for (int i = 0; i < n; ++i) {
      const double x = std::exp(-lambda[i] * t) * x0[i] + (1 - std::exp(-lambda[i] * t)) / lambda[i];
      EXPECT_NEAR(samples.sample(k)[i], x + d[i], 1e-11) << "t = " << t << ", i = " << i;
    }
  }
}

// Fed back through a gain: with feedthrough the loop is algebraic and refused, port by port; without it
// the loop runs, T ẏ = −y − y: y = y0 e^(−2t/T).
TEST(LinearSystemTest, OnlyFeedthroughMakesAFeedbackLoopAlgebraic) {
  {
    DiagramBuilder builder;
    auto* lti = builder.AddNamedSystem("lti", std::make_unique<LinearSystem>(Rows({{-1}}), Rows({{1}}), Rows({{1}}), Rows({{0.5}})));
    auto* gain = builder.AddNamedSystem("gain", std::make_unique<Gain>(1, -1.0));
    builder.Connect(lti->get_output_port(), gain->get_input_port());
    builder.Connect(gain->get_output_port(), lti->get_input_port());
    EXPECT_THAT([&] { builder.Build(); },
                ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("algebraic loop"), HasSubstr("'lti' output 'y'"),
                                                           HasSubstr("'gain' input 'u'"))));
  }
  DiagramBuilder builder;
  auto* lag = builder.AddNamedSystem("lag", LinearSystem::FirstOrderLag(1, 1.0, Vec({2.0})));
  auto* gain = builder.AddNamedSystem("gain", std::make_unique<Gain>(1, -1.0));
  builder.Connect(lag->get_output_port(), gain->get_input_port());
  builder.Connect(gain->get_output_port(), lag->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(1.0);
  EXPECT_NEAR(diagram->GetSubsystemContext(*lag, simulator.get_context()).get_continuous_state()[0], 2 * std::exp(-2.0), 1e-11);
}

TEST(LinearSystemTest, ConstructorErrorsNameTheMatrixAndItsSizes) {
  const Eigen::MatrixXd I2 = Eigen::MatrixXd::Identity(2, 2);
  const Eigen::MatrixXd B = Rows({{1}, {0}});
  const Eigen::MatrixXd C = Rows({{1, 0}});
  using E = std::invalid_argument;
  EXPECT_THAT([&] { LinearSystem s(Eigen::MatrixXd(0, 0), Eigen::MatrixXd(0, 1), Eigen::MatrixXd(1, 0)); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: A must be square with at least one row (the state's size), got 0x0")));
  EXPECT_THAT([&] { LinearSystem s(Rows({{1, 2}}), B, C); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: A must be square with at least one row (the state's size), got 1x2")));
  EXPECT_THAT([&] { LinearSystem s(I2, Rows({{1}}), C); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: B is 1x1; it needs A's 2 rows and at least one column")));
  EXPECT_THAT([&] { LinearSystem s(I2, Eigen::MatrixXd(2, 0), C); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: B is 2x0; it needs A's 2 rows and at least one column")));
  EXPECT_THAT([&] { LinearSystem s(I2, B, Rows({{1, 0, 0}})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: C is 1x3; it needs A's 2 columns and at least one row")));
  EXPECT_THAT([&] { LinearSystem s(I2, B, C, Rows({{1, 2}})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: D is 1x2; it must be empty (no feedthrough) or 1x1 (C's rows by B's columns)")));
  EXPECT_THAT([&] { LinearSystem s(I2, B, C, Eigen::MatrixXd(), Vec({1.0, 2.0, 3.0})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: the initial state x0 has 3 entries; A has 2 rows (empty for zeros)")));
  EXPECT_THAT([&] { LinearSystem s(Rows({{1, 0}, {0, kNaN}}), B, C); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: A(1, 1) is nan; every entry must be finite")));
  EXPECT_THAT([&] { LinearSystem s(I2, Rows({{1}, {-kInf}}), C); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: B(1, 0) is -inf; every entry must be finite")));
  EXPECT_THAT([&] { LinearSystem s(I2, B, Rows({{kInf, 0}})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: C(0, 0) is inf; every entry must be finite")));
  EXPECT_THAT([&] { LinearSystem s(I2, B, C, Rows({{kNaN}})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: D(0, 0) is nan; every entry must be finite")));
  EXPECT_THAT([&] { LinearSystem s(I2, B, C, Eigen::MatrixXd(), Vec({0.0, kInf})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem: x0[1] is inf; every entry must be finite")));

  EXPECT_THAT([] { LinearSystem::FirstOrderLag(0, 1.0); },
              ThrowsMessage<E>(HasSubstr("LinearSystem::FirstOrderLag: the size must be >= 1, got 0")));
  for (double T : {0.0, -1.0, kNaN, kInf, 1e-320}) {
    EXPECT_THAT([T] { LinearSystem::FirstOrderLag(1, T); },
                ThrowsMessage<E>(HasSubstr("LinearSystem::FirstOrderLag: the time constant must be positive and finite "
                                           "with a finite inverse, got")))
        << T;
  }
  EXPECT_THAT([] { LinearSystem::FirstOrderLag(2, 1.0, Vec({1.0})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem::FirstOrderLag: the initial output y0 has 1 entries for a lag of size 2")));
  EXPECT_THAT([] { LinearSystem::FirstOrderLag(1, 1.0, Vec({kNaN})); },
              ThrowsMessage<E>(HasSubstr("LinearSystem::FirstOrderLag: the initial output y0[0] is nan; every entry must be finite")));
}

// ---------------------------------------------------------------------------------------------------------
// DiscreteLinearSystem

// x ← x/2 + u at t_k = 0.1 k from x0 = 1 with u = 1: x[k] = 2 − 2^−k, exact in binary; y = 2x. A logger at the
// period records after the update at t_k, so y(t_k) = 2 x[k + 1].
TEST(DiscreteLinearSystemTest, FollowsItsRecursion) {
  DiagramBuilder builder;
  auto* one = builder.AddNamedSystem("one", std::make_unique<ConstantSource>(Vec({1.0})));
  auto* filter = builder.AddNamedSystem(
      "filter", std::make_unique<DiscreteLinearSystem>(Rows({{0.5}}), Rows({{1}}), Rows({{2}}), Eigen::MatrixXd(), 0.1, 0.0, Vec({1.0})));
  auto* log = builder.AddNamedSystem("log", std::make_unique<VectorLogger>(1, 0.1));
  builder.Connect(one->get_output_port(), filter->get_input_port());
  builder.Connect(filter->get_output_port(), log->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(simulator.get_statistics().discrete_updates, 11);
  const auto& samples = log->GetLog(diagram->GetSubsystemContext(*log, simulator.get_context()));
  ASSERT_EQ(samples.num_samples(), 11);
  for (int k = 0; k < 11; ++k) {
    EXPECT_EQ(samples.times[static_cast<size_t>(k)], k * 0.1);
    EXPECT_EQ(samples.sample(k)[0], 2 * (2 - std::ldexp(1.0, -(k + 1)))) << k;
  }
  EXPECT_FALSE(filter->has_direct_feedthrough());
  EXPECT_EQ(diagram->GetSubsystemContext(*filter, simulator.get_context()).get_discrete_state(filter->state_index()),
            Vec({2 - std::ldexp(1.0, -11)}));
}

// The MIMO example of LinearSystemTest in discrete time, C = [2 1]: y = C x0 + D u = 2 − 1 + 3 = 4 until the
// update at the offset 0.5, from x = (1, −1) with u = (2, 5, 1), gives x = A x + B u = (3, 3) and y = 6 + 3 + 3
// = 12.
TEST(DiscreteLinearSystemTest, OutputWithFeedthroughAndOneUpdate) {
  DiagramBuilder builder;
  auto* u = builder.AddNamedSystem("u", std::make_unique<ConstantSource>(Vec({2.0, 5.0, 1.0})));
  auto* lti = builder.AddNamedSystem(
      "lti", std::make_unique<DiscreteLinearSystem>(Rows({{1, 2}, {3, 4}}), Rows({{1, 0, 2}, {0, 1, -1}}), Rows({{2, 1}}),
                                                    Rows({{0, 0, 3}}), 1.0, 0.5, Vec({1.0, -1.0})));
  auto* log = builder.AddNamedSystem("log", std::make_unique<VectorLogger>(1, 0.25));
  builder.Connect(u->get_output_port(), lti->get_input_port());
  builder.Connect(lti->get_output_port(), log->get_input_port());
  auto diagram = builder.Build();
  EXPECT_TRUE(lti->HasDirectFeedthrough(0, 0));
  Simulator simulator(*diagram);
  simulator.AdvanceTo(0.75);
  const auto& samples = log->GetLog(diagram->GetSubsystemContext(*log, simulator.get_context()));
  ASSERT_EQ(samples.num_samples(), 4);
  for (int k = 0; k < 4; ++k) EXPECT_EQ(samples.sample(k)[0], k < 2 ? 4.0 : 12.0) << k;
  EXPECT_EQ(diagram->GetSubsystemContext(*lti, simulator.get_context()).get_discrete_state(lti->state_index()), Vec({3.0, 3.0}));
}

TEST(DiscreteLinearSystemTest, OnlyFeedthroughMakesAFeedbackLoopAlgebraic) {
  const auto loop = [](const Eigen::MatrixXd& D) {
    DiagramBuilder builder;
    auto* lti = builder.AddNamedSystem("lti", std::make_unique<DiscreteLinearSystem>(Rows({{0.5}}), Rows({{1}}), Rows({{1}}), D, 0.1));
    auto* gain = builder.AddNamedSystem("gain", std::make_unique<Gain>(1, -1.0));
    builder.Connect(lti->get_output_port(), gain->get_input_port());
    builder.Connect(gain->get_output_port(), lti->get_input_port());
    return builder.Build();
  };
  EXPECT_THAT([&] { loop(Rows({{1}})); }, ThrowsMessage<std::invalid_argument>(HasSubstr("algebraic loop")));
  // x ← x/2 − x = −x/2 from 0 stays 0; built and run.
  auto diagram = loop(Eigen::MatrixXd());
  Simulator simulator(*diagram);
  simulator.AdvanceTo(0.5);
  EXPECT_EQ(simulator.get_statistics().discrete_updates, 6);
}

TEST(DiscreteLinearSystemTest, ConstructorErrors) {
  using E = std::invalid_argument;
  const Eigen::MatrixXd one = Rows({{1}});
  EXPECT_THAT([&] { DiscreteLinearSystem s(one, Rows({{1}, {2}}), one, Eigen::MatrixXd(), 0.1); },
              ThrowsMessage<E>(HasSubstr("DiscreteLinearSystem: B is 2x1; it needs A's 1 rows")));
  EXPECT_THAT([&] { DiscreteLinearSystem s(one, one, one, Rows({{kNaN}}), 0.1); },
              ThrowsMessage<E>(HasSubstr("DiscreteLinearSystem: D(0, 0) is nan; every entry must be finite")));
  for (double period : {0.0, -0.1, kNaN, kInf}) {
    EXPECT_THAT([&] { DiscreteLinearSystem s(one, one, one, Eigen::MatrixXd(), period); },
                ThrowsMessage<E>(HasSubstr("DiscreteLinearSystem: the period must be positive and finite, got")))
        << period;
  }
  EXPECT_THAT([&] { DiscreteLinearSystem s(one, one, one, Eigen::MatrixXd(), 0.1, -1.0); },
              ThrowsMessage<E>(HasSubstr("DiscreteLinearSystem: the offset must be >= 0 and finite, got -1")));
}

}  // namespace
}  // namespace kappa::systems
