#pragma once

// Terms shared by the paper's two adaptive controllers (docs/paper.md): tracking errors, the known
// inertia, the force regressor, and the certainty-equivalence input. Templated on the sizes so that the
// paper's arm (n = 2, m = 3) runs on fixed-size Eigen types; any other size runs on fixed-capacity dynamic
// types. Neither allocates.

#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <fmt/format.h>

#include "kappa/framework/context.h"
#include "kappa/framework/leaf_system.h"
#include "kappa/models/manipulator_model.h"

namespace kappa::systems::internal {

constexpr int kMaxDofs = 8;
constexpr int kMaxParams = 16;

/// Throws std::invalid_argument naming `block` if `model` is null or larger than the kernels support.
inline void RequireSupportedModel(const char* block, const models::ManipulatorModel* model) {
  if (model == nullptr) throw std::invalid_argument(std::string(block) + ": the model is null");
  if (model->num_dofs() > kMaxDofs || model->num_parameters() > kMaxParams) {
    throw std::invalid_argument(std::string(block) + ": supports up to " + std::to_string(kMaxDofs) + " joints and " +
                                std::to_string(kMaxParams) + " parameters; model '" + model->name() + "' has " +
                                std::to_string(model->num_dofs()) + " and " + std::to_string(model->num_parameters()));
  }
}

/// Writes θ̂ (the first m entries of `self`'s continuous state) in `context`, `self`'s own context. Throws
/// std::invalid_argument naming `block`, the system and the values for a context of another system, a θ̂ of
/// another size or a non-finite entry; the context is then unchanged.
// The σ-modification's leak rate (not in the paper; 0 is the paper's law): >= 0 and finite.
inline void RequireSigma(const char* block, double sigma) {
  if (!(sigma >= 0) || !std::isfinite(sigma)) {
    throw std::invalid_argument(
        fmt::format("{}: parameter 'sigma' must be >= 0 and finite (0 = the paper's law), got {}", block, sigma));
  }
}

inline void SetThetaHat(const char* block, const LeafSystem& self, int m, Context& context,
                        const Eigen::Ref<const Eigen::VectorXd>& theta_hat) {
  const std::string who = fmt::format("{} '{}'", block, self.GetDescription());
  if (&context.get_system() != &self) {
    throw std::invalid_argument(fmt::format(
        "{}: SetThetaHat was given the context of {}; pass this controller's own (Diagram::GetMutableSubsystemContext)",
        who, kappa::internal::ContextOwner(self, context)));
  }
  if (theta_hat.size() != m) {
    throw std::invalid_argument(
        fmt::format("{}: SetThetaHat needs {} entries (the model's parameters), got {}", who, m, theta_hat.size()));
  }
  for (Eigen::Index i = 0; i < m; ++i) {
    if (!std::isfinite(theta_hat[i])) {
      throw std::invalid_argument(fmt::format("{}: SetThetaHat: theta_hat[{}] is {}", who, i, theta_hat[i]));
    }
  }
  context.get_mutable_continuous_state().head(m) = theta_hat;
}

/// Eigen types for n joints and m parameters (Eigen::Dynamic for sizes known only at run time).
template <int N, int M>
struct Sized {
  static constexpr int kN = N == Eigen::Dynamic ? kMaxDofs : N;
  static constexpr int kM = M == Eigen::Dynamic ? kMaxParams : M;
  using VecN = Eigen::Matrix<double, N, 1, 0, kN, 1>;
  using VecM = Eigen::Matrix<double, M, 1, 0, kM, 1>;
  using MatNN = Eigen::Matrix<double, N, N, 0, kN, kN>;
  using MatMM = Eigen::Matrix<double, M, M, 0, kM, kM>;
  using MatNM = Eigen::Matrix<double, N, M, 0, kN, kM>;
  /// A read-only view of `rows`×`cols` doubles as a matrix of these compile-time sizes.
  template <int R, int C>
  static Eigen::Map<const Eigen::Matrix<double, R, C>> View(const double* data, int rows, int cols) {
    return Eigen::Map<const Eigen::Matrix<double, R, C>>(data, rows, cols);
  }
};

/// Entries [offset, offset + size) of `x`, as a block of compile-time size K when K is not Eigen::Dynamic
/// (so that the paper's sizes get unrolled copies instead of run-time loops).
template <int K, class V>
auto Segment(V&& x, int offset, int size) {
  if constexpr (K == Eigen::Dynamic) {
    return x.segment(offset, size);
  } else {
    return x.template segment<K>(offset);
  }
}

/// e = q − q_d, ė = q̇ − q̇_d, r = ė + α e; M(q), h₀(q, q̇), W(q, q̇); and the input
/// v = g⁻¹(−Y θ̂ − f₀ − K₁ r) with g = M⁻¹, Y = −M⁻¹ W, f₀ = −q̈_d + α ė − M⁻¹ h₀, that is
/// v = W θ̂ + h₀ + M (q̈_d − α ė − K₁ r): no inverse needed.
template <int N, int M>
struct TrackingTerms {
  using S = Sized<N, M>;
  // Zero-initialized (empty when the size is dynamic), so that copying a fresh cache entry reads no
  // uninitialized memory.
  static constexpr int kInitN = N == Eigen::Dynamic ? 0 : N;
  static constexpr int kInitM = M == Eigen::Dynamic ? 0 : M;
  typename S::VecN e = S::VecN::Zero(kInitN), edot = S::VecN::Zero(kInitN), r = S::VecN::Zero(kInitN),
                   h0 = S::VecN::Zero(kInitN), v = S::VecN::Zero(kInitN);
  typename S::MatNN Mq = S::MatNN::Zero(kInitN, kInitN);
  typename S::MatNM W = S::MatNM::Zero(kInitN, kInitM);
  unsigned long version = ~0ul;  ///< Context::version() these terms were computed at

  template <class K1Type, class ThetaType>
  void Compute(const models::ManipulatorModel& model, double alpha, const Eigen::VectorXd& q,
               const Eigen::VectorXd& qdot, const Eigen::VectorXd& q_d, const Eigen::VectorXd& qdot_d,
               const Eigen::VectorXd& qddot_d, const K1Type& K1, const ThetaType& theta_hat) {
    e = q - q_d;
    edot = qdot - qdot_d;
    r = edot + alpha * e;
    if constexpr (N == Eigen::Dynamic || M == Eigen::Dynamic) {
      const int n = model.num_dofs();
      const int m = model.num_parameters();
      Mq.resize(n, n);
      W.resize(n, m);
      h0.resize(n);
    }
    model.CalcDynamicsTerms(q.data(), qdot.data(), Mq.data(), h0.data(), W.data());
    // Coefficient-based (lazy) products: at these sizes Eigen's blocked kernels cost more than the math.
    typename S::VecN a = qddot_d - alpha * edot;
    a.noalias() -= K1.lazyProduct(r);
    v.noalias() = W.lazyProduct(theta_hat);
    v += h0;
    v.noalias() += Mq.lazyProduct(a);
  }

  [[noreturn]] static void ThrowNotPositiveDefinite() {
    throw std::runtime_error(
        "the model's mass matrix M(q) is not positive definite (its Cholesky factorization failed, or its 2x2 "
        "determinant or first entry is not > 0); a manipulator's M(q) must be");
  }
  /// Yᵀ x = −Wᵀ M⁻¹ x.
  typename S::VecM RegressorTransposeTimes(const typename S::VecN& x) const {
    typename S::VecN Minv_x;
    if constexpr (N == 2) {
      // Cramer's rule: M is symmetric positive definite and 2×2, so this is exact to rounding and is what
      // a hand-written loop does.
      const double det = Mq(0, 0) * Mq(1, 1) - Mq(0, 1) * Mq(1, 0);
      // Exactly positive definiteness for a symmetric 2×2 (an indefinite M inverted silently).
      if (!(Mq(0, 0) > 0 && det > 0)) ThrowNotPositiveDefinite();
      Minv_x[0] = (Mq(1, 1) * x[0] - Mq(0, 1) * x[1]) / det;
      Minv_x[1] = (Mq(0, 0) * x[1] - Mq(1, 0) * x[0]) / det;
    } else {
      const Eigen::LLT<typename S::MatNN> llt(Mq);
      // A failed factorization solves with its half-finished factor: finite, wrong adaptation.
      if (llt.info() != Eigen::Success) ThrowNotPositiveDefinite();
      Minv_x = llt.solve(x);
    }
    return -W.transpose().lazyProduct(Minv_x);
  }
};

}  // namespace kappa::systems::internal
