#pragma once

#include <memory>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/models/manipulator_model.h"

namespace kappa::systems {

/// Integrates the true dynamics M(q) q̈ + h₀ + W θ_true = τ of any ManipulatorModel.
/// Input "tau" (n, N·m); outputs "q" (n, rad) and "qdot" (n, rad/s), neither depending directly on τ.
/// State [q; q̇] (2n).
class ManipulatorPlant final : public LeafSystem {
 public:
  /// Throws std::invalid_argument if `model` is null or q0, qdot0 do not have n finite entries.
  ManipulatorPlant(std::shared_ptr<const models::ManipulatorModel> model, const Eigen::VectorXd& q0,
                   const Eigen::VectorXd& qdot0);
  /// Starts at rest at q = 0.
  explicit ManipulatorPlant(std::shared_ptr<const models::ManipulatorModel> model);

  const models::ManipulatorModel& model() const { return *model_; }
  int num_dofs() const { return n_; }
  const InputPort<Eigen::VectorXd>& get_tau_input() const { return *tau_; }
  const OutputPort<Eigen::VectorXd>& get_q_output() const { return *q_; }
  const OutputPort<Eigen::VectorXd>& get_qdot_output() const { return *qdot_; }

 private:
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;
  std::shared_ptr<const models::ManipulatorModel> model_;
  int n_;
  const InputPort<Eigen::VectorXd>* tau_;
  const OutputPort<Eigen::VectorXd>* q_;
  const OutputPort<Eigen::VectorXd>* qdot_;
};

/// Names "q[0]".."q[n-1]", "qdot[0]".. for a [q; q̇] state, for messages.
std::vector<std::string> JointStateNames(int n);

}  // namespace kappa::systems
