#include "kappa/diagrams/scenario.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <tuple>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>
#include <utf8.h>

#include "kappa/systems/adaptive_tracking.h"

#ifndef KAPPA_SOURCE_DIR
#define KAPPA_SOURCE_DIR "."
#endif

namespace kappa::diagrams {

static_assert(Scenario::kMaxJoints == systems::internal::kMaxDofs,
              "a scenario's arm is limited by the controllers' kernels");

using nlohmann::json;

std::string ToString(PlantKind kind) { return kind == PlantKind::kSimbody ? "simbody" : "analytic"; }

PlantKind ParsePlantKind(const std::string& name) {
  if (name == "simbody") return PlantKind::kSimbody;
  if (name == "analytic") return PlantKind::kAnalytic;
  throw std::invalid_argument(fmt::format("unknown plant '{}' (known: simbody, analytic)", name));
}

std::string ToString(KnownModel model) { return model == KnownModel::kAnalytic ? "analytic" : "urdf"; }

KnownModel ParseKnownModel(const std::string& name) {
  if (name == "analytic") return KnownModel::kAnalytic;
  if (name == "urdf") return KnownModel::kUrdf;
  throw std::invalid_argument(fmt::format(
      "unknown model '{}' (known: analytic, the paper's two-joint arm; urdf, the plant URDF's own)", name));
}

std::string ToString(models::UrdfModel::FrictionLaw law) {
  return law == models::UrdfModel::FrictionLaw::kSmooth ? "smooth" : "stick_slip";
}

models::UrdfModel::FrictionLaw ParseFrictionLaw(const std::string& name) {
  if (name == "smooth") return models::UrdfModel::FrictionLaw::kSmooth;
  if (name == "stick_slip") return models::UrdfModel::FrictionLaw::kStickSlip;
  throw std::invalid_argument(fmt::format(
      "unknown friction law '{}' (known: smooth, -F tanh(qdot / v_s); stick_slip, a joint that stops sticks until "
      "its friction cannot hold it)",
      name));
}

namespace {

void RequirePositive(const char* field, double value) {
  if (!(value > 0) || !std::isfinite(value)) {
    throw std::invalid_argument(fmt::format("scenario: '{}' must be > 0 and finite, got {}", field, value));
  }
}

void RequireFiniteVector(const char* field, const Eigen::VectorXd& v, int size) {
  if (v.size() != size) {
    throw std::invalid_argument(fmt::format("scenario: '{}' must have {} entries, got {}", field, size, v.size()));
  }
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) throw std::invalid_argument(fmt::format("scenario: '{}[{}]' is {}", field, i, v[i]));
  }
}

// period = k·dt for a whole k >= 1, within rounding of k·dt (0.3 = 3 × 0.1 to 6e-17), not within a relative
// 1e-9 of it, which passed 100.0000001 s with dt 1e-4 and left a 1e-7 s sliver of a step in every period.
bool IsWholeMultiple(double period, double dt) {
  const double multiple = std::round(period / dt);
  return multiple >= 1 && std::abs(period - multiple * dt) <= 1e-12 * std::max(1.0, period);
}

void RequireSpd(const char* field, const Eigen::MatrixXd& m, int size) {
  systems::RequireSpdMatrix("scenario", field, m, size);
}

}  // namespace

void Scenario::SetNumJoints(int n) {
  if (n < 1 || n > kMaxJoints) {
    throw std::invalid_argument(
        fmt::format("scenario: SetNumJoints: an arm of 1 to {} joints, got {}", kMaxJoints, n));
  }
  const auto resize_vector = [](Eigen::VectorXd& v, int size) {
    Eigen::VectorXd resized = Eigen::VectorXd::Zero(size);
    const Eigen::Index kept = std::min<Eigen::Index>(v.size(), size);
    resized.head(kept) = v.head(kept);
    v = std::move(resized);
  };
  const auto resize_gain = [](Eigen::MatrixXd& m, int size, double multiple) {
    if (m.rows() != size || m.cols() != size) m = multiple * Eigen::MatrixXd::Identity(size, size);
  };
  const int before = num_joints();
  reference.Resize(n);
  resize_gain(blf_K1, n, kBlfK1);
  resize_gain(blf_Gamma, n + 1, kBlfGamma);
  resize_gain(blf_Gamma_d, n, kBlfGammaD);
  resize_gain(blf_Gamma_2, n, kBlfGamma2);
  resize_gain(classical_K1, n, kClassicalK1);
  resize_gain(classical_Gamma, n + 1, kClassicalGamma);
  resize_vector(q0, n);
  resize_vector(qdot0, n);
  resize_vector(theta_hat0, n + 1);
  if (n != 2) known_model = KnownModel::kUrdf;
  if (n == 2 && before != 2) known_model = KnownModel::kAnalytic;
}

void Scenario::Validate() const {
  const int n = num_joints();
  if (n < 1 || n > kMaxJoints) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'initial.q' must have 1 to {} entries (one per joint: its size is the arm's number of joints), "
        "got {}",
        kMaxJoints, n));
  }
  if (reference.a.size() != n || reference.w.size() != n) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'reference' has {} amplitudes a_i and {} frequencies w_i; the arm has {} joints (the size of "
        "initial.q): one of each per joint (Scenario::SetNumJoints({}) sizes every joint-sized field)",
        reference.a.size(), reference.w.size(), n, n));
  }
  try {
    reference.AsFunction();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("scenario: 'reference': {}", e.what()));
  }
  design.Validate("constraints.", "scenario");
  if (!(design.alpha < systems::BlfAlphaUpperLimit())) {
    throw std::invalid_argument(fmt::format("scenario: 'constraints.alpha' must lie in (0, {:.6f}), got {}",
                                            systems::BlfAlphaUpperLimit(), design.alpha));
  }
  if (!(design.alpha1 < design.beta1) || !(design.alpha2 < design.beta2)) {
    throw std::invalid_argument(fmt::format(
        "scenario: need alpha1 < beta1 and alpha2 < beta2 (got alpha1 = {}, beta1 = {}, alpha2 = {}, beta2 = {})",
        design.alpha1, design.beta1, design.alpha2, design.beta2));
  }
  const int m = num_parameters();
  RequireSpd("blf.K1", blf_K1, n);
  RequireSpd("blf.Gamma", blf_Gamma, m);
  RequireSpd("blf.Gamma_d", blf_Gamma_d, n);
  RequireSpd("blf.Gamma_2", blf_Gamma_2, n);
  RequireSpd("classical.K1", classical_K1, n);
  RequireSpd("classical.Gamma", classical_Gamma, m);
  for (const auto& [field, value] : {std::pair<const char*, double>{"blf.sigma", blf_sigma}, {"classical.sigma", classical_sigma}}) {
    if (!(value >= 0) || !std::isfinite(value)) {
      throw std::invalid_argument(fmt::format(
          "scenario: '{}' must be >= 0 and finite (a sigma-modification's leak; 0 = the paper's law), got {}", field, value));
    }
  }
  RequireFiniteVector("initial.q", q0, n);
  RequireFiniteVector("initial.qdot", qdot0, n);
  RequireFiniteVector("initial.theta_hat", theta_hat0, m);
  RequirePositive("simulation.t_final", t_final);
  RequirePositive("simulation.dt", dt);
  RequirePositive("simulation.rtol", rtol);
  RequirePositive("simulation.atol", atol);
  RequirePositive("simulation.max_step", max_step);
  if (!(log_period >= 0) || !std::isfinite(log_period)) {
    throw std::invalid_argument(fmt::format("scenario: 'simulation.log_period' must be >= 0 (0 = every step), got {}", log_period));
  }
  // The integrator first: an unknown one is named with its field. Made with the smallest max_step it
  // accepts, so that a max_step below min_step is named as such (its own message spoke of a min_step that
  // is not a scenario field) and only where it applies.
  const double min_step = IntegratorConfig{}.min_step;
  IntegratorConfig config = integrator_config();
  config.max_step = std::max(max_step, min_step);
  std::unique_ptr<RungeKuttaIntegrator> made;
  try {
    made = MakeIntegrator(integrator, config);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("scenario: 'simulation.integrator': {}", e.what()));
  }
  const bool fixed = !made->is_error_controlled();
  if (!fixed && !(rtol < 1)) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'simulation.rtol' must be < 1 (a relative error of 100% or more controls nothing), got {}", rtol));
  }
  if (!fixed && max_step < min_step) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'simulation.max_step' must be >= {} s (the smallest step error control may take), got {}", min_step,
        max_step));
  }
  // The fewest steps the run can take: t_final / dt at a fixed step; at least t_final / max_step under error
  // control (max_step = 1e-11 was accepted: 1e11 steps, a run that never ends). Every step logs under
  // log_period = 0.
  const char* step_field = fixed ? "simulation.dt" : "simulation.max_step";
  const double step = fixed ? dt : max_step;
  if (fixed && dt > t_final) {
    throw std::invalid_argument(fmt::format("scenario: 'simulation.dt' ({}) exceeds 'simulation.t_final' ({})", dt, t_final));
  }
  const double steps = t_final / step;
  if (steps > kMaxSteps) {
    throw std::invalid_argument(fmt::format(
        "scenario: '{}' = {} s over 'simulation.t_final' = {} s is {}{:.3g} steps; at most {:.0e}", step_field, step,
        t_final, fixed ? "" : "at least ", steps, kMaxSteps));
  }
  if (log_period == 0 && steps > kMaxLogSamples) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'simulation.log_period' = 0 logs every step: '{}' = {} s over 'simulation.t_final' = {} s would "
        "log {}{:.3g} samples per logger; at most {:.0e} (~3 GB of logs in memory)",
        step_field, step, t_final, fixed ? "" : "at least ", steps, kMaxLogSamples));
  }
  // Logging happens at exact times k·log_period: between the steps of a fixed-step integrator, it cut them
  // short (log_period 1.5 ms with dt 1 ms took 400 steps in 0.3 s), so the run did not take the dt reported.
  if (fixed && log_period > 0) {
    if (!IsWholeMultiple(log_period, dt)) {
      throw std::invalid_argument(fmt::format(
          "scenario: 'simulation.log_period' ({} s) must be a whole multiple of 'simulation.dt' ({} s) with the "
          "fixed-step integrator '{}': logging between steps would cut them short; use 0 to log every step",
          log_period, dt, integrator));
    }
  }
  if (log_period > 0 && t_final / log_period > kMaxLogSamples) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'simulation.log_period' = {} s over 'simulation.t_final' = {} s would log {:.3g} samples per "
        "logger; at most {:.0e} (~3 GB of logs in memory)",
        log_period, t_final, t_final / log_period, kMaxLogSamples));
  }
  // Sensor noise and the actuators' lag (not in the paper: off by default).
  for (const auto& [field, value] : {std::pair<const char*, double>{"sensors.q_noise", q_noise}, {"sensors.qdot_noise", qdot_noise}}) {
    if (!(value >= 0) || !std::isfinite(value)) {
      throw std::invalid_argument(fmt::format(
          "scenario: '{}' must be >= 0 and finite (a standard deviation; 0 = no noise), got {}", field, value));
    }
  }
  RequirePositive("sensors.noise_period", noise_period);
  if ((q_noise > 0 || qdot_noise > 0) && t_final / noise_period > kMaxSteps) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'sensors.noise_period' = {} s over 'simulation.t_final' = {} s is {:.3g} draws; at most {:.0e}",
        noise_period, t_final, t_final / noise_period, kMaxSteps));
  }
  if (fixed && (q_noise > 0 || qdot_noise > 0)) {
    // Draws happen at exact times k·noise_period: between a fixed-step integrator's steps they would cut
    // them short, as logging would.
    if (!IsWholeMultiple(noise_period, dt)) {
      throw std::invalid_argument(fmt::format(
          "scenario: 'sensors.noise_period' ({} s) must be a whole multiple of 'simulation.dt' ({} s) with the "
          "fixed-step integrator '{}': draws between steps would cut them short",
          noise_period, dt, integrator));
    }
  }
  if (!(actuator_time_constant >= 0) || !std::isfinite(actuator_time_constant)) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'actuator.time_constant' must be >= 0 and finite (s; 0 = an ideal actuator), got {}",
        actuator_time_constant));
  }
  if (actuator_time_constant > 0 && !std::isfinite(1 / actuator_time_constant)) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'actuator.time_constant' = {} s is too small (its inverse is not finite)", actuator_time_constant));
  }
  if (fixed && actuator_time_constant > 0 && actuator_time_constant < dt) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'actuator.time_constant' ({} s) must be at least 'simulation.dt' ({} s) with the fixed-step "
        "integrator '{}': a shorter lag is not resolved by the step (and is unstable below about dt / 2.8 under "
        "rk4); take a smaller dt, an error-controlled integrator, or 0 for an ideal actuator",
        actuator_time_constant, dt, integrator));
  }
  if (actuator_effort_limits && plant == PlantKind::kAnalytic) {
    throw std::invalid_argument(
        "scenario: 'actuator.effort_limits' clamps the plant's torque to its URDF's <limit effort>, and 'plant.model' "
        "'analytic' has no URDF: use 'plant.model' 'simbody'");
  }
  if (urdf.empty()) throw std::invalid_argument("scenario: 'plant.urdf' is empty");
  RequireFiniteVector("plant.gravity", gravity, 3);
  for (const auto& [field, value, zero] : {std::tuple{"plant.stop_stiffness", stop_stiffness, "no joint stops"},
                                            {"plant.stop_dissipation", stop_dissipation, "elastic stops"}}) {
    if (!(value >= 0) || !std::isfinite(value)) {
      throw std::invalid_argument(
          fmt::format("scenario: '{}' must be >= 0 and finite (0 = {}), got {}", field, zero, value));
    }
  }
  if (stop_dissipation > 0 && stop_stiffness == 0) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.stop_dissipation' = {} acts only in a stop, and 'plant.stop_stiffness' is 0 (no stops)",
        stop_dissipation));
  }
  if (stop_stiffness > 0 && plant == PlantKind::kAnalytic) {
    throw std::invalid_argument(
        "scenario: 'plant.stop_stiffness' gives the plant joint stops at its URDF's <limit>s, and 'plant.model' "
        "'analytic' has no URDF: use 'plant.model' 'simbody'");
  }
  if (stop_stiffness > 0 && integrator == "euler") {
    throw std::invalid_argument(
        "scenario: 'plant.stop_stiffness' > 0 makes a joint in contact with its stop oscillate, and "
        "'simulation.integrator' 'euler' amplifies every undamped oscillation (its stability region leaves out the "
        "imaginary axis): use rk4 or an error-controlled integrator");
  }
  if (friction_law == models::UrdfModel::FrictionLaw::kStickSlip && !witness_localization) {
    throw std::invalid_argument(
        "scenario: 'plant.friction_law' 'stick_slip' switches a joint between sliding and stuck where a witness "
        "crosses, and 'simulation.witness_localization' is false: turn localization on (without it a joint stops "
        "only at a step's end)");
  }
  if (friction_law == models::UrdfModel::FrictionLaw::kStickSlip && plant == PlantKind::kAnalytic) {
    throw std::invalid_argument(
        "scenario: 'plant.friction_law' 'stick_slip' applies its URDF's <dynamics friction>, and 'plant.model' "
        "'analytic' has no URDF: use 'plant.model' 'simbody'");
  }
  if (!(friction_velocity > 0) || !std::isfinite(friction_velocity)) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.friction_velocity' must be > 0 and finite (rad/s: Coulomb friction is applied as "
        "-F tanh(qdot / v_s)), got {}",
        friction_velocity));
  }
  // The analytic arm turns about z in the x-y plane, as the paper's URDF does: gravity along z does no
  // work on it, and any other it cannot model.
  if (plant == PlantKind::kAnalytic && n != 2) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.model' 'analytic' is the paper's two-joint arm, but the scenario has {} joints (the size "
        "of initial.q): use 'plant.model' 'simbody' with a URDF of {} joints",
        n, n));
  }
  if (known_model == KnownModel::kAnalytic && n != 2) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.known_model' 'analytic' is the paper's two-joint arm, but the scenario has {} joints (the "
        "size of initial.q): use 'plant.known_model' 'urdf', the plant URDF's own model",
        n));
  }
  if (plant == PlantKind::kAnalytic && (gravity[0] != 0 || gravity[1] != 0)) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.gravity' = [{}] has a component in the arm's plane, which 'plant.model' 'analytic' "
        "cannot model (the analytic arm turns about z, in the x-y plane, with no gravity term): use gravity "
        "along z only, or 'plant.model' 'simbody'",
        fmt::join(gravity.data(), gravity.data() + 3, ", ")));
  }
}

IntegratorConfig Scenario::integrator_config() const {
  IntegratorConfig config;
  config.fixed_step = dt;
  config.rtol = rtol;
  config.atol = atol;
  config.max_step = max_step;
  return config;
}

bool Scenario::error_controlled() const { return MakeIntegrator(integrator)->is_error_controlled(); }

systems::BlfGains Scenario::blf_gains() const {
  systems::BlfGains gains = systems::BlfGains::ForDesign(design, "constraints.", "scenario");
  gains.K1 = blf_K1;
  gains.Gamma = blf_Gamma;
  gains.Gamma_d = blf_Gamma_d;
  gains.Gamma_2 = blf_Gamma_2;
  gains.sigma = blf_sigma;
  return gains;
}

systems::ClassicalGains Scenario::classical_gains() const {
  systems::ClassicalGains gains;
  gains.alpha = design.alpha;
  gains.K1 = classical_K1;
  gains.Gamma = classical_Gamma;
  gains.sigma = classical_sigma;
  return gains;
}

std::string Scenario::ResolvedUrdf() const {
  namespace fs = std::filesystem;
  const fs::path path(urdf);
  if (path.is_absolute()) return urdf;
  std::error_code ec;
  const fs::path next_to_scenario = fs::path(urdf_base_dir) / path;
  if (!urdf_base_dir.empty() && fs::is_regular_file(next_to_scenario, ec)) return next_to_scenario.lexically_normal().string();
  const fs::path here = fs::current_path(ec);
  if (!here.empty() && fs::is_regular_file(here / path, ec)) return (here / path).lexically_normal().string();
  // An installed kappa's URDFs: the source tree below may be gone, or another version's.
  const char* installed = std::getenv(kUrdfDirVariable);
  std::string installed_place;
  if (installed != nullptr && *installed != '\0') {
    const fs::path bundled_name = path.lexically_normal().lexically_relative("models/urdf");
    const bool is_bundled = !bundled_name.empty() && *bundled_name.begin() != "..";
    // Absolute, as every resolved path is (a relative folder is the working directory's).
    fs::path folder = fs::absolute(fs::path(installed), ec);
    if (ec) folder = fs::path(installed);  // the working directory cannot be read: as given
    const fs::path candidate = (folder / (is_bundled ? bundled_name : path)).lexically_normal();
    if (fs::is_regular_file(candidate, ec)) return candidate.string();
    installed_place = fmt::format(", in {} ('{}')", kUrdfDirVariable, candidate.string());
  } else {
    installed_place = fmt::format(" ({} is not set)", kUrdfDirVariable);
  }
  const fs::path bundled = (fs::path(KAPPA_SOURCE_DIR) / path).lexically_normal();
  if (fs::is_regular_file(bundled, ec)) return bundled.string();
  // It fell back to the source tree unchecked: the plant then failed on '<source>/myarm.urdf', a path the
  // user never wrote.
  const std::string scenario_dir =
      urdf_base_dir.empty() ? std::string() : fmt::format("next to the scenario file ('{}'), ", urdf_base_dir);
  throw std::invalid_argument(fmt::format(
      "scenario: 'plant.urdf' = '{}' was not found: looked {}in the working directory ('{}'){} and in kappa's "
      "source tree ('{}'); a scenario file's relative plant.urdf is looked for next to that file first",
      urdf, scenario_dir, here.string(), installed_place, fs::path(KAPPA_SOURCE_DIR).lexically_normal().string()));
}

namespace {

json MatrixToJson(const Eigen::MatrixXd& m) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index j = 0; j < m.cols(); ++j) row.push_back(m(i, j));
    rows.push_back(row);
  }
  return rows;
}

json VectorToJson(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v[i]);
  return a;
}

// Reads one JSON object against a table of known fields, so that unknown keys and wrong types name their
// path.
class Reader {
 public:
  Reader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void Fail(const std::string& path, const std::string& what) const {
    throw std::invalid_argument(fmt::format("scenario '{}': {}: {}", source_, path, what));
  }

  void CheckKeys(const json& object, const std::string& path, const std::set<std::string>& known) const {
    if (!object.is_object()) Fail(path.empty() ? "(top level)" : path, fmt::format("must be an object, got {}", object.dump()));
    for (auto it = object.begin(); it != object.end(); ++it) {
      if (!known.count(it.key())) {
        std::string names;
        for (const auto& k : known) names += (names.empty() ? "" : ", ") + k;
        Fail(Join(path, it.key()), fmt::format("unknown key (known here: {})", names));
      }
    }
  }

  static std::string Join(const std::string& path, const std::string& key) { return path.empty() ? key : path + "." + key; }

  double Number(const json& value, const std::string& path) const {
    if (!value.is_number()) Fail(path, fmt::format("must be a number, got {}", value.dump()));
    const double x = value.get<double>();
    if (!std::isfinite(x)) Fail(path, fmt::format("must be finite, got {}", x));
    return x;
  }

  std::uint64_t Unsigned(const json& value, const std::string& path) const {
    if (!value.is_number_unsigned()) {
      Fail(path, fmt::format("must be a whole number from 0 to {}, got {}", std::numeric_limits<std::uint64_t>::max(),
                             value.dump()));
    }
    return value.get<std::uint64_t>();
  }

  bool Bool(const json& value, const std::string& path) const {
    if (!value.is_boolean()) Fail(path, fmt::format("must be true or false, got {}", value.dump()));
    return value.get<bool>();
  }

  std::string String(const json& value, const std::string& path) const {
    if (!value.is_string()) Fail(path, fmt::format("must be a string, got {}", value.dump()));
    return value.get<std::string>();
  }

  // `why`: what the size follows, appended to a size error (" (one per joint: …)").
  Eigen::VectorXd Vector(const json& value, const std::string& path, int size, const std::string& why = "") const {
    if (!value.is_array()) Fail(path, fmt::format("must be an array of {} numbers{}, got {}", size, why, value.dump()));
    if (static_cast<int>(value.size()) != size) {
      Fail(path, fmt::format("must have {} entries, got {}{}", size, value.size(), why));
    }
    Eigen::VectorXd v(size);
    for (int i = 0; i < size; ++i) v[i] = Number(value[i], fmt::format("{}[{}]", path, i));
    return v;
  }

  Eigen::MatrixXd Matrix(const json& value, const std::string& path, int size, const std::string& why = "") const {
    if (value.is_number()) return Number(value, path) * Eigen::MatrixXd::Identity(size, size);
    if (value.is_array() && !value.empty() && value[0].is_number()) return Vector(value, path, size, why).asDiagonal();
    if (!value.is_array() || static_cast<int>(value.size()) != size) {
      Fail(path, fmt::format("must be a number (times I), {} numbers (a diagonal) or {} rows of {}{}, got {}", size, size,
                             size, why, value.dump()));
    }
    Eigen::MatrixXd m(size, size);
    for (int i = 0; i < size; ++i) m.row(i) = Vector(value[i], fmt::format("{}[{}]", path, i), size, why).transpose();
    return m;
  }

 private:
  std::string source_;
};

}  // namespace

std::string ScenarioToJson(const Scenario& s, int indent) {
  json j;
  j["reference"] = json::object();
  for (Eigen::Index i = 0; i < s.reference.a.size(); ++i) j["reference"][fmt::format("a{}", i + 1)] = s.reference.a[i];
  for (Eigen::Index i = 0; i < s.reference.w.size(); ++i) j["reference"][fmt::format("w{}", i + 1)] = s.reference.w[i];
  j["constraints"] = {{"alpha", s.design.alpha},   {"alpha1", s.design.alpha1}, {"alpha2", s.design.alpha2},
                      {"beta1", s.design.beta1},   {"beta2", s.design.beta2},   {"tau_max", s.design.tau_max}};
  j["blf"] = {{"K1", MatrixToJson(s.blf_K1)},
              {"Gamma", MatrixToJson(s.blf_Gamma)},
              {"Gamma_d", MatrixToJson(s.blf_Gamma_d)},
              {"Gamma_2", MatrixToJson(s.blf_Gamma_2)},
              {"sigma", s.blf_sigma}};
  j["classical"] = {{"K1", MatrixToJson(s.classical_K1)}, {"Gamma", MatrixToJson(s.classical_Gamma)}, {"sigma", s.classical_sigma}};
  j["initial"] = {{"q", VectorToJson(s.q0)}, {"qdot", VectorToJson(s.qdot0)}, {"theta_hat", VectorToJson(s.theta_hat0)}};
  j["plant"] = {{"model", ToString(s.plant)},
                {"known_model", ToString(s.known_model)},
                {"urdf", s.urdf},
                {"gravity", VectorToJson(s.gravity)},
                {"friction_velocity", s.friction_velocity},
                {"friction_law", ToString(s.friction_law)},
                {"stop_stiffness", s.stop_stiffness},
                {"stop_dissipation", s.stop_dissipation}};
  j["simulation"] = {{"t_final", s.t_final}, {"integrator", s.integrator}, {"dt", s.dt},
                     {"rtol", s.rtol},       {"atol", s.atol},             {"max_step", s.max_step},
                     {"log_period", s.log_period}, {"witness_localization", s.witness_localization}};
  j["sensors"] = {{"q_noise", s.q_noise},
                  {"qdot_noise", s.qdot_noise},
                  {"noise_period", s.noise_period},
                  {"noise_seed", s.noise_seed}};
  j["actuator"] = {{"time_constant", s.actuator_time_constant}, {"effort_limits", s.actuator_effort_limits}};
  // A path is bytes, JSON is UTF-8: a URDF under a folder named in Latin-1 made dump() throw (and lost a
  // finished run's report). Such bytes print as U+FFFD.
  return j.dump(indent, ' ', false, json::error_handler_t::replace);
}

Scenario ReadScenarioJson(const std::string& text, const std::string& source, bool validate) {
  json j;
  // nlohmann keeps the last of two equal keys without a word: a scenario naming a field twice is refused,
  // since which value was meant cannot be told. (The keys read so far also name the field a number too
  // large for a double was given to.)
  struct Object {
    std::string path, last_key;
    std::set<std::string> keys;
  };
  std::vector<Object> objects;
  try {
    const json::parser_callback_t no_duplicates = [&](int, json::parse_event_t event, json& parsed) {
      switch (event) {
        case json::parse_event_t::object_start:
          objects.push_back({objects.empty() ? "" : Reader::Join(objects.back().path, objects.back().last_key), "", {}});
          break;
        case json::parse_event_t::key: {
          Object& object = objects.back();
          object.last_key = parsed.get<std::string>();
          if (!object.keys.insert(object.last_key).second) {
            throw std::invalid_argument(fmt::format("scenario '{}': {}: duplicate key (a JSON object names it twice)",
                                                    source, Reader::Join(object.path, object.last_key)));
          }
          break;
        }
        case json::parse_event_t::object_end:
          objects.pop_back();
          break;
        default:
          break;
      }
      return true;
    };
    j = json::parse(text, no_duplicates);
  } catch (const json::out_of_range& e) {
    // A number too large for a double ("1e999"), found while reading the value of the innermost key read
    // (nlohmann says neither where nor which).
    const std::string field =
        objects.empty() || objects.back().last_key.empty() ? "" : Reader::Join(objects.back().path, objects.back().last_key) + ": ";
    throw std::invalid_argument(
        fmt::format("scenario '{}': {}a number is too large for a double (malformed JSON: {})", source, field, e.what()));
  } catch (const json::exception& e) {
    throw std::invalid_argument(fmt::format("scenario '{}': malformed JSON: {}", source, e.what()));
  }
  Reader r(source);
  Scenario s;
  r.CheckKeys(j, "", {"reference", "constraints", "blf", "classical", "initial", "plant", "simulation", "sensors", "actuator"});
  auto section = [&](const char* name, const std::set<std::string>& keys,
                     const std::function<void(const json&, const std::string&)>& read) {
    if (!j.contains(name)) return;
    r.CheckKeys(j[name], name, keys);
    for (auto it = j[name].begin(); it != j[name].end(); ++it) read(it.value(), std::string(name) + "." + it.key());
  };
  auto field = [](const std::string& path) { return path.substr(path.find('.') + 1); };

  // The number of joints first: every joint-sized field is read at initial.q's size. The sections it is
  // read from are checked as the others are (an object of known keys), and q as a vector, so that their own
  // mistakes are named before any that the joint count would imply.
  if (j.contains("initial")) r.CheckKeys(j["initial"], "initial", {"q", "qdot", "theta_hat"});
  const bool q_given = j.contains("initial") && j["initial"].contains("q");
  if (q_given) {
    const json& q = j["initial"]["q"];
    if (!q.is_array() || q.empty() || static_cast<int>(q.size()) > Scenario::kMaxJoints) {
      r.Fail("initial.q", fmt::format("must be an array of 1 to {} numbers (one per joint: its size is the arm's "
                                      "number of joints), got {}",
                                      Scenario::kMaxJoints, q.dump()));
    }
    r.Vector(q, "initial.q", static_cast<int>(q.size()));
    s.SetNumJoints(static_cast<int>(q.size()));
  }
  const int n = s.num_joints(), m = s.num_parameters();
  // Where the number of joints comes from, for the messages of the fields whose size follows it.
  const std::string joints_from =
      q_given ? "the size of initial.q" : "the paper's arm: initial.q is not given, and its size sets the number";
  const std::string per_joint = fmt::format(" (one per joint: the arm has {}, {})", n, joints_from);
  const std::string per_parameter =
      fmt::format(" (one per parameter: m = n + 1 = {} for an arm of {} joints, {})", m, n, joints_from);
  const std::string reference_names = n == 1 ? std::string("a1 and w1") : fmt::format("a1 … a{0} and w1 … w{0}", n);
  std::map<std::string, double*> reference_fields;
  for (int i = 0; i < n; ++i) {
    reference_fields[fmt::format("a{}", i + 1)] = &s.reference.a[i];
    reference_fields[fmt::format("w{}", i + 1)] = &s.reference.w[i];
  }
  const bool reference_given = j.contains("reference");
  if (reference_given) {
    if (!j["reference"].is_object()) r.Fail("reference", fmt::format("must be an object, got {}", j["reference"].dump()));
    // A joint the arm does not have: say why it is unknown (other unknown keys are named by the section).
    for (auto it = j["reference"].begin(); it != j["reference"].end(); ++it) {
      const std::string& key = it.key();
      if (reference_fields.count(key) == 0 && key.size() >= 2 && (key[0] == 'a' || key[0] == 'w') &&
          key.find_first_not_of("0123456789", 1) == std::string::npos) {
        r.Fail("reference." + key,
               fmt::format("the scenario has {} joints ({}), so the reference's fields are {}", n, joints_from,
                           reference_names));
      }
    }
  }
  std::set<std::string> reference_keys;
  for (const auto& [key, unused] : reference_fields) reference_keys.insert(key);
  if (reference_given) r.CheckKeys(j["reference"], "reference", reference_keys);
  // The defaults are the paper's two joints': another arm gives its own, every one of them.
  if (n != 2) {
    for (int i = 1; i <= n; ++i) {
      for (const char* letter : {"a", "w"}) {
        const std::string key = fmt::format("{}{}", letter, i);
        if (!reference_given || !j["reference"].contains(key)) {
          r.Fail("reference." + key,
                 fmt::format("missing: an arm of {} joint{} ({}) gives every a_i and w_i, {} (the defaults are the "
                             "paper's two joints')",
                             n, n == 1 ? "" : "s", joints_from, reference_names));
        }
      }
    }
  }
  section("reference", reference_keys, [&](const json& v, const std::string& path) {
    *reference_fields.at(field(path)) = r.Number(v, path);
  });
  section("constraints", {"alpha", "alpha1", "alpha2", "beta1", "beta2", "tau_max"},
          [&](const json& v, const std::string& path) {
            const std::map<std::string, double*> fields{{"alpha", &s.design.alpha},   {"alpha1", &s.design.alpha1},
                                                        {"alpha2", &s.design.alpha2}, {"beta1", &s.design.beta1},
                                                        {"beta2", &s.design.beta2},   {"tau_max", &s.design.tau_max}};
            *fields.at(field(path)) = r.Number(v, path);
          });
  section("blf", {"K1", "Gamma", "Gamma_d", "Gamma_2", "sigma"}, [&](const json& v, const std::string& path) {
    const std::string f = field(path);
    if (f == "sigma") s.blf_sigma = r.Number(v, path);
    if (f == "K1") s.blf_K1 = r.Matrix(v, path, n, per_joint);
    if (f == "Gamma") s.blf_Gamma = r.Matrix(v, path, m, per_parameter);
    if (f == "Gamma_d") s.blf_Gamma_d = r.Matrix(v, path, n, per_joint);
    if (f == "Gamma_2") s.blf_Gamma_2 = r.Matrix(v, path, n, per_joint);
  });
  section("classical", {"K1", "Gamma", "sigma"}, [&](const json& v, const std::string& path) {
    if (field(path) == "sigma") s.classical_sigma = r.Number(v, path);
    if (field(path) == "K1") s.classical_K1 = r.Matrix(v, path, n, per_joint);
    if (field(path) == "Gamma") s.classical_Gamma = r.Matrix(v, path, m, per_parameter);
  });
  section("initial", {"q", "qdot", "theta_hat"}, [&](const json& v, const std::string& path) {
    const std::string f = field(path);
    if (f == "q") s.q0 = r.Vector(v, path, n);
    if (f == "qdot") s.qdot0 = r.Vector(v, path, n, per_joint);
    if (f == "theta_hat") s.theta_hat0 = r.Vector(v, path, m, per_parameter);
  });
  section("plant",
          {"model", "known_model", "urdf", "gravity", "friction_velocity", "friction_law", "stop_stiffness",
           "stop_dissipation"},
          [&](const json& v, const std::string& path) {
    const std::map<std::string, double*> numbers{{"friction_velocity", &s.friction_velocity},
                                                 {"stop_stiffness", &s.stop_stiffness},
                                                 {"stop_dissipation", &s.stop_dissipation}};
    if (const auto number = numbers.find(field(path)); number != numbers.end()) {
      *number->second = r.Number(v, path);
      return;
    }
    if (field(path) == "urdf") {
      s.urdf = r.String(v, path);
      return;
    }
    if (field(path) == "gravity") {
      s.gravity = r.Vector(v, path, 3);
      return;
    }
    // A name, parsed by `parse` into *target; its error named with the field's path.
    const auto named = [&](auto parse, auto* target) {
      const std::string name = r.String(v, path);
      try {
        *target = parse(name);
      } catch (const std::invalid_argument& e) {
        r.Fail(path, e.what());
      }
    };
    if (field(path) == "friction_law") {
      named(ParseFrictionLaw, &s.friction_law);
    } else if (field(path) == "known_model") {
      named(ParseKnownModel, &s.known_model);
    } else {
      named(ParsePlantKind, &s.plant);
    }
  });
  section("simulation", {"t_final", "integrator", "dt", "rtol", "atol", "max_step", "log_period", "witness_localization"},
          [&](const json& v, const std::string& path) {
            const std::string f = field(path);
            if (f == "integrator") {
              s.integrator = r.String(v, path);
              return;
            }
            if (f == "witness_localization") {
              s.witness_localization = r.Bool(v, path);
              return;
            }
            const std::map<std::string, double*> fields{{"t_final", &s.t_final}, {"dt", &s.dt},
                                                        {"rtol", &s.rtol},       {"atol", &s.atol},
                                                        {"max_step", &s.max_step}, {"log_period", &s.log_period}};
            *fields.at(f) = r.Number(v, path);
          });
  section("sensors", {"q_noise", "qdot_noise", "noise_period", "noise_seed"}, [&](const json& v, const std::string& path) {
    const std::string f = field(path);
    if (f == "noise_seed") {
      s.noise_seed = r.Unsigned(v, path);
      return;
    }
    const std::map<std::string, double*> fields{
        {"q_noise", &s.q_noise}, {"qdot_noise", &s.qdot_noise}, {"noise_period", &s.noise_period}};
    *fields.at(f) = r.Number(v, path);
  });
  section("actuator", {"time_constant", "effort_limits"}, [&](const json& v, const std::string& path) {
    if (field(path) == "effort_limits") {
      s.actuator_effort_limits = r.Bool(v, path);
      return;
    }
    s.actuator_time_constant = r.Number(v, path);
  });
  if (!validate) return s;
  try {
    s.Validate();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("scenario '{}': {}", source, e.what()));
  }
  return s;
}

Scenario ReadScenarioFile(const std::string& path, bool validate) {
  // A directory opens as a stream that reads nothing, which was reported as malformed JSON.
  std::error_code dir_ec;
  if (std::filesystem::is_directory(path, dir_ec)) {
    throw std::invalid_argument(fmt::format("scenario file '{}' is a directory", path));
  }
  std::ifstream in(path);
  if (!in) throw std::invalid_argument(fmt::format("scenario file '{}' cannot be read", path));
  std::stringstream text;
  text << in.rdbuf();
  Scenario s = ReadScenarioJson(text.str(), path, validate);
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path folder = fs::absolute(fs::path(path), ec).parent_path();
  const fs::path next_to_file = folder / s.urdf;
  if (fs::path(s.urdf).is_relative() && fs::is_regular_file(next_to_file, ec)) {
    // JSON holds UTF-8 only: under a folder whose name is not (Latin-1 "café"), the absolute path could not
    // be printed and read back. The path stays as written, looked for next to the file.
    const std::string absolute = next_to_file.lexically_normal().string();
    if (utf8::is_valid(absolute.begin(), absolute.end())) {
      s.urdf = absolute;
    } else {
      s.urdf_base_dir = folder.lexically_normal().string();
    }
  }
  return s;
}

}  // namespace kappa::diagrams
