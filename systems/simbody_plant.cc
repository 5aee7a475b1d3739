#include "kappa/systems/simbody_plant.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/systems/manipulator_plant.h"

namespace kappa::systems {

namespace {
Eigen::VectorXd InitialOrZero(const models::UrdfModel& model, const char* field, const Eigen::VectorXd& v) {
  const int n = model.num_dofs();
  if (v.size() == 0) return Eigen::VectorXd::Zero(n);
  if (v.size() != n) {
    throw std::invalid_argument(fmt::format("SimbodyPlant ('{}'): {} has {} entries, the URDF has {} movable joints",
                                            model.source(), field, v.size(), n));
  }
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(fmt::format("SimbodyPlant ('{}'): {}[{}] is {}", model.source(), field, i, v[i]));
    }
  }
  return v;
}
}  // namespace

SimbodyPlant::SimbodyPlant(const std::string& urdf_path, const Eigen::Vector3d& gravity, const Eigen::VectorXd& q0,
                           const Eigen::VectorXd& qdot0)
    : SimbodyPlant(models::UrdfModel::FromFile(urdf_path, gravity), q0, qdot0) {}

SimbodyPlant::SimbodyPlant(models::UrdfModel model, const Eigen::VectorXd& q0, const Eigen::VectorXd& qdot0) {
  const Eigen::VectorXd q_init = InitialOrZero(model, "q0", q0);
  const Eigen::VectorXd qdot_init = InitialOrZero(model, "qdot0", qdot0);
  dynamics_ = std::make_unique<models::SimbodyDynamics>(std::move(model));
  n_ = dynamics_->num_dofs();
  tau_ = &DeclareVectorInputPort("tau", n_);
  Eigen::VectorXd x0(2 * n_);
  x0 << q_init, qdot_init;
  DeclareContinuousState(x0, JointStateNames(n_));
  q_ = &DeclareStateOutputPort("q", 0, n_);
  qdot_ = &DeclareStateOutputPort("qdot", n_, n_);
  // A stop's force has a corner where the joint meets its limit: the simulator ends a step there.
  const models::UrdfModel& urdf = dynamics_->model();
  if (urdf.stop_stiffness() > 0) {
    for (int i = 0; i < n_; ++i) {
      const models::UrdfJoint& joint = urdf.joints()[static_cast<size_t>(i)];
      for (const auto& [side, bound] : {std::pair{"upper", joint.upper}, {"lower", joint.lower}}) {
        if (!std::isfinite(bound)) continue;
        DeclareWitnessFunction(fmt::format("q[{}] = {} limit of '{}'", i, side, joint.name),
                               WitnessDirection::kCrossesZero,
                               [i, bound = bound](const Context& c) { return c.get_continuous_state()[i] - bound; });
      }
    }
  }
}

SimbodyPlant::~SimbodyPlant() = default;

void SimbodyPlant::DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  const auto x = context.get_continuous_state();
  derivatives.head(n_) = x.tail(n_);
  dynamics_->CalcAcceleration(x.data(), x.data() + n_, EvalInput(context, *tau_).data(), derivatives.data() + n_);
}

}  // namespace kappa::systems
