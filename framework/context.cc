#include "kappa/framework/context.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/framework/leaf_system.h"
#include "kappa/framework/system.h"

namespace kappa {

Context::Context(const System* system, Context* root, double* xc, int nxc)
    : system_(system), root_(root == nullptr ? this : root), nxc_(nxc), is_diagram_(system->is_diagram()) {
  if (root == nullptr) {
    time_ = &own_time_;
    xc_storage_ = Eigen::VectorXd::Zero(nxc);
    xc_ = xc_storage_.data();
  } else {
    time_ = root->time_;
    xc_ = xc;
  }
}

Context::~Context() = default;

void Context::SetTime(double t) {
  if (!std::isfinite(t)) {
    throw std::invalid_argument(fmt::format("Context of system '{}': time must be finite, got {}",
                                            system_->GetDescription(), t));
  }
  *time_ = t;
  InvalidateTimeOrContinuousState();
}

Context::VectorMap Context::get_mutable_continuous_state() {
  InvalidateTimeOrContinuousState();
  return VectorMap(xc_, nxc_);
}

void Context::CopyContinuousState(const Eigen::Ref<const Eigen::VectorXd>& x) {
  if (x.size() != nxc_) {
    throw std::invalid_argument(fmt::format("Context of system '{}': continuous state has size {}, got a vector of size {}",
                                            system_->GetDescription(), nxc_, x.size()));
  }
  // Called between integrator stages: a plain copy beats Eigen's alignment-peeling assignment at these sizes.
  if (x.data() != xc_ && nxc_ > 0) std::memmove(xc_, x.data(), sizeof(double) * static_cast<std::size_t>(nxc_));
}

void Context::SetContinuousState(const Eigen::Ref<const Eigen::VectorXd>& x) {
  CopyContinuousState(x);
  InvalidateTimeOrContinuousState();
}

const Eigen::VectorXd& Context::get_discrete_state(int i) const {
  if (i < 0 || i >= num_discrete_state_groups()) {
    throw std::out_of_range(fmt::format("system '{}' has {} discrete-state groups; there is no group {}",
                                        system_->GetDescription(), num_discrete_state_groups(), i));
  }
  return discrete_[i];
}

Eigen::VectorXd& Context::get_mutable_discrete_state(int i) {
  get_discrete_state(i);
  Invalidate();
  return discrete_[i];
}

const AbstractValue& Context::abstract_at(int i) const {
  if (i < 0 || i >= num_abstract_states()) {
    throw std::out_of_range(fmt::format("system '{}' has {} abstract states; there is no abstract state {}",
                                        system_->GetDescription(), num_abstract_states(), i));
  }
  return *abstract_[i];
}

void Context::ThrowAbstractStateType(int i, const std::type_info& requested) const {
  throw std::logic_error(
      abstract_[i]->TypeMismatch(fmt::format("system '{}': abstract state {}", system_->GetDescription(), i), requested));
}

AbstractValue& Context::mutable_abstract_at(int i) {
  abstract_at(i);
  // Outputs may read the abstract state (a mode, a table): like every mutable accessor, this one marks them
  // out of date.
  Invalidate();
  return *abstract_[i];
}

void Context::ThrowNoIndex(const char* what, int i, std::size_t count) const {
  throw std::out_of_range(fmt::format("system '{}' has {} {}; there is no index {}", system_->GetDescription(), count,
                                      what, i));
}

void Context::ThrowNoParameter(int i) const {
  throw std::out_of_range(fmt::format("system '{}' has {} numeric parameters; there is no parameter {}",
                                      system_->GetDescription(), num_numeric_parameters(), i));
}

void Context::SetNumericParameter(int i, const Eigen::Ref<const Eigen::VectorXd>& value) {
  get_numeric_parameter(i);
  const auto& leaf = static_cast<const LeafSystem&>(*system_);
  const Eigen::VectorXd candidate = value;
  leaf.ValidateNumericParameter(i, candidate);
  parameters_[i] = candidate;
  Invalidate();
}

void Context::FixInputPortValue(int i, const Eigen::Ref<const Eigen::VectorXd>& value) {
  const InputPortBase& port = system_->get_input_port(i);
  if (port.get_kind() != PortKind::kVector) {
    throw std::invalid_argument(fmt::format("cannot fix {} to a vector: it carries {}", port.Describe(),
                                            port.DescribeType()));
  }
  if (value.size() != port.size()) {
    throw std::invalid_argument(fmt::format("cannot fix {} ({}) to a vector of size {}", port.Describe(),
                                            port.DescribeType(), value.size()));
  }
  FixInputPortAbstractValue(i, Value<Eigen::VectorXd>(value));
}

void Context::FixInputPortAbstractValue(int i, const AbstractValue& value) {
  const InputPortBase& port = system_->get_input_port(i);
  if (!is_root()) root_->get_system().DoCheckSubcontextInputFixable(*root_, *this, i);
  if (value.type() != port.value_type()) {
    throw std::invalid_argument(fmt::format("cannot fix {} ({}) to a value of type '{}'", port.Describe(),
                                            port.DescribeType(), value.type_name()));
  }
  if (port.get_kind() == PortKind::kVector) {
    const Eigen::VectorXd& v = value.get_value<Eigen::VectorXd>();
    if (v.size() != port.size()) {
      throw std::invalid_argument(
          fmt::format("cannot fix {} ({}) to a vector of size {}", port.Describe(), port.DescribeType(), v.size()));
    }
    // Like a parameter: a NaN fixed here was first reported as a NaN derivative, not as this input.
    for (Eigen::Index k = 0; k < v.size(); ++k) {
      if (!std::isfinite(v[k])) {
        throw std::invalid_argument(fmt::format("cannot fix {} to a vector whose entry {} is {}", port.Describe(), k, v[k]));
      }
    }
  }
  if (fixed_inputs_[i]) {
    fixed_inputs_[i]->SetFrom(value);
  } else {
    fixed_inputs_[i] = value.Clone();
  }
  SetInputSource(i, fixed_inputs_[i].get());
}

void Context::SetInputSource(int i, const AbstractValue* source) {
  inputs_[i] = source;
  Invalidate();
  system_->DoSetInputSource(*this, i, source);
}

}  // namespace kappa
