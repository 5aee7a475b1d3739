#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"
#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/urdf_loader.h"

namespace kappa::systems {

/// A fixed-base multibody arm read from URDF and integrated by Simbody.
/// Input "tau" (n: N·m for revolute, N for prismatic joints); outputs "q" and "qdot" (n each, no direct
/// feedthrough). Continuous state [q; q̇] (2n) lives in the kappa context like any block's; each
/// derivative evaluation writes it into one SimTK::State owned by this block (never copied) and asks
/// Simbody for q̈ (models::SimbodyDynamics::CalcAcceleration).
///
/// The model's joint stops (models::UrdfModel::WithJointStops), if it has any, push a joint back past its
/// `<limit>`s; each stop's corner, where the joint meets its limit, is a witness function, so that steps end
/// there. Its Coulomb friction is regularized over the model's friction velocity.
///
/// With stick–slip friction (models::UrdfModel::FrictionLaw::kStickSlip) each joint that has friction is in a
/// mode, kept as abstract state: sliding one way or the other (friction ∓F exactly) or stuck (q̇ = 0 held,
/// the friction force solved from the dynamics). Two witnesses per such joint switch the modes: its q̇
/// reaching 0 while sliding (it sticks, or slides back if its friction cannot hold it), and the force that
/// holds it reaching ±F while stuck (it breaks free toward that force). After every switch, at each
/// segment's start, and after each step's events (an input that jumps at an event, such as a step or a
/// sample, crosses no witness), SettleFrictionModes makes the modes agree with the dynamics. A witness is
/// seen at step ends only: with error control, whose steps grow long while a joint is stuck, bound
/// IntegratorConfig::max_step below the shortest time the torque spends past ±F.
///
/// It declares its fastest rates (LeafSystem::DeclareFastestRate), which the simulator checks a fixed step
/// against: with damping or Coulomb friction, the decay rate CalcFastestDecayRate; with joint stops, the
/// oscillation CalcFastestOscillation. Both take the largest over RateConfigurations of the context's q.
///
/// Not thread-safe: the Simbody state is shared by every context of this block.
class SimbodyPlant final : public LeafSystem {
 public:
  /// Loads `urdf_path`. Throws what models::UrdfModel::FromFile throws (file, link, joint and field named),
  /// and std::invalid_argument if q0/qdot0 do not have n finite entries (empty means zeros).
  explicit SimbodyPlant(const std::string& urdf_path, const Eigen::Vector3d& gravity = models::UrdfModel::DefaultGravity(),
                        const Eigen::VectorXd& q0 = {}, const Eigen::VectorXd& qdot0 = {});
  /// Uses an already loaded model.
  explicit SimbodyPlant(models::UrdfModel model, const Eigen::VectorXd& q0 = {}, const Eigen::VectorXd& qdot0 = {});
  ~SimbodyPlant() override;

  int num_dofs() const { return n_; }
  const models::UrdfModel& model() const { return dynamics_->model(); }
  std::vector<std::string> joint_names() const { return dynamics_->model().joint_names(); }

  /// Stick–slip friction only (else a no-op): sets every friction joint's mode from the context's state and
  /// input, as the simulator does at each segment's start: sliding in the direction of a nonzero q̇; at
  /// q̇ = 0, stuck while the friction force that holds it, solved with the other joints, is inside ±F, and
  /// otherwise (from |h| = F on) sliding toward that force (the joint most over its friction released first, each time the rest
  /// solved again). For a context of one's own evaluated without a simulator: its modes are the plant's
  /// initial ones (from its q̇0) until settled, though a joint whose q̇ is not 0 is never taken as stuck.
  /// Throws std::runtime_error naming the plant if the modes do not settle (a cap of 64 + 16 n² switches).
  void SettleFrictionModes(Context& context) const;
  /// The friction joints' modes in `context` (n entries, stick–slip friction only; else empty): +1 or −1
  /// sliding that way, 0 stuck (and 1 for a joint without friction, which is free).
  const std::vector<signed char>& GetFrictionModes(const Context& context) const;

  /// Where the fastest rates are taken: q0 (when it has the model's n entries), q = 0 clamped into each
  /// joint's limits (a straight arm, where M(q) is often smallest), and 64 configurations drawn uniformly
  /// within the limits (over 2π from a one-sided limit, ±π where there is none), the same on every machine.
  /// Necessarily a sample: a configuration between them may be worse. An M(q) that is not positive definite
  /// at one of them (even off any trajectory) makes the rates throw, naming q, and so every fixed-step run
  /// of a diagram with this plant is refused (the check off, Simulator::set_fixed_step_check, it runs).
  static std::vector<Eigen::VectorXd> RateConfigurations(const models::UrdfModel& model, const Eigen::VectorXd& q0);
  /// The largest decay rate (1/s) of damping and regularized Coulomb friction at q̇ = 0
  /// (models::SimbodyDynamics::CalcFrictionRate) over RateConfigurations(model(), q); 0 without either.
  double CalcFastestDecayRate(const Eigen::VectorXd& q) const;
  /// The joint stops' largest contact frequency (rad/s; models::SimbodyDynamics::CalcStopFrequency) over
  /// RateConfigurations(model(), q); 0 without stops, +∞ for a stiffness beyond the double range.
  double CalcFastestOscillation(const Eigen::VectorXd& q) const;

  const InputPort<Eigen::VectorXd>& get_tau_input() const { return *tau_; }
  const OutputPort<Eigen::VectorXd>& get_q_output() const { return *q_; }
  const OutputPort<Eigen::VectorXd>& get_qdot_output() const { return *qdot_; }

 private:
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;
  // Stick–slip: q̈ and the stuck joints' holding forces at the context, computed once per context version.
  struct StickSlip {
    unsigned long version = ~0ul;
    Eigen::VectorXd qddot, holding;
    std::vector<signed char> modes;  // scratch: the modes used when the context's disagree with q̇
  };
  // Whether the modes agree with the state and input: no stuck joint moving or held at |h| >= F, no sliding
  // joint moving against its mode.
  bool FrictionModesAgree(const Context& context) const;
  const StickSlip& EvalStickSlip(const Context& context) const;
  // The modes made to agree with the dynamics (see SettleFrictionModes), from those in the context.
  void Settle(Context& context) const;
  void DeclareStickSlip(const Eigen::VectorXd& qdot0);

  std::unique_ptr<models::SimbodyDynamics> dynamics_;
  // The largest rate over RateConfigurations but q0 (the model's alone), computed on first use; -1 before.
  mutable double sampled_decay_ = -1, sampled_oscillation_ = -1;
  int modes_ = -1;  // abstract state: std::vector<signed char>; -1 unless stick–slip friction acts on a joint
  bool stick_slip() const { return modes_ >= 0; }
  int stick_slip_cache_ = -1;
  int n_;
  const InputPort<Eigen::VectorXd>* tau_;
  const OutputPort<Eigen::VectorXd>* q_;
  const OutputPort<Eigen::VectorXd>* qdot_;
};

}  // namespace kappa::systems
