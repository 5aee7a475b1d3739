#include "kappa/systems/random_source.h"

#include <cmath>
#include <stdexcept>
#include <utility>
#include <vector>

#include <fmt/format.h>

namespace kappa::systems {

namespace {

constexpr const char* kBlock = "RandomSource";

void CheckTiming(const char* factory, double period, double offset) {
  if (!(period > 0) || !std::isfinite(period)) {
    throw std::invalid_argument(fmt::format("{}::{}: the period must be positive and finite, got {}", kBlock, factory, period));
  }
  if (!(offset >= 0) || !std::isfinite(offset)) {
    throw std::invalid_argument(fmt::format("{}::{}: the offset must be >= 0 and finite, got {}", kBlock, factory, offset));
  }
}

void CheckSizes(const char* factory, const char* first, const Eigen::VectorXd& a, const char* second,
                const Eigen::VectorXd& b) {
  if (a.size() == 0 || a.size() != b.size()) {
    throw std::invalid_argument(fmt::format("{}::{}: {} has {} entries and {} {}; both need the same size >= 1", kBlock,
                                            factory, first, a.size(), second, b.size()));
  }
}

void CheckFinite(const char* factory, const char* what, const Eigen::VectorXd& v) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(fmt::format("{}::{}: {}[{}] is {}; it must be finite", kBlock, factory, what, i, v[i]));
    }
  }
}

}  // namespace

std::unique_ptr<RandomSource> RandomSource::Gaussian(const Eigen::VectorXd& mean, const Eigen::VectorXd& stddev,
                                                     double period, std::uint64_t seed, double offset) {
  CheckSizes("Gaussian", "mean", mean, "stddev", stddev);
  CheckFinite("Gaussian", "mean", mean);
  CheckFinite("Gaussian", "stddev", stddev);
  for (Eigen::Index i = 0; i < stddev.size(); ++i) {
    if (stddev[i] < 0) {
      throw std::invalid_argument(fmt::format("{}::Gaussian: stddev[{}] is {}; it must be >= 0", kBlock, i, stddev[i]));
    }
  }
  CheckTiming("Gaussian", period, offset);
  return std::unique_ptr<RandomSource>(new RandomSource(Distribution::kGaussian, mean, stddev, period, offset, seed));
}

std::unique_ptr<RandomSource> RandomSource::Gaussian(int n, double stddev, double period, std::uint64_t seed,
                                                     double offset) {
  if (n < 1) throw std::invalid_argument(fmt::format("{}::Gaussian: the size must be >= 1, got {}", kBlock, n));
  return Gaussian(Eigen::VectorXd::Zero(n), Eigen::VectorXd::Constant(n, stddev), period, seed, offset);
}

std::unique_ptr<RandomSource> RandomSource::Uniform(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                                    double period, std::uint64_t seed, double offset) {
  CheckSizes("Uniform", "lower", lower, "upper", upper);
  CheckFinite("Uniform", "lower", lower);
  CheckFinite("Uniform", "upper", upper);
  const Eigen::VectorXd width = upper - lower;
  for (Eigen::Index i = 0; i < width.size(); ++i) {
    if (lower[i] > upper[i]) {
      throw std::invalid_argument(
          fmt::format("{}::Uniform: lower[{}] = {} is above upper[{}] = {}", kBlock, i, lower[i], i, upper[i]));
    }
    if (!std::isfinite(width[i])) {
      throw std::invalid_argument(fmt::format("{}::Uniform: the width upper[{}] - lower[{}] = {} - ({}) is not finite",
                                              kBlock, i, i, upper[i], lower[i]));
    }
  }
  CheckTiming("Uniform", period, offset);
  return std::unique_ptr<RandomSource>(new RandomSource(Distribution::kUniform, lower, width, period, offset, seed));
}

RandomSource::RandomSource(Distribution distribution, Eigen::VectorXd a, Eigen::VectorXd b, double period,
                           double offset, std::uint64_t seed)
    : distribution_(distribution), a_(std::move(a)), b_(std::move(b)), period_(period), offset_(offset), seed_(seed) {
  const int n = static_cast<int>(a_.size());
  const int held = held_ = DeclareDiscreteState(Eigen::VectorXd::Zero(n));
  const int engine = engine_ = DeclareAbstractState(std::mt19937_64(seed));
  y_ = &DeclareVectorOutputPort(
      "y", n, [held](const Context& c, Eigen::VectorXd* y) { *y = c.get_discrete_state(held); }, std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*y_);
  DeclarePeriodicDiscreteUpdateEvent(period, offset, [this, held, engine](Context& c) {
    auto& generator = c.get_mutable_abstract_state<std::mt19937_64>(engine);
    Eigen::VectorXd& y = c.get_mutable_discrete_state(held);
    for (Eigen::Index i = 0; i < y.size(); ++i) {
      y[i] = distribution_ == Distribution::kGaussian ? a_[i] + b_[i] * StandardNormal(generator)
                                                      : a_[i] + b_[i] * UnitUniform(generator);
    }
    return EventStatus::Succeeded();
  });
  // A segment that starts before the first draw (a run restarted, the clock moved back) holds 0 again, as
  // the header says: otherwise y held the last run's last draw until the first draw of this one. It runs
  // before the periodic events due at the segment's start, so a draw due then is not undone.
  DeclareSegmentStartEvent([this, held](Context& c) {
    if (c.get_time() < offset_) c.get_mutable_discrete_state(held).setZero();
    return EventStatus::Succeeded();
  });
}

void RandomSource::SetSeed(Context& context, std::uint64_t seed) const {
  RequireOwnContext(context, kBlock, "SetSeed");
  context.get_mutable_abstract_state<std::mt19937_64>(engine_).seed(seed);
  context.get_mutable_discrete_state(held_).setZero();
}

double RandomSource::UnitUniform(std::mt19937_64& engine) {
  return static_cast<double>(engine() >> 11) * 0x1.0p-53;
}

double RandomSource::StandardNormal(std::mt19937_64& engine) {
  for (;;) {
    const double u = 2 * UnitUniform(engine) - 1, v = 2 * UnitUniform(engine) - 1;
    const double s = u * u + v * v;
    if (s > 0 && s < 1) return u * std::sqrt(-2 * std::log(s) / s);
  }
}

}  // namespace kappa::systems
