#pragma once

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <utility>

namespace kappa {

class Context;

/// What an event handler reports back to the simulator.
class EventStatus {
 public:
  enum class Severity { kSucceeded, kReachedTermination, kFailed };

  /// The handler did its job; the simulation goes on.
  static EventStatus Succeeded() { return EventStatus(Severity::kSucceeded, {}); }
  /// The simulation should stop normally after this event (a goal reached, a monitor's bound crossed);
  /// the reason is reported in SimulatorStatus.
  static EventStatus ReachedTermination(std::string reason) {
    return EventStatus(Severity::kReachedTermination, std::move(reason));
  }
  /// The simulation cannot go on: the simulator throws std::runtime_error with the reason and the time.
  static EventStatus Failed(std::string reason) { return EventStatus(Severity::kFailed, std::move(reason)); }

  Severity severity() const { return severity_; }
  const std::string& message() const { return message_; }
  bool succeeded() const { return severity_ == Severity::kSucceeded; }

 private:
  EventStatus(Severity severity, std::string message) : severity_(severity), message_(std::move(message)) {}
  Severity severity_;
  std::string message_;
};

/// A publish handler: reads the context and changes abstract state (logs, monitor records). Like every
/// handler, it may also reset its system's continuous state (a witness's impact map): the simulator goes on
/// from what it wrote (see Simulator). A handler that calls a mutable accessor of a system with continuous
/// state or outputs (state its derivatives or outputs may read) restarts the integrator's carried
/// derivative, so the next step of bs3 or dopri5 costs one evaluation more; a logger's or monitor's (no
/// continuous state, no outputs) does not.
using PublishHandler = std::function<EventStatus(Context&)>;
/// A discrete-update handler: replaces the system's discrete (and abstract, or continuous) state in place.
/// All handlers due at one time read the outputs computed before any of them ran.
using DiscreteUpdateHandler = std::function<EventStatus(Context&)>;

/// Periodic event times are offset + k·period for integer k ≥ 0, computed by multiplication (never by
/// accumulation), so that they stay exact over long horizons.
struct PeriodicEventDeclaration {
  enum class Kind { kPublish, kDiscreteUpdate };
  Kind kind;
  double period;
  double offset;
  PublishHandler handler;
};

/// How far after t a periodic event may be due and still run at t: event times k·period + offset carry
/// rounding of a few ulps, and events that meet at t up to that run together. 1e-12 s, or 16 spacings of
/// doubles at t where those are coarser (a window of 1e-12·|t| was 1.7 ms at t = 1.7e9 s and ran an event
/// due 0.5 ms later early). A block whose output switches at an event's time reads its held value within
/// this window before that time (see StepSource).
inline double PeriodicEventWindow(double t) {
  const double a = std::abs(t);
  const double spacing = std::nextafter(a, INFINITY) - a;  // inf at DBL_MAX: the spacing below it then
  return std::max(1e-12, 16 * (spacing < INFINITY ? spacing : a - std::nextafter(a, 0.0)));
}

/// Which sign changes of a witness function trigger it.
enum class WitnessDirection { kCrossesZero, kPositiveThenNonPositive, kNegativeThenNonNegative };

/// A scalar function of a context whose zero crossings the simulator localizes: the step in which it
/// changes sign is shortened to end within the witness tolerance after the crossing, and the optional
/// handler then runs. The sign is compared at the ends of each step: a step that spans two crossings (out
/// and back, or a bounce's whole flight) shows none, so bound an error-controlled integrator's max_step
/// below the shortest excursion. A handler leaves the state a little past the surface (the step ends up to
/// the tolerance after the crossing): a bounce that reverses v with kCrossesZero sees y cross back at the next
/// step and bounces again; give the direction of approach (kPositiveThenNonPositive) or move y onto the
/// surface.
struct WitnessDeclaration {
  std::string name;
  WitnessDirection direction;
  std::function<double(const Context&)> function;
  PublishHandler handler;  ///< may be empty: the step boundary alone is what is wanted
};

/// The kind of a fast rate of a block's dynamics (see LeafSystem::DeclareFastestRate): a decay σ (1/s;
/// eigenvalues −σ of the linearized dynamics, such as a strong damping or a regularized friction's slope),
/// or an oscillation ω (rad/s; eigenvalues ±iω, such as a stiff contact).
enum class RateKind { kDecay, kOscillation };

/// A block's fastest rate of one kind, a function of its context, that a fixed step must follow.
struct FastestRateDeclaration {
  std::string name;  ///< what sets it, for messages ("joint-stop contact")
  RateKind kind;
  std::function<double(const Context&)> rate;
};

}  // namespace kappa
