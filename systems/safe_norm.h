#pragma once

#include <Eigen/Dense>

namespace kappa::systems::internal {

/// ‖v‖ without overflow or underflow: norm() squares the entries, which overflows past ~1e154 (an input of
/// 1e200 came out inf, or 0 once divided by) and underflows below ~1e-154 (1e-170 passed a bound of 1e-200).
/// Its result is exact enough, and the same bits as norm(), where it is a normal number well inside that
/// range; stableNorm's rescaling, a few times the cost, is paid only outside it. Infinite only for a norm
/// past the largest double.
inline bool NormIsSafe(double norm) { return norm > 1e-140 && norm < 1e140; }
inline double SafeNorm(const Eigen::VectorXd& v) {
  const double norm = v.norm();
  return NormIsSafe(norm) ? norm : v.stableNorm();
}

}  // namespace kappa::systems::internal
