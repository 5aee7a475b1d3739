#pragma once

#include <atomic>
#include <complex>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kappa/diagrams/scenario.h"
#include "kappa/framework/diagram.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/manipulator_model.h"
#include "kappa/models/urdf_loader.h"
#include "kappa/systems/norm_monitor.h"
#include "kappa/systems/range_monitor.h"
#include "kappa/systems/vector_logger.h"

namespace kappa::diagrams {

enum class ControllerKind { kBlf, kClassical };
/// "blf" / "classical".
std::string ToString(ControllerKind kind);

/// The paper's closed loop as a diagram, with pointers to the blocks a caller reads after a run.
///
///   reference ─▶ controller ─▶ saturation ─▶ plant ─┐      (classical: no saturation, no τ feedback)
///        ▲            ▲  ▲__________τ_______│       │
///        │            └──────── q, q̇ ───────────────┘
/// Loggers record q, q̇, q_d, q̇_d, e, r, τ and the adaptive state (θ̂; the BLF controller's r₁, K_d, K₂ too);
/// norm monitors watch ‖r‖ < κ, ‖q‖ < β₁, ‖q̇‖ < β₂, ‖τ‖ ≤ τ_max at
/// every integrator step; with a Simbody plant, range monitors watch q, q̇ and τ against its URDF's joint
/// limits (which the plant does not enforce).
struct PaperLoop {
  ControllerKind controller_kind;
  std::unique_ptr<Diagram> diagram;
  const System* plant = nullptr;
  const System* controller = nullptr;
  /// Loggers in CSV column order: q, qdot, q_d, qdot_d, e, r, tau (n columns each, name_1 … name_n),
  /// theta_hat (m = n + 1 columns, theta_hat_1 …: θ̂ = [p3, fd1, fd2] for the paper's arm), then for the BLF
  /// controller r1 (r1_1 … r1_n), K_d and K_2 (K_d_11, K_d_21, …, K_d_nn: row and column, column-major), and
  /// with actuators (a lag, effort limits) last the torque the controller commands, tau_c (tau is then their
  /// output, the plant's torque).
  std::vector<const systems::VectorLogger*> loggers;
  const systems::NormMonitor* monitor_r = nullptr;
  const systems::NormMonitor* monitor_q = nullptr;
  const systems::NormMonitor* monitor_qdot = nullptr;
  const systems::NormMonitor* monitor_tau = nullptr;
  const systems::NormMonitor* monitor_e = nullptr;  ///< bound +inf: ‖e‖'s RMS over every step
  /// The URDF's position, velocity and effort limits on q, q̇, τ; null without a Simbody plant.
  const systems::RangeMonitor* limits_q = nullptr;
  const systems::RangeMonitor* limits_qdot = nullptr;
  const systems::RangeMonitor* limits_tau = nullptr;
};

/// What a run did against its plant URDF's joint limits (RunResult::urdf_limits).
struct UrdfLimitsResult {
  std::vector<std::string> joints;  ///< in coordinate order
  models::JointLimits limits;
  systems::RangeRecord q, qdot, tau;
};

/// The model both controllers are designed on (docs/paper.md), the scenario's `known_model`, one per call
/// (a Simbody model is not thread-safe): the paper's analytic arm, whatever the plant (two joints; θ = [p3,
/// fd1, fd2]), or the plant URDF's models::SimbodyManipulator with the scenario's gravity (M(q) known;
/// θ = [β, d₁, …, dₙ], a scale on the Coriolis and gravity forces and the joint dampings, true [1, the
/// URDF's dampings]). Throws std::invalid_argument naming the URDF if it cannot be loaded or does not have
/// the scenario's number of joints, and for the analytic arm with n ≠ 2 joints.
std::shared_ptr<const models::ManipulatorModel> MakeControllerModel(const Scenario& scenario);

/// Builds the loop for `scenario` (validated first: throws std::invalid_argument naming the field). The
/// plant is the scenario's (Simbody from its URDF, or the analytic arm); pass `plant` to use another block
/// with ports "tau" → "q", "qdot" of the scenario's size. The controllers' known model is
/// MakeControllerModel's.
PaperLoop BuildPaperLoop(const Scenario& scenario, ControllerKind controller,
                         std::unique_ptr<System> plant = nullptr);

/// The outcome of one simulated run.
struct RunResult {
  ControllerKind controller;
  bool completed = false;     ///< reached t_final
  /// Stopped on request (RunPaperLoop's `stop_requested`) at end_time: not a failure of the loop; `failure`
  /// says when. The satisfied_* flags then hold over the interval simulated.
  bool interrupted = false;
  std::string failure;        ///< why not, if not
  double end_time = 0;        ///< s
  systems::NormRecord r, q, qdot, tau;
  /// Set when the plant is a Simbody plant (its URDF's <limit>s, not enforced by it).
  std::optional<UrdfLimitsResult> urdf_limits;
  /// Where the BLF controller found rᵀr >= κ² (systems::BarrierBreach): an integrator stage's time and
  /// ‖r‖. The monitors see accepted steps only, and the last of them may still be inside the barrier set.
  struct Breach {
    double time;    ///< s
    double norm_r;  ///< >= κ
  };
  std::optional<Breach> barrier_breach;
  /// True when the breach was found at an integrator stage past the last accepted step (usually), false
  /// when at an accepted step's state (an rk4 step's first stage, or the initial state by rounding), which
  /// the monitors then saw too: the simulator leaves the context, and end_time, at the last accepted step.
  bool breach_at_stage() const { return barrier_breach && barrier_breach->time != end_time; }
  /// ‖e‖ at end_time (at final_e_time: a failed run's at its last logged sample if its outputs at end_time
  /// cannot be computed) and its RMS over time (sqrt of ∫‖e‖² dt / time by trapezoids over every accepted
  /// step, not over the logged samples); set when has_tracking.
  double final_norm_e = 0, rms_norm_e = 0;
  double final_e_time = 0;  ///< s: when final_norm_e holds (end_time unless its outputs could not be computed)
  bool has_tracking = false;  ///< false when nothing was logged (a run refused at its start)
  /// The controller's θ̂ (m = n + 1 entries; [p̂3, f̂d1, f̂d2] for the paper's arm) at end_time (a failed
  /// run: its last accepted step).
  Eigen::VectorXd final_theta_hat;
  SimulatorStatistics stats;
  double wall_s = 0;          ///< s of wall-clock time in Initialize and AdvanceTo, a failed run's too
  /// "t" then every logged column; rows at the loggers' sample times (kept up to a failure).
  std::vector<std::string> columns;
  std::vector<std::vector<double>> rows;
  /// ‖r‖ < κ at every step and the run completed or was interrupted (a failed run breached the barrier or
  /// could not go on).
  bool satisfied_r() const;
  /// The other bounds at every step of the simulated interval (false if no step was checked).
  bool satisfied_q() const;
  bool satisfied_qdot() const;
  bool satisfied_tau() const;
};

/// A simulator of `loop` with the scenario's integrator and initial state (q0, qdot0 in the plant, theta_hat0
/// in the controller); what RunPaperLoop runs, for callers that drive AdvanceTo themselves.
std::unique_ptr<Simulator> MakePaperLoopSimulator(const Scenario& scenario, const PaperLoop& loop);

/// Simulates `loop` for `scenario.t_final` seconds with the scenario's integrator. Failures (a refused
/// initial state, a barrier breach, a NaN) do not throw: they end the run and are described in
/// `failure`, with the logs kept. `progress` (optional) is called with the simulated time about every 5%,
/// from a Simulator monitor: the run is one AdvanceTo, whose steps are exactly the integrator's.
/// `stop_requested` (optional) is read after every step: once true, the run ends there with `interrupted`
/// set and everything up to that step kept, as for a failure. It may be set from another thread or a
/// signal handler (a lock-free atomic).
RunResult RunPaperLoop(const Scenario& scenario, PaperLoop& loop,
                       const std::function<void(double t)>& progress = {},
                       const std::atomic<bool>* stop_requested = nullptr);

/// Writes a RunResult's rows as CSV (header row naming every column) through a temporary file renamed
/// into place. Throws std::runtime_error naming the file.
void WriteRunCsv(const RunResult& result, const std::string& path);

/// How the scenario's plant compares with the model both controllers are designed on (MakeControllerModel:
/// by default the paper's analytic arm, its M(q) and W(q, q̇) known, θ = [p3, fd1, fd2] estimated), at its
/// true θ: q̈(q, q̇, τ) of the plant block and of the model at points of the constraint set (q, q̇, τ each
/// within its bound's inscribed cube). For 1 or 2 joints, a grid of 5ⁿ × 3ⁿ × 3ⁿ points (45, 2025); for
/// more, 2025 points drawn uniformly from the cubes by a fixed-seed generator (the grid grows as 45ⁿ), the
/// same points on every machine. For 2 joints,
/// a URDF of another arm is a test of the controllers under model error, and the report says so; with the
/// URDF's own model and the Simbody plant there is none by construction (same_model), and the check confirms
/// the plant block evaluates it.
struct PlantModelCheck {
  KnownModel model = KnownModel::kAnalytic;  ///< the controllers' model the plant was compared with
  /// The plant is the Simbody plant of the URDF whose model the controllers know: no model error by
  /// construction (the check then confirms that the plant block evaluates that model).
  bool same_model = false;
  int samples = 0;
  double max_difference = 0;   ///< max over the points of ‖q̈_plant − q̈_model‖∞ (rad/s² for revolute joints)
  double max_model_qddot = 0;  ///< max over the points of ‖q̈_model‖∞: the scale of the difference
  Eigen::VectorXd q, qdot, tau;  ///< where it is largest (n entries each)
  /// "name (type)" for each plant joint that is not revolute or continuous: the report's rad, rad/s and
  /// N·m are then m, m/s and N for it.
  std::vector<std::string> non_revolute_joints;
  /// The coordinates (0-based) of prismatic joints, whose units are m, m/s and N.
  std::vector<int> prismatic_coordinates;
  /// "name (friction f)" for each plant joint whose URDF gives `<dynamics friction>` f > 0: the Simbody plant
  /// applies it as −f tanh(q̇ / v_s), v_s = friction_velocity, or by stick–slip (friction_law). The URDF's own
  /// model knows it, smooth (its h₀); the
  /// paper's does not, and the difference is then part of max_difference.
  std::vector<std::string> friction_joints;
  double friction_velocity = 0;  ///< v_s, rad/s (m/s), the scenario's plant.friction_velocity
  /// The plant's friction law (the scenario's plant.friction_law): with stick–slip, the check takes each
  /// point's modes as the simulator settles them (sliding with q̇'s sign; stuck at q̇ = 0 while F holds).
  models::UrdfModel::FrictionLaw friction_law = models::UrdfModel::FrictionLaw::kSmooth;
  /// The dynamics agree to 1e-9 relative to the scale (at least 1).
  bool dynamics_match() const;
  /// The dynamics agree and every joint is revolute.
  bool matches() const { return dynamics_match() && non_revolute_joints.empty(); }
};
/// Throws what BuildPaperLoop throws for the scenario's plant (a URDF that cannot be loaded or has another
/// number of movable joints than the scenario).
PlantModelCheck CheckPlantModel(const Scenario& scenario);

/// The closed loop linearized at its initial state (MakePaperLoopSimulator's context, before any event; see
/// CalcLinearizedModes): its fastest mode and, under a fixed step h, the mode the step amplifies most beyond
/// the loop's own flow: the largest |R(h λ)| / max(1, |e^(h λ)|). Above 1 (by more than 1e-6: rounding is not
/// a mode) the step grows that mode where the loop lets it decay, or faster than the loop grows it: a step
/// too long for the loop's gains. A diagnostic at one state only: the loop is nonlinear (the barrier, the
/// saturation, the adaptation) and its rates move along a run.
struct LoopModes {
  /// False, with `why_not` saying so, where a linearization means nothing (stick–slip friction on a joint at
  /// rest, which has no derivative there) or cannot be had (the dynamics throw at the initial state).
  bool computed = false;
  std::string why_not;
  int size = 0;                   ///< the number of modes (the loop's continuous states)
  bool error_controlled = false;  ///< the scenario's integrator adapts its steps: no amplification to judge
  std::complex<double> fastest;   ///< 1/s: the largest |λ|
  /// Under a fixed step: the mode of the largest excess, its |R(h λ)|, and that excess (0 with no modes).
  std::complex<double> worst;
  double worst_amplification = std::numeric_limits<double>::quiet_NaN();
  double worst_excess = 0;
  /// When amplified(): the longest step dt / N (N whole, stable_step_fraction) that amplifies no mode; NaN
  /// otherwise (and if none was found).
  double stable_step = std::numeric_limits<double>::quiet_NaN();
  long long stable_step_fraction = 0;
  bool amplified() const { return worst_excess > 1 + 1e-6; }
};
LoopModes LinearizePaperLoop(const Scenario& scenario, const PaperLoop& loop);

}  // namespace kappa::diagrams
