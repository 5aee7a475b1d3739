#pragma once

// Terms shared by the paper's two adaptive controllers (shared/notes/paper.md): tracking errors, the known
// inertia, the force regressor, and the certainty-equivalence input. Fixed-capacity Eigen types keep the
// hot path free of heap allocation.

#include <Eigen/Core>

#include "models/manipulator_model.h"

namespace kappa::systems::internal {

constexpr int kMaxDofs = 8;
constexpr int kMaxParams = 16;
using VecN = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDofs, 1>;
using VecM = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxParams, 1>;
using MatNN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDofs, kMaxDofs>;
using MatNM = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDofs, kMaxParams>;

/// e = q − q_d, ė = q̇ − q̇_d, r = ė + α e; M(q), h₀(q, q̇), W(q, q̇); and, once filled, the input v.
struct TrackingTerms {
  VecN e, edot, r, h0, v;
  MatNN M;
  MatNM W;

  void Compute(const models::ManipulatorModel& model, double alpha, const Eigen::VectorXd& q,
               const Eigen::VectorXd& qdot, const Eigen::VectorXd& q_d, const Eigen::VectorXd& qdot_d) {
    const int n = model.num_dofs();
    const int m = model.num_parameters();
    e = q - q_d;
    edot = qdot - qdot_d;
    r = edot + alpha * e;
    M.resize(n, n);
    W.resize(n, m);
    h0.resize(n);
    model.CalcMassMatrix(q, M);
    model.CalcKnownForces(q, qdot, h0);
    model.CalcForceRegressor(q, qdot, W);
  }

  /// v = g⁻¹(−Y θ̂ − f₀ − K₁ r) with g = M⁻¹, Y = −M⁻¹ W, f₀ = −q̈_d + α ė − M⁻¹ h₀, i.e.
  /// v = W θ̂ + h₀ + M (q̈_d − α ė − K₁ r): no inverse needed.
  template <class Out>
  void CertaintyEquivalenceInput(const Eigen::Ref<const Eigen::VectorXd>& theta_hat, const Eigen::VectorXd& qddot_d,
                                 double alpha, const Eigen::Ref<const Eigen::MatrixXd>& K1, Out* v) const {
    // Coefficient-based (lazy) products: at these sizes Eigen's blocked kernels cost more than the math.
    VecN a = qddot_d - alpha * edot;
    a.noalias() -= K1.lazyProduct(r);
    v->noalias() = W.lazyProduct(theta_hat);
    *v += h0;
    v->noalias() += M.lazyProduct(a);
  }
};

}  // namespace kappa::systems::internal
