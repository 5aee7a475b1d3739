#include "kappa/systems/norm_monitor.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/systems/safe_norm.h"

namespace kappa::systems {

NormMonitor::NormMonitor(int n, double bound, bool strict, bool stop_on_violation, std::string signal_name)
    : bound_(bound), strict_(strict), stop_(stop_on_violation), signal_(std::move(signal_name)) {
  if (n < 1) throw std::invalid_argument(fmt::format("NormMonitor: the size must be >= 1, got {}", n));
  if (!(bound > 0)) {
    throw std::invalid_argument(fmt::format("NormMonitor: the bound on ||{}|| must be > 0, got {}", signal_, bound));
  }
  u_ = &DeclareVectorInputPort("u", n);
  DeclareAbstractState(NormRecord{});
  DeclarePerStepPublishEvent([this](Context& c) { return Observe(c); });
}

double NormRecord::rms_norm() const {
  if (samples == 0) return std::numeric_limits<double>::quiet_NaN();
  return observed_time > 0 ? std::sqrt(squared_norm_integral / observed_time) : std::sqrt(last_squared_norm);
}

const NormRecord& NormMonitor::GetRecord(const Context& context) const {
  RequireOwnContext(context, "NormMonitor", "GetRecord");
  return context.get_abstract_state<NormRecord>(0);
}

void NormMonitor::ClearRecord(Context& context) const {
  RequireOwnContext(context, "NormMonitor", "ClearRecord");
  context.get_mutable_abstract_state<NormRecord>(0) = NormRecord{};
}

EventStatus NormMonitor::Observe(Context& context) const {
  auto& record = context.get_mutable_abstract_state<NormRecord>(0);
  const double t = context.get_time();
  const Eigen::VectorXd& u = EvalInput(context, *u_);
  double squared_norm = u.squaredNorm();
  double norm = std::sqrt(squared_norm);  // as Eigen's norm(): the same bits
  if (!internal::NormIsSafe(norm)) {
    // Squared, entries past ~1e154 overflowed (a norm of 1.4e200 violated a bound of 1e250) and below
    // ~1e-154 underflowed (1.4e-170 passed a bound of 1e-200). ‖u‖² itself, for the RMS, overflows past
    // ~1.3e154 all the same.
    norm = u.stableNorm();
    squared_norm = norm * norm;
  }
  if (record.samples > 0 && !context.is_segment_start() && t > record.last_time) {
    record.squared_norm_integral += 0.5 * (record.last_squared_norm + squared_norm) * (t - record.last_time);
    record.observed_time += t - record.last_time;
  }
  record.last_squared_norm = squared_norm;
  const bool violated = strict_ ? !(norm < bound_) : !(norm <= bound_);
  if (record.samples == 0 || norm > record.max_norm) {
    record.max_norm = norm;
    record.time_of_max = t;
  }
  if (internal::Tally(record, context, violated, stop_)) {
    return EventStatus::ReachedTermination(fmt::format("||{}|| = {} {} the bound {} at t = {:.6g} s", signal_,
                                                       norm, strict_ ? ">=" : ">", bound_, t));
  }
  return EventStatus::Succeeded();
}

}  // namespace kappa::systems
