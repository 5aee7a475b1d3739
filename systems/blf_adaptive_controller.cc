#include "kappa/systems/blf_adaptive_controller.h"

#include <cmath>
#include <stdexcept>
#include <vector>

#include <Eigen/Cholesky>
#include <fmt/format.h>

#include "kappa/systems/adaptive_tracking.h"

namespace kappa::systems {

using internal::Sized;
using internal::TrackingTerms;
using VecN = Sized<Eigen::Dynamic, Eigen::Dynamic>::VecN;

namespace {
// The paper's arm: n = 2 joints, m = 3 unknown parameters, run on fixed-size kernels.
bool IsPaperSize(int n, int m) { return n == 2 && m == 3; }
}  // namespace

double BlfAlphaUpperLimit() { return (std::sqrt(5.0) - 1.0) / 2.0; }

BlfGains BlfGains::ForDesign(const ConstraintDesign& design, const std::string& prefix, const std::string& who) {
  design.Validate(prefix, who);
  if (!(design.delta() > 0)) {
    throw std::invalid_argument(fmt::format(
        "{}: the design's bounds leave no barrier: delta = min({p}beta1 - {p}alpha1, {p}beta2 - {p}alpha2) = {} "
        "({p}beta1 = {}, {p}alpha1 = {}, {p}beta2 = {}, {p}alpha2 = {}); the reference's bounds alpha1, alpha2 must "
        "lie below beta1, beta2",
        who, design.delta(), design.beta1, design.alpha1, design.beta2, design.alpha2, fmt::arg("p", prefix)));
  }
  BlfGains gains;
  gains.alpha = design.alpha;
  gains.kappa = design.kappa();
  return gains;
}

void RequireSpdMatrix(const char* block, const char* name, const Eigen::MatrixXd& value, int rows) {
  if (value.rows() != rows || value.cols() != rows) {
    throw std::invalid_argument(fmt::format("{}: parameter '{}' must be {}x{}, got {}x{}", block, name, rows, rows,
                                            value.rows(), value.cols()));
  }
  for (Eigen::Index i = 0; i < value.size(); ++i) {
    if (!std::isfinite(value.data()[i])) {
      throw std::invalid_argument(fmt::format("{}: parameter '{}' has a non-finite entry {}", block, name, value.data()[i]));
    }
  }
  if (!value.isApprox(value.transpose(), 1e-12)) {
    // Name the worst pair of mirrored entries.
    Eigen::Index worst_i = 0, worst_j = 0;
    (value - value.transpose()).cwiseAbs().maxCoeff(&worst_i, &worst_j);
    if (worst_i > worst_j) std::swap(worst_i, worst_j);
    throw std::invalid_argument(fmt::format("{}: parameter '{}' must be symmetric: entry ({}, {}) is {} but ({}, {}) is {}",
                                            block, name, worst_i, worst_j, value(worst_i, worst_j), worst_j, worst_i,
                                            value(worst_j, worst_i)));
  }
  Eigen::LLT<Eigen::MatrixXd> llt(value);
  if (llt.info() != Eigen::Success) {
    throw std::invalid_argument(fmt::format("{}: parameter '{}' must be positive definite (smallest eigenvalue {})",
                                            block, name, Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(value).eigenvalues()[0]));
  }
}

namespace {
constexpr const char* kBlock = "BlfAdaptiveController";

Eigen::VectorXd Flatten(const Eigen::MatrixXd& m) { return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size()); }

std::function<void(const Eigen::VectorXd&)> SpdValidator(const char* name, int rows) {
  return [name, rows](const Eigen::VectorXd& v) {
    RequireSpdMatrix(kBlock, name, Eigen::Map<const Eigen::MatrixXd>(v.data(), rows, rows), rows);
  };
}

void ValidateAlpha(const Eigen::VectorXd& v) {
  if (!(v[0] > 0 && v[0] < BlfAlphaUpperLimit())) {
    throw std::invalid_argument(fmt::format("{}: parameter 'alpha' must lie in (0, {:.6f}) ((sqrt(5)-1)/2), got {}",
                                            kBlock, BlfAlphaUpperLimit(), v[0]));
  }
}

void ValidateKappa(const Eigen::VectorXd& v) {
  if (!(v[0] > 0) || !std::isfinite(v[0])) {
    throw std::invalid_argument(fmt::format("{}: parameter 'kappa' must be finite and > 0, got {}", kBlock, v[0]));
  }
  // The barrier is kappa² − rᵀr: kappa = 1e200 passed and failed the first step with an infinite barrier.
  if (!std::isfinite(v[0] * v[0])) {
    throw std::invalid_argument(fmt::format("{}: parameter 'kappa' = {} is too large: kappa^2 is not finite", kBlock, v[0]));
  }
  // Nor can it underflow: kappa = 1e-170 made the barrier 0 at r = 0, a breach reported at ||r|| = 0 < kappa.
  if (!std::isnormal(v[0] * v[0])) {
    throw std::invalid_argument(
        fmt::format("{}: parameter 'kappa' = {} is too small: kappa^2 = {} underflows", kBlock, v[0], v[0] * v[0]));
  }
}

std::vector<std::string> StateNames(int n, int m) {
  std::vector<std::string> names;
  for (int i = 0; i < m; ++i) names.push_back(fmt::format("theta_hat[{}]", i));
  for (int i = 0; i < n; ++i) names.push_back(fmt::format("r1[{}]", i));
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) names.push_back(fmt::format("K_d({},{})", i, j));
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) names.push_back(fmt::format("K_2({},{})", i, j));
  return names;
}
}  // namespace

BlfAdaptiveController::BlfAdaptiveController(std::shared_ptr<const models::ManipulatorModel> model, BlfGains gains)
    : model_(std::move(model)), gains_(std::move(gains)) {
  internal::RequireSupportedModel(kBlock, model_.get());
  n_ = model_->num_dofs();
  m_ = model_->num_parameters();
  if (gains_.K1.size() == 0) gains_.K1 = 10.0 * Eigen::MatrixXd::Identity(n_, n_);
  if (gains_.Gamma.size() == 0) gains_.Gamma = 10.0 * Eigen::MatrixXd::Identity(m_, m_);
  if (gains_.Gamma_d.size() == 0) gains_.Gamma_d = 5.0 * Eigen::MatrixXd::Identity(n_, n_);
  if (gains_.Gamma_2.size() == 0) gains_.Gamma_2 = 5.0 * Eigen::MatrixXd::Identity(n_, n_);
  if (std::isnan(gains_.alpha)) throw std::invalid_argument(fmt::format("{}: parameter 'alpha' is NaN", kBlock));
  ValidateAlpha(Eigen::VectorXd::Constant(1, gains_.alpha));
  ValidateKappa(Eigen::VectorXd::Constant(1, gains_.kappa));
  // The parameters are stored flattened: check the shapes here, or a matrix of the wrong shape would be
  // read as an n×n one (or past its end).
  RequireSpdMatrix(kBlock, "K1", gains_.K1, n_);
  RequireSpdMatrix(kBlock, "Gamma", gains_.Gamma, m_);
  RequireSpdMatrix(kBlock, "Gamma_d", gains_.Gamma_d, n_);
  RequireSpdMatrix(kBlock, "Gamma_2", gains_.Gamma_2, n_);
  internal::RequireSigma(kBlock, gains_.sigma);

  q_ = &DeclareVectorInputPort("q", n_);
  qdot_ = &DeclareVectorInputPort("qdot", n_);
  q_d_ = &DeclareVectorInputPort("q_d", n_);
  qdot_d_ = &DeclareVectorInputPort("qdot_d", n_);
  qddot_d_ = &DeclareVectorInputPort("qddot_d", n_);
  tau_ = &DeclareVectorInputPort("tau", n_);

  DeclareContinuousState(Eigen::VectorXd::Zero(m_ + n_ + 2 * n_ * n_), StateNames(n_, m_));
  terms_ = IsPaperSize(n_, m_) ? DeclareCacheEntry(TrackingTerms<2, 3>{})
                               : DeclareCacheEntry(TrackingTerms<Eigen::Dynamic, Eigen::Dynamic>{});

  alpha_ = DeclareNumericParameter("alpha", Eigen::VectorXd::Constant(1, gains_.alpha), ValidateAlpha);
  kappa_ = DeclareNumericParameter("kappa", Eigen::VectorXd::Constant(1, gains_.kappa), ValidateKappa);
  K1_ = DeclareNumericParameter("K1", Flatten(gains_.K1), SpdValidator("K1", n_));
  Gamma_ = DeclareNumericParameter("Gamma", Flatten(gains_.Gamma), SpdValidator("Gamma", m_));
  Gamma_d_ = DeclareNumericParameter("Gamma_d", Flatten(gains_.Gamma_d), SpdValidator("Gamma_d", n_));
  Gamma_2_ = DeclareNumericParameter("Gamma_2", Flatten(gains_.Gamma_2), SpdValidator("Gamma_2", n_));
  sigma_ = DeclareNumericParameter("sigma", Eigen::VectorXd::Constant(1, gains_.sigma),
                                   [](const Eigen::VectorXd& v) { internal::RequireSigma(kBlock, v[0]); });

  const std::vector<int> reference_and_state{0, 1, 2, 3, 4};
  // The output calls the kernel of the model's size directly.
  v_ = IsPaperSize(n_, m_)
           ? &DeclareVectorOutputPort<&BlfAdaptiveController::CalcVFor<2, 3>>("v", n_, reference_and_state)
           : &DeclareVectorOutputPort<&BlfAdaptiveController::CalcVFor<Eigen::Dynamic, Eigen::Dynamic>>(
                 "v", n_, reference_and_state);
  r_ = &DeclareVectorOutputPort(
      "r", n_,
      [this](const Context& c, Eigen::VectorXd* r) {
        const double alpha = EvalNumericParameter(c, alpha_)[0];
        *r = EvalInput(c, *q_) - EvalInput(c, *q_d_);
        *r *= alpha;
        *r += EvalInput(c, *qdot_) - EvalInput(c, *qdot_d_);
      },
      std::vector<int>{0, 1, 2, 3});
  e_ = &DeclareVectorOutputPort(
      "e", n_, [this](const Context& c, Eigen::VectorXd* e) { *e = EvalInput(c, *q_) - EvalInput(c, *q_d_); },
      std::vector<int>{0, 2});
  barrier_ = &DeclareVectorOutputPort(
      "barrier", 1,
      [this](const Context& c, Eigen::VectorXd* b) {
        const double alpha = EvalNumericParameter(c, alpha_)[0];
        const double kappa = EvalNumericParameter(c, kappa_)[0];
        VecN r = (EvalInput(c, *qdot_) - EvalInput(c, *qdot_d_)) + alpha * (EvalInput(c, *q_) - EvalInput(c, *q_d_));
        (*b)[0] = kappa * kappa - r.squaredNorm();
      },
      std::vector<int>{0, 1, 2, 3});
  theta_hat_ = &DeclareStateOutputPort("theta_hat", theta_hat_offset(), m_);
  r1_ = &DeclareStateOutputPort("r1", r1_offset(), n_);
  K_d_ = &DeclareStateOutputPort("K_d", Kd_offset(), n_ * n_);
  K_2_ = &DeclareStateOutputPort("K_2", K2_offset(), n_ * n_);
  DeclareInitializationEvent([this](Context& c) { return CheckInitialBarrier(c); });
}

void BlfAdaptiveController::SetThetaHat(Context& context, const Eigen::Ref<const Eigen::VectorXd>& theta_hat) const {
  internal::SetThetaHat(kBlock, *this, m_, context, theta_hat);
}

EventStatus BlfAdaptiveController::CheckInitialBarrier(const Context& c) const {
  const double alpha = EvalNumericParameter(c, alpha_)[0];
  const double kappa = EvalNumericParameter(c, kappa_)[0];
  const VecN r = (EvalInput(c, *qdot_) - EvalInput(c, *qdot_d_)) + alpha * (EvalInput(c, *q_) - EvalInput(c, *q_d_));
  if (r.norm() < kappa) return EventStatus::Succeeded();
  return EventStatus::Failed(fmt::format(
      "the initial filtered tracking error ||r(0)|| = {:.6g} is not inside the barrier set ||r|| < kappa = {:.6g}; "
      "the BLF laws are undefined there, so the simulation cannot start (move q(0), qdot(0) closer to the "
      "reference)",
      r.norm(), kappa));
}

void BlfAdaptiveController::DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> xdot) const {
  if (IsPaperSize(n_, m_)) {
    CalcDerivativesFor<2, 3>(c, xdot);
  } else {
    CalcDerivativesFor<Eigen::Dynamic, Eigen::Dynamic>(c, xdot);
  }
}

template <int N, int M>
void BlfAdaptiveController::CalcVFor(const Context& c, Eigen::VectorXd* v) const {
  using S = Sized<N, M>;
  const double alpha = EvalNumericParameter(c, alpha_)[0];
  const auto K1 = S::template View<N, N>(EvalNumericParameter(c, K1_).data(), n_, n_);
  // The derivatives need the same terms at the same context: keep them for CalcDerivativesFor.
  auto& terms = c.get_cache_entry<TrackingTerms<N, M>>(terms_);
  terms.Compute(*model_, alpha, EvalInput(c, *q_), EvalInput(c, *qdot_), EvalInput(c, *q_d_), EvalInput(c, *qdot_d_), EvalInput(c, *qddot_d_), K1,
                internal::Segment<M>(c.get_continuous_state(), theta_hat_offset(), m_));
  terms.version = c.version();
  *v = terms.v;
}

template <int N, int M>
void BlfAdaptiveController::CalcDerivativesFor(const Context& c, Eigen::Ref<Eigen::VectorXd> xdot) const {
  using S = Sized<N, M>;
  const auto x = c.get_continuous_state();
  // Computing v at this very context left the same terms in the cache; otherwise compute them into it.
  // (alpha and θ̂ are read only then: the diagram's sweep computed v first.)
  const auto K1 = S::template View<N, N>(EvalNumericParameter(c, K1_).data(), n_, n_);
  auto& terms = c.get_cache_entry<TrackingTerms<N, M>>(terms_);
  if (terms.version != c.version()) {
    const double alpha = EvalNumericParameter(c, alpha_)[0];
    const typename S::VecM theta_hat = internal::Segment<M>(x, theta_hat_offset(), m_);
    terms.Compute(*model_, alpha, EvalInput(c, *q_), EvalInput(c, *qdot_), EvalInput(c, *q_d_), EvalInput(c, *qdot_d_), EvalInput(c, *qddot_d_), K1,
                  theta_hat);
    terms.version = c.version();
  }
  const double kappa = EvalNumericParameter(c, kappa_)[0];
  const auto Gamma = S::template View<M, M>(EvalNumericParameter(c, Gamma_).data(), m_, m_);
  const auto Gamma_d = S::template View<N, N>(EvalNumericParameter(c, Gamma_d_).data(), n_, n_);
  const auto Gamma_2 = S::template View<N, N>(EvalNumericParameter(c, Gamma_2_).data(), n_, n_);
  const typename S::VecN r1 = internal::Segment<N>(x, r1_offset(), n_);
  const auto K2 = S::template View<N, N>(x.data() + K2_offset(), n_, n_);
  const double barrier = kappa * kappa - terms.r.squaredNorm();
  if (!(barrier > 0)) {
    throw BarrierBreach(
        fmt::format("{} '{}': the barrier is breached at t = {:.9g} s: r^T r = {:.9g} >= kappa^2 = {:.9g} (||r|| = "
                    "{:.9g}, kappa = {:.9g}); the BLF laws are undefined beyond it",
                    kBlock, GetDescription(), c.get_time(), terms.r.squaredNorm(), kappa * kappa, terms.r.norm(), kappa),
        c.get_time(), terms.r.norm(), kappa);
  }
  const typename S::VecN delta_tau = EvalInput(c, *tau_) - terms.v;
  const typename S::VecN r_d = terms.r - r1;
  const typename S::VecN weighted = terms.r / barrier + r_d;

  // θ̂̇ = Γ Yᵀ (r/b + r_d),  ṙ₁ = −K₁ r₁ + K₂ Δτ,  K̇_d = −Γ_d (r/b + r_d) Δτᵀ,  K̇₂ = −Γ₂ r Δτᵀ / b.
  const typename S::VecM YT_weighted = terms.RegressorTransposeTimes(weighted);
  // With a σ-modification (not in the paper): θ̂̇ = Γ (Yᵀ (r/b + r_d) − σ θ̂).
  const double sigma = EvalNumericParameter(c, sigma_)[0];
  if (sigma == 0) {
    internal::Segment<M>(xdot, theta_hat_offset(), m_).noalias() = Gamma.lazyProduct(YT_weighted);
  } else {
    const typename S::VecM leaked = YT_weighted - sigma * internal::Segment<M>(x, theta_hat_offset(), m_);
    internal::Segment<M>(xdot, theta_hat_offset(), m_).noalias() = Gamma.lazyProduct(leaked);
  }
  typename S::VecN r1_dot = -K1.lazyProduct(r1);
  r1_dot.noalias() += K2.lazyProduct(delta_tau);
  internal::Segment<N>(xdot, r1_offset(), n_) = r1_dot;
  Eigen::Map<typename S::MatNN> Kd_dot(xdot.data() + Kd_offset(), n_, n_);
  Eigen::Map<typename S::MatNN> K2_dot(xdot.data() + K2_offset(), n_, n_);
  const typename S::VecN Gd_weighted = Gamma_d.lazyProduct(weighted);
  Kd_dot.noalias() = -Gd_weighted * delta_tau.transpose();
  const typename S::VecN G2_r = Gamma_2.lazyProduct(terms.r) / barrier;
  K2_dot.noalias() = -G2_r * delta_tau.transpose();
}

}  // namespace kappa::systems
