#pragma once

#include <memory>
#include <stdexcept>
#include <string>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/models/manipulator_model.h"
#include "kappa/systems/design_check.h"

namespace kappa::systems {

/// Gains and bounds of the paper's proposed controller (Section III, docs/paper.md). Empty
/// matrices mean the paper's values: K1 = 10 I, Γ = 10 I, Γ_d = 5 I, Γ₂ = 5 I.
struct BlfGains {
  double alpha = 0.6;      ///< filtered-error gain, 0 < α < (√5 − 1)/2
  double kappa = 0.5625;   ///< barrier on ‖r‖ (κ = α δ /(1 + α))
  Eigen::MatrixXd K1;      ///< n×n, symmetric positive definite
  Eigen::MatrixXd Gamma;   ///< m×m, symmetric positive definite
  Eigen::MatrixXd Gamma_d; ///< n×n, symmetric positive definite
  Eigen::MatrixXd Gamma_2; ///< n×n, symmetric positive definite
  /// σ-modification of the estimate (not in the paper): θ̂̇ gains −σ Γ θ̂, a leak that bounds θ̂'s drift
  /// under noise at the price of a bias. 0, the default, is the paper's law. >= 0 and finite.
  double sigma = 0;

  /// The gains of `design`: its α and the κ = α δ /(1 + α) its bounds give (a κ set by hand and not
  /// updated after a change of β₁, β₂, α₁ or α₂ is a barrier the design does not have), with the paper's
  /// matrices. Throws std::invalid_argument, from `who`, naming the field (`prefix` + its name, as
  /// ConstraintDesign::Validate does) of a design that ConstraintDesign::Validate refuses, or saying that
  /// δ = min(β₁ − α₁, β₂ − α₂) is not positive.
  static BlfGains ForDesign(const ConstraintDesign& design, const std::string& prefix = "",
                            const std::string& who = "BlfGains::ForDesign");
};

/// What BlfAdaptiveController throws when rᵀr reaches κ² during a simulation. The values are those of the
/// state its derivatives were asked at: an integrator stage's, which need not be an accepted step's (the
/// last accepted step, where the simulator leaves the context, may still be inside the barrier set).
class BarrierBreach : public std::runtime_error {
 public:
  BarrierBreach(const std::string& what, double time, double norm_r, double kappa)
      : std::runtime_error(what), time_(time), norm_r_(norm_r), kappa_(kappa) {}
  double time() const { return time_; }      ///< s, of the stage
  double norm_r() const { return norm_r_; }  ///< ‖r‖ there, >= kappa
  double kappa() const { return kappa_; }

 private:
  double time_, norm_r_, kappa_;
};

/// The paper's Barrier-Lyapunov-Function adaptive controller with input saturation.
///
/// Inputs: "q", "qdot" (n), "q_d", "qdot_d", "qddot_d" (n), "tau" (n: the applied, saturated torque).
/// Outputs: "v" (n, the auxiliary input; depends on the first five inputs, *not* on "tau", so feeding the
/// saturated torque back is no algebraic loop), "r" (n), "e" (n), "barrier" (1: κ² − rᵀr), and copies of
/// the adaptive state to log: "theta_hat" (m), "r1" (n), "K_d" (n², column-major), "K_2" (n², column-major).
/// State: θ̂ (m), r₁ (n), K_d (n×n, column-major), K₂ (n×n), all starting at zero.
/// Numeric parameters: "alpha", "kappa", "K1", "Gamma", "Gamma_d", "Gamma_2" (matrices column-major), "sigma".
///
///   v = W θ̂ + h₀ + M (q̈_d − α ė − K₁ r)         (= g⁻¹(−Yθ̂ − f₀ − K₁ r))
///   Δτ = τ − v,  r_d = r − r₁,  b = κ² − rᵀr
///   θ̂̇ = Γ Yᵀ r / b + Γ Yᵀ r_d  (− σ Γ θ̂ with a σ-modification, not in the paper),   ṙ₁ = −K₁ r₁ + K₂ Δτ
///   K̇_d = −(Γ_d r Δτᵀ / b + Γ_d r_d Δτᵀ),   K̇₂ = −Γ₂ r Δτᵀ / b
///
/// The laws are undefined for rᵀr ≥ κ²: a simulation whose initial r lies outside the barrier set refuses
/// to start (Simulator::Initialize throws with ‖r(0)‖ and κ), and one whose rᵀr reaches κ² throws a
/// BarrierBreach with the time and the values.
class BlfAdaptiveController final : public LeafSystem {
 public:
  /// Throws std::invalid_argument naming the parameter and the value for a null model, a model of more
  /// than 8 joints or 16 parameters, α outside (0, (√5−1)/2), κ not finite and > 0 (or κ² not finite), a
  /// matrix of the wrong size, not symmetric or not positive definite, or any NaN.
  BlfAdaptiveController(std::shared_ptr<const models::ManipulatorModel> model, BlfGains gains = {});

  const models::ManipulatorModel& model() const { return *model_; }
  const BlfGains& gains() const { return gains_; }
  int num_dofs() const { return n_; }
  int num_parameters() const { return m_; }

  const InputPort<Eigen::VectorXd>& get_q_input() const { return *q_; }
  const InputPort<Eigen::VectorXd>& get_qdot_input() const { return *qdot_; }
  const InputPort<Eigen::VectorXd>& get_q_d_input() const { return *q_d_; }
  const InputPort<Eigen::VectorXd>& get_qdot_d_input() const { return *qdot_d_; }
  const InputPort<Eigen::VectorXd>& get_qddot_d_input() const { return *qddot_d_; }
  const InputPort<Eigen::VectorXd>& get_tau_input() const { return *tau_; }
  const OutputPort<Eigen::VectorXd>& get_v_output() const { return *v_; }
  const OutputPort<Eigen::VectorXd>& get_r_output() const { return *r_; }
  const OutputPort<Eigen::VectorXd>& get_e_output() const { return *e_; }
  const OutputPort<Eigen::VectorXd>& get_barrier_output() const { return *barrier_; }
  const OutputPort<Eigen::VectorXd>& get_theta_hat_output() const { return *theta_hat_; }
  const OutputPort<Eigen::VectorXd>& get_r1_output() const { return *r1_; }
  const OutputPort<Eigen::VectorXd>& get_K_d_output() const { return *K_d_; }
  const OutputPort<Eigen::VectorXd>& get_K_2_output() const { return *K_2_; }

  /// Sets θ̂ (m entries, the model's unknown parameters; zero by default) in `context`, this controller's
  /// own (in a diagram, `diagram->GetMutableSubsystemContext(*controller, root)`). Throws
  /// std::invalid_argument naming the controller for another system's context, another size or a
  /// non-finite entry, leaving the context as it was.
  void SetThetaHat(Context& context, const Eigen::Ref<const Eigen::VectorXd>& theta_hat) const;

  /// Offsets of θ̂, r₁, K_d, K₂ in the continuous state.
  int theta_hat_offset() const { return 0; }
  int r1_offset() const { return m_; }
  int Kd_offset() const { return m_ + n_; }
  int K2_offset() const { return m_ + n_ + n_ * n_; }

 private:
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;
  // The math, for compile-time sizes N, M (the paper's 2, 3) or Eigen::Dynamic.
  template <int N, int M>
  void CalcVFor(const Context& context, Eigen::VectorXd* v) const;
  template <int N, int M>
  void CalcDerivativesFor(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const;
  EventStatus CheckInitialBarrier(const Context& context) const;

  std::shared_ptr<const models::ManipulatorModel> model_;
  BlfGains gains_;
  int n_, m_;
  int terms_;  // cache entry: the TrackingTerms and v of the last output sweep
  int alpha_, kappa_, K1_, Gamma_, Gamma_d_, Gamma_2_, sigma_;  // parameter indices
  const InputPort<Eigen::VectorXd>* q_;
  const InputPort<Eigen::VectorXd>* qdot_;
  const InputPort<Eigen::VectorXd>* q_d_;
  const InputPort<Eigen::VectorXd>* qdot_d_;
  const InputPort<Eigen::VectorXd>* qddot_d_;
  const InputPort<Eigen::VectorXd>* tau_;
  const OutputPort<Eigen::VectorXd>* v_;
  const OutputPort<Eigen::VectorXd>* r_;
  const OutputPort<Eigen::VectorXd>* e_;
  const OutputPort<Eigen::VectorXd>* barrier_;
  const OutputPort<Eigen::VectorXd>* theta_hat_;
  const OutputPort<Eigen::VectorXd>* r1_;
  const OutputPort<Eigen::VectorXd>* K_d_;
  const OutputPort<Eigen::VectorXd>* K_2_;
};

/// Upper limit (√5 − 1)/2 of α in the paper's theorem.
double BlfAlphaUpperLimit();

/// Checks that `value` is an `rows`×`rows` symmetric positive-definite matrix; throws std::invalid_argument
/// "<block>: parameter '<name>' ..." otherwise.
void RequireSpdMatrix(const char* block, const char* name, const Eigen::MatrixXd& value, int rows);

}  // namespace kappa::systems
