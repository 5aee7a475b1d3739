#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/urdf_loader.h"

namespace kappa::systems {

/// A fixed-base multibody arm read from URDF and integrated by Simbody.
/// Input "tau" (n: N·m for revolute, N for prismatic joints); outputs "q" and "qdot" (n each, no direct
/// feedthrough). Continuous state [q; q̇] (2n) lives in the kappa context like any block's; each
/// derivative evaluation writes it into one SimTK::State owned by this block (never copied) and asks
/// Simbody for q̈ (models::SimbodyDynamics::CalcAcceleration).
///
/// The model's joint stops (models::UrdfModel::WithJointStops), if it has any, push a joint back past its
/// `<limit>`s; each stop's corner, where the joint meets its limit, is a witness function, so that steps end
/// there. Its Coulomb friction is regularized over the model's friction velocity.
///
/// Not thread-safe: the Simbody state is shared by every context of this block.
class SimbodyPlant final : public LeafSystem {
 public:
  /// Loads `urdf_path`. Throws what models::UrdfModel::FromFile throws (file, link, joint and field named),
  /// and std::invalid_argument if q0/qdot0 do not have n finite entries (empty means zeros).
  explicit SimbodyPlant(const std::string& urdf_path, const Eigen::Vector3d& gravity = models::UrdfModel::DefaultGravity(),
                        const Eigen::VectorXd& q0 = {}, const Eigen::VectorXd& qdot0 = {});
  /// Uses an already loaded model.
  explicit SimbodyPlant(models::UrdfModel model, const Eigen::VectorXd& q0 = {}, const Eigen::VectorXd& qdot0 = {});
  ~SimbodyPlant() override;

  int num_dofs() const { return n_; }
  const models::UrdfModel& model() const { return dynamics_->model(); }
  std::vector<std::string> joint_names() const { return dynamics_->model().joint_names(); }

  const InputPort<Eigen::VectorXd>& get_tau_input() const { return *tau_; }
  const OutputPort<Eigen::VectorXd>& get_q_output() const { return *q_; }
  const OutputPort<Eigen::VectorXd>& get_qdot_output() const { return *qdot_; }

 private:
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;

  std::unique_ptr<models::SimbodyDynamics> dynamics_;
  int n_;
  const InputPort<Eigen::VectorXd>* tau_;
  const OutputPort<Eigen::VectorXd>* q_;
  const OutputPort<Eigen::VectorXd>* qdot_;
};

}  // namespace kappa::systems
