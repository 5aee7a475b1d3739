#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "kappa/framework/eigen_settings.h"
#include "kappa/framework/event.h"
#include "kappa/framework/system.h"

#if defined(__GNUC__)
#define KAPPA_FLATTEN __attribute__((flatten))
#else
#define KAPPA_FLATTEN
#endif

namespace kappa {

/// A block written by hand: it declares its ports, state, parameters, events and feedthrough in its
/// constructor (Declare* methods) and implements its math in the functions it registers.
class LeafSystem : public System {
 public:
  using VectorCalc = std::function<void(const Context&, Eigen::VectorXd*)>;
  /// Computes a group of vector outputs together: outputs[k] is the k-th port of the group, already of
  /// its declared size.
  using VectorGroupCalc = std::function<void(const Context&, Eigen::VectorXd* const* outputs)>;
  /// Input-port indices an output depends on directly; std::nullopt means "all inputs".
  using Dependencies = std::optional<std::vector<int>>;

  ~LeafSystem() override;

  void EvalAllOutputs(const Context& context) const override;
  bool HasDirectFeedthrough(int input, int output) const override;
  /// The input ports output `output` depends on directly, resolved (never "all").
  std::vector<int> GetDirectFeedthroughInputs(int output) const;

  /// Computes output `i` into its storage in `context` and checks that a vector output is finite
  /// (callers normally use EvalOutput). A diagram's sweep calls the same runner through GetOutputRunner.
  void CalcOutputInPlace(const Context& context, int i) const { Runner(i)(*this, context, i); }
  /// How a diagram's sweep computes output `i`: CalcOutputInPlace with the choices it makes per call (the
  /// output's kind, whether it is reused at an unchanged time) made once, so that a step of a sweep is one
  /// call through this pointer.
  using OutputRunner = void (*)(const LeafSystem& system, const Context& context, int i);
  OutputRunner GetOutputRunner(int i) const {
    get_output_port(i);
    return Runner(i);
  }
  /// True for an output declared so (see DeclareOutputIndependentOfContinuousState), or a member of such
  /// a group.
  bool IsOutputIndependentOfContinuousState(int i) const {
    get_output_port(i);
    return output_calcs_[static_cast<std::size_t>(GetOutputGroupLeader(i))].independent_of_state;
  }

 private:
  struct OutputCalc;
  OutputRunner Runner(int i) const {
    const OutputCalc& calc = output_calcs_[static_cast<std::size_t>(i)];
    return calc.independent_of_state ? &RunReused : calc.run;
  }
  // The runners, one per kind of output (OutputCalc::run), each computing output i into its storage in the
  // context and checking it.
  static void RunReused(const LeafSystem& self, const Context& context, int i) {
    // Reused while the time and everything but the continuous state are unchanged: the stamp is cleared
    // first, so that a computation that throws leaves no stale value to reuse.
    auto& stamp = internal::ContextAccess::output_stamp(context, i);
    const unsigned long version = context.non_continuous_version();
    std::uint64_t time_bits;
    const double t = context.get_time();
    std::memcpy(&time_bits, &t, sizeof time_bits);
    if (stamp.version == version && stamp.time_bits == time_bits) return;
    stamp.version = ~0ul;
    self.output_calcs_[static_cast<std::size_t>(i)].run(self, context, i);
    stamp.version = version;
    stamp.time_bits = time_bits;
  }
  static Eigen::VectorXd& VectorStorage(const Context& context, int i) {
    return static_cast<Value<Eigen::VectorXd>&>(internal::ContextAccess::output_storage(context, i)).get_mutable();
  }
  // A vector output's check: its declared size (its function may have resized it) and finite entries.
  void CheckVectorOutputValue(const Context& context, int i, const Eigen::VectorXd& y) const {
    if (y.size() != output_calcs_[static_cast<std::size_t>(i)].declared_size || !AllFinite(y.data(), y.size())) ThrowBadOutput(context, i);
  }
  template <class S>
  static void RunMember(const LeafSystem& self, const Context& context, int i) {
    void (S::*calc)(const Context&, Eigen::VectorXd*) const;
    std::memcpy(&calc, self.output_calcs_[i].member, sizeof calc);
    Eigen::VectorXd& y = VectorStorage(context, i);
    (static_cast<const S&>(self).*calc)(context, &y);
    self.CheckVectorOutputValue(context, i, y);
  }
  // Flattened: the member (and what it calls, where the compiler sees it) is inlined here, which GCC did
  // not choose for a Gain's on its own (13% of a chain's instructions).
  template <class S, void (S::*Calc)(const Context&, Eigen::VectorXd*) const>
  KAPPA_FLATTEN static void RunNamedMember(const LeafSystem& self, const Context& context, int i) {
    Eigen::VectorXd& y = VectorStorage(context, i);
    (static_cast<const S&>(self).*Calc)(context, &y);
    self.CheckVectorOutputValue(context, i, y);
  }
  // The class of a vector output's member function `void (S::*)(const Context&, Eigen::VectorXd*) const`.
  template <class F>
  struct MemberOf {
    using Class = void;
  };
  template <class S>
  struct MemberOf<void (S::*)(const Context&, Eigen::VectorXd*) const> {
    using Class = S;
  };
  template <class S>
  struct MemberOf<void (S::*)(const Context&, Eigen::VectorXd*) const noexcept> {
    using Class = S;
  };
  // An output group from output `first` on: `calc(outputs)` writes the group's vectors, which are then
  // checked (the group's records are consecutive).
  template <class Calc>
  static void RunGroupWith(const LeafSystem& self, const Context& context, int first, const Calc& calc) {
    // The context's own list of its outputs' vectors, from `first` on: nothing to fill per call (a local
    // array filled up to the size read at run time was, to GCC 12, unset where a group's function read
    // outputs[1]: a -Wmaybe-uninitialized warning in a user's own block).
    Eigen::VectorXd* const* outputs = internal::ContextAccess::vector_outputs(context, first);
    const int size = self.output_calcs_[static_cast<std::size_t>(first)].size;
    calc(outputs);
    for (int k = 0; k < size; ++k) self.CheckVectorOutputValue(context, first + k, *outputs[k]);
  }
  // An output group's, as RunGroup with the member called by name and inlined here.
  template <class S, void (S::*Calc)(const Context&, Eigen::VectorXd* const*) const>
  KAPPA_FLATTEN static void RunNamedGroup(const LeafSystem& self, const Context& context, int first) {
    RunGroupWith(self, context, first,
                 [&](Eigen::VectorXd* const* outputs) { (static_cast<const S&>(self).*Calc)(context, outputs); });
  }
  // The class of an output group's member function `void (S::*)(const Context&, Eigen::VectorXd* const*) const`.
  template <class F>
  struct GroupMemberOf {
    using Class = void;
  };
  template <class S>
  struct GroupMemberOf<void (S::*)(const Context&, Eigen::VectorXd* const*) const> {
    using Class = S;
  };
  template <class S>
  struct GroupMemberOf<void (S::*)(const Context&, Eigen::VectorXd* const*) const noexcept> {
    using Class = S;
  };
  static void RunFunction(const LeafSystem& self, const Context& context, int i);
  static void RunStateSlice(const LeafSystem& self, const Context& context, int i);
  static void RunGroup(const LeafSystem& self, const Context& context, int i);
  static void RunGroupMember(const LeafSystem& self, const Context& context, int i);
  static void RunAbstract(const LeafSystem& self, const Context& context, int i);

 public:
  /// The output that computes output `i`: the first port of its group (see DeclareVectorOutputGroup), or
  /// `i` itself. A diagram's sweep computes only these.
  int GetOutputGroupLeader(int i) const {
    get_output_port(i);
    const OutputCalc& calc = output_calcs_[static_cast<std::size_t>(i)];
    return calc.kind == OutputCalc::Kind::kGroupMember ? calc.first : i;
  }
  /// True when every entry is finite. On the bits: a double is NaN or ±Inf exactly when its 11 exponent
  /// bits are all ones. With SSE2 (every x86-64), two entries at a time: the exponent bits, kept by a mask,
  /// equal the mask (read as a double, +Inf) for those alone; the comparisons are OR-ed, with no
  /// floating-point dependency chain. Elsewhere AllFiniteScalar.
  static bool AllFinite(const double* x, Eigen::Index n) {
#if defined(__SSE2__)
    // _mm_load_sd zeroes the upper lane, whose masked value (0) never equals the mask.
    // Four entries per turn: the loop's own instructions cost as much as the test at these sizes.
    __m128d any = (n & 1) ? NonFiniteLanes(_mm_load_sd(x + n - 1)) : _mm_setzero_pd();
    if (n & 2) any = _mm_or_pd(any, NonFiniteLanes(_mm_loadu_pd(x + (n & ~Eigen::Index{3}))));
    for (Eigen::Index quads = n >> 2; quads > 0; --quads, x += 4) {
      any = _mm_or_pd(any, _mm_or_pd(NonFiniteLanes(_mm_loadu_pd(x)), NonFiniteLanes(_mm_loadu_pd(x + 2))));
    }
    return _mm_movemask_pd(any) == 0;
#else
    return AllFiniteScalar(x, n);
#endif
  }
  /// AllFinite one entry at a time on the integer bits (exponent + 1 reaches 0x800 for NaN and ±Inf
  /// alone): the path of targets without SSE2, compiled everywhere so that it is tested everywhere.
  static bool AllFiniteScalar(const double* x, Eigen::Index n) {
    std::uint64_t any = 0;
    for (Eigen::Index k = 0; k < n; ++k) {
      std::uint64_t bits;
      std::memcpy(&bits, x + k, sizeof bits);
      any |= ((bits >> 52) & 0x7FF) + 1;
    }
    return (any & 0x800) == 0;
  }
  /// Copies n doubles from `from` to `to` (not overlapping) and returns AllFinite of them, in one pass.
  static bool CopyFinite(const double* from, Eigen::Index n, double* to) {
#if defined(__SSE2__)
    __m128d any = _mm_setzero_pd();
    if (n & 1) {
      const __m128d v = _mm_load_sd(from + n - 1);
      _mm_store_sd(to + n - 1, v);
      any = NonFiniteLanes(v);
    }
    for (Eigen::Index pairs = n >> 1; pairs > 0; --pairs, from += 2, to += 2) {
      const __m128d v = _mm_loadu_pd(from);
      _mm_storeu_pd(to, v);
      any = _mm_or_pd(any, NonFiniteLanes(v));
    }
    return _mm_movemask_pd(any) == 0;
#else
    std::memcpy(to, from, sizeof(double) * static_cast<std::size_t>(n));
    return AllFiniteScalar(to, n);
#endif
  }
  /// Computes this leaf's derivatives into `derivatives` and checks them: throws std::runtime_error
  /// naming the system, the state entry and the time for a NaN or infinite entry.
  void CalcLeafTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const;
  /// CalcLeafTimeDerivatives without the check, for a diagram that checks all its leaves' derivatives in
  /// one pass and calls ThrowNonFiniteDerivative on the leaf at fault.
  void CalcLeafTimeDerivativesUnchecked(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
    DoCalcTimeDerivatives(context, derivatives);
  }
  /// Throws std::runtime_error naming this system, the first non-finite entry of `derivatives` (this
  /// leaf's), its state name and the time.
  [[noreturn]] void ThrowNonFiniteDerivative(const Context& context,
                                             const Eigen::Ref<const Eigen::VectorXd>& derivatives) const;

  const std::vector<PeriodicEventDeclaration>& periodic_events() const { return periodic_events_; }
  const std::vector<PublishHandler>& per_step_publish_events() const { return per_step_events_; }
  const std::vector<PublishHandler>& segment_start_events() const { return segment_start_events_; }
  const std::vector<WitnessDeclaration>& witness_functions() const { return witnesses_; }
  const std::vector<PublishHandler>& initialization_events() const { return initialization_events_; }
  const std::vector<FastestRateDeclaration>& fastest_rates() const { return fastest_rates_; }
  /// Name of continuous-state entry `i` (e.g. "theta_hat[1]") for messages; "x[i]" if none was given.
  /// Throws std::out_of_range naming the system for an entry that does not exist.
  std::string GetContinuousStateName(int i) const;
  /// The declared number of entries of discrete-state group `group` (its initial value's); throws
  /// std::out_of_range naming the system for a group that does not exist.
  int GetDiscreteStateSize(int group) const;
  /// Name of numeric parameter `i`; throws std::out_of_range naming the system for a parameter that does not
  /// exist.
  const std::string& GetNumericParameterName(int i) const;
  /// Index of the numeric parameter called `name`; throws std::invalid_argument listing the names.
  int GetNumericParameterIndex(const std::string& name) const;
  /// Checks a context's parameters and values before a simulation; blocks override DoValidateContext.
  void ValidateContext(const Context& context) const { DoValidateContext(context); }
  /// Computes each output declared to depend on some inputs only, once as the context stands and once with
  /// each other vector input changed (a copy of −2u − 1 in its place), and throws std::logic_error naming
  /// the output and the input if the output comes out otherwise or throws: it reads an input it did not
  /// declare, and in a diagram such a read gets a value from before the evaluation (the sweep need not have
  /// computed its source yet), with no error. Not seen: reads made only in other states, reads that the
  /// change does not show in the output, and typed (abstract) inputs. Likewise each output declared
  /// independent of the continuous state (DeclareOutputIndependentOfContinuousState) is computed once more
  /// with this leaf's continuous state changed (−2x − 1, then restored), and refused naming it if it comes out
  /// otherwise or throws. The simulator runs it at Initialize; the outputs it computed are left out of date.
  void CheckOutputsReadOnlyTheirDependencies(Context& context) const;
  /// Checks a candidate value of numeric parameter `i`; throws std::invalid_argument naming it, and
  /// std::out_of_range naming the system for a parameter that does not exist.
  void ValidateNumericParameter(int i, const Eigen::VectorXd& value) const;

 protected:
  LeafSystem() = default;

  /// A vector input of `size` elements.
  const InputPort<Eigen::VectorXd>& DeclareVectorInputPort(std::string name, int size, bool optional = false);
  /// An input carrying a T.
  template <class T>
  const InputPort<T>& DeclareAbstractInputPort(std::string name, bool optional = false) {
    return AddInputPort<T>(std::move(name), PortKind::kAbstract, 0, optional);
  }
  /// A vector output of `size` elements computed by `calc` into a vector already of that size.
  const OutputPort<Eigen::VectorXd>& DeclareVectorOutputPort(std::string name, int size, VectorCalc calc,
                                                             Dependencies depends_on = std::nullopt);
  template <class S>
  const OutputPort<Eigen::VectorXd>& DeclareVectorOutputPort(std::string name, int size,
                                                             void (S::*calc)(const Context&, Eigen::VectorXd*) const,
                                                             Dependencies depends_on = std::nullopt) {
    static_assert(std::is_base_of_v<LeafSystem, S>, "calc must be a member function of this block's class");
    RequireFunction(calc != nullptr, "output port '" + name + "'");
    CheckVectorOutput(name, size, depends_on);
    // Called by RunMember<S> with the member pointer's bytes, not through a std::function of a lambda
    // (whose captures did not fit std::function's buffer: one more pointer to chase per call).
    OutputCalc record;
    static_assert(sizeof calc <= sizeof record.member, "a pointer to member function larger than expected");
    std::memcpy(record.member, &calc, sizeof calc);
    record.run = &RunMember<S>;
    return AddVectorOutput(std::move(name), size, std::move(record), std::move(depends_on));
  }
  /// The same with the member function as a template argument, `DeclareVectorOutputPort<&S::Calc>("y", n)`:
  /// the sweep's runner calls it by name, with the member inlined there (one call per output instead of
  /// two: a gain chain's outputs cost 18% less than through the member pointer). The blocks in systems/
  /// declare theirs so.
  template <auto Calc>
  const OutputPort<Eigen::VectorXd>& DeclareVectorOutputPort(std::string name, int size,
                                                             Dependencies depends_on = std::nullopt) {
    using S = typename MemberOf<decltype(Calc)>::Class;
    static_assert(std::is_base_of_v<LeafSystem, S>,
                  "Calc must be a member function void (const Context&, Eigen::VectorXd*) const of this block's class");
    static_assert(Calc != nullptr, "Calc must be a member function, not a null pointer");
    CheckVectorOutput(name, size, depends_on);
    OutputCalc record;
    record.run = &RunNamedMember<S, Calc>;
    return AddVectorOutput(std::move(name), size, std::move(record), std::move(depends_on));
  }
  /// Vector outputs computed together by one function (e.g. a trajectory and its derivatives), named and
  /// sized by `ports`, all depending on the inputs `depends_on`. `calc` writes every one of them; a diagram's
  /// sweep calls it once per evaluation, where the first of them is due, and evaluating any one of them
  /// alone computes them all. Returns the ports in the given order. Throws std::invalid_argument naming the
  /// system for an empty group, more than kMaxOutputGroupSize ports or an empty `calc`, and naming the port
  /// for a negative size, a name already taken or a dependency on a missing input.
  std::vector<const OutputPort<Eigen::VectorXd>*> DeclareVectorOutputGroup(std::vector<std::pair<std::string, int>> ports,
                                                                          VectorGroupCalc calc,
                                                                          Dependencies depends_on = std::nullopt);
  /// The same with a member function `void Calc(const Context&, Eigen::VectorXd* const* outputs) const` as a
  /// template argument, `DeclareVectorOutputGroup<&S::Calc>(ports)`: called by name from the sweep's runner,
  /// as DeclareVectorOutputPort<&S::Calc>'s (one call fewer per evaluation than through a std::function).
  template <auto Calc>
  std::vector<const OutputPort<Eigen::VectorXd>*> DeclareVectorOutputGroup(std::vector<std::pair<std::string, int>> ports,
                                                                          Dependencies depends_on = std::nullopt) {
    using S = typename GroupMemberOf<decltype(Calc)>::Class;
    static_assert(std::is_base_of_v<LeafSystem, S>,
                  "Calc must be a member function void (const Context&, Eigen::VectorXd* const*) const of this "
                  "block's class");
    static_assert(Calc != nullptr, "Calc must be a member function, not a null pointer");
    return AddVectorOutputGroup(std::move(ports), &RunNamedGroup<S, Calc>, {}, std::move(depends_on));
  }
  static constexpr int kMaxOutputGroupSize = 16;
  /// A vector output that is a copy of continuous-state entries [first, first + size) (a plant's q, an
  /// integrator's x): no user function to call, checked finite like every vector output; it depends on
  /// no input. Declare the continuous state first; throws std::invalid_argument naming the port if the
  /// range is not inside it.
  const OutputPort<Eigen::VectorXd>& DeclareStateOutputPort(std::string name, int first, int size);
  /// Declares that output `port` (with the rest of its group) reads neither the continuous state nor any
  /// input: its value is a function of time, numeric parameters and discrete and abstract state alone (a
  /// source's signal, a zero-order hold). A context then reuses the value while the time and those are
  /// unchanged: Runge–Kutta stages at one time (rk4's two midpoint stages; a step's end and the next
  /// step's start) compute it once. Its function must read nothing else (a counter, a wall clock, a file):
  /// it is not called again while those are unchanged. Throws std::invalid_argument naming the port if it
  /// may depend on an input (declare it with an empty dependency list) or copies continuous state.
  void DeclareOutputIndependentOfContinuousState(const OutputPortBase& port);
  /// An output carrying a T, whose storage starts as a copy of `model`.
  template <class T>
  const OutputPort<T>& DeclareAbstractOutputPort(std::string name, T model,
                                                 std::function<void(const Context&, T*)> calc,
                                                 Dependencies depends_on = std::nullopt) {
    RequireFunction(static_cast<bool>(calc), "output port '" + name + "'");
    const OutputPort<T>& port = AddOutputPort<T>(std::move(name), PortKind::kAbstract, 0);
    const int index = port.get_index();
    output_models_.push_back(std::make_unique<Value<T>>(std::move(model)));
    OutputCalc record;
    record.kind = OutputCalc::Kind::kAbstract;
    record.run = &RunAbstract;
    record.abstract = [calc = std::move(calc), index](const Context& c) {
      calc(c, &internal::ContextAccess::output_storage(c, index).template get_mutable_value<T>());
    };
    output_calcs_.push_back(std::move(record));
    output_dependencies_.push_back(std::move(depends_on));
    return port;
  }

  /// Continuous state of size initial.size(), starting at `initial`; optional entry names for messages.
  void DeclareContinuousState(const Eigen::VectorXd& initial, std::vector<std::string> names = {});
  /// A discrete-state group starting at `initial`; returns its index.
  int DeclareDiscreteState(const Eigen::VectorXd& initial);
  /// An abstract state of type T starting at `initial`; returns its index.
  template <class T>
  int DeclareAbstractState(T initial) {
    abstract_models_.push_back(std::make_unique<Value<T>>(std::move(initial)));
    return static_cast<int>(abstract_models_.size()) - 1;
  }
  /// A cache entry of type T (see Context::get_cache_entry); returns its index.
  template <class T>
  int DeclareCacheEntry(T model) {
    cache_models_.push_back(std::make_unique<Value<T>>(std::move(model)));
    return static_cast<int>(cache_models_.size()) - 1;
  }
  /// A named numeric parameter with a default, which is validated here; `validate` (optional) throws
  /// std::invalid_argument for a bad value, and the message reaches the caller after "system '<name>',
  /// parameter '<name>': ". Returns its index.
  int DeclareNumericParameter(std::string name, const Eigen::VectorXd& default_value,
                              std::function<void(const Eigen::VectorXd&)> validate = {});

  void DeclarePeriodicPublishEvent(double period, double offset, PublishHandler handler);
  void DeclarePeriodicDiscreteUpdateEvent(double period, double offset, DiscreteUpdateHandler handler);
  /// Runs once in Simulator::Initialize, after the initial outputs are computed (e.g. to refuse an
  /// initial state); a Failed status makes Initialize throw.
  void DeclareInitializationEvent(PublishHandler handler);
  /// Runs after every accepted integrator step, and once at the start of each segment: at initialization
  /// and when the caller moved the time or changed the continuous state between AdvanceTo calls (then
  /// Context::is_segment_start() is true: nothing was integrated since the handler last ran).
  void DeclarePerStepPublishEvent(PublishHandler handler);
  /// Runs at the start of each segment only, first of all its events (before the initialization events
  /// at Initialize, and before the periodic events due then and the per-step publishes): for state that
  /// must follow the clock when the caller moves it (a StepSource holds its initial value again before its
  /// step). Costs nothing after steps.
  void DeclareSegmentStartEvent(PublishHandler handler);
  /// `handler` may be empty (the crossing only ends the step there).
  void DeclareWitnessFunction(std::string name, WitnessDirection direction,
                              std::function<double(const Context&)> function, PublishHandler handler = {});

  /// Declares the fastest rate of this block's dynamics of one kind, as a function of its context (see
  /// RateKind): a decay in 1/s, an oscillation in rad/s. When the integrator takes fixed steps h,
  /// Simulator::Initialize (and set_integrator mid-run) evaluates it at the context as it is and refuses a
  /// run whose h · rate exceeds 90% of the method's stability bound on that axis
  /// (RungeKuttaIntegrator::real_stability_bound, imaginary_stability_bound), naming this system, `name`,
  /// the rate and the longest step that passes: an explicit method past its bound blows up, and near it
  /// chatters. The function may give the largest rate over the states the block expects to reach rather
  /// than at the context's own (a plant's over its configurations). It must return a number >= 0 (+∞ for one
  /// beyond the double range, which no fixed step follows).
  /// A necessary condition only: the rates of a loop closed around the block are not the block's own.
  void DeclareFastestRate(std::string name, RateKind kind, std::function<double(const Context&)> rate);

  /// Every Declare* method that takes a function (an output's, an event handler, a witness function) throws
  /// std::invalid_argument "system '<name>': the function of <what> is empty" for an empty one.
  void RequireFunction(bool given, const std::string& what) const;
  /// Throws std::invalid_argument "<block> '<name>': <method> was given the context of system '…'" unless
  /// `context` is this system's own (a block's accessors of its abstract state call it).
  void RequireOwnContext(const Context& context, const char* block, const char* method) const;
  /// The value of this block's own input `port` in `context`, the context the framework handed the block's
  /// function: InputPort::Eval without its check that the context is this system's (a block's functions
  /// read their inputs many times per evaluation). Throws std::logic_error naming the port if it has no
  /// value.
  template <class T>
  const T& EvalInput(const Context& context, const InputPort<T>& port) const {
    return internal::InputValue(context, port);
  }
  /// The value of this block's own numeric parameter `index` (as DeclareNumericParameter returned it) in
  /// `context`, the context the framework handed the block's function: Context::get_numeric_parameter
  /// without its index check (a block's functions read their parameters in every evaluation).
  const Eigen::VectorXd& EvalNumericParameter(const Context& context, int index) const {
    return internal::ContextAccess::numeric_parameter(context, index);
  }
  /// The value of vector input `i`; throws std::logic_error naming the port if it has none.
  const Eigen::VectorXd& EvalVectorInput(const Context& context, int i) const;
  template <class T>
  const T& EvalInputValue(const Context& context, int i) const {
    const AbstractValue* value = context.input_value(i);
    if (value == nullptr) ThrowInputHasNoValue(get_input_port(i));
    if (!value->holds<T>()) ThrowPortValueType(get_input_port(i), *value, typeid(T));
    return value->get_value<T>();
  }

  /// Leaves override: derivatives of their continuous state (default: none, or zero-size).
  virtual void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const;
  /// Leaves override to check the parameters of a context before it is simulated.
  virtual void DoValidateContext(const Context&) const {}

 private:
  void DispatchTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const final {
    CalcLeafTimeDerivatives(context, derivatives);
  }
  void DoBuildContext(Context& context) const override;
  void DoEvalOutput(const Context& context, int i) const final { CalcOutputInPlace(context, i); }
  std::string LocateFailure(const Context& context, const std::exception& failure, bool derivatives) const final;
  friend class Diagram;
  /// For LocateFailure (a diagram's too): computes output `i` (a group's first port), or for i = -1 the
  /// derivatives into `derivatives`, again. Returns its name ("system 'X' failed computing output 'y'") if
  /// it threw `failure` again (type and message), nullopt otherwise. Out of line, so that the hot loops'
  /// inlining is not disturbed.
  std::optional<std::string> FailsAgain(const Context& context, int i, Eigen::Ref<Eigen::VectorXd> derivatives,
                                        const std::exception& failure) const;
  /// Throws std::runtime_error naming the system, vector output `i` and the time: for a size other than the
  /// declared one (its function resized it) or, else, for its first NaN or infinite entry.
  /// Out of line and cold: RunNamedMember's flattening (under LTO, where its body is visible) keeps it a call.
#if defined(__GNUC__)
  [[noreturn, gnu::cold, gnu::noinline]] void ThrowBadOutput(const Context& context, int i) const;
#else
  [[noreturn]] void ThrowBadOutput(const Context& context, int i) const;
#endif
  /// DeclareVectorOutputGroup's body: the group's leader runs `run` (with `calc`, RunGroup's function).
  std::vector<const OutputPort<Eigen::VectorXd>*> AddVectorOutputGroup(std::vector<std::pair<std::string, int>> ports,
                                                                       OutputRunner run, VectorGroupCalc calc,
                                                                       Dependencies depends_on);
  /// Throws std::invalid_argument naming the port for a negative size or a dependency on a missing input.
  void CheckVectorOutput(const std::string& name, int size, const Dependencies& depends_on) const;
  /// Adds a vector output of `size` computed as `record` says (its function or member set, checked by the
  /// caller): the port, its storage model, its calc record and its dependencies.
  const OutputPort<Eigen::VectorXd>& AddVectorOutput(std::string name, int size, OutputCalc record,
                                                     Dependencies depends_on);

#if defined(__SSE2__)
  /// Per lane, all ones where the entry is NaN or ±Inf: its exponent bits, kept by a mask, equal the mask.
  static __m128d NonFiniteLanes(__m128d v) {
    const __m128d exponent = _mm_castsi128_pd(_mm_set1_epi64x(0x7FF0000000000000));
    return _mm_cmpeq_pd(_mm_and_pd(v, exponent), exponent);
  }
#endif
  struct OutputCalc {
    enum class Kind { kVector, kAbstract, kStateSlice, kGroup, kGroupMember };
    Kind kind = Kind::kVector;
    int first = 0, size = 0;                          // kStateSlice: the entries; kGroupMember: first = leader
                                                      // kGroup: size = number of ports, from this one on
    int declared_size = 0;                            // every vector kind: the port's size, copied here for the sweep
    bool independent_of_state = false;                // reused at an unchanged time (a group's leader only)
    VectorGroupCalc group;                            // kGroup
    VectorCalc vector;                                // kVector declared with a function object
    OutputRunner run = nullptr;                       // every kind: RunMember<S>, RunFunction, RunStateSlice, …
    unsigned char member[2 * sizeof(void*)] = {};      // kVector declared with a member function: its bytes
    std::function<void(const Context&)> abstract;     // kAbstract
  };
  std::vector<OutputCalc> output_calcs_;
  std::vector<std::unique_ptr<AbstractValue>> output_models_;
  std::vector<Dependencies> output_dependencies_;
  Eigen::VectorXd initial_continuous_state_;
  std::vector<std::string> continuous_state_names_;
  std::vector<Eigen::VectorXd> initial_discrete_state_;
  std::vector<std::unique_ptr<AbstractValue>> abstract_models_;
  std::vector<std::unique_ptr<AbstractValue>> cache_models_;
  std::vector<std::string> parameter_names_;
  std::vector<Eigen::VectorXd> parameter_defaults_;
  std::vector<std::function<void(const Eigen::VectorXd&)>> parameter_validators_;
  std::vector<PeriodicEventDeclaration> periodic_events_;
  std::vector<PublishHandler> per_step_events_;
  std::vector<PublishHandler> segment_start_events_;
  std::vector<PublishHandler> initialization_events_;
  std::vector<WitnessDeclaration> witnesses_;
  std::vector<FastestRateDeclaration> fastest_rates_;
};

}  // namespace kappa

#undef KAPPA_FLATTEN
