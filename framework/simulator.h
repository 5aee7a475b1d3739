#pragma once

#include <cstddef>
#include <exception>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/context.h"
#include "kappa/framework/eigen_settings.h"
#include "kappa/framework/event.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/leaf_system.h"
#include "kappa/framework/system.h"

namespace kappa {

/// Counters of a simulation, accumulated from Initialize().
struct SimulatorStatistics {
  long steps = 0;                   ///< accepted integrator steps (including steps shortened by witnesses)
  long rejected_steps = 0;          ///< steps rejected by error control
  long derivative_evaluations = 0;  ///< evaluations of the diagram's ẋ
  long discrete_updates = 0;        ///< discrete-update events handled (a handler that threw and ran again counts once)
  long publishes = 0;               ///< publish events handled (per-step, periodic and segment-start; as above)
  long witness_triggers = 0;        ///< witness crossings located
};

/// Why AdvanceTo returned.
struct SimulatorStatus {
  enum class Reason { kReachedBoundaryTime, kReachedTermination };
  Reason reason = Reason::kReachedBoundaryTime;
  double time = 0;        ///< s, the time the simulation stopped at
  /// The system that asked to stop: its path below the diagram (System::GetDescription), or
  /// Simulator::kMonitorName for the monitor of set_monitor; empty at the boundary time.
  std::string system;
  std::string message;    ///< its reason
  bool reached_termination() const { return reason == Reason::kReachedTermination; }
};

/// Advances a system's context through time: integrates its continuous state with a RungeKuttaIntegrator, handles
/// periodic events at exact times offset + k·period, per-step publish events after every step, and
/// localizes witness-function crossings. At the end of a step, the witness handlers of a crossing run
/// first, then the periodic events due then (the discrete updates, all from the outputs before any of them
/// ran, then the periodic publishes), then the per-step publishes, then the monitor of set_monitor. So
/// every publish and monitor sees the state the run goes on from, as at Initialize and at a segment's start:
/// a jump of a discrete state (a ZeroOrderHold's sample, a StepSource's switch) is seen at its own time, and
/// a step monitor catches a bound it breaks then, not at the next step's end (which with dopri5 may be a
/// long step later). After Initialize(), AdvanceTo performs no heap allocation (a logger's amortized
/// storage growth aside).
///
/// Any handler (per-step, periodic, witness, initialization) may also write its leaf's continuous state
/// (an impact, a reset map): the run goes on from what it wrote, at the same time, with the integrator's
/// carried derivative dropped; later handlers of the same time and the witnesses see the new state, and
/// the outputs computed from it (each handler but a discrete update, and the monitor, sees the outputs as
/// the handlers before it left them; the discrete updates of one time all see those from before any of
/// them). Inside a handler, inputs read as they were brought up to date for it (InputPort::Eval too), not
/// recomputed from what the handler itself wrote.
///
/// A witness sees the signs at the ends of steps, after the events there: a sign change that an event
/// makes (a ZeroOrderHold's sample, a StepSource's switch, a reset map) triggers no crossing, and a witness
/// that changes sign twice within one step (in and out of a saturation's corner between two of its ends)
/// is the same sign at both and triggers none either. Limit the step (IntegratorConfig::max_step, or a
/// shorter fixed step) below the shortest time a witness may spend on one side.
///
/// After a throw, the next AdvanceTo goes on from where the events of that time stopped: each handler that
/// returned (even with a failed status) does not run again, and the one that threw does, from the start: a
/// handler that wrote its state and then threw writes it again (make such a write idempotent, or undo it
/// before throwing). Those of the other witnesses crossed at the same time run after it, in their order. A
/// throw while a crossing is being located (a trial stage's failure, a witness function's) leaves the
/// context at the step's end; a resumed call locates the crossing again from the step's start (a lasting
/// fault, such as a NaN there, then throws again).
///
/// Errors are std::runtime_error naming the system and the time: a NaN or Inf in an output, a derivative,
/// the continuous state (checked after every step) or a discrete state, a handler that failed, an
/// integrator that cannot meet its tolerance. A block's own exception of a standard type (std::runtime_error,
/// std::out_of_range, …) is rethrown as the same type with "system 'X' failed computing output 'y' at t =
/// …: " (or "its derivatives", "in an event handler", "computing witness function 'w'") before its
/// message; an exception of any other type passes as it is. The context keeps everything up to the
/// failure (e.g. what loggers recorded); a failure inside a step leaves it at the last accepted step.
class Simulator {
 public:
  /// Simulates `system` from `context` (default: a default context). The system must outlive the simulator
  /// (`Simulator sim(*MakeDiagram())` compiles and leaves it a destroyed diagram: hand such a one over).
  explicit Simulator(const System& system, std::unique_ptr<Context> context = nullptr);
  /// The same, owning the system: `Simulator sim(builder.Build())` keeps the diagram as long as it lives
  /// (get_system() reaches it). Throws std::invalid_argument for a null system.
  explicit Simulator(std::unique_ptr<const System> system, std::unique_ptr<Context> context = nullptr);
  /// Not copyable or movable: the integrator calls back into this object (hold it by unique_ptr to pass
  /// it around). A moved simulator used to leave its integrator calling the old address.
  Simulator(const Simulator&) = delete;
  Simulator& operator=(const Simulator&) = delete;
  Simulator(Simulator&&) = delete;
  Simulator& operator=(Simulator&&) = delete;

  /// Replaces the integrator (default: rk4 with a 1 ms step). Mid-run (after Initialize), the new one takes
  /// over from the current time and state; events and statistics carry on.
  void set_integrator(std::unique_ptr<RungeKuttaIntegrator> integrator);
  RungeKuttaIntegrator& get_mutable_integrator() { return *integrator_; }
  const RungeKuttaIntegrator& get_integrator() const { return *integrator_; }
  /// Witness crossings are located to within this many seconds (default 1e-10): the step ends at the
  /// crossing or after it, by at most this much (or the spacing of doubles at that time, where larger:
  /// 1.5e-8 s at t ~ 1e8 s), and on a smooth witness usually by about a thousandth of it (secant trials,
  /// with bisection as a fallback: never more than twice bisection's trials). Throws
  /// std::invalid_argument for a value that is not positive.
  void set_witness_time_tolerance(double tolerance);

  /// Turns witness localization off (steps then ignore witness functions) or back on (the default).
  /// Off, a diagram takes exactly the integrator's steps: what benchmarks against hand-written loops need.
  /// Mid-run (after Initialize), takes effect from the current time on; turned off (or on) between a witness
  /// handler's throw and the call that resumes, the handlers of that crossing left to run do not.
  void set_witness_localization(bool enabled);
  /// Runs the check Initialize runs on every leaf (LeafSystem::CheckOutputsReadOnlyTheirDependencies) after
  /// every step as well, before the monitor: an output that reads an input it did not declare only in some
  /// states (past some time, above some value), which the check at the initial state cannot see, is then
  /// refused at the first step that reaches them, with std::logic_error "at t = …: " and the check's
  /// message. For debugging a block: it evaluates every checked output a few times more per step, and
  /// allocates (AdvanceTo does not otherwise). Results are unchanged (the trials restore what they change).
  /// Off by default.
  void set_dependency_check_every_step(bool enabled) { dependency_check_every_step_ = enabled; }

  /// Turns off (or back on: the default) the refusal of a fixed step too long for a block's declared fastest
  /// rates (LeafSystem::DeclareFastestRate), which Initialize and a mid-run set_integrator run: for a study
  /// of the instability itself. Takes effect at the next of those.
  void set_fixed_step_check(bool enabled) { fixed_step_check_ = enabled; }

  /// The check Initialize runs (set_fixed_step_check), for `system` at its root context `context` with the
  /// fixed-step `integrator` (nothing for an error-controlled one): throws std::invalid_argument naming a leaf
  /// whose declared fastest rate (LeafSystem::DeclareFastestRate) exceeds 90% of the method's stability bound
  /// on its axis over the step, with the rate and a step that passes (as printed), and std::logic_error for a
  /// rate that is NaN or negative. For a builder of diagrams that would refuse a configuration before its
  /// simulation starts.
  static void CheckFixedStep(const System& system, const Context& context, const RungeKuttaIntegrator& integrator);

  /// Called with the root context after every step, once its events have run (progress reports, checks of
  /// the whole diagram); not at Initialize or at a segment's start (see AdvanceTo). A ReachedTermination status stops the run with system kMonitorName; a Failed one
  /// throws std::runtime_error with its message. An empty function removes the monitor.
  void set_monitor(std::function<EventStatus(const Context&)> monitor) { monitor_ = std::move(monitor); }
  /// SimulatorStatus::system of a stop the monitor asked for, set apart from blocks' paths by its brackets
  /// (a block named "monitor" is not the monitor; one would have to be named exactly so).
  static constexpr const char* kMonitorName = "<simulator monitor>";

  const Context& get_context() const { return *context_; }
  Context& get_mutable_context() { return *context_; }
  const System& get_system() const { return system_; }

  /// Checks the context (inputs have values, parameters are valid), runs the segment-start events,
  /// initialization events, the periodic events due at the initial time and the per-step publish events
  /// once, all with Context::is_segment_start() true. Throws on any failure, and the simulator is then not
  /// initialized: the next AdvanceTo calls Initialize again (and refuses the same state again).
  void Initialize();
  /// Advances to `t_final` (s), or until an event asks to stop. Initializes first if needed. A stop holds:
  /// later calls return the same status without advancing, until ClearStop() lets the run go on or
  /// Initialize() starts a new one. The
  /// caller may change the context's state and time between calls. A change of time or of the continuous
  /// state starts a new segment: its segment-start events run first, and the per-step publish events run
  /// once at its start, with
  /// Context::is_segment_start() true (a VectorLogger records the new start, a NormMonitor counts no time
  /// across the gap), and after a change of time the periodic events start over from the new time, as at
  /// Initialize (those due then run first; initialization events do not run again). The monitor of
  /// set_monitor runs after steps only, not at a segment's start. What a block reads from outside the
  /// context (a member or a captured variable the caller changed between calls) is seen neither by outputs
  /// computed before nor by the derivative dopri5 and bs3 carry from the last step: call the context's
  /// Invalidate() after changing it.
  SimulatorStatus AdvanceTo(double t_final);
  /// Lets AdvanceTo go on after an event or the monitor asked to stop (a pause to inspect the context, or
  /// to replace the monitor): from the time and state the stop left, where every event of that time has already
  /// run, so none runs twice and a logger records no sample again. Initialize() instead starts a new run
  /// from the context as it is, running its initialization, periodic and per-step events at the current
  /// time again (a logger records that time a second time). Does nothing when no stop is pending.
  void ClearStop();

  /// Counters since Initialize(), up to date even after AdvanceTo threw.
  SimulatorStatistics get_statistics() const;

 private:
  /// Runs the events of a step's end from the phase step_end_ says, to the end (see StepEnd).
  void RunStepEndEvents(double t);
  /// Every leaf's LeafSystem::CheckOutputsReadOnlyTheirDependencies, with the outputs brought up to date
  /// first (left out of date after); Initialize runs it.
  void CheckLeafDependencies();
  /// The same after a step at time t (set_dependency_check_every_step), its message prefixed "at t = …: ".
  void CheckDependenciesAt(double t);
  /// LocateWitnessCrossing(locate_from_), then no crossing pending; returns the crossing's time, where the
  /// context and t_reached_ now stand.
  double LocatePendingCrossing();
  /// The handlers of the witnesses crossed (witness_crossed_) from witness *next on, advancing *next.
  void RunWitnessHandlers(std::size_t* next);
  struct PeriodicEvent {
    int leaf;
    const PeriodicEventDeclaration* declaration;
    long long next_k;
    double next_time() const { return declaration->offset + static_cast<double>(next_k) * declaration->period; }
  };
  struct PerStepEvent {
    int leaf;
    const PublishHandler* handler;
  };
  struct Witness {
    int leaf;
    const WitnessDeclaration* declaration;
  };

  /// Rethrows the exception being handled, which an evaluation of the outputs (or, with `derivatives`, of
  /// the derivatives) at the context as it is threw; a block's own (internal::IsNameable) named with the
  /// block, what it computed and the time when System::LocateFailure finds it again.
  [[noreturn]] void RethrowNamingTheFailingBlock(bool derivatives);
  /// system_.EvalAllOutputs of the root context, a block's own exception named.
  void EvalAllOutputs();
  /// The segment-start handlers from `*next` on (all if null), as RunPerStepEvents.
  bool RunSegmentStartEvents(std::size_t* next = nullptr);
  /// `handlers` from `*next` on (all if null), advancing `*next` past each that returned; true if one asked
  /// to stop. The outputs are brought up to date before each handler.
  bool RunPublishHandlers(const std::vector<PerStepEvent>& handlers, std::size_t* next);
  void Derivatives(double t, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot);
  /// Runs an event handler of leaf `leaf` on its mutable context, then invalidates that context and adopts
  /// the continuous state it wrote (checked finite when the handler returned).
  EventStatus RunHandler(const std::function<EventStatus(Context&)>& handler, int leaf);
  /// Makes leaf `leaf`'s continuous state in the context, where a handler may have written it, the state
  /// the run goes on from; true (and the integrator reset) if it differed.
  bool AdoptContinuousState(int leaf) noexcept;
  void EvaluateWitnesses(std::vector<double>* values);
  bool Triggered(int i, double before, double after) const;
  void LocateWitnessCrossing(double t0);
  /// `leaf` -1: the monitor's status.
  bool HandleStatus(const EventStatus& status, int leaf);
  /// From handler `*next` on (all of them if null), advancing `*next` past each handler that returned.
  bool RunPerStepEvents(std::size_t* next = nullptr);
  bool RunPeriodicEventsDueAt(double t);
  double NextPeriodicEventTime() const;
  /// Throws std::runtime_error naming the leaf and the group if a discrete-state group of `leaf` is not of
  /// its declared size (an update handler resized it) or holds a NaN or Inf.
  void CheckDiscreteState(int leaf) const;
  void StartIntegrator();
  /// For a fixed-step `integrator`: throws std::invalid_argument naming the leaf, its rate and the longest
  /// step that passes if a leaf's declared fastest rate, at the context as it is, exceeds 90% of the
  /// method's stability bound on its axis over the step (see LeafSystem::DeclareFastestRate).
  void CheckFixedStep(const RungeKuttaIntegrator& integrator) const;
  void CollectWitnesses();
  /// Sets each periodic event's next time to the first offset + k·period >= t0 (within rounding).
  void SchedulePeriodicEvents(double t0);
  SimulatorStatus FinishAdvance(double t);
  /// Throws std::runtime_error naming the leaf, the state entry and the time if the context's continuous
  /// state holds a NaN or Inf (set so by the caller, or reached by a step that overflowed).
  void CheckContinuousState() const;

  std::unique_ptr<const System> owned_system_;  ///< the system, when the simulator was handed it
  const System& system_;
  std::unique_ptr<Context> context_;
  std::unique_ptr<RungeKuttaIntegrator> integrator_;
  double witness_tolerance_ = 1e-10;
  bool locate_witnesses_ = true;
  bool dependency_check_every_step_ = false;
  bool fixed_step_check_ = true;
  bool initialized_ = false;
  std::vector<const LeafSystem*> leaves_;
  std::vector<PeriodicEvent> periodic_;
  std::vector<PerStepEvent> per_step_;
  std::vector<PerStepEvent> segment_start_;
  std::vector<Witness> witnesses_;
  std::vector<double> w_before_, w_after_, w_mid_, w_lo_;
  std::vector<char> witness_crossed_;  ///< per witness: crossed at the step's end being handled
  bool locate_pending_ = false;        ///< a crossing in the step from locate_from_ is still to be located
  double locate_from_ = 0;             ///< that step's start (its state is x0_, its witnesses w_before_)
  Eigen::VectorXd x_, x0_, x_mid_, x_hi_;
  SimulatorStatistics stats_;
  // Integrator counters: at the current integrator's start, and accumulated from earlier ones of this run.
  long evaluations_at_start_ = 0, rejections_at_start_ = 0;
  long evaluations_done_ = 0, rejections_done_ = 0;
  double t_reached_ = 0;  ///< the time Initialize or the last AdvanceTo left the context at
  /// The context's version when Initialize or AdvanceTo last returned (not threw): unchanged at the next
  /// call, the integrator's carried derivative still holds.
  unsigned long version_at_return_ = ~0ul;
  SimulatorStatus pending_stop_;
  bool segment_pending_ = false;          ///< a segment's start whose per-step events have not all run
  std::size_t segment_next_handler_ = 0;  ///< the next of them to run
  std::size_t segment_start_next_ = 0;    ///< the next segment-start handler to run
  /// The events of a step's end, in their order: the handlers of the witnesses crossed there, the periodic
  /// events due then, the per-step ones, the monitor of set_monitor.
  enum class StepEnd { kDone, kWitness, kPeriodic, kPerStep, kMonitor };
  StepEnd step_end_ = StepEnd::kDone;  ///< the phase left to run (kDone: none)
  std::size_t step_next_handler_ = 0;  ///< the next witness (kWitness) or per-step handler to run
  bool step_end_at_event_ = false;     ///< the step ended on a periodic event time
  bool stop_requested_ = false;
  std::function<EventStatus(const Context&)> monitor_;
};

}  // namespace kappa
