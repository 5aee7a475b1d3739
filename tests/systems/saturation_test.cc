#include "kappa/systems/saturation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"
#include "tests/support/vectors.h"

namespace kappa::systems {
namespace {

using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
// τ_max/√n for the paper's τ_max = 5 and n = 2: 5/√2 = 2.5 √2.
constexpr double kPaperLimit = 3.5355339059327376220;

using test_support::Vec;

Eigen::VectorXd Saturate(const Saturation& saturation, const Eigen::VectorXd& u) {
  auto context = saturation.CreateDefaultContext();
  context->FixInputPortValue(0, u);
  return saturation.get_output_port().Eval(*context);
}

// The values of every declared witness at input u.
std::vector<double> WitnessValues(const Saturation& saturation, const Eigen::VectorXd& u) {
  auto context = saturation.CreateDefaultContext();
  context->FixInputPortValue(0, u);
  std::vector<double> values;
  for (const auto& w : saturation.witness_functions()) values.push_back(w.function(*context));
  return values;
}

TEST(SaturationTest, PortsAndFeedthrough) {
  for (const auto& saturation : {Saturation::PaperInput(2, 5.0), Saturation::NormBall(3, 1.0)}) {
    ASSERT_EQ(saturation->num_input_ports(), 1);
    ASSERT_EQ(saturation->num_output_ports(), 1);
    EXPECT_EQ(saturation->get_input_port().get_name(), "u");
    EXPECT_EQ(saturation->get_output_port().get_name(), "y");
    EXPECT_EQ(saturation->get_input_port().size(), saturation->get_output_port().size());
    EXPECT_TRUE(saturation->HasDirectFeedthrough(0, 0));
    EXPECT_EQ(saturation->num_continuous_states(), 0);
  }
  EXPECT_EQ(Saturation::PaperInput(2, 5.0)->get_input_port().size(), 2);
  EXPECT_EQ(Saturation::NormBall(3, 1.0)->get_input_port().size(), 3);
}

TEST(SaturationTest, PaperInputClipsEachEntryToTauMaxOverRootN) {
  auto saturation = Saturation::PaperInput(2, 5.0);
  EXPECT_EQ(saturation->kind(), Saturation::Kind::kBox);
  EXPECT_NEAR(saturation->upper()[0], kPaperLimit, 1e-15);
  EXPECT_NEAR(saturation->upper()[1], kPaperLimit, 1e-15);
  EXPECT_NEAR(saturation->lower()[0], -kPaperLimit, 1e-15);

  Eigen::VectorXd y = Saturate(*saturation, Vec({10.0, -10.0}));
  EXPECT_NEAR(y[0], kPaperLimit, 1e-15);
  EXPECT_NEAR(y[1], -kPaperLimit, 1e-15);
  EXPECT_NEAR(y.norm(), 5.0, 1e-14) << "both entries saturated: the corner of the box lies on ||y|| = tau_max";

  y = Saturate(*saturation, Vec({1.0, -7.0}));
  EXPECT_EQ(y[0], 1.0);
  EXPECT_NEAR(y[1], -kPaperLimit, 1e-15);

  y = Saturate(*saturation, Vec({-0.5, 3.5}));
  EXPECT_EQ(y, Vec({-0.5, 3.5}));

  // ‖y‖ ≤ τ_max whatever the input.
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-50.0, 50.0);
  auto context = saturation->CreateDefaultContext();
  for (int k = 0; k < 200; ++k) {
    context->FixInputPortValue(0, Vec({u(rng), u(rng)}));
    const Eigen::VectorXd& out = saturation->get_output_port().Eval(*context);
    EXPECT_LE(out.norm(), 5.0 + 1e-12);
    EXPECT_LE(out.cwiseAbs().maxCoeff(), kPaperLimit + 1e-15);
  }
}

TEST(SaturationTest, PaperInputForThreeJoints) {
  auto saturation = Saturation::PaperInput(3, 6.0);
  const double limit = 6.0 / std::sqrt(3.0);  // 2√3
  const Eigen::VectorXd y = Saturate(*saturation, Vec({100.0, -100.0, 1.0}));
  EXPECT_NEAR(y[0], 2 * std::sqrt(3.0), 1e-14);
  EXPECT_NEAR(y[1], -limit, 1e-14);
  EXPECT_EQ(y[2], 1.0);
}

TEST(SaturationTest, AsymmetricBox) {
  auto saturation = Saturation::Box(Vec({-1.0, -2.0, 0.0}), Vec({3.0, 0.5, 0.0}));
  EXPECT_EQ(Saturate(*saturation, Vec({5.0, -5.0, 2.0})), Vec({3.0, -2.0, 0.0}));
  EXPECT_EQ(Saturate(*saturation, Vec({-5.0, 5.0, -2.0})), Vec({-1.0, 0.5, 0.0}));
  EXPECT_EQ(Saturate(*saturation, Vec({2.0, -1.5, 0.0})), Vec({2.0, -1.5, 0.0}));
}

TEST(SaturationTest, BoxWithAnInfiniteSide) {
  auto saturation = Saturation::Box(Vec({-kInf, -1.0}), Vec({2.0, kInf}));
  EXPECT_EQ(Saturate(*saturation, Vec({-1e6, 1e6})), Vec({-1e6, 1e6}));
  EXPECT_EQ(Saturate(*saturation, Vec({1e6, -1e6})), Vec({2.0, -1.0}));
  // Only the finite limits are switching surfaces.
  ASSERT_EQ(saturation->witness_functions().size(), 2u);
  EXPECT_EQ(saturation->witness_functions()[0].name, "u[0] = upper");
  EXPECT_EQ(saturation->witness_functions()[1].name, "u[1] = lower");
  const std::vector<double> w = WitnessValues(*saturation, Vec({0.5, 4.0}));
  EXPECT_EQ(w[0], 0.5 - 2.0);
  EXPECT_EQ(w[1], 4.0 + 1.0);
}

TEST(SaturationTest, NormBall) {
  auto saturation = Saturation::NormBall(2, 2.0);
  EXPECT_EQ(saturation->kind(), Saturation::Kind::kNormBall);
  EXPECT_EQ(saturation->radius(), 2.0);
  // ‖[3, 4]‖ = 5 → 2/5 of it.
  Eigen::VectorXd y = Saturate(*saturation, Vec({3.0, 4.0}));
  EXPECT_NEAR(y[0], 1.2, 1e-15);
  EXPECT_NEAR(y[1], 1.6, 1e-15);
  EXPECT_NEAR(y.norm(), 2.0, 1e-15);
  EXPECT_EQ(Saturate(*saturation, Vec({0.3, -0.4})), Vec({0.3, -0.4}));
  // On the sphere itself: unchanged.
  EXPECT_EQ(Saturate(*saturation, Vec({0.0, -2.0})), Vec({0.0, -2.0}));
}

TEST(SaturationTest, BoxDeclaresAWitnessPerFiniteLimit) {
  auto saturation = Saturation::PaperInput(2, 5.0);
  const auto& witnesses = saturation->witness_functions();
  ASSERT_EQ(witnesses.size(), 4u);
  EXPECT_EQ(witnesses[0].name, "u[0] = upper");
  EXPECT_EQ(witnesses[1].name, "u[0] = lower");
  EXPECT_EQ(witnesses[2].name, "u[1] = upper");
  EXPECT_EQ(witnesses[3].name, "u[1] = lower");
  for (const auto& w : witnesses) EXPECT_EQ(w.direction, WitnessDirection::kCrossesZero);
  const std::vector<double> values = WitnessValues(*saturation, Vec({1.0, -7.0}));
  EXPECT_NEAR(values[0], 1.0 - kPaperLimit, 1e-15);
  EXPECT_NEAR(values[1], 1.0 + kPaperLimit, 1e-15);
  EXPECT_NEAR(values[2], -7.0 - kPaperLimit, 1e-14);
  EXPECT_NEAR(values[3], -7.0 + kPaperLimit, 1e-14);
}

TEST(SaturationTest, NormBallDeclaresOneWitness) {
  auto saturation = Saturation::NormBall(2, 2.0);
  ASSERT_EQ(saturation->witness_functions().size(), 1u);
  EXPECT_EQ(saturation->witness_functions()[0].name, "|u| = radius");
  EXPECT_EQ(WitnessValues(*saturation, Vec({3.0, 4.0}))[0], 3.0);
  EXPECT_EQ(WitnessValues(*saturation, Vec({0.6, 0.8}))[0], -1.0);
}

// Source → saturation, both the input and the output logged at every step.
struct SaturationLoop {
  std::unique_ptr<Diagram> diagram;
  const VectorLogger* input_log;
  const VectorLogger* output_log;
};

SaturationLoop MakeLoop(TrajectorySource::Function u, std::unique_ptr<Saturation> saturation) {
  DiagramBuilder builder;
  const int n = saturation->get_input_port().size();
  auto* source = builder.AddNamedSystem("u", std::make_unique<TrajectorySource>(n, std::move(u)));
  auto* sat = builder.AddNamedSystem("saturation", std::move(saturation));
  auto* in = builder.AddNamedSystem("in", std::make_unique<VectorLogger>(n));
  auto* out = builder.AddNamedSystem("out", std::make_unique<VectorLogger>(n));
  builder.Connect(source->get_q_d_output(), sat->get_input_port());
  builder.Connect(source->get_q_d_output(), in->get_input_port());
  builder.Connect(sat->get_output_port(), out->get_input_port());
  return {builder.Build(), in, out};
}

// The logged time closest to t_cross; the crossing's step ends within the witness tolerance after it.
double ClosestSampleTime(const Eigen::VectorXd& times, double t_cross) {
  Eigen::Index k;
  (times.array() - t_cross).abs().minCoeff(&k);
  return times[k];
}

TEST(SaturationTest, SimulatorLocatesTheCrossingsOfASinusoid) {
  // u = [4 sin t, 2 sin t]: u0 crosses ±5/√2 at t = asin(5/(4√2)) + {0, π − 2·asin, π, 2π − 2·asin}; u1 never
  // saturates.
  auto loop = MakeLoop(
      [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd, Eigen::Ref<Eigen::VectorXd> qdd) {
        q << 4 * std::sin(t), 2 * std::sin(t);
        qd << 4 * std::cos(t), 2 * std::cos(t);
        qdd << -4 * std::sin(t), -2 * std::sin(t);
      },
      Saturation::PaperInput(2, 5.0));
  Simulator simulator(*loop.diagram);
  IntegratorConfig config;
  config.fixed_step = 0.01;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.set_witness_time_tolerance(1e-11);
  simulator.AdvanceTo(6.0);

  const double a = std::asin(5.0 / (4.0 * std::sqrt(2.0)));
  const std::vector<double> crossings{a, M_PI - a, M_PI + a, 2 * M_PI - a};
  EXPECT_EQ(simulator.get_statistics().witness_triggers, 4);
  const auto& out_context = loop.diagram->GetSubsystemContext(*loop.output_log, simulator.get_context());
  const Eigen::VectorXd times = loop.output_log->GetTimes(out_context);
  for (double t_cross : crossings) {
    const double t = ClosestSampleTime(times, t_cross);
    EXPECT_NEAR(t, t_cross, 1e-9);
    EXPECT_GE(t, t_cross - 1e-12) << "the shortened step ends just after the crossing";
  }
  // The output at every logged time is the clipped sinusoid.
  const Eigen::MatrixXd y = loop.output_log->GetSamples(out_context);
  for (Eigen::Index k = 0; k < times.size(); ++k) {
    const double t = times[k];
    EXPECT_NEAR(y(0, k), std::clamp(4 * std::sin(t), -kPaperLimit, kPaperLimit), 1e-14) << t;
    EXPECT_NEAR(y(1, k), 2 * std::sin(t), 1e-14) << t;
  }
}

TEST(SaturationTest, SimulatorLocatesANormBallCrossingOfARamp) {
  // u = [3t, 4t], ‖u‖ = 5t reaches R = 2 at t = 0.4.
  auto loop = MakeLoop(
      [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd, Eigen::Ref<Eigen::VectorXd> qdd) {
        q << 3 * t, 4 * t;
        qd << 3.0, 4.0;
        qdd << 0.0, 0.0;
      },
      Saturation::NormBall(2, 2.0));
  Simulator simulator(*loop.diagram);
  IntegratorConfig config;
  config.fixed_step = 0.03;  // no step ends near 0.4 by itself
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(simulator.get_statistics().witness_triggers, 1);
  const auto& in_context = loop.diagram->GetSubsystemContext(*loop.input_log, simulator.get_context());
  const Eigen::VectorXd times = loop.input_log->GetTimes(in_context);
  EXPECT_NEAR(ClosestSampleTime(times, 0.4), 0.4, 1e-9);
  const auto& out_context = loop.diagram->GetSubsystemContext(*loop.output_log, simulator.get_context());
  const Eigen::MatrixXd y = loop.output_log->GetSamples(out_context);
  for (Eigen::Index k = 0; k < times.size(); ++k) {
    const double s = std::min(1.0, 2.0 / (5.0 * times[k]));
    EXPECT_NEAR(y(0, k), 3 * times[k] * s, 1e-14);
    EXPECT_NEAR(y(1, k), 4 * times[k] * s, 1e-14);
  }
}

// Every entry saturated: the corner must be inside the ball ||y|| <= tau_max, as NormMonitor measures it.
// tau_max/√n rounded to nearest put it an ulp outside for these (found by review), which a non-strict
// monitor reported as the controller breaking the input bound. The limit stays within 2 ulps of tau_max/√n.
TEST(SaturationTest, PaperInputCornerIsInsideTheBallAndAsLargeAsPossible) {
  const std::vector<std::pair<int, double>> cases{{2, 48.27}, {2, 50.47}, {2, 96.54}, {3, 5.0}, {2, 5.0}, {7, 1e-3}};
  for (const auto& [n, tau_max] : cases) {
    const Eigen::VectorXd y = Saturate(*Saturation::PaperInput(n, tau_max), Eigen::VectorXd::Constant(n, 100.0));
    EXPECT_LE(y.norm(), tau_max) << "n = " << n << ", tau_max = " << tau_max;
    // Within two ulps of tau_max/√n computed in long double.
    const long double exact = static_cast<long double>(tau_max) / std::sqrt(static_cast<long double>(n));
    EXPECT_LE(std::abs(static_cast<long double>(y[0]) - exact), 2 * (std::nextafter(y[0], INFINITY) - y[0]));
  }
  // The paper's case keeps the rounded-to-nearest limit, whose corner was already inside: its runs are unchanged.
  EXPECT_EQ(Saturate(*Saturation::PaperInput(2, 5.0), Vec({100, -100})), Vec({5.0 / std::sqrt(2.0), -5.0 / std::sqrt(2.0)}));
}

// norm() squares the entries: an input of 1e200 came out 0, and 1e-170 passed a radius of 1e-200 unsaturated.
TEST(SaturationTest, NormBallHandlesHugeAndTinyInputs) {
  EXPECT_EQ(Saturate(*Saturation::NormBall(2, 5.0), Vec({1e200, 0})), Vec({5.0, 0.0}));
  const Eigen::VectorXd tiny = Saturate(*Saturation::NormBall(2, 1e-200), Vec({1e-170, 0}));
  EXPECT_NEAR(tiny[0], 1e-200, 1e-215);
  EXPECT_EQ(tiny[1], 0.0);
  EXPECT_LE(tiny.stableNorm(), 1e-200);
  // 3-4-5 scaled to 1e200: the output is the same direction at the radius.
  const Eigen::VectorXd big = Saturate(*Saturation::NormBall(2, 1.0), Vec({3e200, 4e200}));
  EXPECT_NEAR(big[0], 0.6, 1e-15);
  EXPECT_NEAR(big[1], 0.8, 1e-15);
  EXPECT_LE(big.stableNorm(), 1.0);
  // Entries whose norm is past the largest double (it was inf, and the output 0): the direction still.
  for (const double second : {1.5e308, -1e308}) {
    const Eigen::VectorXd huge = Saturate(*Saturation::NormBall(2, 1.0), Vec({1.5e308, second}));
    const Eigen::VectorXd direction = Vec({1.5, second / 1e308}).normalized();
    EXPECT_NEAR(huge[0], direction[0], 1e-15) << second;
    EXPECT_NEAR(huge[1], direction[1], 1e-15) << second;
    EXPECT_LE(huge.norm(), 1.0) << second;
  }
  // radius/‖u‖ underflowing (1e-20/1e304 is 0): the direction at the radius all the same.
  const Eigen::VectorXd small_ball = Saturate(*Saturation::NormBall(1, 1e-20), Vec({1e304}));
  EXPECT_NEAR(small_ball[0] / 1e-20, 1.0, 1e-15);
  EXPECT_LE(small_ball[0], 1e-20);
  const Eigen::VectorXd far = Saturate(*Saturation::NormBall(2, 1e300), Vec({1.5e308, 1.5e308}));
  EXPECT_NEAR(far[0] / 1e300, std::sqrt(0.5), 1e-15);
  EXPECT_LE(far.stableNorm(), 1e300);
  // The witness is finite there: |u| − R.
  const std::vector<double> w = WitnessValues(*Saturation::NormBall(2, 5.0), Vec({1e200, 0}));
  ASSERT_EQ(w.size(), 1u);
  EXPECT_EQ(w[0], 1e200);
}

TEST(SaturationTest, BoxErrors) {
  EXPECT_THAT([] { Saturation::Box(Vec({-1.0, -1.0}), Vec({1.0, 1.0, 1.0})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("lower limits have size 2 and upper limits size 3")));
  EXPECT_THAT([] { Saturation::Box(Eigen::VectorXd(0), Eigen::VectorXd(0)); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("lower limits have size 0 and upper limits size 0")));
  EXPECT_THAT([] { Saturation::Box(Vec({-1.0, 2.0}), Vec({1.0, 1.0})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("entry 1 has lower limit 2 and upper limit 1")));
  EXPECT_THAT([] { Saturation::Box(Vec({kNaN}), Vec({1.0})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("entry 0 has lower limit nan and upper limit 1")));
}

TEST(SaturationTest, FactoryErrors) {
  EXPECT_THAT([] { Saturation::Symmetric(0, 1.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Saturation: the size must be >= 1, got 0")));
  EXPECT_THAT([] { Saturation::Symmetric(2, 0.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Saturation: the limit must be > 0, got 0")));
  EXPECT_THAT([] { Saturation::Symmetric(2, kNaN); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the limit must be > 0, got nan")));
  EXPECT_THAT([] { Saturation::PaperInput(2, -5.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("tau_max must be > 0 and finite, got -5")));
  EXPECT_THAT([] { Saturation::PaperInput(2, kInf); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("tau_max must be > 0 and finite, got inf")));
  // The corner's norm overflowed and the search for a limit inside the ball never ended (a user review).
  EXPECT_THAT([] { Saturation::PaperInput(2, 1e160); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("tau_max = 1e+160 is too large for 2 entries")));
  EXPECT_THAT([] { Saturation::PaperInput(0, 5.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the size must be >= 1, got 0")));
  EXPECT_THAT([] { Saturation::NormBall(0, 1.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the size must be >= 1, got 0")));
  EXPECT_THAT([] { Saturation::NormBall(2, 0.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the radius must be > 0 and finite, got 0")));
  EXPECT_THAT([] { Saturation::NormBall(2, kInf); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the radius must be > 0 and finite, got inf")));
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// Both limits at the same infinity: every output entry would be infinite, on either side.
TEST(SaturationTest, BoxRefusesLimitsThatAreBothInfiniteOnOneSide) {
  EXPECT_THAT([] { Saturation::Box(Vec({-1.0, -kInf}), Vec({1.0, -kInf})); },
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("entry 1 has lower limit -inf and upper limit -inf"), HasSubstr("infinite"))));
  EXPECT_THAT([] { Saturation::Box(Vec({kInf}), Vec({kInf})); },
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("entry 0 has lower limit inf and upper limit inf"), HasSubstr("infinite"))));
}

}  // namespace
}  // namespace kappa::systems
