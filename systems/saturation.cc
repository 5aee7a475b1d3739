#include "systems/saturation.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa::systems {

Saturation::Saturation(Kind kind, int n, Eigen::VectorXd lower, Eigen::VectorXd upper, double radius)
    : kind_(kind), lower_(std::move(lower)), upper_(std::move(upper)), radius_(radius) {
  u_ = &DeclareVectorInputPort("u", n);
  y_ = &DeclareVectorOutputPort("y", n, &Saturation::CalcOutput);
  if (kind_ == Kind::kBox) {
    for (int i = 0; i < n; ++i) {
      if (std::isfinite(upper_[i])) {
        DeclareWitnessFunction(fmt::format("u[{}] = upper", i), WitnessDirection::kCrossesZero,
                               [this, i](const Context& c) { return EvalInput(c, *u_)[i] - upper_[i]; });
      }
      if (std::isfinite(lower_[i])) {
        DeclareWitnessFunction(fmt::format("u[{}] = lower", i), WitnessDirection::kCrossesZero,
                               [this, i](const Context& c) { return EvalInput(c, *u_)[i] - lower_[i]; });
      }
    }
  } else {
    DeclareWitnessFunction("|u| = radius", WitnessDirection::kCrossesZero,
                           [this](const Context& c) { return EvalInput(c, *u_).norm() - radius_; });
  }
}

std::unique_ptr<Saturation> Saturation::Box(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
  if (lower.size() != upper.size() || lower.size() == 0) {
    throw std::invalid_argument(fmt::format("Saturation: lower limits have size {} and upper limits size {}; both "
                                            "must have the same size >= 1",
                                            lower.size(), upper.size()));
  }
  for (Eigen::Index i = 0; i < lower.size(); ++i) {
    if (std::isnan(lower[i]) || std::isnan(upper[i]) || lower[i] > upper[i]) {
      throw std::invalid_argument(fmt::format("Saturation: entry {} has lower limit {} and upper limit {}; need "
                                              "lower <= upper, not NaN",
                                              i, lower[i], upper[i]));
    }
  }
  return std::unique_ptr<Saturation>(new Saturation(Kind::kBox, static_cast<int>(lower.size()), lower, upper, 0.0));
}

std::unique_ptr<Saturation> Saturation::Symmetric(int n, double limit) {
  if (n < 1) throw std::invalid_argument(fmt::format("Saturation: the size must be >= 1, got {}", n));
  if (!(limit > 0)) throw std::invalid_argument(fmt::format("Saturation: the limit must be > 0, got {}", limit));
  return Box(Eigen::VectorXd::Constant(n, -limit), Eigen::VectorXd::Constant(n, limit));
}

std::unique_ptr<Saturation> Saturation::PaperInput(int n, double tau_max) {
  if (!(tau_max > 0) || !std::isfinite(tau_max)) {
    throw std::invalid_argument(fmt::format("Saturation: tau_max must be > 0 and finite, got {}", tau_max));
  }
  if (n < 1) throw std::invalid_argument(fmt::format("Saturation: the size must be >= 1, got {}", n));
  return Symmetric(n, tau_max / std::sqrt(static_cast<double>(n)));
}

std::unique_ptr<Saturation> Saturation::NormBall(int n, double radius) {
  if (n < 1) throw std::invalid_argument(fmt::format("Saturation: the size must be >= 1, got {}", n));
  if (!(radius > 0) || !std::isfinite(radius)) {
    throw std::invalid_argument(fmt::format("Saturation: the radius must be > 0 and finite, got {}", radius));
  }
  return std::unique_ptr<Saturation>(new Saturation(Kind::kNormBall, n, Eigen::VectorXd(), Eigen::VectorXd(), radius));
}

void Saturation::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  const Eigen::VectorXd& u = EvalInput(context, *u_);
  if (kind_ == Kind::kBox) {
    *y = u.cwiseMax(lower_).cwiseMin(upper_);
    return;
  }
  const double norm = u.norm();
  if (norm <= radius_) {
    *y = u;
  } else {
    *y = (radius_ / norm) * u;
  }
}

}  // namespace kappa::systems
