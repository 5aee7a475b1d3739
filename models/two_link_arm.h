#pragma once

#include "kappa/models/manipulator_model.h"

namespace kappa::models {

/// The paper's two-link direct-drive arm (Section IV), horizontal so that G_r = 0:
///   M = [[p1 + 2 p3 c2, p2 + p3 c2], [p2 + p3 c2, p2]],  V_m q̇ = p3 w(q, q̇),  F_d = diag(fd1, fd2) q̇,
///   w = [−s2 (2 q̇1 q̇2 + q̇2²), s2 q̇1²].
/// M is known; θ = [p3, fd1, fd2] is unknown, so h₀ = 0 and W = [w, (q̇1, 0)ᵀ, (0, q̇2)ᵀ]
/// (docs/paper.md). Units: kg·m² for p1..p3, N·m·s for fd1, fd2.
class TwoLinkArm final : public ManipulatorModel {
 public:
  struct Parameters {
    double p1 = 3.473;
    double p2 = 0.196;
    double p3 = 0.242;
    double fd1 = 5.3;
    double fd2 = 1.1;
  };

  /// The paper's arm.
  TwoLinkArm();
  /// Throws std::invalid_argument naming the parameter if one is not finite, if p2 is not positive, if
  /// p3 or a damping is negative, or if M(q) is not positive definite for every q
  /// (that needs p2 (p1 − p2) > p3²).
  explicit TwoLinkArm(const Parameters& parameters);

  const Parameters& parameters() const { return parameters_; }

  int num_dofs() const override { return 2; }
  int num_parameters() const override { return 3; }
  std::string name() const override { return "TwoLinkArm"; }
  const Eigen::VectorXd& true_parameters() const override { return theta_; }

  void CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q,
                      Eigen::Ref<Eigen::MatrixXd> M) const override;
  void CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>& q,
                       const Eigen::Ref<const Eigen::VectorXd>& qdot,
                       Eigen::Ref<Eigen::VectorXd> h) const override;
  void CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>& q,
                          const Eigen::Ref<const Eigen::VectorXd>& qdot,
                          Eigen::Ref<Eigen::MatrixXd> W) const override;
  /// M, h₀ = 0 and W with sin q₂ and cos q₂ taken once.
  void CalcDynamicsTerms(const double* q, const double* qdot, double* M, double* h0, double* W) const override;
  /// Closed form of M⁻¹(τ − V_m q̇ − F_d q̇) with the 2×2 inverse written out.
  void CalcForwardDynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                           const Eigen::Ref<const Eigen::VectorXd>& qdot,
                           const Eigen::Ref<const Eigen::VectorXd>& tau,
                           Eigen::Ref<Eigen::VectorXd> qddot) const override;
  /// The same closed form on raw arrays.
  void CalcJointAccelerations(const double* q, const double* qdot, const double* tau, double* qddot) const override;

 private:
  Parameters parameters_;
  Eigen::VectorXd theta_;
};

}  // namespace kappa::models
