#pragma once

#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "framework/event.h"
#include "framework/system.h"

namespace kappa {

/// A block written by hand: it declares its ports, state, parameters, events and feedthrough in its
/// constructor (Declare* methods) and implements its math in the functions it registers.
class LeafSystem : public System {
 public:
  using VectorCalc = std::function<void(const Context&, Eigen::VectorXd*)>;
  /// Input-port indices an output depends on directly; std::nullopt means "all inputs".
  using Dependencies = std::optional<std::vector<int>>;

  ~LeafSystem() override;

  void EvalAllOutputs(const Context& context) const override;
  bool HasDirectFeedthrough(int input, int output) const override;
  /// The input ports output `output` depends on directly, resolved (never "all").
  std::vector<int> GetDirectFeedthroughInputs(int output) const;

  /// Computes output `i` into its storage in `context` and checks that a vector output is finite
  /// (used by diagrams' sweeps; callers normally use EvalOutput).
  void CalcOutputInPlace(const Context& context, int i) const { DoEvalOutput(context, i); }
  /// Computes this leaf's derivatives into `derivatives` and checks them: throws std::runtime_error
  /// naming the system, the state entry and the time for a NaN or infinite entry.
  void CalcLeafTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const;

  const std::vector<PeriodicEventDeclaration>& periodic_events() const { return periodic_events_; }
  const std::vector<PublishHandler>& per_step_publish_events() const { return per_step_events_; }
  const std::vector<WitnessDeclaration>& witness_functions() const { return witnesses_; }
  const std::vector<PublishHandler>& initialization_events() const { return initialization_events_; }
  /// Name of continuous-state entry `i` (e.g. "theta_hat[1]") for messages; "x[i]" if none was given.
  std::string GetContinuousStateName(int i) const;
  /// Name of numeric parameter `i`.
  const std::string& GetNumericParameterName(int i) const { return parameter_names_[i]; }
  /// Index of the numeric parameter called `name`; throws std::invalid_argument listing the names.
  int GetNumericParameterIndex(const std::string& name) const;
  /// Checks a context's parameters and values before a simulation; blocks override DoValidateContext.
  void ValidateContext(const Context& context) const { DoValidateContext(context); }
  /// Checks a candidate value of numeric parameter `i`; throws std::invalid_argument naming it.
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
    const S* self = static_cast<const S*>(this);
    return DeclareVectorOutputPort(
        std::move(name), size, [self, calc](const Context& c, Eigen::VectorXd* y) { (self->*calc)(c, y); },
        std::move(depends_on));
  }
  /// An output carrying a T, whose storage starts as a copy of `model`.
  template <class T>
  const OutputPort<T>& DeclareAbstractOutputPort(std::string name, T model,
                                                 std::function<void(const Context&, T*)> calc,
                                                 Dependencies depends_on = std::nullopt) {
    const OutputPort<T>& port = AddOutputPort<T>(std::move(name), PortKind::kAbstract, 0);
    const int index = port.get_index();
    output_models_.push_back(std::make_unique<Value<T>>(std::move(model)));
    vector_calcs_.emplace_back();
    output_calcs_.push_back([calc = std::move(calc), index](const Context& c) {
      calc(c, &const_cast<Context&>(c).output_storage(index).template get_mutable_value<T>());
    });
    output_dependencies_.push_back(std::move(depends_on));
    output_is_vector_.push_back(0);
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
  /// A named numeric parameter with a default; `validate` (optional) throws std::invalid_argument naming
  /// the parameter for a bad value. Returns its index.
  int DeclareNumericParameter(std::string name, const Eigen::VectorXd& default_value,
                              std::function<void(const Eigen::VectorXd&)> validate = {});

  void DeclarePeriodicPublishEvent(double period, double offset, PublishHandler handler);
  void DeclarePeriodicDiscreteUpdateEvent(double period, double offset, DiscreteUpdateHandler handler);
  /// Runs once in Simulator::Initialize, after the initial outputs are computed (e.g. to refuse an
  /// initial state); a Failed status makes Initialize throw.
  void DeclareInitializationEvent(PublishHandler handler);
  /// Runs after every accepted integrator step (and once at initialization).
  void DeclarePerStepPublishEvent(PublishHandler handler);
  void DeclareWitnessFunction(std::string name, WitnessDirection direction,
                              std::function<double(const Context&)> function, PublishHandler handler = {});

  /// The value of vector input `i`; throws std::logic_error naming the port if it has none.
  const Eigen::VectorXd& EvalVectorInput(const Context& context, int i) const;
  template <class T>
  const T& EvalInputValue(const Context& context, int i) const {
    const AbstractValue* value = context.input_value(i);
    if (value == nullptr) ThrowInputHasNoValue(get_input_port(i));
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
  void DoEvalOutput(const Context& context, int i) const override;
  [[noreturn]] void ThrowNonFiniteOutput(const Context& context, int i) const;

  std::vector<std::function<void(const Context&)>> output_calcs_;  // abstract outputs
  std::vector<VectorCalc> vector_calcs_;                            // vector outputs
  std::vector<std::unique_ptr<AbstractValue>> output_models_;
  std::vector<Dependencies> output_dependencies_;
  Eigen::VectorXd initial_continuous_state_;
  std::vector<std::string> continuous_state_names_;
  std::vector<Eigen::VectorXd> initial_discrete_state_;
  std::vector<std::unique_ptr<AbstractValue>> abstract_models_;
  std::vector<std::unique_ptr<AbstractValue>> cache_models_;
  std::vector<char> output_is_vector_;
  std::vector<std::string> parameter_names_;
  std::vector<Eigen::VectorXd> parameter_defaults_;
  std::vector<std::function<void(const Eigen::VectorXd&)>> parameter_validators_;
  std::vector<PeriodicEventDeclaration> periodic_events_;
  std::vector<PublishHandler> per_step_events_;
  std::vector<PublishHandler> initialization_events_;
  std::vector<WitnessDeclaration> witnesses_;
};

}  // namespace kappa
