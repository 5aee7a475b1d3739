#include "kappa/systems/range_monitor.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa::systems {

RangeMonitor::RangeMonitor(Eigen::VectorXd lower, Eigen::VectorXd upper, bool stop_on_violation,
                           std::string signal_name, std::vector<std::string> entry_names)
    : lower_(std::move(lower)), upper_(std::move(upper)), stop_(stop_on_violation), signal_(std::move(signal_name)),
      names_(std::move(entry_names)) {
  const Eigen::Index n = lower_.size();
  if (n < 1 || upper_.size() != n) {
    throw std::invalid_argument(fmt::format("RangeMonitor on '{}': need lower and upper bounds of one size >= 1, got {} and {}",
                                            signal_, n, upper_.size()));
  }
  if (!names_.empty() && static_cast<Eigen::Index>(names_.size()) != n) {
    throw std::invalid_argument(fmt::format("RangeMonitor on '{}': {} entry names for {} entries", signal_,
                                            names_.size(), n));
  }
  for (int i = 0; i < n; ++i) {
    if (!(lower_[i] <= upper_[i])) {  // false for a NaN too
      throw std::invalid_argument(fmt::format("RangeMonitor: the range of {} is [{}, {}]; need lower <= upper, no NaN",
                                              DescribeEntry(i), lower_[i], upper_[i]));
    }
    // [inf, inf] passed as "no bound" and then reported every value as out of range by an infinite excess.
    if (lower_[i] == std::numeric_limits<double>::infinity() || upper_[i] == -std::numeric_limits<double>::infinity()) {
      throw std::invalid_argument(fmt::format(
          "RangeMonitor: the range of {} is [{}, {}], which no value is in (for no bound, give -inf as the lower "
          "and inf as the upper one)",
          DescribeEntry(i), lower_[i], upper_[i]));
    }
  }
  u_ = &DeclareVectorInputPort("u", static_cast<int>(n));
  DeclareAbstractState(EmptyRecord());
  DeclarePerStepPublishEvent([this](Context& c) { return Observe(c); });
}

std::string RangeMonitor::DescribeEntry(int i) const {
  if (i < 0 || i >= lower_.size()) {
    throw std::out_of_range(fmt::format("RangeMonitor on '{}' has {} entries; there is no entry {}", signal_,
                                        lower_.size(), i));
  }
  if (names_.empty()) return fmt::format("{}[{}]", signal_, i);
  return fmt::format("{}[{}] ('{}')", signal_, i, names_.at(i));
}

RangeRecord RangeMonitor::EmptyRecord() const {
  RangeRecord record;
  record.min = Eigen::VectorXd::Constant(lower_.size(), std::numeric_limits<double>::infinity());
  record.max = Eigen::VectorXd::Constant(lower_.size(), -std::numeric_limits<double>::infinity());
  return record;
}

const RangeRecord& RangeMonitor::GetRecord(const Context& context) const {
  RequireOwnContext(context, "RangeMonitor", "GetRecord");
  return context.get_abstract_state<RangeRecord>(0);
}

void RangeMonitor::ClearRecord(Context& context) const {
  RequireOwnContext(context, "RangeMonitor", "ClearRecord");
  context.get_mutable_abstract_state<RangeRecord>(0) = EmptyRecord();
}

EventStatus RangeMonitor::Observe(Context& context) const {
  auto& record = context.get_mutable_abstract_state<RangeRecord>(0);
  const double t = context.get_time();
  const Eigen::VectorXd& u = EvalInput(context, *u_);
  int worst = -1;  // the entry furthest out of its range now
  double worst_excess = 0;
  int first = -1;  // the lowest entry out of its range now
  for (Eigen::Index i = 0; i < u.size(); ++i) {
    record.min[i] = std::min(record.min[i], u[i]);
    record.max[i] = std::max(record.max[i], u[i]);
    // A NaN is in no range (std::max of NaNs is NaN, which read as inside): out by an infinite excess.
    const double excess = std::isnan(u[i]) ? std::numeric_limits<double>::infinity()
                                            : std::max(lower_[i] - u[i], u[i] - upper_[i]);
    if (!(excess > 0)) continue;
    if (first < 0) first = static_cast<int>(i);
    if (excess > worst_excess) {
      worst_excess = excess;
      worst = static_cast<int>(i);
    }
  }
  const bool violated = first >= 0;
  if (violated && !record.violated()) {
    record.first_entry = first;
    record.first_value = u[first];
  }
  if (violated && worst_excess > record.max_excess) {
    record.max_excess = worst_excess;
    record.max_excess_entry = worst;
    record.time_of_max_excess = t;
  }
  if (internal::Tally(record, context, violated, stop_)) {
    if (std::isnan(u[first])) {
      return EventStatus::ReachedTermination(fmt::format("{} is NaN at t = {:.6g} s", DescribeEntry(first), t));
    }
    const bool below = u[first] < lower_[first];
    // Every digit of the value and the bound: rounded, a value just past its bound read as equal to it.
    return EventStatus::ReachedTermination(fmt::format("{} = {} is {} its {} bound {} at t = {:.6g} s",
                                                       DescribeEntry(first), u[first], below ? "below" : "above",
                                                       below ? "lower" : "upper", below ? lower_[first] : upper_[first], t));
  }
  return EventStatus::Succeeded();
}

}  // namespace kappa::systems
