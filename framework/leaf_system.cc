#include "kappa/framework/leaf_system.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <typeinfo>

#include <fmt/format.h>

namespace kappa {

LeafSystem::~LeafSystem() = default;

const InputPort<Eigen::VectorXd>& LeafSystem::DeclareVectorInputPort(std::string name, int size, bool optional) {
  if (size < 0) {
    throw std::invalid_argument(
        fmt::format("system '{}': vector input port '{}' needs a size >= 0, got {}", GetDescription(), name, size));
  }
  return AddInputPort<Eigen::VectorXd>(std::move(name), PortKind::kVector, size, optional);
}

const OutputPort<Eigen::VectorXd>& LeafSystem::DeclareVectorOutputPort(std::string name, int size, VectorCalc calc,
                                                                       Dependencies depends_on) {
  CheckVectorOutput(name, size, depends_on);
  RequireFunction(static_cast<bool>(calc), fmt::format("output port '{}'", name));
  OutputCalc record;
  record.vector = std::move(calc);
  return AddVectorOutput(std::move(name), size, std::move(record), std::move(depends_on));
}

const OutputPort<Eigen::VectorXd>& LeafSystem::AddVectorOutput(std::string name, int size, OutputCalc record,
                                                               Dependencies depends_on) {
  const OutputPort<Eigen::VectorXd>& port = AddOutputPort<Eigen::VectorXd>(std::move(name), PortKind::kVector, size);
  output_models_.push_back(std::make_unique<Value<Eigen::VectorXd>>(Eigen::VectorXd::Zero(size)));
  record.kind = OutputCalc::Kind::kVector;
  if (record.run == nullptr) record.run = &RunFunction;  // else a member's RunMember<S> or RunNamedMember<S, Calc>
  record.declared_size = size;
  output_calcs_.push_back(std::move(record));
  output_dependencies_.push_back(std::move(depends_on));
  return port;
}

void LeafSystem::CheckVectorOutput(const std::string& name, int size, const Dependencies& depends_on) const {
  if (size < 0) {
    throw std::invalid_argument(
        fmt::format("system '{}': vector output port '{}' needs a size >= 0, got {}", GetDescription(), name, size));
  }
  if (!depends_on) return;
  for (int i : *depends_on) {
    if (i < 0 || i >= num_input_ports()) {
      throw std::invalid_argument(fmt::format(
          "system '{}': output port '{}' is declared to depend on input port {}, which does not exist (declare "
          "inputs before the outputs that depend on them)",
          GetDescription(), name, i));
    }
  }
}

std::vector<const OutputPort<Eigen::VectorXd>*> LeafSystem::DeclareVectorOutputGroup(
    std::vector<std::pair<std::string, int>> ports, VectorGroupCalc calc, Dependencies depends_on) {
  if (!calc) throw std::invalid_argument(fmt::format("system '{}': the output group's function is empty", GetDescription()));
  return AddVectorOutputGroup(std::move(ports), &RunGroup, std::move(calc), std::move(depends_on));
}

std::vector<const OutputPort<Eigen::VectorXd>*> LeafSystem::AddVectorOutputGroup(
    std::vector<std::pair<std::string, int>> ports, OutputRunner run, VectorGroupCalc calc, Dependencies depends_on) {
  if (ports.empty() || static_cast<int>(ports.size()) > kMaxOutputGroupSize) {
    throw std::invalid_argument(fmt::format("system '{}': an output group needs 1 to {} ports, got {}", GetDescription(),
                                            kMaxOutputGroupSize, ports.size()));
  }
  // Every check before the first port is added: a group is declared whole or not at all.
  for (size_t k = 0; k < ports.size(); ++k) {
    const auto& [name, size] = ports[k];
    CheckVectorOutput(name, size, depends_on);
    CheckNewPortName(name, /*input=*/false);
    for (size_t j = 0; j < k; ++j) {
      if (ports[j].first == name) {
        throw std::invalid_argument(
            fmt::format("system '{}': output group names port '{}' twice", GetDescription(), name));
      }
    }
  }
  const int leader = num_output_ports();
  std::vector<const OutputPort<Eigen::VectorXd>*> result;
  for (auto& [name, size] : ports) {
    result.push_back(&AddOutputPort<Eigen::VectorXd>(std::move(name), PortKind::kVector, size));
    output_models_.push_back(std::make_unique<Value<Eigen::VectorXd>>(Eigen::VectorXd::Zero(size)));
    OutputCalc record;
    record.declared_size = size;
    if (result.size() == 1) {
      record.kind = OutputCalc::Kind::kGroup;
      record.run = run;
      record.size = static_cast<int>(ports.size());
      record.group = std::move(calc);
    } else {
      record.kind = OutputCalc::Kind::kGroupMember;
      record.run = &RunGroupMember;
      record.first = leader;
    }
    output_calcs_.push_back(std::move(record));
    output_dependencies_.push_back(depends_on);
  }
  return result;
}

void LeafSystem::RunFunction(const LeafSystem& self, const Context& context, int i) {
  Eigen::VectorXd& y = VectorStorage(context, i);
  self.output_calcs_[i].vector(context, &y);
  self.CheckVectorOutputValue(context, i, y);
}

void LeafSystem::RunStateSlice(const LeafSystem& self, const Context& context, int i) {
  const OutputCalc& calc = self.output_calcs_[i];
  if (!CopyFinite(context.get_continuous_state().data() + calc.first, calc.size, VectorStorage(context, i).data())) {
    self.ThrowBadOutput(context, i);
  }
}

void LeafSystem::RunGroupMember(const LeafSystem& self, const Context& context, int i) {
  self.CalcOutputInPlace(context, self.output_calcs_[i].first);
}

void LeafSystem::RunAbstract(const LeafSystem& self, const Context& context, int i) {
  self.output_calcs_[i].abstract(context);
}

void LeafSystem::RunGroup(const LeafSystem& self, const Context& context, int first) {
  RunGroupWith(self, context, first,
               [&](Eigen::VectorXd* const* outputs) { self.output_calcs_[first].group(context, outputs); });
}

void LeafSystem::DeclareOutputIndependentOfContinuousState(const OutputPortBase& port) {
  const int i = port.get_index();
  if (i < 0 || i >= num_output_ports() || &get_output_port(i) != &port) {
    throw std::invalid_argument(fmt::format(
        "system '{}': DeclareOutputIndependentOfContinuousState was given output port '{}', which is not one of its own",
        GetDescription(), port.get_name()));
  }
  const int leader = GetOutputGroupLeader(i);
  OutputCalc& calc = output_calcs_[leader];
  if (calc.kind == OutputCalc::Kind::kStateSlice) {
    throw std::invalid_argument(fmt::format(
        "system '{}': output port '{}' copies continuous state; it cannot be declared independent of it",
        GetDescription(), port.get_name()));
  }
  const Dependencies& depends_on = output_dependencies_[leader];
  if (!depends_on || !depends_on->empty()) {
    throw std::invalid_argument(fmt::format(
        "system '{}': output port '{}' may depend on input ports, which may change with the continuous state; declare "
        "it with an empty dependency list to declare it independent of the continuous state",
        GetDescription(), port.get_name()));
  }
  calc.independent_of_state = true;
}

const OutputPort<Eigen::VectorXd>& LeafSystem::DeclareStateOutputPort(std::string name, int first, int size) {
  if (first < 0 || size < 0 || first > num_continuous_states() || size > num_continuous_states() - first) {
    throw std::invalid_argument(fmt::format(
        "system '{}': state output port '{}' copies continuous-state entries [{}, {}), but the system has {} (declare "
        "the continuous state first)",
        GetDescription(), name, first, static_cast<long long>(first) + size, num_continuous_states()));
  }
  const OutputPort<Eigen::VectorXd>& port = AddOutputPort<Eigen::VectorXd>(std::move(name), PortKind::kVector, size);
  output_models_.push_back(std::make_unique<Value<Eigen::VectorXd>>(Eigen::VectorXd::Zero(size)));
  OutputCalc record;
  record.kind = OutputCalc::Kind::kStateSlice;
  record.run = &RunStateSlice;
  record.first = first;
  record.size = size;
  record.declared_size = size;
  output_calcs_.push_back(std::move(record));
  output_dependencies_.push_back(std::vector<int>{});
  return port;
}

void LeafSystem::DeclareContinuousState(const Eigen::VectorXd& initial, std::vector<std::string> names) {
  if (!names.empty() && static_cast<int>(names.size()) != initial.size()) {
    throw std::invalid_argument(fmt::format("system '{}': {} continuous-state names given for {} states",
                                            GetDescription(), names.size(), initial.size()));
  }
  for (int i = 0; i < num_output_ports(); ++i) {
    const OutputCalc& calc = output_calcs_[i];
    if (calc.kind == OutputCalc::Kind::kStateSlice && calc.first + calc.size > initial.size()) {
      throw std::invalid_argument(fmt::format(
          "system '{}': a continuous state of size {} would not hold the entries [{}, {}) that state output port "
          "'{}' copies",
          GetDescription(), initial.size(), calc.first, calc.first + calc.size, get_output_port(i).get_name()));
    }
  }
  initial_continuous_state_ = initial;
  continuous_state_names_ = std::move(names);
  set_num_continuous_states(static_cast<int>(initial.size()));
}

int LeafSystem::DeclareDiscreteState(const Eigen::VectorXd& initial) {
  initial_discrete_state_.push_back(initial);
  return static_cast<int>(initial_discrete_state_.size()) - 1;
}

const std::string& LeafSystem::GetNumericParameterName(int i) const {
  if (i < 0 || i >= static_cast<int>(parameter_names_.size())) {
    throw std::out_of_range(fmt::format("system '{}' has {} numeric parameters; there is no parameter {}",
                                        GetDescription(), parameter_names_.size(), i));
  }
  return parameter_names_[i];
}

int LeafSystem::GetDiscreteStateSize(int group) const {
  if (group < 0 || group >= static_cast<int>(initial_discrete_state_.size())) {
    throw std::out_of_range(fmt::format("system '{}' has {} discrete-state groups; there is no group {}",
                                        GetDescription(), initial_discrete_state_.size(), group));
  }
  return static_cast<int>(initial_discrete_state_[group].size());
}

int LeafSystem::DeclareNumericParameter(std::string name, const Eigen::VectorXd& default_value,
                                        std::function<void(const Eigen::VectorXd&)> validate) {
  for (const auto& existing : parameter_names_) {
    if (existing == name) {
      throw std::invalid_argument(
          fmt::format("system '{}' already has a numeric parameter named '{}'", GetDescription(), name));
    }
  }
  parameter_names_.push_back(std::move(name));
  parameter_defaults_.push_back(default_value);
  parameter_validators_.push_back(std::move(validate));
  const int index = static_cast<int>(parameter_names_.size()) - 1;
  ValidateNumericParameter(index, default_value);
  return index;
}

void LeafSystem::ValidateNumericParameter(int i, const Eigen::VectorXd& value) const {
  GetNumericParameterName(i);  // throws std::out_of_range for a parameter that does not exist
  if (value.size() != parameter_defaults_[i].size()) {
    throw std::invalid_argument(fmt::format("system '{}': parameter '{}' has size {}, got a value of size {}",
                                            GetDescription(), parameter_names_[i], parameter_defaults_[i].size(),
                                            value.size()));
  }
  for (Eigen::Index k = 0; k < value.size(); ++k) {
    if (!std::isfinite(value[k])) {
      throw std::invalid_argument(fmt::format("system '{}': parameter '{}' entry {} must be finite, got {}",
                                              GetDescription(), parameter_names_[i], k, value[k]));
    }
  }
  if (!parameter_validators_[i]) return;
  try {
    parameter_validators_[i](value);
  } catch (const std::invalid_argument& e) {
    // A block's own validator need not know its system's name (nor, at construction, have one).
    throw std::invalid_argument(
        fmt::format("system '{}', parameter '{}': {}", GetDescription(), parameter_names_[i], e.what()));
  }
}

int LeafSystem::GetNumericParameterIndex(const std::string& name) const {
  for (size_t i = 0; i < parameter_names_.size(); ++i) {
    if (parameter_names_[i] == name) return static_cast<int>(i);
  }
  std::string names;
  for (const auto& n : parameter_names_) names += (names.empty() ? "'" : ", '") + n + "'";
  throw std::invalid_argument(fmt::format("system '{}' has no numeric parameter '{}' (its parameters: {})",
                                          GetDescription(), name, names.empty() ? "none" : names));
}

void LeafSystem::RequireFunction(bool given, const std::string& what) const {
  // An empty std::function failed only when called, as a bare std::bad_function_call naming nothing.
  if (!given) throw std::invalid_argument(fmt::format("system '{}': the function of {} is empty", GetDescription(), what));
}

namespace {
void CheckPeriod(const LeafSystem& system, double period, double offset) {
  if (!(period > 0) || !std::isfinite(period)) {
    throw std::invalid_argument(
        fmt::format("system '{}': an event period must be positive and finite, got {}", system.GetDescription(), period));
  }
  if (!(offset >= 0) || !std::isfinite(offset)) {
    throw std::invalid_argument(fmt::format("system '{}': an event offset must be >= 0 and finite, got {}",
                                            system.GetDescription(), offset));
  }
}
}  // namespace

void LeafSystem::DeclarePeriodicPublishEvent(double period, double offset, PublishHandler handler) {
  CheckPeriod(*this, period, offset);
  RequireFunction(static_cast<bool>(handler), fmt::format("a periodic publish event (period {})", period));
  periodic_events_.push_back({PeriodicEventDeclaration::Kind::kPublish, period, offset, std::move(handler)});
}

void LeafSystem::DeclarePeriodicDiscreteUpdateEvent(double period, double offset, DiscreteUpdateHandler handler) {
  CheckPeriod(*this, period, offset);
  RequireFunction(static_cast<bool>(handler), fmt::format("a periodic discrete update (period {})", period));
  periodic_events_.push_back({PeriodicEventDeclaration::Kind::kDiscreteUpdate, period, offset, std::move(handler)});
}

void LeafSystem::DeclareInitializationEvent(PublishHandler handler) {
  RequireFunction(static_cast<bool>(handler), "an initialization event");
  initialization_events_.push_back(std::move(handler));
}

void LeafSystem::DeclarePerStepPublishEvent(PublishHandler handler) {
  RequireFunction(static_cast<bool>(handler), "a per-step publish event");
  per_step_events_.push_back(std::move(handler));
}

void LeafSystem::RequireOwnContext(const Context& context, const char* block, const char* method) const {
  if (&context.get_system() != this) {
    throw std::invalid_argument(fmt::format("{} '{}': {} was given the context of {}", block, GetDescription(), method,
                                            internal::ContextOwner(*this, context)));
  }
}

void LeafSystem::DeclareSegmentStartEvent(PublishHandler handler) {
  RequireFunction(static_cast<bool>(handler), "a segment-start event");
  segment_start_events_.push_back(std::move(handler));
}

void LeafSystem::DeclareWitnessFunction(std::string name, WitnessDirection direction,
                                        std::function<double(const Context&)> function, PublishHandler handler) {
  RequireFunction(static_cast<bool>(function), fmt::format("witness '{}'", name));
  witnesses_.push_back({std::move(name), direction, std::move(function), std::move(handler)});
}

void LeafSystem::DeclareFastestRate(std::string name, RateKind kind, std::function<double(const Context&)> rate) {
  RequireFunction(static_cast<bool>(rate), fmt::format("fastest rate '{}'", name));
  fastest_rates_.push_back({std::move(name), kind, std::move(rate)});
}

const Eigen::VectorXd& LeafSystem::EvalVectorInput(const Context& context, int i) const {
  const AbstractValue* value = context.input_value(i);
  if (value == nullptr) ThrowInputHasNoValue(get_input_port(i));
  return static_cast<const Value<Eigen::VectorXd>*>(value)->get();
}

std::string LeafSystem::GetContinuousStateName(int i) const {
  if (i < 0 || i >= num_continuous_states()) {
    throw std::out_of_range(fmt::format("system '{}' has {} continuous-state entries; there is no entry {}",
                                        GetDescription(), num_continuous_states(), i));
  }
  if (i < static_cast<int>(continuous_state_names_.size())) return continuous_state_names_[i];
  return fmt::format("x[{}]", i);
}

bool LeafSystem::HasDirectFeedthrough(int input, int output) const {
  get_input_port(input);
  get_output_port(output);
  const auto& deps = output_dependencies_[output];
  return !deps || std::find(deps->begin(), deps->end(), input) != deps->end();
}

void LeafSystem::CheckOutputsReadOnlyTheirDependencies(Context& context) const {
  const internal::ContextAccess::Evaluating evaluating(context);
  // The vector outputs `calc` (output i) computes, as they stand in the context.
  const auto values = [&](int i, const OutputCalc& calc) {
    std::vector<Eigen::VectorXd> out;
    const int count = calc.kind == OutputCalc::Kind::kGroup ? calc.size : calc.kind == OutputCalc::Kind::kVector ? 1 : 0;
    for (int k = i; k < i + count; ++k) {
      out.push_back(static_cast<const Value<Eigen::VectorXd>&>(internal::ContextAccess::output_storage(context, k)).get());
    }
    return out;
  };
  // Computes output i afresh (a cache entry stamped with the context's version is stale after Invalidate);
  // false if it threw, what it threw then in *thrown if given.
  const auto compute = [&](int i, const OutputCalc& calc, std::string* thrown = nullptr) {
    context.Invalidate();
    try {
      calc.run(*this, context, i);
      return true;
    } catch (const std::exception& e) {
      if (thrown != nullptr) *thrown = e.what();
    } catch (...) {
      if (thrown != nullptr) *thrown = "an exception of unknown type";
    }
    return false;
  };
  for (int i = 0; i < num_output_ports(); ++i) {
    const OutputCalc& calc = output_calcs_[i];
    const Dependencies& depends_on = output_dependencies_[i];
    if (!depends_on || calc.kind == OutputCalc::Kind::kStateSlice || calc.kind == OutputCalc::Kind::kGroupMember) {
      continue;
    }
    std::vector<int> others;  // vector inputs with a value that the output was declared not to depend on
    for (int p = 0; p < num_input_ports(); ++p) {
      if (get_input_port(p).get_kind() == PortKind::kVector && context.input_value(p) != nullptr &&
          std::find(depends_on->begin(), depends_on->end(), p) == depends_on->end()) {
        others.push_back(p);
      }
    }
    if (others.empty()) continue;
    // With every input as it is, then with one of the others changed (−2u − 1, a copy: the source is left
    // alone); an output that comes out otherwise, or throws, read it. A pointer withheld instead was missed
    // by a read behind HasValue and crashed a block that dereferenced input_value.
    const InputPortBase* read = nullptr;
    // Failing as it is, the output is left to the evaluations, which say why with every input.
    if (compute(i, calc)) {
      const std::vector<Eigen::VectorXd> reference = values(i, calc);
      for (int p : others) {
        const AbstractValue*& source = internal::ContextAccess::input_source(context, p);
        const AbstractValue* const original = source;
        const Value<Eigen::VectorXd> changed(
            (-2.0 * original->get_value<Eigen::VectorXd>().array() - 1.0).matrix().eval());
        source = &changed;
        const bool same = compute(i, calc) && values(i, calc) == reference;
        source = original;
        if (!same) {
          read = &get_input_port(p);
          break;
        }
      }
    }
    // What the trials computed (outputs, their reuse stamps, cache entries stamped with version()) is stale
    // from here: the run evaluates everything again.
    context.Invalidate();
    if (read == nullptr) continue;
    std::string declared;
    for (int p : *depends_on) {
      declared += fmt::format("{}'{}'", declared.empty() ? "" : ", ", get_input_port(p).get_name());
    }
    throw std::logic_error(fmt::format(
        "system '{}': output '{}' reads input '{}', which it was declared not to depend on (its dependencies: {}); "
        "in a diagram it would read a value from before the evaluation, silently. Declare it among the output's "
        "dependencies (or std::nullopt for all inputs)",
        GetDescription(), get_output_port(i).get_name(), read->get_name(), declared.empty() ? "none" : declared));
  }
  // An output declared independent of the continuous state is reused while the time and the rest are
  // unchanged: one that reads the state anyway was reused at a stale value, silently (x = e^-t integrated
  // by rk4 at h = 0.1 drifted 5.6e-4 off, 1700 times rk4's own error). The same trial, with the state changed.
  // Typed (abstract) outputs are not compared: their values need not be comparable.
  if (context.num_continuous_states() == 0) return;
  const Eigen::VectorXd state = context.get_continuous_state();
  for (int i = 0; i < num_output_ports(); ++i) {
    const OutputCalc& calc = output_calcs_[static_cast<std::size_t>(i)];
    if (!calc.independent_of_state || calc.kind == OutputCalc::Kind::kGroupMember ||
        calc.kind == OutputCalc::Kind::kAbstract) {
      continue;
    }
    // Failing as it is, the output is left to the evaluations, which say why.
    if (!compute(i, calc)) {
      context.Invalidate();
      continue;
    }
    const std::vector<Eigen::VectorXd> reference = values(i, calc);
    // Once more at the same context: an output that differs then reads something else that changes (a
    // counter, a clock), which reuse would hide just the same, and the state is not to blame.
    const bool repeatable = compute(i, calc) && values(i, calc) == reference;
    std::string thrown;  // what the output threw at the changed state
    int changed = -1;    // the first port of the group that came out otherwise there
    if (repeatable) {
      context.get_mutable_continuous_state() = (-2.0 * state.array() - 1.0).matrix();
      if (compute(i, calc, &thrown)) {
        const std::vector<Eigen::VectorXd> after = values(i, calc);
        for (std::size_t k = 0; k < after.size() && changed < 0; ++k) {
          if (after[k] != reference[k]) changed = i + static_cast<int>(k);
        }
      }
      context.get_mutable_continuous_state() = state;
    }
    context.Invalidate();
    const std::string declared = fmt::format(
        "system '{}': output '{}' was declared independent of the continuous state "
        "(DeclareOutputIndependentOfContinuousState), and is reused while the time, parameters and discrete and "
        "abstract state are unchanged",
        GetDescription(), get_output_port(i).get_name());
    if (!repeatable) {
      throw std::logic_error(declared + ", but two computations at one context differ: it reads something else "
                                        "that changes (a counter, a clock, a file), which reuse hides");
    }
    if (!thrown.empty()) {
      throw std::logic_error(
          fmt::format("{}, but it throws when its system's continuous state changes ({}): it reads that state. Drop "
                      "the declaration, or compute the output from time, parameters and discrete state alone",
                      declared, thrown));
    }
    if (changed >= 0) {
      throw std::logic_error(fmt::format(
          "{}, but {} changes with the continuous state: it would be reused at a stale value, silently, across "
          "integrator stages at one time. Drop the declaration, or compute the output from time, parameters and "
          "discrete state alone",
          declared, changed == i ? "it" : fmt::format("output '{}' of its group", get_output_port(changed).get_name())));
    }
  }
}

std::vector<int> LeafSystem::GetDirectFeedthroughInputs(int output) const {
  get_output_port(output);
  const auto& deps = output_dependencies_[output];
  if (deps) return *deps;
  std::vector<int> all(num_input_ports());
  for (int i = 0; i < num_input_ports(); ++i) all[i] = i;
  return all;
}

void LeafSystem::DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  if (derivatives.size() != 0) {
    throw std::logic_error(fmt::format("system '{}' declares {} continuous states but does not override "
                                       "DoCalcTimeDerivatives",
                                       GetDescription(), derivatives.size()));
  }
}

void LeafSystem::CalcLeafTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  DoCalcTimeDerivatives(context, derivatives);
  if (!AllFinite(derivatives.data(), derivatives.size())) ThrowNonFiniteDerivative(context, derivatives);
}

void LeafSystem::ThrowNonFiniteDerivative(const Context& context, const Eigen::Ref<const Eigen::VectorXd>& derivatives) const {
  for (Eigen::Index k = 0; k < derivatives.size(); ++k) {
    if (!std::isfinite(derivatives[k])) {
      throw std::runtime_error(fmt::format("system '{}': the derivative of continuous state {} is {} at t = {}",
                                           GetDescription(), GetContinuousStateName(static_cast<int>(k)),
                                           derivatives[k], context.get_time()));
    }
  }
  throw std::logic_error(fmt::format("system '{}': derivatives were reported non-finite but are finite", GetDescription()));
}

void LeafSystem::DoBuildContext(Context& context) const {
  Context::VectorMap(context.xc_, context.nxc_) = initial_continuous_state_;
  context.discrete_ = initial_discrete_state_;
  context.abstract_.clear();
  for (const auto& model : abstract_models_) context.abstract_.push_back(model->Clone());
  context.cache_.clear();
  for (const auto& model : cache_models_) context.cache_.push_back(model->Clone());
  context.parameters_ = parameter_defaults_;
  context.inputs_.assign(num_input_ports(), nullptr);
  context.fixed_inputs_.resize(num_input_ports());
  context.owned_outputs_.clear();
  context.outputs_.clear();
  context.vector_outputs_.clear();
  context.output_stamps_.assign(output_models_.size(), Context::OutputStamp{});
  for (const auto& model : output_models_) {
    context.owned_outputs_.push_back(model->Clone());
    context.outputs_.push_back(context.owned_outputs_.back().get());
    auto* vector = dynamic_cast<Value<Eigen::VectorXd>*>(context.outputs_.back());
    context.vector_outputs_.push_back(vector != nullptr ? &vector->get_mutable() : nullptr);
  }
}

void LeafSystem::ThrowBadOutput(const Context& context, int i) const {
  Eigen::VectorXd& y = VectorStorage(context, i);
  if (y.size() != output_calcs_[i].declared_size) {
    const std::string message = fmt::format(
        "system '{}' output port '{}' has {} entries at t = {}, but was declared with {} (its function must fill the "
        "vector it is given, not resize it)",
        GetDescription(), get_output_port(i).get_name(), y.size(), context.get_time(), output_calcs_[i].declared_size);
    // The storage gets its size back: a caller that goes on after this error hands the function a vector of
    // the declared size again (the one it was refused at would be written past its end).
    y.resize(output_calcs_[i].declared_size);
    y.setZero();
    throw std::runtime_error(message);
  }
  for (Eigen::Index k = 0; k < y.size(); ++k) {
    if (!std::isfinite(y[k])) {
      throw std::runtime_error(fmt::format("system '{}' output port '{}' entry {} is {} at t = {}", GetDescription(),
                                           get_output_port(i).get_name(), k, y[k], context.get_time()));
    }
  }
  throw std::logic_error(fmt::format("system '{}' output port '{}' was reported non-finite but is finite",
                                     GetDescription(), get_output_port(i).get_name()));
}

std::optional<std::string> LeafSystem::FailsAgain(const Context& context, int i, Eigen::Ref<Eigen::VectorXd> derivatives,
                                                  const std::exception& failure) const {
  try {
    if (i >= 0) {
      CalcOutputInPlace(context, i);
    } else {
      DoCalcTimeDerivatives(context, derivatives);
    }
  } catch (const std::exception& e) {
    if (typeid(e) != typeid(failure) || std::strcmp(e.what(), failure.what()) != 0) return std::nullopt;
    if (i < 0) return fmt::format("system '{}' failed computing its derivatives", GetDescription());
    return fmt::format("system '{}' failed computing output '{}'", GetDescription(), get_output_port(i).get_name());
  }
  return std::nullopt;
}

std::string LeafSystem::LocateFailure(const Context& context, const std::exception& failure, bool derivatives_only) const {
  Eigen::VectorXd derivatives(num_continuous_states());
  // A leaf's derivatives need none of its outputs.
  if (derivatives_only) return FailsAgain(context, -1, derivatives, failure).value_or("");
  for (int i = 0; i < num_output_ports(); ++i) {
    if (output_calcs_[i].kind == OutputCalc::Kind::kGroupMember) continue;
    if (auto found = FailsAgain(context, i, derivatives, failure)) return *found;
  }
  return FailsAgain(context, -1, derivatives, failure).value_or("");
}

void LeafSystem::EvalAllOutputs(const Context& context) const {
  if (context.outputs_current()) return;
  // A group's first port computes the whole group.
  for (int i = 0; i < num_output_ports(); ++i) {
    if (output_calcs_[i].kind != OutputCalc::Kind::kGroupMember) CalcOutputInPlace(context, i);
  }
  context.set_outputs_current(true);
}

}  // namespace kappa
