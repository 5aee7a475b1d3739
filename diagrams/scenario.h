#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Core>

#include "kappa/framework/integrators.h"
#include "kappa/models/urdf_loader.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/classical_adaptive_controller.h"
#include "kappa/systems/design_check.h"
#include "kappa/systems/sources.h"

namespace kappa::diagrams {

/// Which plant block integrates the arm.
enum class PlantKind { kSimbody, kAnalytic };

/// The model both controllers are designed on (docs/paper.md; MakeControllerModel in paper_loop.h): the
/// paper's analytic two-joint arm (M(q) known, θ = [p3, fd1, fd2] estimated), or the plant URDF's own Simbody
/// model (M(q) known, θ = [β, d₁, …, dₙ]: a scale on its Coriolis and gravity forces, and its joint dampings).
enum class KnownModel { kAnalytic, kUrdf };

/// Everything the paper's comparison depends on (Section IV, docs/paper.md), with the paper's
/// values as defaults. Initial conditions and the horizon are not in the paper: the defaults
/// q(0) = [0.2, 1.8] rad, q̇(0) = 0 satisfy Assumption 3 (‖e(0)‖ = 0.28 < κ, ‖ė(0)‖ = 0.5 < δ₂,
/// ‖r(0)‖ = 0.40 < κ = 0.5625).
///
/// The paper's arm has n = 2 joints; another URDF arm of n = 1 … kMaxJoints joints runs the same loop
/// (SetNumJoints). The number of joints is q0's size, and every joint-sized field follows it: the reference
/// (n sinusoids), K1, Γ_d, Γ₂ (n×n), q̇(0), and the m = n + 1 parameters' Γ and θ̂(0). The controllers'
/// known model is the paper's analytic arm (two joints only) or the URDF's own (`known_model`).
struct Scenario {
  /// The paper's gains, each that multiple of I (SetNumJoints sizes them for another arm).
  static constexpr double kBlfK1 = 10, kBlfGamma = 10, kBlfGammaD = 5, kBlfGamma2 = 5;
  static constexpr double kClassicalK1 = 10, kClassicalGamma = 100;

  systems::SinusoidalReference reference;
  systems::ConstraintDesign design;  ///< alpha, alpha1, alpha2, beta1, beta2, tau_max
  Eigen::MatrixXd blf_K1 = kBlfK1 * Eigen::MatrixXd::Identity(2, 2);
  Eigen::MatrixXd blf_Gamma = kBlfGamma * Eigen::MatrixXd::Identity(3, 3);
  Eigen::MatrixXd blf_Gamma_d = kBlfGammaD * Eigen::MatrixXd::Identity(2, 2);
  Eigen::MatrixXd blf_Gamma_2 = kBlfGamma2 * Eigen::MatrixXd::Identity(2, 2);
  Eigen::MatrixXd classical_K1 = kClassicalK1 * Eigen::MatrixXd::Identity(2, 2);
  Eigen::MatrixXd classical_Gamma = kClassicalGamma * Eigen::MatrixXd::Identity(3, 3);
  /// Each controller's σ-modification of its estimate (not in the paper; 0, the default, is the paper's law):
  /// θ̂̇ gains −σ Γ θ̂, which bounds the estimates' drift under sensor noise (BlfGains::sigma).
  double blf_sigma = 0, classical_sigma = 0;
  Eigen::VectorXd q0 = Eigen::Vector2d(0.2, 1.8);
  Eigen::VectorXd qdot0 = Eigen::Vector2d::Zero();
  Eigen::VectorXd theta_hat0 = Eigen::Vector3d::Zero();  ///< both controllers' θ̂(0)
  PlantKind plant = PlantKind::kSimbody;
  /// The model the controllers know: the paper's arm by default, the URDF's for an arm of n ≠ 2 joints
  /// (SetNumJoints sets it; the analytic arm is refused for n ≠ 2).
  KnownModel known_model = KnownModel::kAnalytic;
  std::string urdf = "models/urdf/two_link_arm.urdf";  ///< relative: see ResolvedUrdf
  /// m/s², in the URDF's root frame: the Simbody plant's (models::UrdfModel::DefaultGravity()). The paper's
  /// arm turns about z, so this one does no work on it; the analytic arm, which turns about z too, has no
  /// gravity term and refuses a gravity with an x or y component.
  Eigen::Vector3d gravity = Eigen::Vector3d(0, 0, -9.81);
  /// rad/s (m/s for a prismatic joint): the speed over which the Simbody plant regularizes each joint's
  /// Coulomb friction F (the URDF's `<dynamics friction>`) as −F tanh(q̇ / v_s)
  /// (models::UrdfModel::friction_velocity(), whose default this is). Unused without friction. With a
  /// fixed-step integrator, BuildPaperLoop refuses a v_s so small that the step cannot resolve it.
  double friction_velocity = models::UrdfModel::kDefaultFrictionVelocity;
  /// How the Simbody plant applies the Coulomb friction: "smooth" (−F tanh(q̇ / v_s), the default) or
  /// "stick_slip" (a joint that stops sticks exactly and breaks free at ±F: models::UrdfModel::FrictionLaw).
  /// The controllers' model (the URDF's own) keeps the smooth law over friction_velocity either way.
  models::UrdfModel::FrictionLaw friction_law = models::UrdfModel::FrictionLaw::kSmooth;
  /// Joint stops (not in the paper; off at 0): the Simbody plant pushes a joint back past its URDF's position
  /// `<limit>` with −k x (1 + d q̇) (models::UrdfModel::WithJointStops), k = stop_stiffness (N·m/rad), d =
  /// stop_dissipation (s/rad). The controllers' model leaves them out. With rk4, BuildPaperLoop refuses a k whose
  /// contact oscillation the step cannot follow; euler cannot follow one at all.
  double stop_stiffness = 0;
  double stop_dissipation = 0;
  /// Where a relative `urdf` is looked for first (not part of the JSON): set by ReadScenarioFile when the
  /// URDF next to the file has an absolute path that is not UTF-8, so that `urdf` can stay as written.
  std::string urdf_base_dir;
  double t_final = 30.0;                               ///< s
  std::string integrator = "rk4";
  double dt = 1e-3;          ///< s, fixed step (rk4, euler)
  double rtol = 1e-8;        ///< error-controlled integrators
  double atol = 1e-10;
  double max_step = 1e-2;    ///< s, error-controlled integrators
  double log_period = 1e-2;  ///< s; 0 logs every step; t_final / log_period at most kMaxLogSamples
  /// Steps end at the saturation's corners and the other witnesses' crossings, located in time (true), or
  /// only on the integrator's own steps (false: the same steps as a plain RK4 loop, for comparisons).
  bool witness_localization = true;
  /// Sensor noise (not in the paper; off by default): Gaussian noise of these standard deviations on each
  /// joint's measured q (rad; m for a prismatic joint) and q̇ (rad/s; m/s), drawn every noise_period s from
  /// noise_seed and held (systems::RandomSource; one seed, one noise on every standard library). The
  /// controllers see the measured signals; the logs and the bounds' monitors the plant's own q and q̇. Both 0:
  /// no noise blocks, the paper's loop exactly.
  double q_noise = 0, qdot_noise = 0;
  double noise_period = 1e-3;  ///< s; with a fixed-step integrator, a whole multiple of dt
  std::uint64_t noise_seed = 1;
  /// The actuators' lag (s; not in the paper, 0 = ideal): T τ̇ = τ_c − τ per joint between the controller's
  /// torque τ_c (the BLF's saturation output) and the torque τ the plant receives
  /// (systems::LinearSystem::FirstOrderLag, from τ = 0). The logged and monitored τ is the plant's. With a
  /// fixed-step integrator, at least dt (a shorter lag is not resolved by the step, and is unstable below
  /// about dt / 2.8 under rk4).
  double actuator_time_constant = 0;
  /// The actuators' torque limits (not in the paper; off by default): the torque the Simbody plant receives
  /// is clamped to its URDF's `<limit effort>` per joint, ±effort (a joint without one is not clamped), after
  /// the lag if there is one, as a motor's limit would (a systems::Saturation box, its corners located by its
  /// witnesses). The logged and monitored τ is then the plant's, and the controller's torque is logged as τ_c.
  /// The analytic plant has no URDF: refused with it.
  bool actuator_effort_limits = false;
  /// paper_comparison keeps ~0.8 kB per sample in memory (both runs' loggers and their rows, measured) and
  /// writes ~0.9 kB of CSV: 4e6 samples take ~3 GB and ~3.5 GB. (1e8 passed, and runs that needed ~80 GB on
  /// a 24 GB machine were accepted.)
  static constexpr double kMaxLogSamples = 4e6;
  /// t_final / dt (fixed step) or t_final / max_step (error control) at most this; logging every step, at
  /// most kMaxLogSamples. With a fixed step, log_period must be a whole multiple of dt.
  static constexpr double kMaxSteps = 1e10;
  /// The most joints a scenario's arm may have (the controllers' fixed-capacity kernels, which hold up to
  /// 8 joints and 16 parameters).
  static constexpr int kMaxJoints = 8;

  /// n, the arm's number of joints: q0's size.
  int num_joints() const { return static_cast<int>(q0.size()); }
  /// m = n + 1, the number of parameters the controllers estimate (θ̂'s size).
  int num_parameters() const { return num_joints() + 1; }
  /// Sizes every joint-sized field for an arm of n joints. Vectors keep their first entries and the new
  /// ones are 0 (q0, q̇0, θ̂(0); the reference's new joints a_i = 0, w_i = 1: held at 0); a gain of another
  /// size becomes its default multiple of I (K1 = 10 I, Γ = 10 I, Γ_d = Γ₂ = 5 I; the classical K1 = 10 I,
  /// Γ = 100 I). known_model becomes kUrdf for n ≠ 2 (there is no analytic arm of that size), and kAnalytic
  /// again when n becomes 2 from another size (as for a scenario made for two joints). Throws
  /// std::invalid_argument for n outside 1 … kMaxJoints.
  void SetNumJoints(int n);

  /// Throws std::invalid_argument naming the field and the value for anything out of range: sizes (each
  /// joint-sized field against q0's), NaN, non-positive bounds, gains or horizon, an unknown integrator,
  /// α outside (0, (√5−1)/2), the analytic plant (the paper's arm) for n ≠ 2.
  void Validate() const;
  /// The integrator settings this scenario asks for.
  IntegratorConfig integrator_config() const;
  /// True when `integrator` is error-controlled (rtol, atol, max_step apply), false for a fixed step (dt).
  /// Throws std::invalid_argument for an unknown integrator (Validate names its field).
  bool error_controlled() const;
  systems::BlfGains blf_gains() const;
  systems::ClassicalGains classical_gains() const;
  /// The URDF path, absolute. A relative one is looked for in urdf_base_dir (if set), in the working
  /// directory, in the folder the environment variable KAPPA_URDF_DIR names (an installed kappa's
  /// share/kappa/urdf: a path under models/urdf/, as the bundled arms are named, is looked for there by the
  /// rest of it, so the default scenario finds the installed two_link_arm.urdf), then in the source tree
  /// (where the bundled arms are); throws std::invalid_argument naming 'plant.urdf' and the places if it is
  /// in none. (ReadScenarioFile has already made one found next to the scenario file absolute.)
  std::string ResolvedUrdf() const;
  /// "KAPPA_URDF_DIR", the environment variable ResolvedUrdf reads.
  static constexpr const char* kUrdfDirVariable = "KAPPA_URDF_DIR";
};

/// The scenario as JSON, every field present (the schema ReadScenarioJson reads).
std::string ScenarioToJson(const Scenario& scenario, int indent = 2);
/// Reads a scenario: fields absent from `json` keep their defaults. The number of joints is the size of
/// initial.q (2 without it): the joint-sized fields are read at that size, and absent ones take
/// SetNumJoints's defaults; the reference's fields are a1 … an, w1 … wn, all required for n ≠ 2 (the
/// defaults are the paper's two joints'). Matrices may be given as a number
/// (that multiple of I), a vector (a diagonal) or an array of rows. Throws std::invalid_argument naming
/// `source`, the field path (e.g. "blf.Gamma[1][2]") and the offending value for malformed JSON, unknown
/// keys, wrong types, wrong sizes and values that fail Validate(). With `validate` false, only the JSON and
/// the fields' types, sizes and finiteness are checked (and, for n ≠ 2, that every a_i, w_i is given): for a
/// caller that changes fields (command-line options) and calls Validate() on the result.
Scenario ReadScenarioJson(const std::string& json, const std::string& source, bool validate = true);
/// Reads a scenario file; throws std::invalid_argument naming the file if it cannot be read. A relative
/// plant.urdf that exists next to the file becomes that file's absolute path, so that the scenario names
/// the same URDF wherever it is printed or run from.
Scenario ReadScenarioFile(const std::string& path, bool validate = true);

/// "simbody" / "analytic", and the inverse (throws std::invalid_argument for another name).
std::string ToString(PlantKind kind);
PlantKind ParsePlantKind(const std::string& name);
/// "analytic" / "urdf", and the inverse (throws std::invalid_argument for another name).
std::string ToString(KnownModel model);
KnownModel ParseKnownModel(const std::string& name);
/// "smooth" / "stick_slip", and the inverse (throws std::invalid_argument for another name).
std::string ToString(models::UrdfModel::FrictionLaw law);
models::UrdfModel::FrictionLaw ParseFrictionLaw(const std::string& name);

}  // namespace kappa::diagrams
