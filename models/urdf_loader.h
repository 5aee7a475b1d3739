#pragma once

#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Dense>

#include "kappa/framework/eigen_settings.h"

namespace kappa::models {

/// One movable joint of a loaded URDF, i.e. one generalized coordinate.
struct UrdfJoint {
  /// The joint's `name` attribute.
  std::string name;
  /// "revolute", "continuous" or "prismatic".
  std::string type;
  /// Viscous damping from `<dynamics damping>`, N·m·s/rad (revolute, continuous) or N·s/m (prismatic);
  /// 0 when the joint has no `<dynamics>`.
  double damping = 0;
  /// Coulomb friction from `<dynamics friction>`, N·m or N: the joint feels −friction · tanh(q̇ / v_s), with v_s
  /// the model's UrdfModel::friction_velocity() (SimbodyDynamics applies it; 0 when the joint has no
  /// `<dynamics>`).
  double friction = 0;
  /// Position limits from `<limit lower upper>`, rad or m: −∞ / +∞ for a continuous joint and for a bound
  /// the file leaves out (the URDF specification's default of 0 would pin the joint; Drake reads it so too),
  /// and for an all-zero `<limit lower="0" upper="0" effort="0" velocity="0"/>`, which exporters write for
  /// "no limits".
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
  /// `<limit velocity>` (rad/s or m/s) and `<limit effort>` (N·m or N), which urdfdom requires in a
  /// `<limit>`: +∞ when 0, which exported files write for "no limit" (as ros2_control reads them), and for a
  /// joint without `<limit>` (a continuous one).
  double velocity_limit = std::numeric_limits<double>::infinity();
  double effort_limit = std::numeric_limits<double>::infinity();
};

/// The `<limit>`s of a model's movable joints as vectors in coordinate order (see UrdfJoint). The plant
/// enforces the position limits only with joint stops (UrdfModel::WithJointStops) and the effort limits only
/// through a clamp of one's own (a systems::Saturation box; the paper's loop's actuator.effort_limits); a
/// systems::RangeMonitor on q, q̇ or τ reports a run that leaves them.
struct JointLimits {
  Eigen::VectorXd lower, upper;  ///< position, rad or m
  Eigen::VectorXd velocity;      ///< |q̇_i| bound, rad/s or m/s
  Eigen::VectorXd effort;        ///< |τ_i| bound, N·m or N
};

/// A fixed-base manipulator read from a URDF and built as a Simbody MultibodySystem: a
/// SimbodyMatterSubsystem, a GeneralForceSubsystem with uniform gravity, one
/// MobilityLinearDamper per damped joint, and a DiscreteForces element through which callers apply
/// joint forces.
///
/// Mapping (docs/simbody.md): revolute and continuous joints become Pin mobilizers,
/// prismatic joints Slider mobilizers, fixed joints Weld; q = 0 is the URDF's zero configuration and each
/// body frame is its link frame. The root link is Ground (a fixed base): its `<inertial>`, if any, is
/// ignored, not even read. A link attached by a fixed joint may omit `<inertial>` or give a mass of 0 with
/// a zero tensor (a massless frame), and so may a moving link that carries a link with a mass > 0 (welded
/// to it, or further out through moving joints at any depth: a gimbal's intermediate frame, or the frames
/// between the x, y and yaw joints of a planar base); every other link must have `<mass>` > 0 and
/// `<inertia>`, given once. A joint that then moves no inertia (two coaxial pins around a massless link)
/// makes M(q) singular: SimbodyDynamics refuses a model whose M(0) is, naming the joint; one singular only
/// elsewhere (a gimbal carrying a thin rod, at ±90°) gives non-finite accelerations there, which a
/// simulation reports naming the plant and the state entry. Inertias
/// are checked relative to their own size (positive semi-definite, triangle inequality), however small. Joint limits are read (`joint_limits()`; an
/// upper bound below the lower one, or a negative velocity or effort limit, is refused), the position limits
/// enforced only by joint stops (WithJointStops);
/// `<dynamics friction>` is Coulomb friction, regularized (see friction_velocity()); visuals and collisions are ignored.
/// Floating, planar and mimic joints, and closed loops, are refused. The file must be UTF-8 text (as URDF
/// files are; a byte that is not, even in a comment of a file declaring another encoding, is refused naming
/// its line and column).
///
/// Coordinate order: depth-first from the root; the children of a link are visited in the document order
/// of their joints (not urdfdom's order, which sorts by name). `joints()` lists the movable joints in that
/// order; coordinate i of q, q̇ and τ belongs to `joints()[i]`.
///
/// A UrdfModel is an immutable, cheaply copyable handle (copies share one system; WithFrictionVelocity and
/// WithJointStops make copies that differ in those settings alone). Loading is serialized
/// by a process-wide lock because urdfdom reports through console_bridge's global output handler.
class UrdfModel {
 public:
  /// The gravity of a model whose caller gives none: 9.81 m/s² along −z.
  static Eigen::Vector3d DefaultGravity() { return Eigen::Vector3d(0, 0, -9.81); }

  /// Reads and builds the URDF file at `path`. `gravity` is the gravitational acceleration in the root
  /// (Ground) frame, m/s².
  /// Throws std::runtime_error if the file is missing or unreadable, and std::invalid_argument with a
  /// message naming the file, the link or joint, the field and the offending value if the URDF is
  /// malformed (urdfdom's own diagnosis is included), uses an unsupported joint type, has a zero or
  /// non-finite axis, a missing, non-numeric, non-positive or non-finite mass, a missing or non-physical
  /// inertia (not positive semi-definite or violating the triangle inequality), or if `gravity` is not
  /// finite.
  static UrdfModel FromFile(const std::string& path, const Eigen::Vector3d& gravity = DefaultGravity());

  /// Same as FromFile for URDF text held in memory; `source_name` stands for the file name in messages.
  static UrdfModel FromString(const std::string& urdf_xml, const std::string& source_name,
                              const Eigen::Vector3d& gravity = DefaultGravity());

  /// The `<robot name>`.
  const std::string& robot_name() const;
  /// The file name (or `source_name`) the model came from.
  const std::string& source() const;
  /// Number of generalized coordinates n (= number of movable joints).
  int num_dofs() const;
  /// The movable joints in coordinate order (see the class comment).
  const std::vector<UrdfJoint>& joints() const;
  /// The joints' `<limit>`s in coordinate order.
  JointLimits joint_limits() const;
  /// Names of the movable joints in coordinate order.
  std::vector<std::string> joint_names() const;
  /// Gravitational acceleration in the Ground frame, m/s².
  const Eigen::Vector3d& gravity() const;

  /// v_s of every joint's Coulomb friction F (`<dynamics friction>`) unless a model asks for another: 0.01 rad/s
  /// (m/s for a prismatic joint).
  static constexpr double kDefaultFrictionVelocity = 1e-2;
  /// The speed v_s (rad/s, or m/s for a prismatic joint) over which each joint's Coulomb friction F is
  /// regularized: the joint feels −F tanh(q̇ / v_s), which is ∓F within 0.5% once |q̇| > 3 v_s. The law is smooth,
  /// so error control and RK4's order of accuracy hold through a reversal; the price is that a joint held by
  /// friction does not stick but creeps, at the q̇ that solves D q̇ + F tanh(q̇ / v_s) = τ under a net force
  /// |τ| < F (v_s atanh(τ / F) without damping D), and that the
  /// dynamics are stiff near q̇ = 0 (a rate of F / v_s times M(q)⁻¹), which a fixed step must resolve.
  double friction_velocity() const { return friction_velocity_; }
  /// This model (the same Simbody system, shared) with friction_velocity() = `v`. Throws std::invalid_argument
  /// naming the model and the value unless v is finite and > 0, and naming the joint if some F / v overflows.
  UrdfModel WithFrictionVelocity(double v) const;

  /// How a plant applies each joint's Coulomb friction F (`<dynamics friction>`).
  enum class FrictionLaw {
    /// −F tanh(q̇ / v_s), over friction_velocity() (the default): smooth, so a joint held by friction creeps,
    /// and stiff near q̇ = 0.
    kSmooth,
    /// Stick–slip (a hybrid Coulomb law): a sliding joint feels −F sign(q̇), exactly; one whose q̇ reaches 0
    /// sticks (q̇ = 0, q̈ = 0 exactly) while the friction force that holds it, solved from the dynamics with
    /// the other joints, stays within ±F, and breaks free, toward that force, once it would exceed F (static
    /// and kinetic friction equal). SimbodyPlant switches between these modes at witness crossings; the law
    /// adds no stiffness. SimbodyDynamics::CalcAcceleration applies the sliding law, −F sign(q̇) (0 at q̇ = 0).
    kStickSlip,
  };
  FrictionLaw friction_law() const { return friction_law_; }
  /// This model (the same Simbody system, shared) with friction_law() = `law`.
  UrdfModel WithFrictionLaw(FrictionLaw law) const {
    UrdfModel copy = *this;
    copy.friction_law_ = law;
    return copy;
  }

  /// Joint stops: with stiffness k > 0, each joint with a finite position limit (`<limit lower upper>`) is pushed
  /// back past it by a compliant stop, Hunt and Crossley's f = min(0, −k x (1 + d q̇)) for x = q − upper > 0 and
  /// f = max(0, −k x (1 − d q̇)) for x = q − lower < 0 (Simbody's Force::MobilityLinearStop law: no force at
  /// first touch, dissipation d while in contact, never a pull). 0, the default, leaves the limits unenforced.
  /// k in N·m/rad (N/m for a prismatic joint), d in s/rad (s/m). A plant's: SimbodyManipulator, the model a
  /// controller knows, leaves them out. The contact oscillates at about √(k / M) rad/s, which a fixed step must
  /// resolve; its damping, k d x / M at penetration x, grows with the push, and a large d (k d x well over
  /// 1 / dt) chatters under a fixed step. The law has a second corner where a joint leaves fast (1 + d q̇ = 0),
  /// which no witness marks.
  double stop_stiffness() const { return stop_stiffness_; }
  double stop_dissipation() const { return stop_dissipation_; }
  /// This model (the same Simbody system, shared) with joint stops of stiffness k and dissipation d. Throws
  /// std::invalid_argument naming the model and the value unless both are >= 0 and finite.
  UrdfModel WithJointStops(double stiffness, double dissipation) const;

  /// The Simbody objects; defined in models/urdf_loader_internal.h, which only Simbody-compiled sources
  /// (built with NDEBUG undefined) may include.
  struct Impl;
  /// The shared Simbody system, for Simbody-compiled code.
  const std::shared_ptr<const Impl>& impl() const { return impl_; }

 private:
  explicit UrdfModel(std::shared_ptr<const Impl> impl);

  std::shared_ptr<const Impl> impl_;
  double friction_velocity_ = kDefaultFrictionVelocity;
  FrictionLaw friction_law_ = FrictionLaw::kSmooth;
  double stop_stiffness_ = 0;
  double stop_dissipation_ = 0;
};

}  // namespace kappa::models
