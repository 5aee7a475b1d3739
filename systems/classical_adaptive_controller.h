#pragma once

#include <memory>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/models/manipulator_model.h"

namespace kappa::systems {

/// Gains of the paper's comparison controller. Empty matrices mean the paper's: K1 = 10 I, Γ_c = 100 I.
struct ClassicalGains {
  double alpha = 0.6;     ///< filtered-error gain (> 0)
  Eigen::MatrixXd K1;     ///< n×n, symmetric positive definite
  Eigen::MatrixXd Gamma;  ///< m×m, symmetric positive definite
  /// σ-modification (not in the paper): θ̂̇ = Γ (Yᵀ r − σ θ̂). 0, the default, is the paper's law.
  double sigma = 0;
};

/// The classical (unconstrained) adaptive controller the paper compares against:
///   τ = W θ̂ + h₀ + M (q̈_d − α ė − K₁ r)  (= g⁻¹(−Yθ̂ − f₀ − K₁ r)),   θ̂̇ = Γ Yᵀ r,  with no saturation
///   (θ̂̇ = Γ (Yᵀ r − σ θ̂) with a σ-modification, not in the paper).
/// Inputs "q", "qdot", "q_d", "qdot_d", "qddot_d" (n). Outputs "tau" (n), "r" (n), "e" (n), "theta_hat" (m).
/// State θ̂ (m, starting at zero). Numeric parameters "alpha", "K1", "Gamma", "sigma".
class ClassicalAdaptiveController final : public LeafSystem {
 public:
  /// Throws std::invalid_argument naming the parameter and the value for a null model, a model of more than 8
  /// joints or 16 parameters, α not > 0, a matrix of the wrong size, not symmetric or not positive definite,
  /// or any NaN.
  ClassicalAdaptiveController(std::shared_ptr<const models::ManipulatorModel> model, ClassicalGains gains = {});

  const models::ManipulatorModel& model() const { return *model_; }
  const ClassicalGains& gains() const { return gains_; }

  const InputPort<Eigen::VectorXd>& get_q_input() const { return *q_; }
  const InputPort<Eigen::VectorXd>& get_qdot_input() const { return *qdot_; }
  const InputPort<Eigen::VectorXd>& get_q_d_input() const { return *q_d_; }
  const InputPort<Eigen::VectorXd>& get_qdot_d_input() const { return *qdot_d_; }
  const InputPort<Eigen::VectorXd>& get_qddot_d_input() const { return *qddot_d_; }
  const OutputPort<Eigen::VectorXd>& get_tau_output() const { return *tau_; }
  const OutputPort<Eigen::VectorXd>& get_r_output() const { return *r_; }
  const OutputPort<Eigen::VectorXd>& get_e_output() const { return *e_; }
  const OutputPort<Eigen::VectorXd>& get_theta_hat_output() const { return *theta_hat_; }

  /// Sets θ̂ (m entries, the model's unknown parameters; zero by default) in `context`, this controller's
  /// own (in a diagram, `diagram->GetMutableSubsystemContext(*controller, root)`). Throws
  /// std::invalid_argument naming the controller for another system's context, another size or a
  /// non-finite entry, leaving the context as it was.
  void SetThetaHat(Context& context, const Eigen::Ref<const Eigen::VectorXd>& theta_hat) const;

 private:
  void CalcTau(const Context& context, Eigen::VectorXd* tau) const;
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;

  std::shared_ptr<const models::ManipulatorModel> model_;
  ClassicalGains gains_;
  int n_, m_;
  int alpha_, K1_, Gamma_, sigma_;
  const InputPort<Eigen::VectorXd>* q_;
  const InputPort<Eigen::VectorXd>* qdot_;
  const InputPort<Eigen::VectorXd>* q_d_;
  const InputPort<Eigen::VectorXd>* qdot_d_;
  const InputPort<Eigen::VectorXd>* qddot_d_;
  const OutputPort<Eigen::VectorXd>* tau_;
  const OutputPort<Eigen::VectorXd>* r_;
  const OutputPort<Eigen::VectorXd>* e_;
  const OutputPort<Eigen::VectorXd>* theta_hat_;
};

}  // namespace kappa::systems
