#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/eigen_settings.h"

#include "kappa/framework/value.h"

namespace kappa {

class System;
class LeafSystem;
class Diagram;
namespace internal {
struct ContextAccess;
}  // namespace internal

/// Everything that changes during a simulation of one system: time, continuous state, discrete state,
/// abstract state, numeric parameters, fixed input values, and the storage of computed outputs.
///
/// A diagram's context holds one contiguous continuous-state vector; the context of each subsystem sees
/// its segment of it through an Eigen::Map (no copy). Contexts are created by System::CreateDefaultContext
/// and are tied to the system that made them. Mutating accessors mark computed outputs out of date.
class Context {
 public:
  using VectorMap = Eigen::Map<Eigen::VectorXd>;
  using ConstVectorMap = Eigen::Map<const Eigen::VectorXd>;

  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
  ~Context();

  /// The system this context belongs to.
  const System& get_system() const { return *system_; }

  /// Simulated time in seconds.
  double get_time() const { return *time_; }
  void SetTime(double t);

  /// This system's continuous state (a segment of the root context's vector).
  ConstVectorMap get_continuous_state() const { return ConstVectorMap(xc_, nxc_); }
  /// A writable view of it; taking it marks the outputs out of date. Write through it before evaluating
  /// anything: a write made after an output was evaluated goes unseen (the output keeps its value), so take
  /// the view again, or use SetContinuousState, for each change.
  VectorMap get_mutable_continuous_state();
  int num_continuous_states() const { return nxc_; }
  /// Copies `x` into the continuous state; throws std::invalid_argument if the size differs.
  void SetContinuousState(const Eigen::Ref<const Eigen::VectorXd>& x);
  /// Sets time and the whole continuous state at once (what integrators do between stages).
  void SetTimeAndContinuousState(double t, const Eigen::Ref<const Eigen::VectorXd>& x) {
    // An integrator writing its stages into this state passes the state itself: nothing to copy.
    if (x.data() != xc_ || x.size() != nxc_) CopyContinuousState(x);
    *time_ = t;
    InvalidateTimeOrContinuousState();
  }

  /// Discrete state group `i` of a leaf system.
  int num_discrete_state_groups() const { return static_cast<int>(discrete_.size()); }
  const Eigen::VectorXd& get_discrete_state(int i) const;
  /// As get_mutable_continuous_state: a reference kept past an evaluation and written then goes unseen.
  Eigen::VectorXd& get_mutable_discrete_state(int i);

  /// Abstract state `i` of a leaf system, as a T. Throws std::logic_error naming the system, the state and
  /// both types on a type mismatch.
  int num_abstract_states() const { return static_cast<int>(abstract_.size()); }
  template <class T>
  const T& get_abstract_state(int i) const {
    const AbstractValue& value = abstract_at(i);
    if (!value.holds<T>()) ThrowAbstractStateType(i, typeid(T));
    return value.get_value<T>();
  }
  /// (The same holds for a reference kept from here.)
  template <class T>
  T& get_mutable_abstract_state(int i) {
    AbstractValue& value = mutable_abstract_at(i);
    if (!value.holds<T>()) ThrowAbstractStateType(i, typeid(T));
    return value.get_mutable_value<T>();
  }

  /// Cache entry `i` of a leaf system: scratch a block fills while computing one output and reads back in
  /// another computation at the same context (e.g. terms shared by an output and the derivatives). Stamp
  /// it with version() when filling it: it is fresh while version() is unchanged. Mutable through a const
  /// context on purpose: filling it changes no state. Throws std::out_of_range naming the system for an
  /// entry that does not exist, std::logic_error naming both types for one that is not a T.
  template <class T>
  T& get_cache_entry(int i) const {
    if (static_cast<std::size_t>(i) >= cache_.size()) ThrowNoIndex("cache entries", i, cache_.size());
    return cache_[i]->get_mutable_value<T>();
  }

  /// Numeric parameter `i` of a leaf system.
  int num_numeric_parameters() const { return static_cast<int>(parameters_.size()); }
  const Eigen::VectorXd& get_numeric_parameter(int i) const {
    if (static_cast<unsigned>(i) >= parameters_.size()) ThrowNoParameter(i);
    return parameters_[static_cast<std::size_t>(i)];
  }
  /// Sets numeric parameter `i`; throws std::invalid_argument naming the parameter if the size differs or
  /// a value is not finite, and whatever the system's own validation throws.
  void SetNumericParameter(int i, const Eigen::Ref<const Eigen::VectorXd>& value);

  /// Gives input port `i` of this context's system a fixed vector value, so that it can be evaluated
  /// without a diagram. Throws std::invalid_argument naming the port on a size or kind mismatch or a NaN
  /// or infinite entry.
  void FixInputPortValue(int i, const Eigen::Ref<const Eigen::VectorXd>& value);
  /// Gives input port `i` a fixed value of any type. Throws std::invalid_argument on a type mismatch.
  void FixInputPortAbstractValue(int i, const AbstractValue& value);
  template <class T>
  void FixInputPortTypedValue(int i, const T& value) {
    FixInputPortAbstractValue(i, Value<T>(value));
  }
  /// The value feeding input port `i`, or nullptr when there is none. Throws std::out_of_range naming the
  /// system for an index it does not have (as do output_storage and subcontext).
  const AbstractValue* input_value(int i) const {
    if (static_cast<std::size_t>(i) >= inputs_.size()) ThrowNoIndex("input ports", i, inputs_.size());
    return inputs_[static_cast<std::size_t>(i)];
  }

  /// Storage of output port `i` of a leaf system (computed by the system, not by callers).
  AbstractValue& output_storage(int i) {
    if (static_cast<std::size_t>(i) >= outputs_.size()) ThrowNoIndex("output ports", i, outputs_.size());
    return *outputs_[static_cast<std::size_t>(i)];
  }
  const AbstractValue& output_storage(int i) const { return const_cast<Context&>(*this).output_storage(i); }
  int num_outputs() const { return static_cast<int>(outputs_.size()); }

  /// Subcontexts of a diagram's subsystems, in the order they were added.
  int num_subcontexts() const { return static_cast<int>(children_.size()); }
  Context& subcontext(int i) {
    if (static_cast<std::size_t>(i) >= children_.size()) ThrowNoIndex("subcontexts", i, children_.size());
    return *children_[static_cast<std::size_t>(i)];
  }
  const Context& subcontext(int i) const { return const_cast<Context&>(*this).subcontext(i); }

  /// True when the cached outputs of the whole (root) context reflect the current time, state, parameters
  /// and inputs.
  bool outputs_current() const { return root_->outputs_current_; }
  void set_outputs_current(bool current) const { root_->outputs_current_ = current; }
  /// Marks every cached output of the root context out of date. Called on a leaf's context (as its mutable
  /// accessors do), it also tells that leaf's outputs declared independent of the continuous state that
  /// something they may read changed; called on a diagram's, it tells every leaf's.
  void Invalidate() const {
    root_->outputs_current_ = false;
    ++root_->version_;
    ++(is_diagram_ ? root_->shared_version_ : own_version_);
  }
  /// A number that changes whenever time, state, parameters or inputs of the root context may have changed:
  /// a cache entry stamped with it is fresh while it is unchanged.
  unsigned long version() const { return root_->version_; }
  /// A number that changes whenever anything but the time and the continuous state that this (leaf)
  /// context's outputs may read may have changed: its own parameters, discrete or abstract state or fixed
  /// inputs, or anything a diagram's context was invalidated for. With the time, it says when an output
  /// declared independent of the continuous state may be reused (see
  /// LeafSystem::DeclareOutputIndependentOfContinuousState). A logger appending to its own abstract state
  /// leaves a source's outputs reusable. A reference taken from a mutable accessor must not be written after
  /// an output was evaluated: take it again (the simulator invalidates a leaf's context after each of its
  /// event handlers).
  unsigned long non_continuous_version() const { return own_version_ + root_->shared_version_; }

  /// The root context's flat list of leaf contexts (in the root diagram's leaf order); for a leaf root it
  /// holds just itself.
  const std::vector<Context*>& leaf_contexts() const { return root_->leaves_; }
  bool is_root() const { return root_ == this; }

  /// True while the simulator runs the events of a segment's start: at Initialize(), and in AdvanceTo when
  /// the caller moved the time or changed the continuous state since the last call. A segment is a stretch
  /// of time integrated without a break; a per-step handler that sums over time (a monitor's violation
  /// duration) must not count the gap before a segment's start. False at the end of every step.
  bool is_segment_start() const { return root_->segment_start_; }

 private:
  friend class System;
  friend class LeafSystem;
  friend class Diagram;
  friend struct internal::ContextAccess;

  Context(const System* system, Context* root, double* xc, int nxc);
  [[noreturn]] void ThrowNoParameter(int i) const;
  [[noreturn]] void ThrowNoIndex(const char* what, int i, std::size_t count) const;
  [[noreturn]] void ThrowAbstractStateType(int i, const std::type_info& requested) const;
  /// Copies `x` into the continuous state; throws std::invalid_argument naming the system if the size differs.
  void CopyContinuousState(const Eigen::Ref<const Eigen::VectorXd>& x);
  const AbstractValue& abstract_at(int i) const;
  AbstractValue& mutable_abstract_at(int i);
  void SetInputSource(int i, const AbstractValue* source);
  /// Invalidate for a change of the time or the continuous state alone.
  void InvalidateTimeOrContinuousState() const {
    root_->outputs_current_ = false;
    ++root_->version_;
  }
  /// When an output declared independent of the continuous state was last computed (leaf contexts).
  struct OutputStamp {
    unsigned long version = ~0ul;  // non_continuous_version() then; ~0ul: never, or its computation threw
    std::uint64_t time_bits = 0;   // the time's bits (a function of t may tell -0.0 from +0.0)
  };

  const System* system_;
  Context* root_;
  double own_time_ = 0.0;
  double* time_;
  Eigen::VectorXd xc_storage_;  // only the root owns storage
  double* xc_;
  int nxc_;
  std::vector<Eigen::VectorXd> discrete_;
  std::vector<std::unique_ptr<AbstractValue>> abstract_;
  std::vector<std::unique_ptr<AbstractValue>> cache_;
  std::vector<Eigen::VectorXd> parameters_;
  std::vector<const AbstractValue*> inputs_;
  std::vector<std::unique_ptr<AbstractValue>> fixed_inputs_;
  std::vector<std::unique_ptr<AbstractValue>> owned_outputs_;
  std::vector<AbstractValue*> outputs_;  // a leaf's own storage, or a diagram's exported leaf outputs
  std::vector<Eigen::VectorXd*> vector_outputs_;  // leaf: each output's vector in outputs_ (null for a typed one)
  mutable std::vector<OutputStamp> output_stamps_;  // leaf: per output port
  std::vector<std::unique_ptr<Context>> children_;
  std::vector<Context*> leaves_;  // root only
  mutable bool outputs_current_ = false;
  mutable unsigned long version_ = 0;
  // Both only grow, so their sum (non_continuous_version) changes whenever either does.
  mutable unsigned long own_version_ = 0;     // this context's own time-free changes (leaf contexts)
  mutable unsigned long shared_version_ = 0;  // root only: invalidations of a diagram's context
  bool is_diagram_ = false;
  bool segment_start_ = false;  // root only
  mutable bool evaluating_ = false;  // root only: a sweep or a derivative evaluation is running blocks' code
};

namespace internal {
/// Unchecked reads for the framework's own sweeps, whose indices come from the system's declarations (the
/// public accessors check theirs).
struct ContextAccess {
  static const AbstractValue* input_value(const Context& c, int i) { return c.inputs_[static_cast<std::size_t>(i)]; }
  /// Where input `i` reads its value (LeafSystem::CheckOutputsReadOnlyTheirDependencies swaps in a copy).
  static const AbstractValue*& input_source(Context& c, int i) { return c.inputs_[static_cast<std::size_t>(i)]; }
  static AbstractValue& output_storage(const Context& c, int i) { return *c.outputs_[static_cast<std::size_t>(i)]; }
  /// A leaf's output vectors from output `first` on, one pointer per output (an output group's, in order).
  static Eigen::VectorXd* const* vector_outputs(const Context& c, int first) {
    return c.vector_outputs_.data() + first;
  }
  static Context::OutputStamp& output_stamp(const Context& c, int i) { return c.output_stamps_[static_cast<std::size_t>(i)]; }
  static const Eigen::VectorXd& numeric_parameter(const Context& c, int i) { return c.parameters_[static_cast<std::size_t>(i)]; }
  /// The simulator marks the events it runs at a segment's start (see Context::is_segment_start).
  static void set_segment_start(Context& root, bool start) { root.root_->segment_start_ = start; }
  static const Context& root(const Context& c) { return *c.root_; }
  /// True while blocks' functions run inside an evaluation of the root's outputs or derivatives (see
  /// Evaluating), where a port's stored value is the one to read: bringing the outputs up to date from
  /// there would run the evaluation inside itself.
  static bool evaluating(const Context& c) { return c.root_->evaluating_; }
  /// Marks, while it lives, an evaluation of `c`'s root (a sweep, derivatives, a dependency check).
  class Evaluating {
   public:
    explicit Evaluating(const Context& c) : root_(*c.root_), before_(root_.evaluating_) { root_.evaluating_ = true; }
    ~Evaluating() { root_.evaluating_ = before_; }
    Evaluating(const Evaluating&) = delete;
    Evaluating& operator=(const Evaluating&) = delete;

   private:
    const Context& root_;
    bool before_;
  };
};
}  // namespace internal

}  // namespace kappa
