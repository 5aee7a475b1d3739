#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"

namespace kappa::systems {

/// `text` as one CSV field (RFC 4180): as it is, or in double quotes (quotes doubled) if it holds a comma,
/// a quote or a line break.
std::string CsvField(const std::string& text);

/// What a VectorLogger recorded: sample times and the samples, stored sample after sample.
struct VectorLog {
  int size = 0;
  size_t reserved_samples = 0;  ///< storage every copy reserves up front (copies keep no capacity otherwise)
  std::vector<double> times;
  std::vector<double> values;  // times.size() × size, row-major

  VectorLog() = default;
  VectorLog(const VectorLog& other) { *this = other; }
  VectorLog& operator=(const VectorLog& other) {
    size = other.size;
    reserved_samples = other.reserved_samples;
    times.reserve(std::max(reserved_samples, other.times.size()));
    values.reserve(std::max(reserved_samples * static_cast<size_t>(size), other.values.size()));
    times.assign(other.times.begin(), other.times.end());
    values.assign(other.values.begin(), other.values.end());
    return *this;
  }
  int num_samples() const { return static_cast<int>(times.size()); }
  /// Sample k as a vector; throws std::out_of_range for k outside [0, num_samples()).
  Eigen::Map<const Eigen::VectorXd> sample(int k) const {
    if (k < 0 || k >= num_samples()) ThrowNoSample(k);
    return {values.data() + static_cast<size_t>(k) * static_cast<size_t>(size), size};
  }
  [[noreturn]] void ThrowNoSample(int k) const;
};

/// Records its input "u" (n) at every integrator step (period 0) or at t = k·period. The log lives in the
/// context (abstract state 0), so a failed simulation keeps what was recorded up to the failure.
/// Column names default to "u_1".."u_n".
class VectorLogger final : public LeafSystem {
 public:
  /// `expected_horizon` (s, optional) reserves storage for that many seconds: horizon/period samples for a
  /// periodic logger, horizon/expected_step for a per-step one, at most 2^24 values (128 MiB; beyond, the log
  /// grows as it fills, which AdvanceTo may then allocate for). Throws std::invalid_argument for n < 1, a
  /// negative or non-finite period, or a wrong number of column names.
  VectorLogger(int n, double period = 0.0, std::vector<std::string> column_names = {}, double expected_horizon = 0.0,
               double expected_step = 1e-3);

  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const std::vector<std::string>& column_names() const { return names_; }
  double period() const { return period_; }

  /// The log recorded in `context` (this logger's own context within a diagram's).
  const VectorLog& GetLog(const Context& context) const;
  /// Empties the log recorded in `context`, keeping its storage (to start a new run in the same context:
  /// Initialize() does not clear it).
  void ClearLog(Context& context) const;
  /// Sample times (s).
  Eigen::VectorXd GetTimes(const Context& context) const;
  /// Samples as a matrix, one column per sample.
  Eigen::MatrixXd GetSamples(const Context& context) const;
  /// Writes "t,<names...>" then one row per sample, full precision, to `path` via a temporary file renamed
  /// into place. Throws std::runtime_error naming the file if it cannot be written.
  void WriteCsv(const Context& context, const std::string& path) const;

 private:
  EventStatus Record(Context& context) const;
  const InputPort<Eigen::VectorXd>* u_;
  std::vector<std::string> names_;
  double period_;
};

}  // namespace kappa::systems
