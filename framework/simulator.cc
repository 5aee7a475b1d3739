#include "kappa/framework/simulator.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>
#include <optional>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/framework/diagram.h"

namespace kappa {
namespace {

/// Marks the events run while it lives as those of a segment's start (Context::is_segment_start), also
/// when one of them throws.
class SegmentStart {
 public:
  explicit SegmentStart(Context& root) : root_(root) { internal::ContextAccess::set_segment_start(root_, true); }
  ~SegmentStart() { internal::ContextAccess::set_segment_start(root_, false); }
  SegmentStart(const SegmentStart&) = delete;
  SegmentStart& operator=(const SegmentStart&) = delete;

 private:
  Context& root_;
};

const System& Require(const std::unique_ptr<const System>& system) {
  if (!system) throw std::invalid_argument("Simulator: the system is null");
  return *system;
}

}  // namespace

Simulator::Simulator(std::unique_ptr<const System> system, std::unique_ptr<Context> context)
    : Simulator(Require(system), std::move(context)) {
  owned_system_ = std::move(system);
}

Simulator::Simulator(const System& system, std::unique_ptr<Context> context)
    : system_(system), context_(context ? std::move(context) : system.CreateDefaultContext()) {
  if (&context_->get_system() != &system_) {
    throw std::invalid_argument(fmt::format("Simulator of system '{}' was given a context of {}",
                                            system_.GetDescription(), internal::ContextOwner(system_, *context_)));
  }
  if (!context_->is_root()) {
    throw std::invalid_argument(fmt::format("Simulator of system '{}' needs a root context", system_.GetDescription()));
  }
  integrator_ = MakeIntegrator("rk4");
}

void Simulator::set_integrator(std::unique_ptr<RungeKuttaIntegrator> integrator) {
  if (!integrator) throw std::invalid_argument("Simulator::set_integrator: the integrator is null");
  if (initialized_) {
    CheckFixedStep(*integrator);  // before anything changes: a refused integrator leaves the run as it was
    // Mid-run: the events and statistics of the run so far stay; the new integrator takes over from here.
    evaluations_done_ += integrator_->num_derivative_evaluations() - evaluations_at_start_;
    rejections_done_ += integrator_->num_rejected_steps() - rejections_at_start_;
    integrator_ = std::move(integrator);
    StartIntegrator();
    return;
  }
  integrator_ = std::move(integrator);
}

void Simulator::set_witness_localization(bool enabled) {
  if (enabled == locate_witnesses_) return;  // (recollecting cleared a pending crossing's record)
  locate_witnesses_ = enabled;
  if (!initialized_) return;
  // Handlers of a crossing left pending by a throw (or one still to locate) belong to the witnesses being
  // replaced: they do not run.
  if (step_end_ == StepEnd::kWitness) step_end_ = StepEnd::kPeriodic;
  locate_pending_ = false;
  CollectWitnesses();
  EvaluateWitnesses(&w_before_);
}

void Simulator::StartIntegrator() {
  // The stages are written straight into the context's state, which Derivatives then need not copy.
  integrator_->Initialize(
      system_.num_continuous_states(),
      [this](double t, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot) { Derivatives(t, x, xdot); },
      context_->get_mutable_continuous_state().data());
  evaluations_at_start_ = integrator_->num_derivative_evaluations();
  rejections_at_start_ = integrator_->num_rejected_steps();
}

namespace {
// The leaves of `system` in the order of its root context's leaf contexts: itself, if it is a leaf.
std::vector<const LeafSystem*> LeavesOf(const System& system) {
  if (!system.is_diagram()) return {&static_cast<const LeafSystem&>(system)};
  std::vector<const LeafSystem*> leaves;
  for (const auto& leaf : static_cast<const Diagram&>(system).leaves()) leaves.push_back(leaf.system);
  return leaves;
}
}  // namespace

void Simulator::CheckFixedStep(const RungeKuttaIntegrator& integrator) const {
  if (fixed_step_check_) CheckFixedStep(system_, *context_, integrator);
}

void Simulator::CheckFixedStep(const System& system, const Context& context, const RungeKuttaIntegrator& integrator) {
  if (integrator.is_error_controlled()) return;
  const std::vector<const LeafSystem*> leaves = LeavesOf(system);
  const double h = integrator.config().fixed_step;
  const auto& leaf_contexts = context.leaf_contexts();
  for (size_t l = 0; l < leaves.size(); ++l) {
    for (const FastestRateDeclaration& declaration : leaves[l]->fastest_rates()) {
      const bool decay = declaration.kind == RateKind::kDecay;
      const char* kind = decay ? "a decay rate" : "an oscillation";
      const char* unit = decay ? "1/s" : "rad/s";
      const std::string who = fmt::format("Simulator: system '{}'", leaves[l]->GetDescription());
      double rate;
      try {
        rate = declaration.rate(*leaf_contexts[l]);
      } catch (...) {
        internal::RethrowNamingSystem(
            fmt::format("{} failed computing its fastest rate '{}' at t = {}", who, declaration.name, context.get_time()));
      }
      if (!(rate >= 0)) {
        throw std::logic_error(fmt::format("{}: its fastest rate '{}' ({}) is {} at t = {}; it must be >= 0", who,
                                           declaration.name, decay ? "a decay" : "an oscillation", rate,
                                           context.get_time()));
      }
      const double bound = decay ? integrator.real_stability_bound() : integrator.imaginary_stability_bound();
      const double allowed = 0.9 * bound / h;
      if (rate <= allowed) continue;
      const std::string off = "or turn this check off (Simulator::set_fixed_step_check)";
      if (std::isinf(rate)) {
        throw std::invalid_argument(fmt::format(
            "{} declares {} '{}' beyond the double range, which no explicit integrator follows at any step: the "
            "block's dynamics cannot be simulated as they stand (make its rate finite), {}",
            who, kind, declaration.name, off));
      }
      const std::string ways = "an error-controlled integrator (dopri5), " + off;
      if (bound == 0) {
        throw std::invalid_argument(fmt::format(
            "{} declares {} '{}' of {:.4g} {}, and '{}' follows none at any fixed step (its stability region leaves "
            "out the {} axis next to 0); take another method (rk4), {}",
            who, kind, declaration.name, rate, unit, integrator.name(), decay ? "negative real" : "imaginary", ways));
      }
      // Digits enough that the rate and what is allowed do not print alike.
      int digits = 4;
      while (digits < 17 && fmt::format("{:.{}g}", rate, digits) == fmt::format("{:.{}g}", allowed, digits)) ++digits;
      const std::string step = ThreeDigitsPassing(0.9 * bound / rate, false, [&](double step) {
        return rate <= 0.9 * bound / step;
      });
      throw std::invalid_argument(fmt::format(
          "{} declares {} '{}' of {:.{}g} {}, and '{}' at its fixed step of {} s follows at most {:.{}g} {} (90% of "
          "its stability bound {:.4g} / h); take a fixed step of at most {} s, {}",
          who, kind, declaration.name, rate, digits, unit, integrator.name(), h, allowed, digits, unit, bound, step,
          ways));
    }
  }
}

void Simulator::CollectWitnesses() {
  witnesses_.clear();
  if (locate_witnesses_) {
    for (size_t l = 0; l < leaves_.size(); ++l) {
      for (const auto& w : leaves_[l]->witness_functions()) witnesses_.push_back({static_cast<int>(l), &w});
    }
  }
  w_before_.assign(witnesses_.size(), 0.0);
  w_after_.assign(witnesses_.size(), 0.0);
  w_mid_.assign(witnesses_.size(), 0.0);
  w_lo_.assign(witnesses_.size(), 0.0);
  witness_crossed_.assign(witnesses_.size(), 0);
}

void Simulator::SchedulePeriodicEvents(double t0) {
  // The first k with offset + k·period >= t0 − PeriodicEventWindow(t0): a time that rounding put just before
  // t0 is due at t0, as one just after it is. (A margin of 1e-9 periods was 86 µs for a daily event, and ran
  // the event of 86400 s at a clock moved to 86400.00004.) The division rounds too: k is settled on the
  // event times themselves, a few turns at most.
  const double earliest = t0 - PeriodicEventWindow(t0);
  for (auto& e : periodic_) {
    const double offset = e.declaration->offset, period = e.declaration->period;
    double k = std::max(0.0, std::ceil((earliest - offset) / period));
    for (int turn = 0; turn < 4 && k > 0 && offset + (k - 1) * period >= earliest; ++turn) --k;
    for (int turn = 0; turn < 4 && offset + k * period < earliest; ++turn) ++k;
    e.next_k = static_cast<long long>(std::min(k, 9e18));  // beyond, times cannot move anyway (refused when due)
  }
}

void Simulator::set_witness_time_tolerance(double tolerance) {
  if (!(tolerance > 0) || !std::isfinite(tolerance)) {
    throw std::invalid_argument(fmt::format("Simulator: the witness time tolerance must be > 0, got {}", tolerance));
  }
  witness_tolerance_ = tolerance;
}

void Simulator::Derivatives(double t, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* xdot) {
  context_->SetTimeAndContinuousState(t, x);
  system_.DispatchTimeDerivatives(*context_, *xdot);
}

EventStatus Simulator::RunHandler(const std::function<EventStatus(Context&)>& handler, int leaf) {
  // The handler had the leaf's mutable context: whatever it wrote (through references it may have taken
  // before evaluating an output, too) makes that leaf's outputs out of date, and a continuous state it
  // wrote is where the run goes on from, even if it threw.
  Context& context = *context_->leaf_contexts()[leaf];
  bool adopted = false;
  struct AfterHandler {
    Simulator& simulator;
    Context& context;
    int leaf;
    unsigned long version_before;
    bool outputs_were_current;
    bool& adopted;
    ~AfterHandler() {
      // A mutable accessor was called (each one invalidates): the handler may have changed discrete or
      // abstract state that the leaf's derivatives or outputs read, so the derivative the integrator
      // carries from the end of the step (bs3's, dopri5's first stage) may be stale. A leaf with neither
      // continuous state nor outputs (a logger, a monitor) reaches no derivative and costs nothing.
      const LeafSystem& system = *simulator.leaves_[leaf];
      if (context.version() != version_before &&
          (system.num_continuous_states() > 0 || system.num_output_ports() > 0)) {
        simulator.integrator_->Reset();
      }
      context.Invalidate();
      // A leaf without outputs (a logger, a monitor) changes no output whatever it wrote: the outputs stay
      // current, and the next handler (each phase brings them up to date before every handler) and the
      // witnesses are not computed again for nothing.
      if (system.num_output_ports() == 0 && outputs_were_current) context.set_outputs_current(true);
      adopted = simulator.AdoptContinuousState(leaf);
    }
  };
  std::optional<EventStatus> status;
  try {
    const AfterHandler after{*this, context, leaf, context.version(), context.outputs_current(), adopted};
    // The phase brought the outputs up to date for this handler (the discrete updates of one time, all to
    // those from before any of them ran): an InputPort::Eval in it reads them as they stand, rather than
    // computing them again from what this handler, or an update before it, wrote.
    const internal::ContextAccess::Evaluating evaluating(context);
    status.emplace(handler(context));
  } catch (...) {
    internal::RethrowNamingSystem(fmt::format("system '{}' failed in an event handler at t = {}",
                                              leaves_[leaf]->GetDescription(), context.get_time()));
  }
  // A written NaN names its entry here (after a throw, at the next AdvanceTo's check of the state).
  if (adopted) CheckContinuousState();
  return std::move(*status);
}

bool Simulator::AdoptContinuousState(int leaf) noexcept {
  const auto written = context_->leaf_contexts()[leaf]->get_continuous_state();
  if (written.size() == 0) return false;
  auto held = x_.segment(written.data() - context_->get_continuous_state().data(), written.size());
  if (held == written) return false;
  // An impact, a reset map: the integrator's carried derivative belongs to the old state.
  held = written;
  integrator_->Reset();
  return true;
}

bool Simulator::HandleStatus(const EventStatus& status, int leaf) {
  // Any handler is given the leaf's mutable context: whatever it did to the discrete state is checked
  // (after a failure, the failure is the message).
  if (leaf >= 0 && status.severity() != EventStatus::Severity::kFailed) CheckDiscreteState(leaf);
  switch (status.severity()) {
    case EventStatus::Severity::kSucceeded:
      return false;
    case EventStatus::Severity::kReachedTermination:
      if (!stop_requested_) {
        stop_requested_ = true;
        pending_stop_.reason = SimulatorStatus::Reason::kReachedTermination;
        pending_stop_.time = context_->get_time();
        pending_stop_.system = leaf < 0 ? kMonitorName : leaves_[leaf]->GetDescription();
        pending_stop_.message = status.message();
      }
      return true;
    case EventStatus::Severity::kFailed:
      break;
  }
  if (leaf < 0) {
    throw std::runtime_error(fmt::format("the simulator's monitor failed at t = {}: {}", context_->get_time(), status.message()));
  }
  throw std::runtime_error(fmt::format("system '{}' failed at t = {}: {}", leaves_[leaf]->GetDescription(),
                                       context_->get_time(), status.message()));
}

void Simulator::CheckDiscreteState(int leaf) const {
  const Context& c = *context_->leaf_contexts()[leaf];
  const LeafSystem& system = *leaves_[leaf];
  for (int g = 0; g < c.num_discrete_state_groups(); ++g) {
    const Eigen::VectorXd& xd = c.get_discrete_state(g);
    if (xd.size() != system.GetDiscreteStateSize(g)) {
      throw std::runtime_error(fmt::format("system '{}': discrete state group {} has {} entries at t = {}, but was "
                                           "declared with {}",
                                           system.GetDescription(), g, xd.size(), c.get_time(),
                                           system.GetDiscreteStateSize(g)));
    }
    for (Eigen::Index k = 0; k < xd.size(); ++k) {
      if (!std::isfinite(xd[k])) {
        throw std::runtime_error(fmt::format("system '{}': discrete state group {} entry {} is {} at t = {}",
                                             system.GetDescription(), g, k, xd[k], c.get_time()));
      }
    }
  }
}

void Simulator::CheckContinuousState() const {
  const auto x = context_->get_continuous_state();
  if (LeafSystem::AllFinite(x.data(), x.size())) return;
  const auto& leaf_contexts = context_->leaf_contexts();
  for (size_t l = 0; l < leaves_.size(); ++l) {
    const auto xl = leaf_contexts[l]->get_continuous_state();
    for (Eigen::Index k = 0; k < xl.size(); ++k) {
      if (!std::isfinite(xl[k])) {
        throw std::runtime_error(fmt::format("system '{}': continuous state {} is {} at t = {}",
                                             leaves_[l]->GetDescription(),
                                             leaves_[l]->GetContinuousStateName(static_cast<int>(k)), xl[k],
                                             context_->get_time()));
      }
    }
  }
  throw std::logic_error("Simulator: the continuous state was reported non-finite but every leaf's part is finite");
}

void Simulator::EvalAllOutputs() {
  try {
    system_.EvalAllOutputs(*context_);
  } catch (...) {
    RethrowNamingTheFailingBlock(/*derivatives=*/false);
  }
}

void Simulator::RethrowNamingTheFailingBlock(bool derivatives) {
  const std::exception_ptr failure = std::current_exception();
  std::string where;
  try {
    throw;
  } catch (const std::exception& e) {
    if (internal::IsNameable(e)) {
      try {
        where = system_.LocateFailure(*context_, e, derivatives);
      } catch (...) {
        where.clear();  // a block that threw something else this time: the first exception stands
      }
    }
  } catch (...) {
  }
  if (where.empty()) std::rethrow_exception(failure);
  try {
    std::rethrow_exception(failure);
  } catch (...) {
    internal::RethrowNamingSystem(fmt::format("{} at t = {}", where, context_->get_time()));
  }
}

void Simulator::Initialize() {
  // Until this call succeeds: one that throws (an initialization event refusing the state) must not leave a
  // run initialized before it, or the next AdvanceTo would go on from the state just refused.
  initialized_ = false;
  leaves_ = LeavesOf(system_);
  for (int i = 0; i < system_.num_input_ports(); ++i) {
    const InputPortBase& port = system_.get_input_port(i);
    if (!port.is_optional() && !port.HasValue(*context_)) {
      throw std::invalid_argument(fmt::format("Simulator: {} has no value; fix it in the context before simulating",
                                              port.Describe()));
    }
  }
  const auto& leaf_contexts = context_->leaf_contexts();
  for (size_t l = 0; l < leaves_.size(); ++l) {
    leaves_[l]->ValidateContext(*leaf_contexts[l]);
    CheckDiscreteState(static_cast<int>(l));
  }
  CheckContinuousState();
  CheckFixedStep(*integrator_);

  const double t0 = context_->get_time();
  periodic_.clear();
  per_step_.clear();
  segment_start_.clear();
  for (size_t l = 0; l < leaves_.size(); ++l) {
    const int leaf = static_cast<int>(l);
    for (const auto& e : leaves_[l]->periodic_events()) periodic_.push_back({leaf, &e, 0});
    for (const auto& h : leaves_[l]->per_step_publish_events()) per_step_.push_back({leaf, &h});
    for (const auto& h : leaves_[l]->segment_start_events()) segment_start_.push_back({leaf, &h});
  }
  SchedulePeriodicEvents(t0);
  CollectWitnesses();
  const int n = system_.num_continuous_states();
  x_ = context_->get_continuous_state();
  x0_ = x_;
  x_mid_ = x_;
  x_hi_ = x_;
  StartIntegrator();
  stats_ = {};
  evaluations_done_ = rejections_done_ = 0;
  stop_requested_ = false;
  pending_stop_ = {};
  segment_pending_ = false;
  step_end_ = StepEnd::kDone;
  locate_pending_ = false;

  {
    const SegmentStart segment_start(*context_);
    RunSegmentStartEvents();
    // An output reading an input it did not declare is refused here, where it would otherwise read stale
    // values all run long.
    CheckLeafDependencies();
    EvalAllOutputs();
    for (size_t l = 0; l < leaves_.size(); ++l) {
      for (const auto& h : leaves_[l]->initialization_events()) {
        EvalAllOutputs();  // as the initialization events before it left them
        HandleStatus(RunHandler(h, static_cast<int>(l)), static_cast<int>(l));
      }
    }
    Eigen::VectorXd xdot(n);
    try {
      system_.CalcTimeDerivatives(*context_, xdot);
    } catch (...) {
      RethrowNamingTheFailingBlock(/*derivatives=*/true);
    }
    RunPeriodicEventsDueAt(t0);
    RunPerStepEvents();
  }
  EvaluateWitnesses(&w_before_);
  t_reached_ = t0;
  version_at_return_ = context_->version();
  initialized_ = true;
}

void Simulator::EvaluateWitnesses(std::vector<double>* values) {
  if (witnesses_.empty()) return;
  EvalAllOutputs();
  const auto& leaf_contexts = context_->leaf_contexts();
  for (size_t i = 0; i < witnesses_.size(); ++i) {
    double w;
    try {
      w = witnesses_[i].declaration->function(*leaf_contexts[witnesses_[i].leaf]);
    } catch (...) {
      internal::RethrowNamingSystem(fmt::format("system '{}' failed computing witness function '{}' at t = {}",
                                                leaves_[witnesses_[i].leaf]->GetDescription(),
                                                witnesses_[i].declaration->name, context_->get_time()));
    }
    if (!std::isfinite(w)) {
      // A NaN compares false both ways: its crossing would be missed without a word.
      throw std::runtime_error(fmt::format("system '{}': witness function '{}' is {} at t = {}",
                                           leaves_[witnesses_[i].leaf]->GetDescription(),
                                           witnesses_[i].declaration->name, w, context_->get_time()));
    }
    (*values)[i] = w;
  }
}

bool Simulator::Triggered(int i, double before, double after) const {
  switch (witnesses_[i].declaration->direction) {
    case WitnessDirection::kPositiveThenNonPositive:
      return before > 0 && after <= 0;
    case WitnessDirection::kNegativeThenNonNegative:
      return before < 0 && after >= 0;
    case WitnessDirection::kCrossesZero:
      break;
  }
  return (before > 0 && after <= 0) || (before < 0 && after >= 0);
}

namespace {
// Secant trials in a row that may leave the bracket unhalved before a bisection. More is faster on curved
// witnesses and slower on flat ones: 2 took 5–7 trials where 1 takes 6–9, and up to 65 where 1 takes 49.
constexpr int kSecantTrialsPerHalving = 1;
}  // namespace

void Simulator::LocateWitnessCrossing(double t0) {
  // A bracket [lo, hi] of the earliest crossing of any witness, narrowed by re-integrating from the step's
  // start (t0, x0_) to trial times: no witness has crossed by lo, one has by hi. x_hi_ and w_after_ always
  // hold the state and witnesses at hi, w_lo_ the witnesses at lo.
  //
  // Trial times come from the secant through each crossed witness's values at lo and hi, the earliest of
  // them, with the Illinois modification (the value at an end that two secant trials running left in place
  // counts half, then a quarter, …, so that a secant creeping up on the crossing from one side pulls the
  // other end in) and kept a little inside the bracket, so that a trial next to the crossing closes the
  // bracket from the other side. A secant trial that did not halve the bracket makes the next trial a
  // bisection: never more than twice bisection's trials (a flat witness such as (x − c)³ takes that), and
  // on a smooth one a few (2 on a linear witness, about 6 on a curved one, where bisection took 24 from a
  // 1 ms step to 1e-10). Once the bracket is within the tolerance, one more trial just past the fresh
  // secant's estimate usually ends the step about a thousandth of the tolerance past the crossing:
  // bisection's ends, anywhere up to the tolerance past, added up over many crossings (a relay's 24th
  // switch was 1.9e-9 s late at the default tolerance).
  double lo = t0;
  double hi = context_->get_time();
  const double t_end = hi;
  x_hi_ = x_;
  std::copy(w_before_.begin(), w_before_.end(), w_lo_.begin());
  // A trial that throws (a stage's NaN, a witness that is NaN at tm) leaves the context at the step's end,
  // not at the trial state: the next call would take that for a move of the clock and log the trial.
  struct RestoreStepEnd {
    Simulator& simulator;
    double t;
    bool armed = true;
    ~RestoreStepEnd() {
      if (armed) simulator.context_->SetTimeAndContinuousState(t, simulator.x_);
    }
  } restore{*this, t_end};
  double weight_lo = 1, weight_hi = 1;  // Illinois: the weights of the values at lo and hi
  int side_kept = 0;                    // -1 lo stayed put at the last secant trial, +1 hi did, 0 at first
  double halved_from = hi - lo;         // the bracket's width when it was last halved
  int trials_since_halved = 0;
  bool polished = false;
  while (true) {
    const double width = hi - lo;
    // Inside the bracket by a thousandth of the tolerance, or a few rounding units of the time where that
    // is less (past t ~ 3e4 s at the default tolerance), and by a quarter of the bracket at most: an
    // estimate next to an end is tried just past the crossing, or just before it, and the next trial
    // closes the bracket to about that much.
    const double margin = std::min(0.25 * width, std::max(1e-3 * witness_tolerance_,
                                                          8 * std::numeric_limits<double>::epsilon() * std::abs(hi)));
    bool polish = false;
    if (width <= witness_tolerance_) {
      // Closed to the tolerance, hi may still be up to the tolerance past the crossing (the step's end, a
      // trial of a secant creeping up from that side, or one that Illinois's weights sent past it): one
      // trial more, just past the unweighted secant's estimate on this short bracket, usually ends the step
      // about `margin` past the crossing. None when the estimate is already that close to hi.
      if (polished || width <= 4 * margin) break;
      polish = polished = true;
    }
    double tm = 0.5 * (lo + hi);
    const bool bisect = !polish && trials_since_halved >= kSecantTrialsPerHalving;
    if (!bisect) {
      const double wl = polish ? 1.0 : weight_lo, wh = polish ? 1.0 : weight_hi;
      double earliest = hi;
      for (size_t i = 0; i < witnesses_.size(); ++i) {
        if (!Triggered(static_cast<int>(i), w_before_[i], w_after_[i])) continue;
        // Not crossed by lo, crossed by hi: the two values have opposite signs (or the one at hi is 0), so
        // the denominator is not 0. Subnormal values can overflow the quotient: a non-finite estimate
        // counts as the midpoint. (Huge ones overflow the denominator instead: the estimate is then hi,
        // and the margin keeps the trial inside.)
        const double g_lo = wl * w_lo_[i], g_hi = wh * w_after_[i];
        const double estimate = hi - g_hi * (width / (g_hi - g_lo));
        earliest = std::min(earliest, std::isfinite(estimate) ? estimate : tm);
      }
      if (polish && hi - earliest <= 2 * margin) break;
      tm = std::clamp(polish ? earliest + margin : earliest, lo + margin, hi - margin);
      if (tm <= lo || tm >= hi) tm = 0.5 * (lo + hi);
    }
    // lo and hi adjacent doubles: the tolerance is below the spacing of times here (1e-10 s past t ~ 6e5 s),
    // and hi is as close as time can be.
    if (tm <= lo || tm >= hi) break;
    try {
      integrator_->RawStep(t0, x0_, tm - t0, x_mid_);
    } catch (...) {
      RethrowNamingTheFailingBlock(/*derivatives=*/true);  // at the trial's stage, before the context goes back
    }
    context_->SetTimeAndContinuousState(tm, x_mid_);
    EvaluateWitnesses(&w_mid_);
    bool any = false;
    for (size_t i = 0; i < witnesses_.size() && !any; ++i) any = Triggered(static_cast<int>(i), w_before_[i], w_mid_[i]);
    // Illinois's bookkeeping follows the secant's trials alone: a bisection in between moves the other end
    // by design, and counting it reset the weights before they ever pulled a stuck end in (9 trials on the
    // paper loop's saturation corner, alternating with bisections).
    if (any) {
      hi = tm;
      x_hi_.swap(x_mid_);
      w_after_.swap(w_mid_);
      if (!bisect) {
        weight_hi = 1;
        if (side_kept == -1) weight_lo *= 0.5;  // lo stayed put at two secant trials running
        side_kept = -1;
      }
    } else {
      lo = tm;
      w_lo_.swap(w_mid_);
      if (!bisect) {
        weight_lo = 1;
        if (side_kept == 1) weight_hi *= 0.5;
        side_kept = 1;
      }
    }
    if (bisect || hi - lo <= 0.5 * halved_from) {
      halved_from = hi - lo;
      trials_since_halved = 0;
    } else {
      ++trials_since_halved;
    }
  }
  restore.armed = false;
  x_.swap(x_hi_);
  context_->SetTimeAndContinuousState(hi, x_);
  t_reached_ = hi;  // a later call (after a handler of the step's end threw) resumes from the crossing
  integrator_->Reset();
  // Their handlers are the first phase of the step's end (RunStepEndEvents), resumable after a throw.
  for (size_t i = 0; i < witnesses_.size(); ++i) {
    witness_crossed_[i] = Triggered(static_cast<int>(i), w_before_[i], w_after_[i]);
    stats_.witness_triggers += witness_crossed_[i];
  }
  step_end_ = StepEnd::kWitness;
  step_next_handler_ = 0;
}

double Simulator::LocatePendingCrossing() {
  LocateWitnessCrossing(locate_from_);
  locate_pending_ = false;
  const double t = context_->get_time();
  t_reached_ = t;
  CheckContinuousState();
  return t;
}

void Simulator::RunWitnessHandlers(std::size_t* next) {
  while (*next < witnesses_.size()) {
    const std::size_t i = *next;
    const auto& handler = witnesses_[i].declaration->handler;
    if (!witness_crossed_[i] || !handler) {
      ++*next;
      continue;
    }
    // The outputs at the crossing, as the handlers before this one left them (a reset map of one block is
    // what the next one reads).
    EvalAllOutputs();
    const EventStatus status = RunHandler(handler, witnesses_[i].leaf);
    ++*next;  // done once it returned, even if its status makes HandleStatus throw
    HandleStatus(status, witnesses_[i].leaf);
  }
}

bool Simulator::RunSegmentStartEvents(std::size_t* next) {
  return RunPublishHandlers(segment_start_, next);
}

bool Simulator::RunPerStepEvents(std::size_t* next) { return RunPublishHandlers(per_step_, next); }

bool Simulator::RunPublishHandlers(const std::vector<PerStepEvent>& handlers, std::size_t* next) {
  bool stop = false;
  std::size_t first = 0;
  std::size_t& i = next != nullptr ? *next : first;
  while (i < handlers.size()) {
    const PerStepEvent& e = handlers[i];
    // Each handler sees the outputs as the handlers before it left them: a monitor after a block's reset
    // map sees the state the run goes on from (current outputs cost nothing here).
    EvalAllOutputs();
    const EventStatus status = RunHandler(*e.handler, e.leaf);
    ++stats_.publishes;  // once it returned (a handler that threw runs again when the call resumes)
    ++i;  // done once it returned, even if its status makes HandleStatus throw
    stop |= HandleStatus(status, e.leaf);
  }
  return stop;
}

double Simulator::NextPeriodicEventTime() const {
  double next = std::numeric_limits<double>::infinity();
  for (const auto& e : periodic_) next = std::min(next, e.next_time());
  return next;
}

bool Simulator::RunPeriodicEventsDueAt(double t) {
  const double due = t + PeriodicEventWindow(t);
  bool any_due = false;
  for (const auto& e : periodic_) any_due |= e.next_time() <= due;
  if (!any_due) return false;
  const auto& leaf_contexts = context_->leaf_contexts();
  bool stop = false;
  // Each event counts as done as soon as its handler returns, so that a run resumed after a later handler
  // threw does not run it again.
  const auto run = [&](PeriodicEvent& e, long& handled) {
    const EventStatus status = RunHandler(e.declaration->handler, e.leaf);
    ++handled;  // once it returned (a handler that threw runs again when the call resumes)
    ++e.next_k;
    if (!(e.next_time() > t)) {
      throw std::runtime_error(fmt::format(
          "system '{}': periodic event of period {} s cannot move past t = {} s (doubles there are {} s apart)",
          leaf_contexts[e.leaf]->get_system().GetDescription(), e.declaration->period, t, TimeSpacing(t)));
    }
    stop |= HandleStatus(status, e.leaf);
  };
  // Discrete updates first, all from the outputs computed before any of them ran; publishes then see the
  // updated state.
  EvalAllOutputs();
  bool updated = false;
  for (auto& e : periodic_) {
    if (e.declaration->kind != PeriodicEventDeclaration::Kind::kDiscreteUpdate || e.next_time() > due) continue;
    updated = true;
    run(e, stats_.discrete_updates);
  }
  // Each handler's leaf context was invalidated after it (RunHandler); the carried derivative is stale.
  if (updated) integrator_->Reset();
  for (auto& e : periodic_) {
    if (e.declaration->kind != PeriodicEventDeclaration::Kind::kPublish || e.next_time() > due) continue;
    EvalAllOutputs();  // as the updates and the publishes before it left them
    run(e, stats_.publishes);
  }
  return stop;
}

SimulatorStatistics Simulator::get_statistics() const {
  SimulatorStatistics stats = stats_;
  stats.derivative_evaluations = evaluations_done_ + integrator_->num_derivative_evaluations() - evaluations_at_start_;
  stats.rejected_steps = rejections_done_ + integrator_->num_rejected_steps() - rejections_at_start_;
  return stats;
}

SimulatorStatus Simulator::AdvanceTo(double t_final) {
  if (!initialized_) Initialize();
  double t = context_->get_time();
  if (!std::isfinite(t_final) || t_final < t) {
    throw std::invalid_argument(
        fmt::format("Simulator::AdvanceTo: the final time must be finite and >= the current time {}, got {}", t, t_final));
  }
  // A stop holds (asked for by an event of Initialize or of an earlier call) until ClearStop or Initialize.
  if (stop_requested_) return pending_stop_;
  // The caller may have changed the state or the time between calls.
  CheckContinuousState();
  const bool moved = t != t_reached_;
  const bool state_changed = !moved && context_->get_continuous_state() != x_;
  x_ = context_->get_continuous_state();
  // The derivative the integrator carries from the last step's end (dopri5's, bs3's first stage) holds
  // while nothing it may read changed since the last call returned: a run advanced in many calls (once per
  // control period) does not pay an evaluation per call for it.
  if (moved || state_changed || context_->version() != version_at_return_) integrator_->Reset();
  if (moved || state_changed) {
    // A new segment starts here. Moved in time, the periodic events start over from t, as at Initialize.
    // (Its events replace those a step's end left pending.)
    segment_pending_ = true;
    step_end_ = StepEnd::kDone;
    locate_pending_ = false;
    segment_next_handler_ = 0;
    segment_start_next_ = 0;
    t_reached_ = t;
    if (moved) SchedulePeriodicEvents(t);
  }
  if (locate_pending_) {
    // A throw while locating a crossing (a trial's failure) left the context at the step's end: locate it
    // again from the step's start, then finish that step's end from the crossing, as the loop below does.
    EvaluateWitnesses(&w_after_);  // the trials left the values of their own times there
    t = LocatePendingCrossing();
    w_before_.swap(w_after_);
  }
  if (segment_pending_) {
    // The periodic events due at t (after a move; or left due by an earlier call that threw), then the
    // per-step events once, seeing the state the segment starts from: a logger records it, a monitor counts
    // no time across the gap. Pending until the last per-step handler has returned: a call resumed after a
    // handler threw finishes the segment's start, without running a handler twice.
    const SegmentStart segment_start(*context_);
    RunSegmentStartEvents(&segment_start_next_);
    RunPeriodicEventsDueAt(t);
    RunPerStepEvents(&segment_next_handler_);
    segment_pending_ = false;
    if (stop_requested_) return FinishAdvance(t);
  } else if (step_end_ != StepEnd::kDone || NextPeriodicEventTime() <= t) {
    // An earlier call threw while handling the events of a step's end: those left run now, in their order.
    if (step_end_ == StepEnd::kDone) step_end_ = StepEnd::kPeriodic;
    step_end_at_event_ = step_end_at_event_ || NextPeriodicEventTime() <= t;
    RunStepEndEvents(t);
    if (stop_requested_) return FinishAdvance(t);
  }
  EvaluateWitnesses(&w_before_);
  while (t < t_final && !stop_requested_) {
    const double t_event = NextPeriodicEventTime();
    const double t_limit = std::min(t_event, t_final);
    const double t0 = t;
    if (!witnesses_.empty()) x0_ = x_;
    try {
      integrator_->Step(t, x_, t_limit);
    } catch (...) {
      // A stage failed (a NaN, a block's own error): the context goes back to the last accepted step, the
      // state the logs end at, rather than the stage's trial state. The error names the stage's time (a
      // block's own exception is named at the stage, before the context goes back).
      std::exception_ptr failure;
      try {
        RethrowNamingTheFailingBlock(/*derivatives=*/true);
      } catch (...) {
        failure = std::current_exception();
      }
      context_->SetTimeAndContinuousState(t, x_);
      std::rethrow_exception(failure);
    }
    context_->SetTimeAndContinuousState(t, x_);
    t_reached_ = t;  // before anything below may throw: a later call resumes from here
    ++stats_.steps;
    if (!LeafSystem::AllFinite(x_.data(), x_.size())) CheckContinuousState();
    // The step's end is pending from here: a witness handler that throws leaves its other events to the
    // call that resumes (a logger's sample at the crossing, the monitor).
    step_end_ = StepEnd::kPeriodic;
    step_end_at_event_ = false;
    if (!witnesses_.empty()) {
      EvaluateWitnesses(&w_after_);
      bool any = false;
      for (size_t i = 0; i < witnesses_.size() && !any; ++i) any = Triggered(static_cast<int>(i), w_before_[i], w_after_[i]);
      if (any) {
        // Pending until located: a call resumed after a trial threw locates the crossing again.
        locate_pending_ = true;
        locate_from_ = t0;
        t = LocatePendingCrossing();
      }
      w_before_.swap(w_after_);
    }
    // At t_final too: an event time offset + k·period may round to just above a t_final it equals.
    step_end_at_event_ = t == t_limit;
    RunStepEndEvents(t);
    if (!witnesses_.empty()) EvaluateWitnesses(&w_before_);
  }
  return FinishAdvance(t);
}

void Simulator::RunStepEndEvents(double t) {
  // Each phase is left for the next only once its last handler has returned, so that a call resumed after
  // a handler threw goes on from where it did, running no handler that returned a second time.
  if (step_end_ == StepEnd::kWitness) {
    RunWitnessHandlers(&step_next_handler_);
    step_end_ = StepEnd::kPeriodic;
  }
  if (step_end_ == StepEnd::kPeriodic) {
    if (step_end_at_event_) RunPeriodicEventsDueAt(t);
    step_end_ = StepEnd::kPerStep;
    step_next_handler_ = 0;
  }
  if (step_end_ == StepEnd::kPerStep) {
    RunPerStepEvents(&step_next_handler_);
    step_end_ = StepEnd::kMonitor;
    if (dependency_check_every_step_) CheckDependenciesAt(t);
  }
  if (step_end_ == StepEnd::kMonitor) {
    if (!monitor_) {
      step_end_ = StepEnd::kDone;
      return;
    }
    EvalAllOutputs();  // as the handlers left them
    const EventStatus status = monitor_(*context_);
    step_end_ = StepEnd::kDone;  // it returned: not again, even if its status makes HandleStatus throw
    HandleStatus(status, -1);
  }
}

void Simulator::CheckLeafDependencies() {
  EvalAllOutputs();  // with every input current
  const auto& leaf_contexts = context_->leaf_contexts();
  for (size_t l = 0; l < leaves_.size(); ++l) leaves_[l]->CheckOutputsReadOnlyTheirDependencies(*leaf_contexts[l]);
}

void Simulator::CheckDependenciesAt(double t) {
  try {
    CheckLeafDependencies();
  } catch (const std::logic_error& e) {
    throw std::logic_error(fmt::format("at t = {}: {}", t, e.what()));
  }
}

void Simulator::ClearStop() {
  stop_requested_ = false;
  pending_stop_ = {};
}

SimulatorStatus Simulator::FinishAdvance(double t) {
  t_reached_ = t;
  version_at_return_ = context_->version();
  if (stop_requested_) return pending_stop_;
  SimulatorStatus status;
  status.time = t;
  return status;
}

}  // namespace kappa
