#pragma once

#include <string>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/systems/monitor_tally.h"

namespace kappa::systems {

/// What a NormMonitor saw (and, from MonitorTally, when it was first violated and for how long). Read its
/// fields by name: since MonitorTally became its base, a brace list NormRecord{a, b} fills the base's fields
/// first, and structured bindings do not apply.
struct NormRecord : MonitorTally {
  double max_norm = 0;            ///< largest ‖u‖ seen
  double time_of_max = 0;         ///< s
  /// ∫‖u‖² dt over the time between samples, by trapezoids (exact for a ‖u‖² linear between steps), and
  /// that time: what passes across a segment's start (the clock or the state moved) is not counted.
  double squared_norm_integral = 0;
  double observed_time = 0;       ///< s
  double last_squared_norm = 0;   ///< ‖u‖² at last_time
  /// The RMS of ‖u‖ over the observed time, sqrt(∫‖u‖² dt / time), taken at every step and so independent
  /// of any logging; a record of one sample (no time observed) gives that sample's ‖u‖, none gives NaN.
  /// ‖u‖² overflows to inf past ‖u‖ ≈ 1.3e154 and underflows to 0 below ≈ 1.5e-154 (the maximum and the
  /// violations do not: they use ‖u‖ itself).
  double rms_norm() const;
};

/// Watches ‖u‖ (Euclidean) against a bound at every integrator step: records the maximum, the RMS over
/// time, when the bound was first exceeded and for how long (a non-strict bound of +inf records and is never
/// exceeded; a strict one is, by a norm that overflows to +inf). A strict monitor requires ‖u‖ < bound, a non-strict one ‖u‖ ≤ bound.
/// With `stop_on_violation`, the first violation stops the simulation (SimulatorStatus says why), once per
/// segment: after Simulator::ClearStop the run goes on, recording, through that violation and any later
/// one, and a new segment (Initialize, or the clock or the state moved) arms the stop again, as does
/// ClearRecord.
/// Input "u" (n); no outputs; the record is abstract state 0.
class NormMonitor final : public LeafSystem {
 public:
  /// Throws std::invalid_argument for n < 1 or a bound that is not > 0 (NaN included).
  NormMonitor(int n, double bound, bool strict, bool stop_on_violation = false, std::string signal_name = "u");

  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  double bound() const { return bound_; }
  bool strict() const { return strict_; }
  const NormRecord& GetRecord(const Context& context) const;
  /// Forgets what was seen in `context` (to start a new run in the same context: Initialize() does not),
  /// and arms the stop again.
  void ClearRecord(Context& context) const;

 private:
  EventStatus Observe(Context& context) const;
  const InputPort<Eigen::VectorXd>* u_;
  double bound_;
  bool strict_;
  bool stop_;
  std::string signal_;
};

}  // namespace kappa::systems
