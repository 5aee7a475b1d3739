#include "kappa/systems/classical_adaptive_controller.h"

#include <cmath>
#include <stdexcept>

#include <Eigen/Cholesky>
#include <fmt/format.h>

#include "kappa/systems/adaptive_tracking.h"
#include "kappa/systems/blf_adaptive_controller.h"

namespace kappa::systems {

using Terms = internal::TrackingTerms<Eigen::Dynamic, Eigen::Dynamic>;

namespace {
constexpr const char* kBlock = "ClassicalAdaptiveController";

Eigen::VectorXd Flatten(const Eigen::MatrixXd& m) { return Eigen::Map<const Eigen::VectorXd>(m.data(), m.size()); }

void ValidateAlpha(const Eigen::VectorXd& v) {
  if (!(v[0] > 0) || !std::isfinite(v[0])) {
    throw std::invalid_argument(fmt::format("{}: parameter 'alpha' must be > 0, got {}", kBlock, v[0]));
  }
}
}  // namespace

ClassicalAdaptiveController::ClassicalAdaptiveController(std::shared_ptr<const models::ManipulatorModel> model,
                                                         ClassicalGains gains)
    : model_(std::move(model)), gains_(std::move(gains)) {
  internal::RequireSupportedModel(kBlock, model_.get());
  n_ = model_->num_dofs();
  m_ = model_->num_parameters();
  if (gains_.K1.size() == 0) gains_.K1 = 10.0 * Eigen::MatrixXd::Identity(n_, n_);
  if (gains_.Gamma.size() == 0) gains_.Gamma = 100.0 * Eigen::MatrixXd::Identity(m_, m_);
  if (std::isnan(gains_.alpha)) throw std::invalid_argument(fmt::format("{}: parameter 'alpha' is NaN", kBlock));
  ValidateAlpha(Eigen::VectorXd::Constant(1, gains_.alpha));
  // The parameters are stored flattened: check the shapes here, or a matrix of the wrong shape would be
  // read as an n×n one (or past its end).
  RequireSpdMatrix(kBlock, "K1", gains_.K1, n_);
  RequireSpdMatrix(kBlock, "Gamma", gains_.Gamma, m_);
  internal::RequireSigma(kBlock, gains_.sigma);

  q_ = &DeclareVectorInputPort("q", n_);
  qdot_ = &DeclareVectorInputPort("qdot", n_);
  q_d_ = &DeclareVectorInputPort("q_d", n_);
  qdot_d_ = &DeclareVectorInputPort("qdot_d", n_);
  qddot_d_ = &DeclareVectorInputPort("qddot_d", n_);

  std::vector<std::string> names;
  for (int i = 0; i < m_; ++i) names.push_back(fmt::format("theta_hat[{}]", i));
  DeclareContinuousState(Eigen::VectorXd::Zero(m_), names);

  alpha_ = DeclareNumericParameter("alpha", Eigen::VectorXd::Constant(1, gains_.alpha), ValidateAlpha);
  const int n = n_, m = m_;
  K1_ = DeclareNumericParameter("K1", Flatten(gains_.K1), [n](const Eigen::VectorXd& v) {
    RequireSpdMatrix(kBlock, "K1", Eigen::Map<const Eigen::MatrixXd>(v.data(), n, n), n);
  });
  Gamma_ = DeclareNumericParameter("Gamma", Flatten(gains_.Gamma), [m](const Eigen::VectorXd& v) {
    RequireSpdMatrix(kBlock, "Gamma", Eigen::Map<const Eigen::MatrixXd>(v.data(), m, m), m);
  });
  sigma_ = DeclareNumericParameter("sigma", Eigen::VectorXd::Constant(1, gains_.sigma),
                                   [](const Eigen::VectorXd& v) { internal::RequireSigma(kBlock, v[0]); });

  tau_ = &DeclareVectorOutputPort<&ClassicalAdaptiveController::CalcTau>("tau", n_);
  r_ = &DeclareVectorOutputPort(
      "r", n_,
      [this](const Context& c, Eigen::VectorXd* r) {
        *r = (EvalInput(c, *qdot_) - EvalInput(c, *qdot_d_)) + EvalNumericParameter(c, alpha_)[0] * (EvalInput(c, *q_) - EvalInput(c, *q_d_));
      },
      std::vector<int>{0, 1, 2, 3});
  e_ = &DeclareVectorOutputPort(
      "e", n_, [this](const Context& c, Eigen::VectorXd* e) { *e = EvalInput(c, *q_) - EvalInput(c, *q_d_); },
      std::vector<int>{0, 2});
  theta_hat_ = &DeclareStateOutputPort("theta_hat", 0, m_);
}

void ClassicalAdaptiveController::SetThetaHat(Context& context, const Eigen::Ref<const Eigen::VectorXd>& theta_hat) const {
  internal::SetThetaHat(kBlock, *this, m_, context, theta_hat);
}

void ClassicalAdaptiveController::CalcTau(const Context& c, Eigen::VectorXd* tau) const {
  const double alpha = EvalNumericParameter(c, alpha_)[0];
  const Eigen::Map<const Eigen::MatrixXd> K1(EvalNumericParameter(c, K1_).data(), n_, n_);
  Terms terms;
  terms.Compute(*model_, alpha, EvalInput(c, *q_), EvalInput(c, *qdot_), EvalInput(c, *q_d_), EvalInput(c, *qdot_d_), EvalInput(c, *qddot_d_), K1,
                c.get_continuous_state());
  *tau = terms.v;
}

void ClassicalAdaptiveController::DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> xdot) const {
  const double alpha = EvalNumericParameter(c, alpha_)[0];
  const Eigen::Map<const Eigen::MatrixXd> K1(EvalNumericParameter(c, K1_).data(), n_, n_);
  const Eigen::Map<const Eigen::MatrixXd> Gamma(EvalNumericParameter(c, Gamma_).data(), m_, m_);
  Terms terms;
  terms.Compute(*model_, alpha, EvalInput(c, *q_), EvalInput(c, *qdot_), EvalInput(c, *q_d_), EvalInput(c, *qdot_d_), EvalInput(c, *qddot_d_), K1,
                c.get_continuous_state());
  // θ̂̇ = Γ Yᵀ r, or Γ (Yᵀ r − σ θ̂) with a σ-modification (not in the paper).
  const auto YT_r = terms.RegressorTransposeTimes(terms.r);
  const double sigma = EvalNumericParameter(c, sigma_)[0];
  if (sigma == 0) {
    xdot.noalias() = Gamma.lazyProduct(YT_r);
  } else {
    auto leaked = YT_r;  // of fixed capacity: nothing allocated
    leaked -= sigma * c.get_continuous_state();
    xdot.noalias() = Gamma.lazyProduct(leaked);
  }
}

}  // namespace kappa::systems
