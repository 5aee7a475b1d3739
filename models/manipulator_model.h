#pragma once

#include <string>

#include <Eigen/Dense>

#include "kappa/framework/eigen_settings.h"

namespace kappa::models {

/// An Euler-Lagrange manipulator  M(q) q̈ + h₀(q, q̇) + W(q, q̇) θ = τ  split the way a model-based adaptive
/// controller sees it (docs/paper.md):
///  - M(q), the generalized inertia (n×n), is known;
///  - h₀(q, q̇), the known generalized forces (Coriolis, gravity, friction the designer trusts), n;
///  - W(q, q̇) θ, the forces linear in the unknown parameters θ (m), with W the force regressor (n×m).
/// The paper's regressor of ṙ = f₀ + Yθ + gτ is then Y = −M⁻¹ W and g = M⁻¹.
/// `true_parameters()` is θ of the physical system, used by plants that integrate the true dynamics.
/// Units: q in rad or m, q̇ in rad/s or m/s, τ in N·m or N.
class ManipulatorModel {
 public:
  virtual ~ManipulatorModel() = default;

  /// Degrees of freedom n.
  virtual int num_dofs() const = 0;
  /// Number of unknown parameters m.
  virtual int num_parameters() const = 0;
  /// A short human-readable name, used in error messages.
  virtual std::string name() const = 0;
  /// θ of the physical system (size m).
  virtual const Eigen::VectorXd& true_parameters() const = 0;

  /// Writes M(q) (n×n, symmetric positive definite) into `M`, which must already be n×n.
  virtual void CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q,
                              Eigen::Ref<Eigen::MatrixXd> M) const = 0;
  /// Writes the known forces h₀(q, q̇) (n) into `h`.
  virtual void CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>& q,
                               const Eigen::Ref<const Eigen::VectorXd>& qdot,
                               Eigen::Ref<Eigen::VectorXd> h) const = 0;
  /// Writes the force regressor W(q, q̇) (n×m) into `W`.
  virtual void CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>& q,
                                  const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                  Eigen::Ref<Eigen::MatrixXd> W) const = 0;

  /// M(q), h₀(q, q̇) and W(q, q̇) in one call, into column-major arrays of n×n, n and n×m doubles: what a
  /// controller evaluates at every step. Models override it to share work between the three (the two-link
  /// arm takes sin q₂ and cos q₂ once) and to skip the Eigen::Ref plumbing; the default calls the three
  /// methods above.
  virtual void CalcDynamicsTerms(const double* q, const double* qdot, double* M, double* h0, double* W) const;

  /// Forward dynamics of the true system: q̈ = M⁻¹ (τ − h₀ − W θ_true). Models with a cheaper
  /// closed form override it. Allocates nothing for n ≤ 6.
  virtual void CalcForwardDynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                                   const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                   const Eigen::Ref<const Eigen::VectorXd>& tau,
                                   Eigen::Ref<Eigen::VectorXd> qddot) const;
  /// The same forward dynamics on raw arrays of n doubles: what a plant evaluates at every derivative.
  /// Models override it to skip the Eigen::Ref plumbing; the default forwards to CalcForwardDynamics.
  virtual void CalcJointAccelerations(const double* q, const double* qdot, const double* tau, double* qddot) const;

 protected:
  /// For the Eigen entry points: throws std::invalid_argument "<name>::<method>: '<argument>' is RxC,
  /// expected WxV" unless the shape is the expected one (a wrong one wrote out of bounds).
  void CheckSize(const char* method, const char* argument, Eigen::Index rows, Eigen::Index cols,
                 Eigen::Index want_rows, Eigen::Index want_cols) const;
};

}  // namespace kappa::models
