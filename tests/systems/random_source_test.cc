#include "kappa/systems/random_source.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/vector_logger.h"
#include "tests/support/vectors.h"

namespace kappa::systems {
namespace {

using ::testing::HasSubstr;
using ::testing::ThrowsMessage;
using test_support::Vec;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// The source's draws as a periodic logger at its own period records them (publishes follow the discrete
// updates due at the same time), one column per draw.
struct Draws {
  std::vector<double> times;
  Eigen::MatrixXd samples;  // n × draws
};

Draws Record(std::unique_ptr<RandomSource> source, double t_final, double log_period = 0.0) {
  const int n = source->get_output_port().size();
  const double period = log_period > 0 ? log_period : source->period();
  DiagramBuilder builder;
  auto* noise = builder.AddNamedSystem("noise", std::move(source));
  auto* log = builder.AddNamedSystem("log", std::make_unique<VectorLogger>(n, period, std::vector<std::string>{}, t_final));
  builder.Connect(noise->get_output_port(), log->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(t_final);
  const auto& context = diagram->GetSubsystemContext(*log, simulator.get_context());
  return {log->GetLog(context).times, log->GetSamples(context)};
}

// The documented mapping, worked here from the standard's engine alone: each draw takes the engine's next
// 64 bits per entry, entry after entry, the top 53 scaled by 2^-53 onto [lower, upper].
TEST(RandomSourceTest, UniformDrawsFollowTheDocumentedMapping) {
  const Draws run = Record(RandomSource::Uniform(Vec({0.0, -2.0}), Vec({1.0, 2.0}), 0.1, 42), 0.35);
  ASSERT_EQ(run.times.size(), 4u);
  std::mt19937_64 engine(42);
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(run.times[static_cast<size_t>(k)], k * 0.1);
    const double u0 = static_cast<double>(engine() >> 11) / 9007199254740992.0;
    const double u1 = static_cast<double>(engine() >> 11) / 9007199254740992.0;
    EXPECT_EQ(run.samples(0, k), u0) << k;
    EXPECT_EQ(run.samples(1, k), -2.0 + 4.0 * u1) << k;
  }
}

// Marsaglia's polar method as documented, from the standard's engine alone.
TEST(RandomSourceTest, GaussianDrawsFollowThePolarMethod) {
  const Draws run = Record(RandomSource::Gaussian(Vec({1.0}), Vec({0.5}), 0.1, 7), 0.95);
  ASSERT_EQ(run.times.size(), 10u);
  std::mt19937_64 engine(7);
  const auto unit = [&engine] { return static_cast<double>(engine() >> 11) / 9007199254740992.0; };
  for (int k = 0; k < 10; ++k) {
    double u = 0, s = 0;
    do {
      u = 2 * unit() - 1;
      const double v = 2 * unit() - 1;
      s = u * u + v * v;
    } while (!(s > 0 && s < 1));
    EXPECT_EQ(run.samples(0, k), 1.0 + 0.5 * (u * std::sqrt(-2 * std::log(s) / s))) << k;
  }
}

double NormalCdf(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

// Kolmogorov–Smirnov distance between the sample and a CDF.
template <class Cdf>
double KsDistance(std::vector<double> x, Cdf cdf) {
  std::sort(x.begin(), x.end());
  const double n = static_cast<double>(x.size());
  double d = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    const double f = cdf(x[i]);
    d = std::max({d, f - static_cast<double>(i) / n, static_cast<double>(i + 1) / n - f});
  }
  return d;
}

std::vector<double> Row(const Eigen::MatrixXd& m, Eigen::Index i) {
  std::vector<double> out(static_cast<size_t>(m.cols()));
  for (Eigen::Index k = 0; k < m.cols(); ++k) out[static_cast<size_t>(k)] = m(i, k);
  return out;
}

// 100 001 draws of two entries, N(1, 0.5²) and N(-3, 2²): their means, deviations, correlation and
// distribution (Kolmogorov–Smirnov at the 0.1% level) as the distribution's. The seed fixes the draws, so
// the bounds, several standard errors wide, hold every run.
TEST(RandomSourceTest, GaussianDrawsHaveTheirDistribution) {
  const Eigen::Vector2d mean(1.0, -3.0), stddev(0.5, 2.0);
  const Draws run = Record(RandomSource::Gaussian(mean, stddev, 1e-3, 20261218), 100.0);
  const Eigen::Index N = run.samples.cols();
  ASSERT_EQ(N, 100001);
  const double n = static_cast<double>(N);
  Eigen::MatrixXd z(2, N);
  for (int i = 0; i < 2; ++i) {
    const double m = run.samples.row(i).mean();
    const double s = std::sqrt((run.samples.row(i).array() - m).square().sum() / (n - 1));
    EXPECT_NEAR(m, mean[i], 5 * stddev[i] / std::sqrt(n)) << i;
    EXPECT_NEAR(s / stddev[i], 1.0, 5 / std::sqrt(2 * n)) << i;
    z.row(i) = (run.samples.row(i).array() - mean[i]) / stddev[i];
    EXPECT_LT(KsDistance(Row(z, i), NormalCdf), 1.95 / std::sqrt(n)) << i;
    // About 68.27% within one standard deviation.
    const double inside = static_cast<double>((z.row(i).array().abs() < 1).count()) / n;
    EXPECT_NEAR(inside, 0.682689, 5 * std::sqrt(0.682689 * 0.317311 / n)) << i;
  }
  const double correlation = (z.row(0).array() * z.row(1).array()).mean();
  EXPECT_LT(std::abs(correlation), 5 / std::sqrt(n));
  // Successive draws are independent too.
  const double lag_one = (z.row(0).head(N - 1).array() * z.row(0).tail(N - 1).array()).mean();
  EXPECT_LT(std::abs(lag_one), 5 / std::sqrt(n));
}

TEST(RandomSourceTest, UniformDrawsHaveTheirDistribution) {
  const Draws run = Record(RandomSource::Uniform(Vec({-0.25}), Vec({0.75}), 1e-3, 5), 100.0);
  const Eigen::Index N = run.samples.cols();
  ASSERT_EQ(N, 100001);
  EXPECT_GE(run.samples.minCoeff(), -0.25);
  EXPECT_LE(run.samples.maxCoeff(), 0.75);
  EXPECT_LT(KsDistance(Row(run.samples, 0), [](double x) { return std::clamp(x + 0.25, 0.0, 1.0); }),
            1.95 / std::sqrt(static_cast<double>(N)));
}

// y holds each draw until the next, at every step in between; the draws happen at k·period exactly (steps
// end there); a run from a fresh context repeats the noise and one split into segments continues it.
TEST(RandomSourceTest, HeldBetweenDrawsAndRepeatable) {
  const double period = 0.1;
  DiagramBuilder builder;
  auto* noise = builder.AddNamedSystem("noise", RandomSource::Gaussian(3, 1.0, period, 11));
  auto* on_draws = builder.AddNamedSystem("on_draws", std::make_unique<VectorLogger>(3, period));
  auto* per_step = builder.AddNamedSystem("per_step", std::make_unique<VectorLogger>(3));
  auto* integrator = builder.AddNamedSystem("x", std::make_unique<Integrator>(3));  // gives the run steps
  builder.Connect(noise->get_output_port(), on_draws->get_input_port());
  builder.Connect(noise->get_output_port(), per_step->get_input_port());
  builder.Connect(noise->get_output_port(), integrator->get_input_port());
  auto diagram = builder.Build();
  IntegratorConfig config;
  config.fixed_step = 0.03;  // not a divisor of the period
  const auto run = [&](std::vector<double> stops) {
    Simulator simulator(*diagram);
    simulator.set_integrator(MakeIntegrator("rk4", config));
    for (double t : stops) simulator.AdvanceTo(t);
    EXPECT_EQ(simulator.get_statistics().discrete_updates, 11);
    const auto& c = simulator.get_context();
    return std::make_pair(on_draws->GetSamples(diagram->GetSubsystemContext(*on_draws, c)),
                          per_step->GetLog(diagram->GetSubsystemContext(*per_step, c)));
  };
  const auto [draws, steps] = run({1.0});
  ASSERT_EQ(draws.cols(), 11);
  int checked = 0;
  for (int k = 0; k < steps.num_samples(); ++k) {
    const double t = steps.times[static_cast<size_t>(k)];
    const double j = std::floor(t / period + 1e-9);
    if (std::abs(t - j * period) < 1e-9) continue;  // on a draw time the per-step publish precedes the draw
    EXPECT_EQ(steps.sample(k), draws.col(static_cast<Eigen::Index>(j))) << "t = " << t;
    ++checked;
  }
  EXPECT_GT(checked, 20);
  EXPECT_EQ(run({0.25, 0.5, 1.0}).first, draws);
  EXPECT_EQ(run({1.0}).first, draws);
  EXPECT_NE(draws.col(0), draws.col(1));
}

TEST(RandomSourceTest, SeedsAndOffset) {
  const Draws a = Record(RandomSource::Gaussian(2, 1.0, 0.5, 1), 2.0);
  const Draws b = Record(RandomSource::Gaussian(2, 1.0, 0.5, 1), 2.0);
  const Draws c = Record(RandomSource::Gaussian(2, 1.0, 0.5, 2), 2.0);
  EXPECT_EQ(a.samples, b.samples);
  EXPECT_NE(a.samples, c.samples);
  // First draw at the offset; 0 before it (logged every 0.1 s).
  const Draws late = Record(RandomSource::Uniform(Vec({1.0}), Vec({2.0}), 0.5, 3, 0.3), 0.95, 0.1);
  ASSERT_EQ(late.times.size(), 10u);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(late.samples(0, k), 0.0) << k;
  for (int k = 3; k < 8; ++k) EXPECT_EQ(late.samples(0, k), late.samples(0, 3)) << k;  // t = 0.3 … 0.7
  EXPECT_GE(late.samples(0, 3), 1.0);
  EXPECT_NE(late.samples(0, 8), late.samples(0, 3));  // t = 0.8: the second draw
  // No spread: the mean itself, bit for bit.
  const Draws fixed = Record(RandomSource::Gaussian(Vec({0.1, -7.0}), Vec({0.0, 0.0}), 0.5, 9), 1.0);
  for (Eigen::Index k = 0; k < fixed.samples.cols(); ++k) EXPECT_EQ(fixed.samples.col(k), Vec({0.1, -7.0}));
}

// Runs repeated in one context (a Monte Carlo study): Initialize() alone goes on with the generator where the
// last run left it; SetSeed restarts it as a new context of that seed would.
TEST(RandomSourceTest, SetSeedRestartsTheNoiseInAContext) {
  const auto source = [](std::uint64_t seed) { return RandomSource::Gaussian(2, 1.0, 0.1, seed); };
  DiagramBuilder builder;
  auto* noise = builder.AddNamedSystem("noise", source(1));
  auto* log = builder.AddNamedSystem("log", std::make_unique<VectorLogger>(2, 0.1));
  builder.Connect(noise->get_output_port(), log->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  Context& root = simulator.get_mutable_context();
  Context& noise_context = diagram->GetMutableSubsystemContext(*noise, root);
  Context& log_context = diagram->GetMutableSubsystemContext(*log, root);
  const auto run_again = [&] {
    root.SetTime(0.0);
    log->ClearLog(log_context);
    simulator.Initialize();
    simulator.AdvanceTo(1.0);
    return log->GetSamples(log_context);
  };
  simulator.AdvanceTo(1.0);
  const Eigen::MatrixXd first = log->GetSamples(log_context);
  ASSERT_EQ(first.cols(), 11);
  EXPECT_EQ(first, Record(source(1), 1.0).samples);
  // Initialize alone: the 11 draws after the first 11 of seed 1.
  EXPECT_EQ(run_again(), Record(source(1), 2.1).samples.rightCols(11));
  noise->SetSeed(noise_context, 5);
  EXPECT_EQ(noise_context.get_discrete_state(0), Eigen::VectorXd::Zero(2));
  EXPECT_EQ(run_again(), Record(source(5), 1.0).samples);
  noise->SetSeed(noise_context, 1);
  EXPECT_EQ(run_again(), first);
  EXPECT_EQ(noise->seed(), 1u);  // the block's own seed is unchanged
  EXPECT_THAT([&] { noise->SetSeed(log_context, 2); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("RandomSource 'noise': SetSeed was given the context of system 'log'")));
}

// Before the first draw y is 0 in every segment: a run restarted in its context, or the clock moved back,
// does not hold the last run's last draw until its first.
TEST(RandomSourceTest, ASegmentStartedBeforeTheFirstDrawHoldsZero) {
  DiagramBuilder builder;
  auto* noise = builder.AddNamedSystem("noise", RandomSource::Uniform(Vec({2.0}), Vec({5.0}), 0.1, 4, 0.3));
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  Context& root = simulator.get_mutable_context();
  const auto y = [&] { return noise->get_output_port().Eval(diagram->GetSubsystemContext(*noise, simulator.get_context()))[0]; };
  simulator.AdvanceTo(0.55);
  EXPECT_GE(y(), 2.0);
  root.SetTime(0.0);
  simulator.Initialize();
  simulator.AdvanceTo(0.2);
  EXPECT_EQ(y(), 0.0);
  simulator.AdvanceTo(0.35);
  EXPECT_GE(y(), 2.0);
  root.SetTime(0.1);  // the clock moved back, without Initialize
  simulator.AdvanceTo(0.25);
  EXPECT_EQ(y(), 0.0);
  // A segment that starts on a draw time keeps that draw.
  root.SetTime(0.3);
  simulator.AdvanceTo(0.32);
  EXPECT_GE(y(), 2.0);
}

TEST(RandomSourceTest, FactoryErrorsNameTheFieldAndValue) {
  using E = std::invalid_argument;
  EXPECT_THAT([] { RandomSource::Gaussian(0, 1.0, 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Gaussian: the size must be >= 1, got 0")));
  EXPECT_THAT([] { RandomSource::Gaussian(Vec({0.0, 0.0}), Vec({1.0}), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Gaussian: mean has 2 entries and stddev 1; both need the same size >= 1")));
  EXPECT_THAT([] { RandomSource::Gaussian(Vec({kNaN}), Vec({1.0}), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Gaussian: mean[0] is nan; it must be finite")));
  EXPECT_THAT([] { RandomSource::Gaussian(2, kInf, 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Gaussian: stddev[0] is inf; it must be finite")));
  EXPECT_THAT([] { RandomSource::Gaussian(Vec({0.0, 0.0}), Vec({1.0, -0.5}), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Gaussian: stddev[1] is -0.5; it must be >= 0")));
  for (double period : {0.0, -1.0, kNaN, kInf}) {
    EXPECT_THAT([period] { RandomSource::Gaussian(1, 1.0, period, 1); },
                ThrowsMessage<E>(HasSubstr("RandomSource::Gaussian: the period must be positive and finite, got")))
        << period;
  }
  EXPECT_THAT([] { RandomSource::Uniform(Vec({0.0}), Vec({1.0}), 0.1, 1, -0.5); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Uniform: the offset must be >= 0 and finite, got -0.5")));
  EXPECT_THAT([] { RandomSource::Uniform(Eigen::VectorXd(), Eigen::VectorXd(), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Uniform: lower has 0 entries and upper 0; both need the same size >= 1")));
  EXPECT_THAT([] { RandomSource::Uniform(Vec({0.0, 2.0}), Vec({1.0, 1.0}), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Uniform: lower[1] = 2 is above upper[1] = 1")));
  EXPECT_THAT([] { RandomSource::Uniform(Vec({-kInf}), Vec({1.0}), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Uniform: lower[0] is -inf; it must be finite")));
  EXPECT_THAT([] { RandomSource::Uniform(Vec({-1e308}), Vec({1e308}), 0.1, 1); },
              ThrowsMessage<E>(HasSubstr("RandomSource::Uniform: the width upper[0] - lower[0] = 1e+308 - (-1e+308) is not finite")));
}

}  // namespace
}  // namespace kappa::systems
