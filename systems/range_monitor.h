#pragma once

#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/systems/monitor_tally.h"

namespace kappa::systems {

/// What a RangeMonitor saw (and, from MonitorTally, when a range was first left and for how long).
struct RangeRecord : MonitorTally {
  Eigen::VectorXd min, max;  ///< per entry, the smallest and largest value seen (±∞ before any sample)
  int first_entry = -1;      ///< the entry out of its range at first_violation (the lowest index if several)
  double first_value = std::numeric_limits<double>::quiet_NaN();  ///< its value then
  /// The largest distance by which any entry left its range, the entry and when.
  double max_excess = 0;
  int max_excess_entry = -1;
  double time_of_max_excess = std::numeric_limits<double>::quiet_NaN();
};

/// Watches each entry of u against its own range, lower_i ≤ u_i ≤ upper_i (a lower bound of −∞ or an upper one of
/// +∞ is none; a NaN is
/// out of every range, by an infinite excess; a diagram's outputs are never NaN, a check refuses them), at
/// every integrator step: records each entry's extremes, when and where a range was first left, the largest
/// excess and the time spent out of range. Joint limits from a URDF (models::UrdfModel::joint_limits())
/// are its typical ranges: the plant does not enforce them, and this is how a run that leaves them is
/// reported. With `stop_on_violation`, the first violation stops the simulation (SimulatorStatus names the
/// entry, its value and bound), once per segment, as NormMonitor does.
/// Input "u" (n); no outputs; the record is abstract state 0.
class RangeMonitor final : public LeafSystem {
 public:
  /// `entry_names` (empty, or one per entry, e.g. the joints' names) name entries in messages.
  /// Throws std::invalid_argument for empty bounds, bounds of different sizes, a NaN bound, lower_i > upper_i,
  /// a lower bound of +∞ or an upper one of −∞ (a range nothing is in), or a number of names other than n,
  /// naming the entry.
  RangeMonitor(Eigen::VectorXd lower, Eigen::VectorXd upper, bool stop_on_violation = false,
               std::string signal_name = "u", std::vector<std::string> entry_names = {});

  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const Eigen::VectorXd& lower() const { return lower_; }
  const Eigen::VectorXd& upper() const { return upper_; }
  const RangeRecord& GetRecord(const Context& context) const;
  /// Forgets what was seen in `context` and arms the stop again (see NormMonitor::ClearRecord).
  void ClearRecord(Context& context) const;
  /// "u[1] ('elbow')", or "u[1]" without names. Throws std::out_of_range for an entry it does not have.
  std::string DescribeEntry(int i) const;

 private:
  RangeRecord EmptyRecord() const;
  EventStatus Observe(Context& context) const;
  const InputPort<Eigen::VectorXd>* u_;
  Eigen::VectorXd lower_, upper_;
  bool stop_;
  std::string signal_;
  std::vector<std::string> names_;
};

}  // namespace kappa::systems
