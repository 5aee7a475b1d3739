#include "kappa/systems/design_check.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <boost/math/tools/minima.hpp>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "kappa/systems/blf_adaptive_controller.h"

namespace kappa::systems {

void ConstraintDesign::Validate(const std::string& prefix, const std::string& who) const {
  for (auto [name, value] : {std::pair{"alpha", alpha}, {"alpha1", alpha1}, {"alpha2", alpha2}, {"beta1", beta1},
                             {"beta2", beta2}, {"tau_max", tau_max}}) {
    if (!(value > 0) || !std::isfinite(value)) {
      throw std::invalid_argument(fmt::format("{}: '{}{}' must be > 0 and finite, got {}", who, prefix, name, value));
    }
  }
  for (auto [name, value] : {std::pair{"beta1", beta1}, {"beta2", beta2}, {"tau_max", tau_max}}) {
    if (value > kMaxNormBound) {
      throw std::invalid_argument(fmt::format(
          "{}: '{}{}' must be at most {:g} (the norm of a vector near it overflows), got {:g}", who, prefix, name,
          kMaxNormBound, value));
    }
  }
}

double ConstraintDesign::delta() const { return std::min(delta1(), delta2()); }

bool DesignReport::all_ok() const {
  return std::all_of(checks.begin(), checks.end(), [](const DesignCheck& c) { return c.ok; });
}

const DesignCheck* DesignReport::Find(const std::string& name) const {
  for (const auto& c : checks) {
    if (c.name.rfind(name, 0) == 0) return &c;
  }
  return nullptr;
}

double DesignSampleStep(double t_final) {
  if (!(t_final > 0) || !std::isfinite(t_final)) {
    throw std::invalid_argument(fmt::format("design check: t_final must be > 0 and finite, got {}", t_final));
  }
  double step = std::max(1e-3, t_final / kMaxDesignSamples);
  while (t_final / step > kMaxDesignSamples) step = std::nextafter(step, INFINITY);
  return step;
}

DesignReport CheckDesign(const ConstraintDesign& design, const TrajectorySource& reference, const Eigen::VectorXd& q0,
                         const Eigen::VectorXd& qdot0, double t_final, double sample_dt) {
  design.Validate();
  const int n = reference.size();
  if (q0.size() != n || qdot0.size() != n) {
    throw std::invalid_argument(fmt::format("design check: q0 has {} and qdot0 {} entries; the reference has {}",
                                            q0.size(), qdot0.size(), n));
  }
  // A NaN start made every initial-condition row "value nan, not ok" instead of an error naming it.
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!std::isfinite(q0[i])) throw std::invalid_argument(fmt::format("design check: q0[{}] = {} is not finite", i, q0[i]));
    if (!std::isfinite(qdot0[i])) {
      throw std::invalid_argument(fmt::format("design check: qdot0[{}] = {} is not finite", i, qdot0[i]));
    }
  }
  if (!(t_final > 0) || !std::isfinite(t_final) || !(sample_dt > 0) || !std::isfinite(sample_dt)) {
    throw std::invalid_argument(
        fmt::format("design check: t_final ({}) and sample_dt ({}) must be > 0 and finite", t_final, sample_dt));
  }
  // The reference is sampled t_final / sample_dt times: 1e-300 made that count infinite (an undefined
  // conversion that sampled nothing and passed).
  constexpr double kMaxSamples = kMaxDesignSamples;
  if (t_final / sample_dt > kMaxSamples) {
    throw std::invalid_argument(fmt::format(
        "design check: t_final / sample_dt = {} / {} = {:.3g} samples of the reference, more than {:.0e}", t_final,
        sample_dt, t_final / sample_dt, kMaxSamples));
  }
  DesignReport report{design.delta1(), design.delta2(), design.delta(), design.kappa(), {}};
  auto add = [&](std::string name, double value, double bound, bool ok) {
    report.checks.push_back({std::move(name), value, bound, ok});
  };
  add("0 < alpha < (sqrt(5)-1)/2", design.alpha, BlfAlphaUpperLimit(),
      design.alpha > 0 && design.alpha < BlfAlphaUpperLimit());
  add("alpha1 < beta1", design.alpha1, design.beta1, design.alpha1 < design.beta1);
  add("alpha2 < beta2", design.alpha2, design.beta2, design.alpha2 < design.beta2);

  Eigen::VectorXd q(n), qd(n), qdd(n);
  // ‖q_d(t)‖ and ‖q̇_d(t)‖, refusing a reference that is not finite there (std::max drops a NaN, so a NaN
  // reference would pass Assumption 1 unseen).
  auto norms_at = [&](double t) {
    reference.Evaluate(t, q, qd, qdd);
    if (!q.allFinite() || !qd.allFinite()) {
      throw std::invalid_argument(fmt::format(
          "design check: the reference is not finite at t = {} s (q_d = [{}], qdot_d = [{}])", t,
          fmt::join(q.data(), q.data() + n, ", "), fmt::join(qd.data(), qd.data() + n, ", ")));
    }
    return std::array<double, 2>{q.norm(), qd.norm()};
  };
  // Each norm is sampled, and a sampled local maximum (t₋, t₀, t₊) that the parabola through its three
  // samples could lift above the largest value found so far is refined by Brent's method on [t₋, t₊]:
  // sampling every 1 ms alone put the paper's max ‖q̇_d‖ = √0.5 at 0.70710677, 6e-9 low. (With f₀ the
  // largest of the three, the parabola's vertex exceeds it by at most |f₋ − 2f₀ + f₊| / 8.) The first and
  // the last interval are refined when their outer sample is the larger: a peak inside them has no
  // sample on its far side.
  std::array<double, 2> best{0.0, 0.0};
  std::array<double, 3> t_window{};
  std::array<std::array<double, 3>, 2> f_window{};
  // Brent's method over the offset s = t − t_lo, not over t: its tolerance is relative to the argument, and
  // relative to t it grew past the bracket on long horizons (no refinement at all near t = 1e5 s).
  auto refine_on = [&](int which, double t_lo, double t_hi) {
    const auto minus_norm = [&](double s) { return -norms_at(std::min(t_hi, t_lo + s))[which]; };
    const double minus_max =
        boost::math::tools::brent_find_minima(minus_norm, 0.0, t_hi - t_lo, std::numeric_limits<double>::digits / 2).second;
    best[which] = std::max(best[which], -minus_max);
  };
  auto refine = [&](int which) {
    const auto& f = f_window[which];
    if (!(f[1] >= f[0] && f[1] >= f[2])) return;
    if (!(f[1] + std::abs(f[0] - 2 * f[1] + f[2]) / 8 > best[which])) return;
    refine_on(which, t_window[0], t_window[2]);
  };
  const long samples = static_cast<long>(std::ceil(t_final / sample_dt));
  for (long k = 0; k <= samples; ++k) {
    const double t = std::min(t_final, static_cast<double>(k) * sample_dt);
    const std::array<double, 2> v = norms_at(t);
    std::rotate(t_window.begin(), t_window.begin() + 1, t_window.end());
    t_window[2] = t;
    for (int which = 0; which < 2; ++which) {
      best[which] = std::max(best[which], v[which]);
      auto& f = f_window[which];
      std::rotate(f.begin(), f.begin() + 1, f.end());
      f[2] = v[which];
      if (k >= 2) refine(which);
      if (k == 1 && f[1] >= f[2]) refine_on(which, t_window[1], t_window[2]);  // the first interval
    }
  }
  // The last interval (samples >= 1: t_final > 0).
  for (int which = 0; which < 2; ++which) {
    if (f_window[which][2] >= f_window[which][1]) refine_on(which, t_window[1], t_window[2]);
  }
  const double max_q = best[0], max_qd = best[1];
  add("Assumption 1: max ||q_d|| <= alpha1", max_q, design.alpha1, max_q <= design.alpha1);
  add("Assumption 1: max ||qdot_d|| <= alpha2", max_qd, design.alpha2, max_qd <= design.alpha2);

  reference.Evaluate(0.0, q, qd, qdd);
  const Eigen::VectorXd e0 = q0 - q;
  const Eigen::VectorXd edot0 = qdot0 - qd;
  const Eigen::VectorXd r0 = edot0 + design.alpha * e0;
  add("Assumption 3: ||e(0)|| < kappa", e0.norm(), report.kappa, e0.norm() < report.kappa);
  add("Assumption 3: ||edot(0)|| < delta2", edot0.norm(), report.delta2, edot0.norm() < report.delta2);
  add("Lemma 1: ||r(0)|| < kappa", r0.norm(), report.kappa, r0.norm() < report.kappa);
  return report;
}

}  // namespace kappa::systems
