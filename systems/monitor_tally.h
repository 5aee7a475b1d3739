#pragma once

#include <limits>

#include "kappa/framework/context.h"

namespace kappa::systems {

/// What every step monitor (NormMonitor, RangeMonitor) keeps of its violations: when the first was, how
/// long the steps in violation lasted, how many samples it took, and whether it asked to stop.
struct MonitorTally {
  double first_violation = std::numeric_limits<double>::quiet_NaN();  ///< s; NaN if never violated
  double violation_duration = 0;  ///< s, summed over the steps that started in violation
  long samples = 0;
  double last_time = std::numeric_limits<double>::quiet_NaN();
  bool last_violated = false;     ///< the sample at last_time was in violation
  bool stop_asked = false;        ///< a stopping monitor asked to stop in this segment
  bool violated() const { return first_violation == first_violation; }
};

namespace internal {
/// Counts the sample at `context`'s time, in violation or not, into `tally`; true when a monitor that
/// stops on violation should stop now. A step that started in violation counts in full: a sample is the
/// state the run goes on from (after the events of its time), so a discrete jump into a violation counts
/// from its own time and one out of it up to its time, exactly (a step that ended in violation counted the
/// step before a jump). At a segment's start (Initialize, or the caller moved the clock or the state) no
/// time passed since the last sample (a jump from t = 1 to 100 is not 99 s of violation), and the stop is
/// armed again: it is asked once per segment, so that after Simulator::ClearStop the run goes on through
/// the rest of the violation.
inline bool Tally(MonitorTally& tally, const Context& context, bool violated, bool stop_on_violation) {
  const double t = context.get_time();
  if (context.is_segment_start()) tally.stop_asked = false;
  if (tally.last_violated && !context.is_segment_start() && tally.samples > 0 && t > tally.last_time) {
    tally.violation_duration += t - tally.last_time;
  }
  if (violated && !tally.violated()) tally.first_violation = t;
  tally.last_time = t;
  tally.last_violated = violated;
  ++tally.samples;
  if (!violated || !stop_on_violation || tally.stop_asked) return false;
  tally.stop_asked = true;
  return true;
}
}  // namespace internal

}  // namespace kappa::systems
