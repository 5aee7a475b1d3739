#include "kappa/framework/system.h"

#include <cmath>
#include <stdexcept>
#include <string_view>
#include <typeinfo>

#include <fmt/format.h>

#include "kappa/framework/value.h"

namespace kappa {

std::string PortBase::DescribeType() const {
  return kind_ == PortKind::kVector ? fmt::format("vector({})", size_) : DemangledTypeName(*type_);
}

std::string InputPortBase::Describe() const {
  return fmt::format("input port '{}' of system '{}'", get_name(), get_system().GetDescription());
}

std::string OutputPortBase::Describe() const {
  return fmt::format("output port '{}' of system '{}'", get_name(), get_system().GetDescription());
}

bool InputPortBase::HasValue(const Context& context) const {
  if (&context.get_system() != &get_system()) ThrowContextOfAnotherSystem(*this, context);
  return internal::ContextAccess::input_value(context, get_index()) != nullptr;
}

std::string internal::ContextOwner(const System& expected, const Context& context) {
  const std::string owner = context.get_system().GetDescription();
  if (owner == expected.GetDescription()) {
    return fmt::format("another system named '{}' (a context belongs to the system object that created it)", owner);
  }
  return fmt::format("system '{}'", owner);
}

void ThrowContextOfAnotherSystem(const PortBase& port, const Context& context) {
  throw std::invalid_argument(
      fmt::format("{} was given a context of {}", port.Describe(), internal::ContextOwner(port.get_system(), context)));
}

void ThrowInputHasNoValue(const InputPortBase& port) {
  if (port.is_optional()) {
    // Left unconnected on purpose, most likely: the block is what should not have read it.
    throw std::logic_error(fmt::format(
        "{} has no value: it is optional and nothing connects or fixes it; a block reads an optional input only "
        "when HasValue(context) is true (or connect it, or fix it in the context)",
        port.Describe()));
  }
  throw std::logic_error(fmt::format("{} has no value: connect it in a diagram or fix it in the context",
                                     port.Describe()));
}

void ThrowPortValueType(const PortBase& port, const AbstractValue& value, const std::type_info& requested) {
  throw std::logic_error(value.TypeMismatch(port.Describe(), requested));
}

namespace internal {
namespace {
// The standard exception types a block's own exception is renamed as: Contains tells one of them itself
// (not a subclass); ThrowAs throws a new one of that type with `message` (nothing for another type).
template <class... Types>
struct ExceptionTypes {
  static bool Contains(const std::type_info& type) { return ((type == typeid(Types)) || ...); }
  static void ThrowAs(const std::type_info& type, const std::string& message) {
    ((type == typeid(Types) ? throw Types(message) : void()), ...);
  }
};
using Nameable = ExceptionTypes<std::runtime_error, std::logic_error, std::invalid_argument, std::out_of_range,
                                std::length_error, std::domain_error, std::range_error, std::overflow_error,
                                std::underflow_error>;
}  // namespace

bool IsNameable(const std::exception& e) {
  return std::string_view(e.what()).rfind("system '", 0) != 0 && Nameable::Contains(typeid(e));
}

void RethrowNamingSystem(const std::string& where) {
  try {
    throw;
  } catch (const std::exception& e) {
    if (IsNameable(e)) Nameable::ThrowAs(typeid(e), where + ": " + e.what());
    throw;
  }
}
}  // namespace internal

System::~System() = default;

std::string System::GetDescription() const {
  std::string path = name_.empty() ? fmt::format("<unnamed {}>", WithoutFunctionScopes(DemangledTypeName(typeid(*this)))) : name_;
  for (const System* above = parent_; above != nullptr && above->parent_ != nullptr; above = above->parent_) {
    path = above->get_name() + "/" + path;
  }
  return path;
}

const InputPortBase& System::get_input_port(int i) const {
  if (i < 0 || i >= num_input_ports()) {
    throw std::out_of_range(fmt::format("system '{}' has {} input ports; there is no input port {}",
                                        GetDescription(), num_input_ports(), i));
  }
  return *inputs_[i];
}

const OutputPortBase& System::get_output_port(int i) const {
  if (i < 0 || i >= num_output_ports()) {
    throw std::out_of_range(fmt::format("system '{}' has {} output ports; there is no output port {}",
                                        GetDescription(), num_output_ports(), i));
  }
  return *outputs_[i];
}

namespace {
template <class Ports>
std::string PortNames(const Ports& ports) {
  std::string names;
  for (const auto& p : ports) names += (names.empty() ? "'" : ", '") + p->get_name() + "'";
  return names.empty() ? "none" : names;
}
}  // namespace

const InputPortBase& System::GetInputPort(const std::string& name) const {
  if (const auto found = input_index_.find(name); found != input_index_.end()) return *inputs_[found->second];
  throw std::invalid_argument(fmt::format("system '{}' has no input port '{}' (its input ports: {})",
                                          GetDescription(), name, PortNames(inputs_)));
}

const OutputPortBase& System::GetOutputPort(const std::string& name) const {
  if (const auto found = output_index_.find(name); found != output_index_.end()) return *outputs_[found->second];
  throw std::invalid_argument(fmt::format("system '{}' has no output port '{}' (its output ports: {})",
                                          GetDescription(), name, PortNames(outputs_)));
}

void System::CheckNewPortName(const std::string& name, bool input) const {
  if (name.empty()) {
    throw std::invalid_argument(fmt::format("system '{}': a port name must not be empty", GetDescription()));
  }
  if ((input ? input_index_ : output_index_).count(name) != 0) {
    throw std::invalid_argument(fmt::format("system '{}' already has an {} port named '{}'", GetDescription(),
                                            input ? "input" : "output", name));
  }
}

const InputPortBase& System::AddInputPortLike(std::string name, const InputPortBase& like) {
  CheckNewPortName(name, true);
  inputs_.push_back(std::make_unique<InputPortBase>(this, num_input_ports(), name, like.get_kind(), like.size(),
                                                    &like.value_type(), like.is_optional()));
  input_index_.emplace(std::move(name), num_input_ports() - 1);
  return *inputs_.back();
}

const OutputPortBase& System::AddOutputPortLike(std::string name, const OutputPortBase& like) {
  CheckNewPortName(name, false);
  outputs_.push_back(
      std::make_unique<OutputPortBase>(this, num_output_ports(), name, like.get_kind(), like.size(), &like.value_type()));
  output_index_.emplace(std::move(name), num_output_ports() - 1);
  return *outputs_.back();
}

std::unique_ptr<Context> System::CreateDefaultContext() const {
  std::unique_ptr<Context> root(new Context(this, nullptr, nullptr, num_continuous_states()));
  DoBuildContext(*root);
  DoFinalizeRootContext(*root);
  return root;
}

void System::DoFinalizeRootContext(Context& root) const { root.leaves_.assign(1, &root); }

std::unique_ptr<Context> System::MakeSubcontext(const System& system, Context& root, double* xc) {
  std::unique_ptr<Context> context(new Context(&system, &root, xc, system.num_continuous_states()));
  system.DoBuildContext(*context);
  return context;
}

void System::CalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  if (&context.get_system() != this) {
    throw std::invalid_argument(fmt::format("CalcTimeDerivatives of system '{}' was given a context of {}", GetDescription(),
                                            internal::ContextOwner(*this, context)));
  }
  if (derivatives.size() != num_continuous_states()) {
    throw std::invalid_argument(fmt::format("CalcTimeDerivatives of system '{}': derivatives have size {}, the state {}",
                                            GetDescription(), derivatives.size(), num_continuous_states()));
  }
  DispatchTimeDerivatives(context, derivatives);
}

const AbstractValue& System::EvalOutput(const Context& context, int i) const {
  get_output_port(i);
  if (&context.get_system() != this) {
    throw std::invalid_argument(fmt::format("EvalOutput of system '{}' was given a context of {}", GetDescription(),
                                            internal::ContextOwner(*this, context)));
  }
  if (!context.is_root() && !context.outputs_current() && !internal::ContextAccess::evaluating(context)) {
    // A subsystem's inputs are other subsystems' outputs: bring the whole diagram up to date first, or this
    // output would be computed from stale inputs. (Not from a block's function inside an evaluation, which
    // computes in order: that would run the evaluation inside itself.)
    context.root_->get_system().EvalAllOutputs(*context.root_);
  }
  DoEvalOutput(context, i);
  return context.output_storage(i);
}

const Eigen::VectorXd& System::EvalVectorOutput(const Context& context, int i) const {
  const AbstractValue& value = EvalOutput(context, i);
  if (get_output_port(i).get_kind() != PortKind::kVector) {
    throw std::logic_error(fmt::format("{} is not a vector port (it carries {})", get_output_port(i).Describe(),
                                       get_output_port(i).DescribeType()));
  }
  return value.get_value<Eigen::VectorXd>();
}

}  // namespace kappa
