#pragma once

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "kappa/models/manipulator_model.h"
#include "kappa/models/urdf_loader.h"

namespace kappa::models {

/// Rigid-body dynamics of a UrdfModel evaluated by Simbody in ONE SimTK::State owned by this object and
/// reused by every call (copying a State costs tens of µs; docs/simbody.md).
///
/// Equations: M(q) q̈ + b(q, q̇) + D q̇ = τ, where b = C(q, q̇) q̇ + G(q) (Coriolis, centrifugal, gyroscopic and
/// gravity forces) and D = diag(joint dampings). Coordinates follow `model().joints()`; units are SI
/// (rad, m, s, kg; τ in N·m for revolute and N for prismatic joints).
///
/// Each call writes q (and q̇) into the State only if they differ from what it holds, so successive calls
/// at one configuration (mass matrix, then b, then q̈) share Simbody's position and velocity
/// computations. Costs below were measured on the two-link arm on the project machine
/// (bench/simbody_bench.cc; ±30% from run to run); the closed-form TwoLinkArm takes 25-40 ns.
///
/// Not thread-safe: the Calc methods mutate the State (hence they are not const). Use one instance per
/// thread. Instances made from copies of one UrdfModel share its Simbody system, which they only read
/// (Simbody keeps results in the State); Simbody does not document concurrent use of one System, so
/// threads should load their own UrdfModel.
class SimbodyDynamics {
 public:
  /// Makes the State (one copy of the model's default State, at construction only). Throws
  /// std::invalid_argument naming the URDF if the model has no movable joint, or if at q = 0 its mass
  /// matrix is not finite or singular to rounding (naming a joint that moves nothing), or q̈ at rest is
  /// not finite (an overflowing gravity force).
  explicit SimbodyDynamics(UrdfModel model);
  ~SimbodyDynamics();
  SimbodyDynamics(SimbodyDynamics&&) noexcept;
  SimbodyDynamics& operator=(SimbodyDynamics&&) noexcept;
  SimbodyDynamics(const SimbodyDynamics&) = delete;
  SimbodyDynamics& operator=(const SimbodyDynamics&) = delete;

  const UrdfModel& model() const { return model_; }
  /// Number of generalized coordinates n.
  int num_dofs() const { return n_; }
  /// Joint damping D (n), in the units of τ / q̇.
  const Eigen::VectorXd& dampings() const { return dampings_; }
  /// Coulomb friction F (n, units of τ: the URDF's `<dynamics friction>`), regularized over
  /// friction_velocity() v_s (UrdfModel::friction_velocity(), which the model carried).
  const Eigen::VectorXd& frictions() const { return frictions_; }
  double friction_velocity() const { return friction_velocity_; }
  /// f_i = F_i tanh(q̇_i / v_s) (n, units of τ): the friction force each joint feels is −f. Throws
  /// std::invalid_argument if a size is wrong or an entry of q̇ is not finite.
  void CalcFriction(const Eigen::Ref<const Eigen::VectorXd>& qdot, Eigen::Ref<Eigen::VectorXd> f) const;
  /// The largest rate λ (1/s) of the joint forces' slope at q̇ = 0 and configuration q, damping included: the
  /// largest λ with diag(D + F / v_s) x = λ M(q) x, i.e. ∂q̈/∂q̇ of damping and regularized friction has
  /// eigenvalues −λ there. An explicit method of fixed step h is stable through a reversal only for h λ below
  /// its real stability bound (2.785 for RK4, 2 for Euler). `friction_velocity` replaces v_s (> 0); the first
  /// overload takes the model's; +∞ for a slope the solver overflows on. Stick–slip friction has no slope:
  /// the damping's rate alone. Throws like CalcMassMatrix, and std::runtime_error naming q if M(q) is not
  /// positive definite.
  double CalcFrictionRate(const Eigen::Ref<const Eigen::VectorXd>& q);
  double CalcFrictionRate(const Eigen::Ref<const Eigen::VectorXd>& q, double friction_velocity);
  /// True when the model carries joint stops (UrdfModel::stop_stiffness() > 0) and some joint has a finite
  /// position limit for them to act at.
  bool has_joint_stops() const { return has_stops_; }
  /// The stops' generalized forces f (n, units of τ; UrdfModel::WithJointStops gives the law): 0 within the
  /// limits and without stops. Throws std::invalid_argument if a size is wrong or an entry is not finite.
  void CalcJointStops(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                      Eigen::Ref<Eigen::VectorXd> f) const;
  /// The stops' largest angular frequency ω (rad/s) in configuration q: √λ for the largest λ of
  /// diag(k) x = λ M(q) x over the joints that have a stop (every stop in contact at once, dissipation left
  /// out). An explicit method of fixed step h follows the contact's oscillation stably only for h ω below its
  /// imaginary-axis bound (2.83 for RK4; none for Euler). 0 without stops, +∞ for a stiffness the solver
  /// overflows on. Throws like CalcFrictionRate.
  double CalcStopFrequency(const Eigen::Ref<const Eigen::VectorXd>& q);

  /// Forward dynamics q̈ = M⁻¹ (τ − b − D q̇ − f(q̇) + s(q, q̇)), f the Coulomb friction (CalcFriction) and s
  /// the joint stops' forces (CalcJointStops), through Simbody's O(n) operators: realize(Velocity), inverse
  /// dynamics with q̈ = 0 under gravity and τ − D q̇ (calcResidualForceIgnoringConstraints), then the
  /// articulated-body M⁻¹ operator (multiplyByMInv). bench/simbody_bench.cc measured this as the cheapest
  /// Simbody sequence: 5-8 µs on the two-link arm, against 1.05-1.4× that for a full
  /// realize(Stage::Acceleration). Each pointer addresses n doubles; sizes are not checked.
  /// Not allocation-free: Simbody's operators allocate temporaries internally (17 small blocks per call
  /// measured on models/urdf/spatial_arm.urdf); CalcAccelerationByRealizing allocates 2.
  void CalcAcceleration(const double* q, const double* qdot, const double* tau, double* qddot);
  /// Same with size checks: throws std::invalid_argument naming the argument and both sizes, or the
  /// argument, entry and joint of a NaN or infinite value. (The unchecked overload passes what Simbody
  /// throws on such a value on as std::runtime_error naming the model; so do all the methods here.)
  void CalcAcceleration(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                        const Eigen::Ref<const Eigen::VectorXd>& tau, Eigen::Ref<Eigen::VectorXd> qddot);
  /// True for a model of stick–slip friction (UrdfModel::FrictionLaw::kStickSlip), whose sliding law
  /// −F sign(q̇) CalcAcceleration applies (0 at q̇ = 0), and whose modes CalcStickSlipAcceleration takes.
  bool stick_slip() const { return stick_slip_; }
  /// Stick–slip friction: q̈ with each joint that has friction F_i > 0 either sliding, `modes[i]` = +1 or −1
  /// (friction −F_i modes[i], whatever q̇_i), or stuck, `modes[i]` = 0 (q̈_i = 0 exactly). holding[i] is the
  /// generalized force the stuck joint's friction must cancel (the friction it feels is −holding[i]): the
  /// joint would start moving toward its sign, and its friction holds it while |holding[i]| < F_i. The stuck joints' forces are solved together with the free joints' q̈: with
  /// M q̈ = g − h (g every other generalized force), q̈_S = 0 on the stuck set S gives
  /// q̈_F = M_FF⁻¹ g_F and h_S = g_S − M_SF q̈_F. holding[i] is 0 for the other joints, and so is the mode
  /// of a joint without friction, which is free whatever it says. For a model of either law (the modes then
  /// replace its own). Each pointer addresses n values; sizes are not checked. Throws like CalcAcceleration,
  /// and std::runtime_error naming q if the free joints' M_FF is not positive definite.
  void CalcStickSlipAcceleration(const double* q, const double* qdot, const double* tau, const signed char* modes,
                                 double* qddot, double* holding);
  /// The same q̈ through Simbody's force elements (Force::Gravity, the MobilityLinearDampers, τ through a
  /// Force::DiscreteForces) and a full realize(Stage::Acceleration). 1.05-1.4× slower than
  /// CalcAcceleration but allocates less (2 blocks per call); a cross-check of CalcAcceleration and the
  /// baseline of the benchmark. Throws like the checked CalcAcceleration.
  void CalcAccelerationByRealizing(const Eigen::Ref<const Eigen::VectorXd>& q,
                                   const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                   const Eigen::Ref<const Eigen::VectorXd>& tau,
                                   Eigen::Ref<Eigen::VectorXd> qddot);

  /// Writes the generalized inertia M(q) (n×n, kg·m², kg·m or kg) into `M`. Simbody's calcM, O(n²);
  /// about 2.4 µs on the two-link arm at a new q.
  /// Throws std::invalid_argument if a size is wrong or an entry of q is not finite.
  void CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Ref<Eigen::MatrixXd> M);
  /// Writes b(q, q̇) = C(q, q̇) q̇ + G(q) (n, units of τ) into `b`: Simbody's inverse dynamics with q̈ = 0,
  /// gravity as the only applied force, dampers excluded; about 4 µs on the two-link arm at a new (q, q̇).
  /// Throws std::invalid_argument if a size is wrong or an entry of q or q̇ is not finite.
  void CalcCoriolisAndGravity(const Eigen::Ref<const Eigen::VectorXd>& q,
                              const Eigen::Ref<const Eigen::VectorXd>& qdot, Eigen::Ref<Eigen::VectorXd> b);
  /// Kinetic energy ½ q̇ᵀ M(q) q̇, J. Throws std::invalid_argument if a size is wrong or an entry is not
  /// finite.
  double CalcKineticEnergy(const Eigen::Ref<const Eigen::VectorXd>& q,
                           const Eigen::Ref<const Eigen::VectorXd>& qdot);
  /// Gravitational potential energy −Σ mᵢ g·pᵢ (pᵢ the mass centres in Ground; zero at the Ground origin),
  /// J, from Simbody's Force::Gravity. Throws std::invalid_argument if a size is wrong or an entry is not
  /// finite.
  double CalcPotentialEnergy(const Eigen::Ref<const Eigen::VectorXd>& q);

 private:
  struct Workspace;
  static std::unique_ptr<Workspace> MakeWorkspace(const UrdfModel& model);
  void CheckSize(const char* method, const char* argument, Eigen::Index size) const;
  /// Refuses a NaN or infinite entry of q, q̇ or τ (Simbody throws its own exception type on a NaN q).
  void CheckFinite(const char* method, const char* argument, const Eigen::Ref<const Eigen::VectorXd>& v) const;

  /// F_i times the joint's mode where `modes` is given (CalcStickSlipAcceleration's), else F_i sign(q̇_i) for
  /// stick–slip friction and F_i tanh(q̇_i / v_s) for the smooth law.
  double FrictionForce(int i, double qdot, const signed char* modes) const {
    if (modes != nullptr) return frictions_[i] * modes[i];
    if (!stick_slip_) return frictions_[i] * std::tanh(qdot / friction_velocity_);
    return frictions_[i] * ((qdot > 0) - (qdot < 0));
  }
  /// The stop's generalized force on joint i (see UrdfModel::WithJointStops).
  double StopForce(int i, double q, double qdot) const {
    if (q > upper_[i]) return std::min(0.0, -stop_stiffness_ * (q - upper_[i]) * (1 + stop_dissipation_ * qdot));
    if (q < lower_[i]) return std::max(0.0, -stop_stiffness_ * (q - lower_[i]) * (1 - stop_dissipation_ * qdot));
    return 0.0;
  }
  /// forces −= friction (FrictionForce with `modes`), += stops (n entries, forces[i]), as both forward-dynamics
  /// paths apply them (defined, and used, in the .cc with a SimTK::Vector).
  template <class Forces>
  void AddJointForces(const double* q, const double* qdot, const signed char* modes, Forces& forces) const;
  /// CalcAcceleration with the friction FrictionForce gives for `modes` (null: the model's law).
  void CalcAccelerationWithModes(const double* q, const double* qdot, const double* tau, const signed char* modes,
                                 double* qddot);
  /// M(q), refused with std::runtime_error naming q unless positive definite.
  Eigen::MatrixXd PositiveDefiniteMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q);

  UrdfModel model_;
  int n_ = 0;
  Eigen::VectorXd dampings_;
  Eigen::VectorXd frictions_;
  double friction_velocity_;
  bool has_friction_ = false;
  bool stick_slip_ = false;
  // CalcStickSlipAcceleration's scratch (n, n×n): M, the system with the stuck rows and columns made unit, its
  // factor, g = M q̈ of the free pass, the solution.
  Eigen::MatrixXd stick_M_, stick_A_;
  Eigen::LLT<Eigen::MatrixXd> stick_llt_;
  Eigen::VectorXd stick_g_, stick_x_;
  double stop_stiffness_;
  double stop_dissipation_;
  Eigen::VectorXd lower_, upper_;  ///< where the stops act: the limits, or ∓∞ without stops
  bool has_stops_ = false;
  std::unique_ptr<Workspace> work_;
};

/// A ManipulatorModel of a fixed-base arm read from a URDF and evaluated by Simbody.
///
/// Split of M(q) q̈ + h₀ + W θ = τ: M(q) is known (Simbody's calcM); h₀ is the joints' Coulomb friction
/// F tanh(q̇ / v_s) (SimbodyDynamics::CalcFriction; 0 for a URDF without `<dynamics friction>`), known as the
/// file gives it; the unknown parameters are
/// θ = [β, d₁, …, dₙ] (m = n + 1) with force regressor W = [b(q, q̇), diag(q̇)], where b = C(q, q̇) q̇ + G(q)
/// (see SimbodyDynamics) and β a scale on it. The true θ is [1, the URDF's joint dampings]
/// (0 for a joint without `<dynamics>`). The model of the free arm: the model's joint stops, if it has any, are
/// left out (UrdfModel::WithJointStops; they are a plant's).
///
/// Not thread-safe: every method, const included, uses one internal SimTK::State.
class SimbodyManipulator final : public ManipulatorModel {
 public:
  /// Loads `urdf_path` with `gravity` (m/s², Ground frame). Throws what UrdfModel::FromFile throws.
  explicit SimbodyManipulator(const std::string& urdf_path,
                              const Eigen::Vector3d& gravity = UrdfModel::DefaultGravity());
  /// Uses an already loaded model.
  explicit SimbodyManipulator(UrdfModel model);

  int num_dofs() const override { return dynamics_.num_dofs(); }
  int num_parameters() const override { return dynamics_.num_dofs() + 1; }
  /// "SimbodyManipulator(<robot name>)".
  std::string name() const override;
  const Eigen::VectorXd& true_parameters() const override { return theta_; }

  /// Throws std::invalid_argument if a size is wrong (this applies to every Calc method below).
  void CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Ref<Eigen::MatrixXd> M) const override;
  /// h = F tanh(q̇ / v_s), the joints' Coulomb friction (zero without `<dynamics friction>`). Also throws
  /// std::invalid_argument (from SimbodyDynamics::CalcFriction) for a NaN or infinite q̇.
  void CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                       Eigen::Ref<Eigen::VectorXd> h) const override;
  /// W = [b(q, q̇), diag(q̇)] (n×(n+1)).
  void CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                          Eigen::Ref<Eigen::MatrixXd> W) const override;
  /// q̈ of the true system through SimbodyDynamics::CalcAcceleration (which allocates inside Simbody).
  void CalcForwardDynamics(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                           const Eigen::Ref<const Eigen::VectorXd>& tau,
                           Eigen::Ref<Eigen::VectorXd> qddot) const override;

  /// Names of the joints, in coordinate order.
  std::vector<std::string> joint_names() const { return dynamics_.model().joint_names(); }
  /// Gravitational acceleration, m/s², Ground frame.
  const Eigen::Vector3d& gravity() const { return dynamics_.model().gravity(); }
  const UrdfModel& model() const { return dynamics_.model(); }
  /// The evaluator this model uses (for energies and b). Using it changes no result of this model.
  SimbodyDynamics& dynamics() const { return dynamics_; }

 private:
  mutable SimbodyDynamics dynamics_;
  Eigen::VectorXd theta_;
};

}  // namespace kappa::models
