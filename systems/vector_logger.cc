#include "kappa/systems/vector_logger.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/framework/atomic_file.h"

namespace kappa::systems {

void VectorLog::ThrowNoSample(int k) const {
  throw std::out_of_range(fmt::format("VectorLog: no sample {}; the log holds {}", k, num_samples()));
}

std::string CsvField(const std::string& text) {
  if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

VectorLogger::VectorLogger(int n, double period, std::vector<std::string> column_names, double expected_horizon,
                           double expected_step)
    : names_(std::move(column_names)), period_(period) {
  if (n < 1) throw std::invalid_argument(fmt::format("VectorLogger: the size must be >= 1, got {}", n));
  if (!(period >= 0) || !std::isfinite(period)) {
    throw std::invalid_argument(fmt::format("VectorLogger: the period must be >= 0 (0 = every step), got {}", period));
  }
  if (!(expected_horizon >= 0) || !std::isfinite(expected_horizon) || !(expected_step > 0)) {
    throw std::invalid_argument(fmt::format("VectorLogger: expected_horizon must be >= 0 and expected_step > 0, got "
                                            "{} and {}",
                                            expected_horizon, expected_step));
  }
  if (names_.empty()) {
    for (int i = 0; i < n; ++i) names_.push_back(fmt::format("u_{}", i + 1));
  }
  if (static_cast<int>(names_.size()) != n) {
    throw std::invalid_argument(
        fmt::format("VectorLogger: {} column names given for an input of size {}", names_.size(), n));
  }
  u_ = &DeclareVectorInputPort("u", n);
  VectorLog log;
  log.size = n;
  const double dt = period > 0 ? period : expected_step;
  // A hint, capped: past it the log grows as it goes (an absurd horizon must not be a failed allocation here).
  constexpr double kMaxReservedValues = 1 << 24;
  const auto reserve = static_cast<size_t>(std::min(std::ceil(expected_horizon / dt) + 2, kMaxReservedValues / n));
  log.reserved_samples = reserve;
  DeclareAbstractState(std::move(log));
  if (period > 0) {
    DeclarePeriodicPublishEvent(period, 0.0, [this](Context& c) { return Record(c); });
  } else {
    DeclarePerStepPublishEvent([this](Context& c) { return Record(c); });
  }
}

EventStatus VectorLogger::Record(Context& context) const {
  auto& log = context.get_mutable_abstract_state<VectorLog>(0);
  const Eigen::VectorXd& u = EvalInput(context, *u_);
  log.times.push_back(context.get_time());
  log.values.insert(log.values.end(), u.data(), u.data() + u.size());
  return EventStatus::Succeeded();
}

const VectorLog& VectorLogger::GetLog(const Context& context) const {
  RequireOwnContext(context, "VectorLogger", "GetLog");
  return context.get_abstract_state<VectorLog>(0);
}

void VectorLogger::ClearLog(Context& context) const {
  RequireOwnContext(context, "VectorLogger", "ClearLog");
  auto& log = context.get_mutable_abstract_state<VectorLog>(0);
  log.times.clear();
  log.values.clear();
}

Eigen::VectorXd VectorLogger::GetTimes(const Context& context) const {
  const VectorLog& log = GetLog(context);
  return Eigen::Map<const Eigen::VectorXd>(log.times.data(), log.num_samples());
}

Eigen::MatrixXd VectorLogger::GetSamples(const Context& context) const {
  const VectorLog& log = GetLog(context);
  return Eigen::Map<const Eigen::MatrixXd>(log.values.data(), log.size, log.num_samples());
}

void VectorLogger::WriteCsv(const Context& context, const std::string& path) const {
  const VectorLog& log = GetLog(context);
  try {
    WriteFileAtomically(path, [&](std::ostream& out) {
      out << "t";
      for (const auto& name : names_) out << ',' << CsvField(name);
      out << '\n';
      for (int k = 0; k < log.num_samples(); ++k) {
        out << fmt::format("{:.17g}", log.times[k]);
        for (int i = 0; i < log.size; ++i) out << fmt::format(",{:.17g}", log.values[static_cast<size_t>(k) * log.size + i]);
        out << '\n';
      }
    });
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(fmt::format("VectorLogger '{}': {}", GetDescription(), e.what()));
  }
}

}  // namespace kappa::systems
