#include "kappa/systems/saturation.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/systems/safe_norm.h"

namespace kappa::systems {

using internal::SafeNorm;

Saturation::Saturation(Kind kind, int n, Eigen::VectorXd lower, Eigen::VectorXd upper, double radius)
    : kind_(kind), lower_(std::move(lower)), upper_(std::move(upper)), radius_(radius) {
  u_ = &DeclareVectorInputPort("u", n);
  y_ = &DeclareVectorOutputPort<&Saturation::CalcOutput>("y", n);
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
                           [this](const Context& c) { return SafeNorm(EvalInput(c, *u_)) - radius_; });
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
    // Both limits at +inf (or both at -inf) would make every output entry infinite.
    if (lower[i] == INFINITY || upper[i] == -INFINITY) {
      throw std::invalid_argument(fmt::format("Saturation: entry {} has lower limit {} and upper limit {}; the "
                                              "output would be infinite (need lower < +inf and upper > -inf)",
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
  // tau_max/√n rounded to nearest can put the corner, where every entry saturates, an ulp outside the
  // ball (n = 2, tau_max = 48.27 gave ||y|| = 48.27000000000001, which a non-strict monitor calls a
  // violation): step the limit down until the corner's norm, computed as NormMonitor computes it, is inside.
  double limit = tau_max / std::sqrt(static_cast<double>(n));
  if (!std::isfinite(Eigen::VectorXd::Constant(n, limit).norm())) {
    // The norm squares its entries: past ~1e154 it is infinite and the search below never ends.
    throw std::invalid_argument(
        fmt::format("Saturation: tau_max = {:g} is too large for {} entries: the norm of the saturated input overflows",
                    tau_max, n));
  }
  while (Eigen::VectorXd::Constant(n, limit).norm() > tau_max) limit = std::nextafter(limit, 0.0);
  return Symmetric(n, limit);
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
  const double norm = SafeNorm(u);
  if (norm <= radius_) {
    *y = u;
    return;
  }
  // The direction from u scaled by a power of two, exactly, to a largest entry of about 1: past the largest
  // double ‖u‖ is inf, and radius/‖u‖ may underflow (R = 1e-20, u = 1e304 gave 0). The same bits as
  // radius/‖u‖ · u where neither happens (scaling by powers of two is exact).
  const double power = std::ldexp(1.0, -std::ilogb(u.cwiseAbs().maxCoeff()));
  *y = power * u;
  const double base_norm = SafeNorm(*y);
  // radius/norm rounded can leave ||y|| an ulp above the radius: shrink the scale until it is inside.
  double scale = radius_ / base_norm;
  *y = (power * u) * scale;
  while (SafeNorm(*y) > radius_) {
    scale = std::nextafter(scale, 0.0);
    *y = (power * u) * scale;
  }
}

}  // namespace kappa::systems
