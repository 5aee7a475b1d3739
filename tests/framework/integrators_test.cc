#include "kappa/framework/integrators.h"

#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>
#include <stdexcept>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/simulator.h"
#include "tests/framework/test_systems.h"

namespace kappa {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

// Global error at t = 2 of the oscillator x'' = −x, x(0) = 1: exact solution cos t.
double OscillatorError(const std::string& method, const IntegratorConfig& config) {
  test::Oscillator osc(1.0);
  Simulator simulator(osc);
  simulator.set_integrator(MakeIntegrator(method, config));
  simulator.AdvanceTo(2.0);
  const auto x = simulator.get_context().get_continuous_state();
  return std::hypot(x[0] - std::cos(2.0), x[1] + std::sin(2.0));
}

TEST(IntegratorsTest, Rk4ErrorFallsSixteenfoldWhenTheStepHalves) {
  IntegratorConfig coarse, fine;
  coarse.fixed_step = 0.1;
  fine.fixed_step = 0.05;
  const double ratio = OscillatorError("rk4", coarse) / OscillatorError("rk4", fine);
  EXPECT_NEAR(ratio, 16.0, 1.0);
}

// A step adds its increment to x once, summed over the stages first: adding the stage terms h w_j k_j to x
// one by one rounded at the size of x each time (a constant rate of 3 at 1 ms for 1 s: 3 − 9.2e-14 with
// rk4). And the weights are the tableau's fractions: 1/6 + 1/3 + 1/3 + 1/6 rounds to 1 − 1.1e-16, but
// (1 + 2 + 2 + 1) / 6 is 1, so that ẋ = 1 follows the time that passed exactly.
TEST(IntegratorsTest, AStepAddsItsIncrementOnceWithTheTableausFractions) {
  const auto rate = [](double value) {
    return [value](double, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) { (*xdot)[0] = value; };
  };
  for (const std::string method : {"euler", "rk4", "bs3", "dopri5"}) {
    IntegratorConfig config;
    config.fixed_step = config.max_step = config.initial_step = 0.1;
    auto integrator = MakeIntegrator(method, config);
    integrator->Initialize(1, rate(1.0));
    double t = 0;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(1);
    int steps = 0;
    while (t < 1.0) {
      integrator->Step(t, x, 1.0);
      ++steps;
      ASSERT_EQ(x[0], t) << method << " step " << steps;  // 0.1 + 0.1 + … rounds alike in both
    }
    EXPECT_EQ(x[0], 1.0) << method;  // was 1.0000000000000002 with rk4
    // Stage terms each below half a spacing of x, their sum above it: 1 + 1.4 spacings rounds to 1 + 1
    // spacing; added one by one, each was lost and x stayed 1.
    const double spacing = std::nextafter(1.0, 2.0) - 1.0;
    auto small = MakeIntegrator(method, config);
    small->Initialize(1, rate(1.4 * spacing / 0.1));
    t = 0;
    x = Eigen::VectorXd::Ones(1);
    small->Step(t, x, 1.0);
    EXPECT_EQ(x[0], 1.0 + spacing) << method;
  }
}

// Fixed steps end on the grid origin + j h, each time rounded once. Accumulating t += h drifted: the step
// times were 1e-12 s off j h by 10 s and 1.7e-8 s by 1000 s, at h = 1 ms. The grid also holds from an
// origin that is not 0 (a step a witness ended early), and x' = 1 still follows the time that passed.
TEST(IntegratorsTest, FixedStepsEndOnTheGridOfTheirStep) {
  for (const double origin : {0.0, 0.3141592653589793}) {
    SCOPED_TRACE(origin);
    IntegratorConfig config;
    config.fixed_step = 1e-3;
    auto integrator = MakeIntegrator("rk4", config);
    integrator->Initialize(1, [](double, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) {
      (*xdot)[0] = 1.0;
    });
    double t = origin;
    Eigen::VectorXd x = Eigen::VectorXd::Constant(1, origin);
    for (long j = 1; j <= 1000000; ++j) {
      integrator->Step(t, x, 2000.0);
      ASSERT_EQ(t, std::fma(static_cast<double>(j), 1e-3, origin)) << "step " << j;
      ASSERT_EQ(x[0], t) << "step " << j;
    }
  }
}

// Heun's method (second order, two stages): R(z) = 1 + z + z²/2, stable on the real axis to 2 and nowhere on
// the imaginary axis (|R(iy)|² = 1 + y⁴/4).
RungeKuttaIntegrator::Tableau Heun() {
  RungeKuttaIntegrator::Tableau heun{"heun", 2, 0, Eigen::MatrixXd::Zero(2, 2), Eigen::VectorXd(2), {}, Eigen::VectorXd(2)};
  heun.a(1, 0) = 1;
  heun.b << 0.5, 0.5;
  heun.c << 0, 1;
  return heun;
}

// The stability bounds against their closed forms: R(−y) = −1 at the real bound (rk4: y³ − 4y² + 12y − 24 = 0;
// the third-order polynomial of bs3: y³ − 3y² + 6y − 12 = 0), and |R(iy)|² − 1 = y⁶ (y² − 8) / 576 for rk4,
// y⁴ (y² − 3) / 36 for bs3, which follow oscillations to 2√2 and √3.
TEST(IntegratorsTest, StabilityBoundsAreThoseOfTheTableausPolynomials) {
  const auto root = [](double a, double b, double c) {  // y³ + a y² + b y + c = 0 by Newton from 3
    double y = 3;
    for (int i = 0; i < 50; ++i) y -= (((y + a) * y + b) * y + c) / ((3 * y + 2 * a) * y + b);
    return y;
  };
  struct Expected {
    std::string method;
    double real, imaginary;
  };
  for (const Expected& e : {Expected{"euler", 2.0, 0.0}, Expected{"rk4", root(-4, 12, -24), 2 * std::sqrt(2.0)},
                            Expected{"bs3", root(-3, 6, -12), std::sqrt(3.0)}}) {
    const auto integrator = MakeIntegrator(e.method);
    EXPECT_NEAR(integrator->real_stability_bound(), e.real, 1e-9) << e.method;
    EXPECT_NEAR(integrator->imaginary_stability_bound(), e.imaginary, 1e-9) << e.method;
  }
  EXPECT_NEAR(MakeIntegrator("rk4")->real_stability_bound(), 2.785293563405, 1e-12);
  EXPECT_NEAR(MakeIntegrator("rk4")->imaginary_stability_bound(), 2 * std::sqrt(2.0), 1e-12);
  // dopri5's propagated solution: |R(iy)|² − 1 = y⁶ (y⁶ − 25 y⁴ + 225 y² − 200) / 360000, whose one positive
  // root in u = y² is the cubic's; its real bound 3.3066 (to R(−y) = −1).
  const auto dopri5 = MakeIntegrator("dopri5");
  const double u = [] {
    double u = 1;
    for (int i = 0; i < 50; ++i) u -= (((u - 25) * u + 225) * u - 200) / ((3 * u - 50) * u + 225);
    return u;
  }();
  EXPECT_NEAR(dopri5->imaginary_stability_bound(), std::sqrt(u), 1e-12);
  EXPECT_NEAR(dopri5->real_stability_bound(), 3.306567892635, 1e-11);
  const RungeKuttaIntegrator heun(Heun(), {});
  EXPECT_NEAR(heun.real_stability_bound(), 2.0, 1e-12);
  EXPECT_EQ(heun.imaginary_stability_bound(), 0.0);
}

// Tableaux of one's own that a scan of the axis would misjudge: a one-stage method of weight 1/2
// (R = 1 + z/2: stable to 4, not everywhere), b = 0 (R = 1: stable along both axes), R = 1 + z + z²/2 + z³/8
// (|R(iy)|² = 1 + y⁶/64: unstable on the whole imaginary axis, however near 0), and a four-stage chain whose R
// is (1 + z/16)⁴-like but for an unstable gap of width 4e-3 at y = 4.684 on the real axis.
TEST(IntegratorsTest, StabilityBoundsOfTableausOfOnesOwnAreExact) {
  const auto tableau = [](Eigen::MatrixXd a, Eigen::VectorXd b) {
    Eigen::VectorXd c = a.rowwise().sum();
    return RungeKuttaIntegrator::Tableau{"own", 1, 0, std::move(a), std::move(b), {}, std::move(c)};
  };
  const RungeKuttaIntegrator half(tableau(Eigen::MatrixXd::Zero(1, 1), Eigen::VectorXd::Constant(1, 0.5)), {});
  EXPECT_NEAR(half.real_stability_bound(), 4.0, 1e-12);
  EXPECT_EQ(half.imaginary_stability_bound(), 0.0);
  const RungeKuttaIntegrator none(tableau(Eigen::MatrixXd::Zero(1, 1), Eigen::VectorXd::Zero(1)), {});
  EXPECT_EQ(none.real_stability_bound(), std::numeric_limits<double>::infinity());
  EXPECT_EQ(none.imaginary_stability_bound(), std::numeric_limits<double>::infinity());
  // c₁ = Σb = 1, c₂ = bᵀ A 𝟙 = 1/2, c₃ = bᵀ A² 𝟙 = 1/8: a chain a(i, i−1) = 1/2, b = (1/4, 1/4, 1/2).
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(3, 3);
  a(1, 0) = 0.5;
  a(2, 1) = 0.5;
  const RungeKuttaIntegrator eighth(tableau(a, Eigen::Vector3d(0.25, 0.25, 0.5)), {});
  EXPECT_EQ(eighth.imaginary_stability_bound(), 0.0);
  Eigen::MatrixXd chain = Eigen::MatrixXd::Zero(4, 4);
  for (int i = 1; i < 4; ++i) chain(i, i - 1) = 0.5;
  const RungeKuttaIntegrator gap(tableau(chain, Eigen::Vector4d(0.68750002, 0.28124998, 31.0 / 1024, 1.0 / 1024)), {});
  EXPECT_NEAR(gap.real_stability_bound(), 4.6844, 1e-3);
  // Its R(−y) at the bound is −1, and just past it |R| > 1.
  const auto R = [](double y) {
    const double c[5] = {1, 0.68750002 + 0.28124998 + 31.0 / 1024 + 1.0 / 1024,
                         0.5 * (0.28124998 + 31.0 / 1024 + 1.0 / 1024), 0.25 * (31.0 / 1024 + 1.0 / 1024),
                         0.125 / 1024};
    double r = 0;
    for (int k = 4; k >= 0; --k) r = r * -y + c[k];
    return r;
  };
  const double y = gap.real_stability_bound();
  EXPECT_NEAR(std::abs(R(y)), 1.0, 1e-12);
  EXPECT_GT(std::abs(R(y * (1 + 1e-9))), 1.0);
  for (double v = 0.01; v < y; v += 0.01) EXPECT_LE(std::abs(R(v)), 1.0) << v;
}

// A suggested value passes as it is printed, however near a three-digit decimal the exact limit lies.
TEST(IntegratorsTest, ThreeDigitsPassingSuggestsAValueThatPassesAsPrinted) {
  for (int k = 100; k < 1000; ++k) {
    for (const double nudge : {-1e-15, 0.0, 1e-15}) {
      const double limit = k * 1e-5 * (1 + nudge);
      const std::string down = ThreeDigitsPassing(limit, false, [&](double x) { return x <= limit; });
      EXPECT_LE(std::strtod(down.c_str(), nullptr), limit) << down;
      EXPECT_GE(std::strtod(down.c_str(), nullptr), limit * (1 - 2e-2)) << down;
      const std::string up = ThreeDigitsPassing(limit, true, [&](double x) { return x >= limit; });
      EXPECT_GE(std::strtod(up.c_str(), nullptr), limit) << up;
      EXPECT_LE(std::strtod(up.c_str(), nullptr), limit * (1 + 2e-2)) << up;
    }
  }
  EXPECT_EQ(ThreeDigitsPassing(0.0009473, false, [](double x) { return x <= 0.0009473; }), "0.000947");
  EXPECT_EQ(ThreeDigitsPassing(2.5e-4, false, [](double x) { return x < 2.5e-4; }), "0.000249");
}

// The bounds are what the steps do: on ẋ = −σ x and on an oscillation at ω, steps of h σ (or h ω) just
// inside a method's bound shrink the state, and just outside it grow it (every built-in method, the
// error-controlled ones by RawStep, which takes the propagated solution without error control).
TEST(IntegratorsTest, StepsInsideAStabilityBoundShrinkTheStateAndOutsideItGrowIt) {
  const auto growth = [](RungeKuttaIntegrator& integrator, const Eigen::Matrix2d& A, double h) {
    integrator.Initialize(2, [A](double, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot) {
      *xdot = A * x;
    });
    Eigen::VectorXd x = Eigen::Vector2d(1, 0), next(2);
    for (int k = 0; k < 400; ++k) {
      integrator.RawStep(0, x, h, next);
      x.swap(next);
    }
    return x.norm();
  };
  const double h = 1e-2;
  for (const std::string& method : IntegratorNames()) {
    const auto integrator = MakeIntegrator(method);
    for (const bool oscillation : {false, true}) {
      const double bound =
          oscillation ? integrator->imaginary_stability_bound() : integrator->real_stability_bound();
      if (bound == 0) continue;
      for (const double factor : {0.98, 1.02}) {
        const double rate = factor * bound / h;
        Eigen::Matrix2d A;
        if (oscillation) {
          A << 0, rate, -rate, 0;
        } else {
          A << -rate, 0, 0, -rate;
        }
        const double norm = growth(*integrator, A, h);
        if (factor < 1) {
          EXPECT_LT(norm, 1.0) << method << (oscillation ? " oscillation" : " decay");
        } else {
          EXPECT_GT(norm, 1.0) << method << (oscillation ? " oscillation" : " decay");
        }
      }
    }
  }
  // Euler follows no oscillation: it grows it at any step.
  const auto euler = MakeIntegrator("euler");
  Eigen::Matrix2d A;
  A << 0, 1, -1, 0;
  EXPECT_GT(growth(*euler, A, 1e-3), 1.0);
}

// A tableau of one's own: irrational weights take the plain sums (no fraction to find), and a row of seven
// or more terms the general one. Each converges at its order on ẋ = −x, and the eight-stage row of 1/8s
// still sums to 1 exactly.
TEST(IntegratorsTest, TableausOfOnesOwnWithIrrationalWeightsOrLongRows) {
  // Second order, c₂ = α = 1/√2: a₂₁ = α, b = (1 − 1/(2α), 1/(2α)).
  const double alpha = 1 / std::sqrt(2.0);
  RungeKuttaIntegrator::Tableau irrational{"ralston-like", 2, 0, Eigen::MatrixXd::Zero(2, 2), Eigen::VectorXd(2), {},
                                           Eigen::VectorXd(2)};
  irrational.a(1, 0) = alpha;
  irrational.b << 1 - 1 / (2 * alpha), 1 / (2 * alpha);
  irrational.c << 0, alpha;
  // First order: eight Euler-like stages, stage i at c = i/8 from x + h/8 Σ_{j<i} k_j, b = 1/8 each.
  RungeKuttaIntegrator::Tableau long_rows{"eighths", 1, 0, Eigen::MatrixXd::Zero(8, 8), Eigen::VectorXd::Constant(8, 0.125),
                                          {}, Eigen::VectorXd(8)};
  for (int i = 0; i < 8; ++i) {
    long_rows.c[i] = i / 8.0;
    for (int j = 0; j < i; ++j) long_rows.a(i, j) = 0.125;
  }
  for (const auto& entry : {std::pair{irrational, 2}, std::pair{long_rows, 1}}) {
    // Named copies, not structured bindings: C++17 lambdas cannot capture those (clang refuses).
    const RungeKuttaIntegrator::Tableau& tableau = entry.first;
    const int order = entry.second;
    const auto error = [&](double h) {
      IntegratorConfig config;
      config.fixed_step = h;
      RungeKuttaIntegrator integrator(tableau, config);
      integrator.Initialize(1, [](double, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot) {
        (*xdot)[0] = -x[0];
      });
      double t = 0;
      Eigen::VectorXd x = Eigen::VectorXd::Ones(1);
      while (t < 1.0) integrator.Step(t, x, 1.0);
      return std::abs(x[0] - std::exp(-1.0));
    };
    EXPECT_NEAR(error(0.01) / error(0.005), std::pow(2.0, order), 0.1 * std::pow(2.0, order)) << tableau.name;
  }
  IntegratorConfig config;
  config.fixed_step = 0.1;
  RungeKuttaIntegrator eighths(long_rows, config);
  eighths.Initialize(1, [](double, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) { (*xdot)[0] = 1; });
  double t = 0;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(1);
  while (t < 1.0) {
    eighths.Step(t, x, 1.0);
    ASSERT_EQ(x[0], t);
  }
}

TEST(IntegratorsTest, EulerErrorHalvesWhenTheStepHalves) {
  IntegratorConfig coarse, fine;
  coarse.fixed_step = 1e-3;
  fine.fixed_step = 5e-4;
  EXPECT_NEAR(OscillatorError("euler", coarse) / OscillatorError("euler", fine), 2.0, 0.05);
}

class ErrorControlledTest : public ::testing::TestWithParam<std::string> {};

TEST_P(ErrorControlledTest, MeetsItsToleranceOnAKnownSolution) {
  // ẋ = −3x, x(0) = 1 over [0, 2]: the global error stays within a small multiple of the tolerance.
  for (double rtol : {1e-4, 1e-6, 1e-8}) {
    test::Decay decay(3.0);
    Simulator simulator(decay);
    IntegratorConfig config;
    config.rtol = rtol;
    config.atol = rtol * 1e-3;
    simulator.set_integrator(MakeIntegrator(GetParam(), config));
    simulator.AdvanceTo(2.0);
    const double exact = std::exp(-6.0);
    const double error = std::abs(simulator.get_context().get_continuous_state()[0] - exact);
    EXPECT_LT(error, 10 * rtol * 1.0) << GetParam() << " rtol " << rtol;
    EXPECT_GT(simulator.get_statistics().steps, 2);
  }
}

TEST_P(ErrorControlledTest, ErrorFallsWithTheTolerance) {
  double previous = 1;
  for (double rtol : {1e-3, 1e-6, 1e-9}) {
    IntegratorConfig config;
    config.rtol = rtol;
    config.atol = rtol;
    const double error = OscillatorError(GetParam(), config);
    EXPECT_LT(error, previous);
    previous = error;
  }
  EXPECT_LT(previous, 1e-7);
}

INSTANTIATE_TEST_SUITE_P(Methods, ErrorControlledTest, ::testing::Values("bs3", "dopri5"));

TEST(IntegratorsTest, DormandPrinceTakesFarFewerStepsThanRk4ForTheSameAccuracy) {
  test::Oscillator osc(1.0);
  Simulator simulator(osc);
  IntegratorConfig config;
  config.rtol = 1e-8;
  config.atol = 1e-10;
  simulator.set_integrator(MakeIntegrator("dopri5", config));
  simulator.AdvanceTo(10.0);
  const auto x = simulator.get_context().get_continuous_state();
  EXPECT_NEAR(x[0], std::cos(10.0), 1e-6);
  EXPECT_LT(simulator.get_statistics().steps, 500);
  // FSAL: about six evaluations per accepted or rejected step.
  const auto& stats = simulator.get_statistics();
  EXPECT_LE(stats.derivative_evaluations, 6 * (stats.steps + stats.rejected_steps) + 10);
}

TEST(IntegratorsTest, MinimumStepViolationIsAClearError) {
  // ẋ = −λ x with λ = 1e9 is so stiff that an explicit method needs steps near 1e-9 s.
  test::Decay decay(1e9);
  decay.set_name("stiff");
  Simulator simulator(decay);
  IntegratorConfig config;
  config.rtol = 1e-10;
  config.atol = 1e-14;
  config.min_step = 1e-6;
  simulator.set_integrator(MakeIntegrator("dopri5", config));
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'dopri5' cannot meet its tolerance"), HasSubstr("min_step 1e-06"))));
}

TEST(IntegratorsTest, AStepToALimitNotAfterTheTimeIsRefused) {
  for (const char* method : {"rk4", "dopri5"}) {
    auto integrator = MakeIntegrator(method);
    integrator->Initialize(1, [](double, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) {
      (*xdot)[0] = 1.0;
    });
    double t = 2.0;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(1);
    EXPECT_THAT([&] { integrator->Step(t, x, 1.0); },
                ThrowsMessage<std::logic_error>(HasSubstr("asked to step from t = 2 to t_limit = 1")))
        << method;
    EXPECT_THAT([&] { integrator->Step(t, x, 2.0); }, ThrowsMessage<std::logic_error>(HasSubstr("not after it")))
        << method;
    EXPECT_EQ(t, 2.0);
    EXPECT_EQ(x[0], 0.0);
    integrator->Step(t, x, 2.5);
    EXPECT_GT(t, 2.0);
    EXPECT_NEAR(x[0], t - 2.0, 1e-12) << method;
  }
}

TEST(IntegratorsTest, BadConfigurationAndNamesAreRejected) {
  IntegratorConfig config;
  config.rtol = -1;
  EXPECT_THAT([&] { MakeIntegrator("dopri5", config); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("rtol must be > 0, got -1")));
  IntegratorConfig step;
  step.fixed_step = 0;
  EXPECT_THAT([&] { MakeIntegrator("rk4", step); }, ThrowsMessage<std::invalid_argument>(HasSubstr("fixed_step must be > 0")));
  EXPECT_THAT([&] { MakeIntegrator("rk5"); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("unknown integrator 'rk5'"), HasSubstr("dopri5"))));
}

// From a mutation review: each test below fails on a mutant of the code that every other test passed.
// A method of order p integrates ẋ = (p′+1) t^p′ exactly for every p′ < p, whatever its steps: its weights
// are a quadrature of that degree, at the stage times c. Every other test's derivative is autonomous (ẋ = −λx,
// the oscillator), so a wrong c (bs3's 0.75 as 0.5, dopri5's 8/9 as 7/9) passed them all: the stages then
// read the time at the wrong place, and a time-varying input (a reference, a sine) is integrated at first
// order. Loose tolerances: the steps are long, and the result is still exact.
TEST(IntegratorsTest, EachMethodIntegratesAPolynomialInTimeOfItsOrderExactly) {
  struct Case {
    const char* method;
    int degree;  // of ẋ: the method's order − 1
  };
  for (const Case& c : {Case{"rk4", 3}, Case{"bs3", 2}, Case{"dopri5", 4}}) {
    IntegratorConfig config;
    config.fixed_step = 0.125;
    config.rtol = 1e-2;
    config.atol = 1e-2;
    auto integrator = MakeIntegrator(c.method, config);
    const int p = c.degree;
    integrator->Initialize(1, [p](double t, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) {
      (*xdot)[0] = (p + 1) * std::pow(t, p);  // x = t^(p+1)
    });
    double t = 0;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(1);
    while (t < 1.0) {
      integrator->Step(t, x, 1.0);
      ASSERT_NEAR(x[0], std::pow(t, p + 1), 1e-14) << c.method << " at t = " << t;
    }
    EXPECT_NEAR(x[0], 1.0, 1e-14) << c.method;
  }
}

// The error norm is the root mean square over the entries (Hairer, Nørsett & Wanner II.4): a state of n
// identical entries steps as one of them does (to the rounding of the mean). The plain 2-norm (no division by n) tightened the
// tolerance by √n, so that a larger system took more steps for the same per-entry accuracy.
TEST(IntegratorsTest, TheErrorNormIsTheRootMeanSquareOverTheEntries) {
  for (const std::string method : {"bs3", "dopri5"}) {
    const auto steps = [&](int n) {
      IntegratorConfig config;
      config.rtol = 1e-6;
      config.atol = 1e-9;
      auto integrator = MakeIntegrator(method, config);
      integrator->Initialize(n, [](double, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot) {
        *xdot = -3.0 * x;
      });
      double t = 0;
      Eigen::VectorXd x = Eigen::VectorXd::Ones(n);
      std::vector<double> h;
      while (t < 2.0) h.push_back(integrator->Step(t, x, 2.0));
      h.push_back(static_cast<double>(integrator->num_rejected_steps()));
      return h;
    };
    const std::vector<double> one = steps(1);
    for (const int n : {2, 8}) {
      const std::vector<double> many = steps(n);
      ASSERT_EQ(many.size(), one.size()) << method << " n = " << n;
      for (size_t k = 0; k < one.size(); ++k) EXPECT_NEAR(many[k], one[k], 1e-9 * one[k]) << method << " n = " << n;
    }
  }
}

// Each entry's error is measured against the larger of its values at the step's two ends: a state that
// starts at 0 (x = t⁵ here) is held to its relative tolerance at the value it reaches, rather than to atol
// alone at 0 (which rejected a first step that rtol 1e-2 accepts, many times over, down to h ≈ 0.06).
TEST(IntegratorsTest, AStateStartingAtZeroIsMeasuredAgainstItsValueAtTheStepsEnd) {
  IntegratorConfig config;
  config.rtol = 1e-2;
  config.atol = 1e-12;
  config.initial_step = 0.5;
  auto integrator = MakeIntegrator("dopri5", config);
  integrator->Initialize(1, [](double t, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) {
    (*xdot)[0] = 5 * std::pow(t, 4);  // dopri5's error estimate is 0.0013 h⁵ of the step's h⁵
  });
  double t = 0;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(1);
  EXPECT_EQ(integrator->Step(t, x, 10.0), 0.5);
  EXPECT_EQ(integrator->num_rejected_steps(), 0);
  EXPECT_NEAR(x[0], std::pow(0.5, 5), 1e-15);
}

// A step shortened to end on t_limit says nothing about the next step's size: the next one tries the step
// error control had chosen (ẋ = 1 has no error: 1 s), not five times the sliver.
TEST(IntegratorsTest, AStepShortenedToLandOnTheLimitDoesNotShortenTheNext) {
  for (const char* method : {"bs3", "dopri5"}) {
    IntegratorConfig config;
    config.initial_step = 1.0;
    auto integrator = MakeIntegrator(method, config);
    integrator->Initialize(1, [](double, const Eigen::Ref<const Eigen::VectorXd>&, Eigen::VectorXd* xdot) {
      (*xdot)[0] = 1.0;
    });
    double t = 0;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(1);
    EXPECT_EQ(integrator->Step(t, x, 0.01), 0.01) << method;
    EXPECT_EQ(t, 0.01);
    EXPECT_EQ(integrator->Step(t, x, 100.0), 1.0) << method;
  }
}

// The new step is 0.9 of what the error estimate asks for (the safety factor): on smooth problems few steps
// are rejected. Without it (factor 1) about every other step was: dopri5 on ẋ = −3x rejected 63 of 66, bs3 on
// the oscillator 1953 of 3823, each a step's evaluations for nothing.
TEST(IntegratorsTest, ErrorControlRejectsFewStepsOnASmoothProblem) {
  IntegratorConfig config;
  config.rtol = 1e-8;
  config.atol = 1e-12;
  {
    test::Decay decay(3.0);
    Simulator simulator(decay);
    simulator.set_integrator(MakeIntegrator("dopri5", config));
    simulator.AdvanceTo(2.0);
    EXPECT_LE(simulator.get_statistics().rejected_steps, 2);
  }
  {
    test::Oscillator osc(1.0);
    Simulator simulator(osc);
    config.atol = 1e-11;
    simulator.set_integrator(MakeIntegrator("bs3", config));
    simulator.AdvanceTo(20.0);
    const auto& stats = simulator.get_statistics();
    EXPECT_LT(stats.rejected_steps, stats.steps / 20);
  }
}

}  // namespace
}  // namespace kappa
