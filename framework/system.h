#pragma once

#include <memory>
#include <exception>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/context.h"
#include "kappa/framework/eigen_settings.h"
#include "kappa/framework/port.h"

namespace kappa {

/// The interface shared by leaf systems and diagrams: named ports, continuous state, outputs and
/// derivatives evaluated on a Context. Public methods check their arguments and throw; subclasses
/// implement the protected Do* hooks.
class System {
 public:
  System(const System&) = delete;
  System& operator=(const System&) = delete;
  virtual ~System();

  /// The system's name, unique within its diagram and without '/' (DiagramBuilder::Build refuses both). Empty
  /// until set; a DiagramBuilder names unnamed systems.
  const std::string& get_name() const { return name_; }
  void set_name(std::string name) { name_ = std::move(name); }
  /// The system's name for messages: its path below the outermost diagram it is part of, as
  /// Diagram::leaves() names it ("axis_y/sensor": two instances of one sub-diagram are told apart), or for
  /// a system in no diagram its name, or its C++ type if unnamed.
  std::string GetDescription() const;
  /// The diagram this system is a subsystem of (set when one is built from it), or nullptr.
  const System* get_parent() const { return parent_; }

  int num_input_ports() const { return static_cast<int>(inputs_.size()); }
  int num_output_ports() const { return static_cast<int>(outputs_.size()); }
  /// Port `i`; throws std::out_of_range naming the system and the index.
  const InputPortBase& get_input_port(int i) const;
  const OutputPortBase& get_output_port(int i) const;
  /// Port by name; throws std::invalid_argument listing the system's port names if there is none.
  const InputPortBase& GetInputPort(const std::string& name) const;
  const OutputPortBase& GetOutputPort(const std::string& name) const;

  /// Size of the continuous state.
  int num_continuous_states() const { return num_continuous_states_; }

  /// A context holding this system's default state, parameters and no input values.
  std::unique_ptr<Context> CreateDefaultContext() const;

  /// Writes ẋ at `context` into `derivatives` (size num_continuous_states()). Throws std::runtime_error
  /// naming the system, the state entry and the time if an entry is NaN or infinite.
  void CalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const;

  /// Computes output port `i` at `context` and returns a reference to its storage in the context.
  const AbstractValue& EvalOutput(const Context& context, int i) const;
  /// EvalOutput for a vector port.
  const Eigen::VectorXd& EvalVectorOutput(const Context& context, int i) const;
  /// EvalOutput's value as a T. Throws std::logic_error naming the port and both types if it carries
  /// another (EvalOutput(...).get_value<T>() can name only the types). OutputPort<T>::Eval is the typed
  /// form, for a port whose type is known where it is declared.
  template <class T>
  const T& EvalOutputValue(const Context& context, int i) const;

  /// Brings every output of `context` (a root context) up to date, in dependency order. Throws
  /// std::runtime_error naming the system, port and entry if a vector output is NaN or infinite.
  virtual void EvalAllOutputs(const Context& context) const = 0;

  /// True when output `output` depends directly on input `input` (not only through state).
  virtual bool HasDirectFeedthrough(int input, int output) const = 0;

  virtual bool is_diagram() const { return false; }

 protected:
  System() = default;

  template <class T>
  const InputPort<T>& AddInputPort(std::string name, PortKind kind, int size, bool optional) {
    CheckNewPortName(name, true);
    auto port = std::make_unique<InputPort<T>>(this, num_input_ports(), name, kind, size, &typeid(T), optional);
    const InputPort<T>& ref = *port;
    inputs_.push_back(std::move(port));
    input_index_.emplace(std::move(name), ref.get_index());  // once the port is there (a throw left a ghost)
    return ref;
  }
  template <class T>
  const OutputPort<T>& AddOutputPort(std::string name, PortKind kind, int size) {
    CheckNewPortName(name, false);
    auto port = std::make_unique<OutputPort<T>>(this, num_output_ports(), name, kind, size, &typeid(T));
    const OutputPort<T>& ref = *port;
    outputs_.push_back(std::move(port));
    output_index_.emplace(std::move(name), ref.get_index());
    return ref;
  }
  /// An untyped port with the kind, size and type of `like` (a diagram's exported ports).
  const InputPortBase& AddInputPortLike(std::string name, const InputPortBase& like);
  const OutputPortBase& AddOutputPortLike(std::string name, const OutputPortBase& like);
  void set_num_continuous_states(int n) { num_continuous_states_ = n; }
  /// Throws std::invalid_argument naming the system and `name` if it is empty or taken by a port of this
  /// direction (AddInputPort and AddOutputPort call it; a declaration of several ports calls it first).
  void CheckNewPortName(const std::string& name, bool input) const;

  /// Fills a freshly made context (its xc_ already points at its segment of the root vector).
  virtual void DoBuildContext(Context& context) const = 0;
  /// Computes and checks derivatives (leaf: the block's math; diagram: every leaf's segment).
  virtual void DispatchTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const = 0;
  /// After an evaluation at `context` (a root context of this system) threw `failure`: computes again, one
  /// at a time and in evaluation order, what that evaluation computes (with `derivatives`, the outputs the
  /// derivatives need and then the derivatives; otherwise every output), and returns "system 'X' failed
  /// computing output 'y'" (or "... its derivatives") for the first that throws the same exception (type
  /// and message), or "" if none does (a block that threw once only). The simulator names a block's own
  /// exception this way, after the fact, so that evaluations pay nothing for it.
  virtual std::string LocateFailure(const Context& context, const std::exception& failure, bool derivatives) const = 0;
  virtual void DoEvalOutput(const Context& context, int i) const = 0;
  /// Hook run once the whole root context exists (a diagram wires its leaves here).
  virtual void DoFinalizeRootContext(Context& root) const;
  /// Hook run when input `i` of `context` gets a new source (a diagram forwards it to its leaves).
  virtual void DoSetInputSource(Context&, int, const AbstractValue*) const {}
  /// Hook of a root system, run before input `i` of its subcontext `subcontext` is fixed: a diagram refuses
  /// an input it feeds itself (a connection or one of its own inputs) and any input of a nested diagram.
  virtual void DoCheckSubcontextInputFixable(const Context& /*root*/, const Context& /*subcontext*/, int /*i*/) const {}

  // Context construction helpers for subclasses (Context's constructor is private to System).
  static std::unique_ptr<Context> MakeSubcontext(const System& system, Context& root, double* xc);
  static void BuildContext(const System& system, Context& context) { system.DoBuildContext(context); }

 private:
  friend class Context;
  // Its derivative function calls DispatchTimeDerivatives directly, skipping CalcTimeDerivatives' checks at
  // every stage: its constructor checked that the context is a root context of the system, and the
  // integrator's vectors are sized from the system's state when it starts the integrator.
  friend class Simulator;
  friend class Diagram;  // sets parent_

  std::string name_;
  const System* parent_ = nullptr;
  std::vector<std::unique_ptr<InputPortBase>> inputs_;
  std::vector<std::unique_ptr<OutputPortBase>> outputs_;
  // Port name -> index: a scan of the ports per new one made a diagram of 50000 exported outputs take 5 s.
  std::unordered_map<std::string, int> input_index_, output_index_;
  int num_continuous_states_ = 0;
};

[[noreturn]] void ThrowInputHasNoValue(const InputPortBase& port);
/// Throws std::logic_error naming `port`, the type of its `value` and the `requested` one.
[[noreturn]] void ThrowPortValueType(const PortBase& port, const AbstractValue& value, const std::type_info& requested);
/// Throws std::invalid_argument naming `port` and the system `context` belongs to.
[[noreturn]] void ThrowContextOfAnotherSystem(const PortBase& port, const Context& context);

namespace internal {
/// The system `context` belongs to, for a message about a context given to `expected`, another system:
/// "system 'pd'", or, where both go by one name (two instances of one diagram), "another system named
/// 'pd' (a context belongs to the system object that created it)".
std::string ContextOwner(const System& expected, const Context& context);
/// True for an exception of a standard type itself (std::runtime_error, std::invalid_argument, …, not a
/// subclass) whose message does not name its system already ("system '…"): one a block threw on its own,
/// which RethrowNamingSystem can name without changing its type.
bool IsNameable(const std::exception& e);
/// Rethrows the exception being handled (call it from a catch block), a block's own, with `where` (the
/// system, what it was computing, the time) put before its message: "<where>: <message>", as the same
/// type, so that a caller's catch still matches. An exception that is not IsNameable passes as it is.
[[noreturn]] void RethrowNamingSystem(const std::string& where);

/// The value of `port` in `context`, which must be a context of the port's system (not checked here);
/// throws std::logic_error naming the port if it has none. InputPort::Eval and LeafSystem::EvalInput.
template <class T>
const T& InputValue(const Context& context, const InputPort<T>& port) {
  const AbstractValue* value = ContextAccess::input_value(context, port.get_index());
  if (value == nullptr) ThrowInputHasNoValue(port);
  return static_cast<const Value<T>*>(value)->get();
}
}  // namespace internal

template <class T>
const T& InputPort<T>::Eval(const Context& context) const {
  if (&context.get_system() != &get_system()) ThrowContextOfAnotherSystem(*this, context);
  if (!context.is_root() && !context.outputs_current() && !internal::ContextAccess::evaluating(context)) {
    // A subsystem's input is another subsystem's output: bring the diagram up to date first (as EvalOutput
    // does), or this would read the value from before a change of the state, or the zeros of a context
    // never evaluated.
    const Context& root = internal::ContextAccess::root(context);
    root.get_system().EvalAllOutputs(root);
  }
  return internal::InputValue(context, *this);
}

template <class T>
const T& System::EvalOutputValue(const Context& context, int i) const {
  const AbstractValue& value = EvalOutput(context, i);
  if (!value.holds<T>()) ThrowPortValueType(get_output_port(i), value, typeid(T));
  return value.get_value<T>();
}

template <class T>
const T& OutputPort<T>::Eval(const Context& context) const {
  return get_system().EvalOutput(context, get_index()).template get_value<T>();
}

}  // namespace kappa
