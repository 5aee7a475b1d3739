#pragma once

#include <cstdint>
#include <memory>
#include <random>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"

namespace kappa::systems {

/// Sampled noise: n independent random values, drawn at t = offset + k·period and held until the next draw
/// (output "y", no inputs; 0 before the first draw, in every segment that starts before it). Gaussian,
/// y_i ~ N(mean_i, stddev_i²), or uniform on [lower_i, upper_i]. For measurement noise add it to a signal with
/// an Adder; for a disturbance, to a torque.
///
/// The draws come from a std::mt19937_64 seeded with `seed`, which the standard specifies to the bit, turned
/// into doubles by kappa's own arithmetic (UnitUniform, StandardNormal below) rather than by std::
/// distributions, whose algorithms differ between standard libraries: one seed gives the same noise on every
/// one (only std::log comes from the C library). The generator is the block's abstract state: every new
/// context starts from the seed, so a run repeated from a fresh context repeats its noise (SetSeed restarts
/// it in a context). Give each source of a diagram its own seed.
class RandomSource final : public LeafSystem {
 public:
  enum class Distribution { kGaussian, kUniform };

  /// y_i ~ N(mean_i, stddev_i²). Throws std::invalid_argument for empty vectors or vectors of different
  /// sizes, a non-finite mean, a stddev that is negative or not finite, or a period that is not positive and
  /// finite or an offset that is negative or not finite.
  static std::unique_ptr<RandomSource> Gaussian(const Eigen::VectorXd& mean, const Eigen::VectorXd& stddev,
                                                double period, std::uint64_t seed, double offset = 0.0);
  /// n values of mean 0 and standard deviation `stddev`.
  static std::unique_ptr<RandomSource> Gaussian(int n, double stddev, double period, std::uint64_t seed,
                                                double offset = 0.0);
  /// y_i uniform on [lower_i, upper_i]. Throws std::invalid_argument as Gaussian does, and for lower_i >
  /// upper_i or a width upper_i − lower_i that is not finite.
  static std::unique_ptr<RandomSource> Uniform(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                               double period, std::uint64_t seed, double offset = 0.0);

  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

  Distribution distribution() const { return distribution_; }
  double period() const { return period_; }
  double offset() const { return offset_; }
  /// The seed every new context starts from.
  std::uint64_t seed() const { return seed_; }

  /// Restarts the noise in `context` (this source's own, within a diagram's) from `seed`, as a new context
  /// of a source of that seed: the generator reseeded and y back to 0 until the next draw. For runs
  /// repeated in one context (Simulator::Initialize() keeps the generator where the last run left it, so
  /// the noise goes on), e.g. a Monte Carlo study with a seed per run. Throws std::invalid_argument if
  /// `context` is not this source's.
  void SetSeed(Context& context, std::uint64_t seed) const;

  /// A double uniform on [0, 1): the engine's next 64 bits, of which the top 53 scaled by 2^−53.
  static double UnitUniform(std::mt19937_64& engine);
  /// A standard normal number by Marsaglia's polar method: pairs (u, v) = 2 UnitUniform − 1 until
  /// 0 < s = u² + v² < 1, then u √(−2 ln s / s) (v's partner is not kept: each draw starts afresh).
  static double StandardNormal(std::mt19937_64& engine);

 private:
  // `a`, `b`: mean and stddev, or lower and width.
  RandomSource(Distribution distribution, Eigen::VectorXd a, Eigen::VectorXd b, double period, double offset,
               std::uint64_t seed);

  Distribution distribution_;
  Eigen::VectorXd a_, b_;
  double period_, offset_;
  std::uint64_t seed_;
  int held_ = 0, engine_ = 0;  // discrete and abstract state indices
  const OutputPort<Eigen::VectorXd>* y_ = nullptr;
};

}  // namespace kappa::systems
