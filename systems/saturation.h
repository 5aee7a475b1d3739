#pragma once

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"

namespace kappa::systems {

/// Input "u" (n), output "y" (n, direct feedthrough), no state.
///  - Box:  yᵢ = clamp(uᵢ, lowerᵢ, upperᵢ); the paper's input saturation is the symmetric box ±τ_max/√n,
///    which keeps ‖y‖ ≤ τ_max.
///  - Norm ball: y = u if ‖u‖ ≤ R, else R u/‖u‖.
/// Each switching surface (uᵢ = lowerᵢ, uᵢ = upperᵢ, or ‖u‖ = R) is a witness function, so that a
/// simulator ends a step where the saturation switches instead of smearing the corner.
class Saturation final : public LeafSystem {
 public:
  enum class Kind { kBox, kNormBall };

  /// Element-wise limits. Throws std::invalid_argument naming the entry if sizes differ, a limit is NaN, or
  /// lower > upper.
  static std::unique_ptr<Saturation> Box(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper);
  /// Symmetric box ±limit on n entries. Throws std::invalid_argument for n < 1 or limit not > 0.
  static std::unique_ptr<Saturation> Symmetric(int n, double limit);
  /// The paper's saturation: each entry clipped to ±τ_max/√n. Throws for τ_max not > 0 and finite.
  static std::unique_ptr<Saturation> PaperInput(int n, double tau_max);
  /// Euclidean ball of radius R. Throws std::invalid_argument for n < 1 or R not > 0 and finite.
  static std::unique_ptr<Saturation> NormBall(int n, double radius);

  Kind kind() const { return kind_; }
  const Eigen::VectorXd& lower() const { return lower_; }
  const Eigen::VectorXd& upper() const { return upper_; }
  double radius() const { return radius_; }

  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  Saturation(Kind kind, int n, Eigen::VectorXd lower, Eigen::VectorXd upper, double radius);
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;

  Kind kind_;
  Eigen::VectorXd lower_, upper_;
  double radius_;
  const InputPort<Eigen::VectorXd>* u_;
  const OutputPort<Eigen::VectorXd>* y_;
};

}  // namespace kappa::systems
