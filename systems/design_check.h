#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/systems/sources.h"

namespace kappa::systems {

/// The user-specified constraints and the filtered-error gain of the paper's design (Section II–III):
/// ‖q‖ < β₁, ‖q̇‖ < β₂, ‖τ‖ ≤ τ_max, with the reference bounded by ‖q_d‖ ≤ α₁, ‖q̇_d‖ ≤ α₂.
struct ConstraintDesign {
  double alpha = 0.6;   ///< filtered-error gain α
  double alpha1 = 2.0;  ///< bound on ‖q_d‖ (rad)
  double alpha2 = 0.6;  ///< bound on ‖q̇_d‖ (rad/s)
  double beta1 = 3.6;   ///< bound on ‖q‖ (rad)
  double beta2 = 2.1;   ///< bound on ‖q̇‖ (rad/s)
  double tau_max = 5.0; ///< bound on ‖τ‖ (N·m)

  /// The largest norm bound (beta1, beta2, tau_max) accepted: the norm of a vector near a larger one
  /// overflows when squared (a tau_max of 1e160 hung the saturation's corner search on an infinite norm).
  static constexpr double kMaxNormBound = 1e150;
  /// Throws std::invalid_argument, from `who`, naming the field (`prefix` + its name, e.g. "constraints.tau_max") for a
  /// NaN, infinite or non-positive value, or a norm bound above kMaxNormBound.
  void Validate(const std::string& prefix = "", const std::string& who = "design") const;
  double delta1() const { return beta1 - alpha1; }
  double delta2() const { return beta2 - alpha2; }
  double delta() const;
  /// κ = α δ /(1 + α).
  double kappa() const { return alpha * delta() / (1 + alpha); }
};

/// One checkable fact about a scenario: `value` compared against `bound`.
struct DesignCheck {
  std::string name;
  double value;
  double bound;
  bool ok;
};

/// Every condition the paper's theorem rests on, evaluated for a scenario before simulating.
struct DesignReport {
  double delta1, delta2, delta, kappa;
  std::vector<DesignCheck> checks;
  bool all_ok() const;
  /// The first check whose name starts with `name`, or nullptr.
  const DesignCheck* Find(const std::string& name) const;
};

/// Evaluates: α within (0, (√5−1)/2); α₁ < β₁, α₂ < β₂ (so δ₁, δ₂ > 0); Assumption 1 over [0, t_final]
/// (max ‖q_d‖ ≤ α₁, max ‖q̇_d‖ ≤ α₂: each norm sampled every `sample_dt` s, and each sampled local
/// maximum that could hold a larger value between its neighbours refined by Brent's method, so that a
/// smooth reference's maximum is found to rounding, not to the sampling); Assumption 3 (‖e(0)‖ < κ,
/// ‖ė(0)‖ < δ₂); and the lemma's ‖r(0)‖ < κ at the initial state. Throws std::invalid_argument for an
/// invalid design, mismatched sizes, t_final/sample_dt not positive and finite or more than 1e8 samples,
/// or a reference that is not finite where it is evaluated.
DesignReport CheckDesign(const ConstraintDesign& design, const TrajectorySource& reference, const Eigen::VectorXd& q0,
                         const Eigen::VectorXd& qdot0, double t_final, double sample_dt = 1e-3);

/// The most samples CheckDesign takes of the reference.
inline constexpr double kMaxDesignSamples = 1e8;
/// A sampling step for CheckDesign over [0, t_final]: 1 ms, or coarser past a horizon of 1e5 s, so that the
/// samples stay within kMaxDesignSamples (a 2e5 s horizon was refused for a sample_dt the user never set).
/// Throws std::invalid_argument for a t_final that is not positive and finite.
double DesignSampleStep(double t_final);

}  // namespace kappa::systems
