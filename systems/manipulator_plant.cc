#include "kappa/systems/manipulator_plant.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa::systems {

std::vector<std::string> JointStateNames(int n) {
  std::vector<std::string> names;
  for (int i = 0; i < n; ++i) names.push_back(fmt::format("q[{}]", i));
  for (int i = 0; i < n; ++i) names.push_back(fmt::format("qdot[{}]", i));
  return names;
}

namespace {
std::shared_ptr<const models::ManipulatorModel> Require(std::shared_ptr<const models::ManipulatorModel> model) {
  if (!model) throw std::invalid_argument("ManipulatorPlant: the model is null");
  return model;
}

void CheckInitial(const models::ManipulatorModel& model, const char* field, const Eigen::VectorXd& v) {
  if (v.size() != model.num_dofs()) {
    throw std::invalid_argument(fmt::format("ManipulatorPlant ({}): {} has {} entries, the model has {} joints",
                                            model.name(), field, v.size(), model.num_dofs()));
  }
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(fmt::format("ManipulatorPlant ({}): {}[{}] is {}", model.name(), field, i, v[i]));
    }
  }
}
}  // namespace

ManipulatorPlant::ManipulatorPlant(std::shared_ptr<const models::ManipulatorModel> model)
    // Function arguments are evaluated in no fixed order: each one checks the model before dereferencing it.
    : ManipulatorPlant(model, Eigen::VectorXd::Zero(Require(model)->num_dofs()),
                       Eigen::VectorXd::Zero(Require(model)->num_dofs())) {}

ManipulatorPlant::ManipulatorPlant(std::shared_ptr<const models::ManipulatorModel> model, const Eigen::VectorXd& q0,
                                   const Eigen::VectorXd& qdot0)
    : model_(Require(std::move(model))), n_(model_->num_dofs()) {
  CheckInitial(*model_, "q0", q0);
  CheckInitial(*model_, "qdot0", qdot0);
  tau_ = &DeclareVectorInputPort("tau", n_);
  Eigen::VectorXd x0(2 * n_);
  x0 << q0, qdot0;
  DeclareContinuousState(x0, JointStateNames(n_));
  q_ = &DeclareStateOutputPort("q", 0, n_);
  qdot_ = &DeclareStateOutputPort("qdot", n_, n_);
}

void ManipulatorPlant::DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  // x = [q, q̇], ẋ = [q̇, q̈]; the framework has sized both (2n) and tau (n).
  const double* x = context.get_continuous_state().data();
  double* xdot = derivatives.data();
  std::copy(x + n_, x + 2 * n_, xdot);
  model_->CalcJointAccelerations(x, x + n_, EvalInput(context, *tau_).data(), xdot + n_);
}

}  // namespace kappa::systems
