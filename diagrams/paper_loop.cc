#include "kappa/diagrams/paper_loop.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <stdexcept>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "kappa/framework/atomic_file.h"
#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/linearization.h"
#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/classical_adaptive_controller.h"
#include "kappa/systems/linear_system.h"
#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/random_source.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/simbody_plant.h"
#include "kappa/systems/sources.h"

namespace kappa::diagrams {

std::string ToString(ControllerKind kind) { return kind == ControllerKind::kBlf ? "blf" : "classical"; }

namespace {

// name_1 … name_size, for a vector.
std::vector<std::string> Columns(const std::string& name, int size) {
  std::vector<std::string> columns;
  for (int i = 1; i <= size; ++i) columns.push_back(fmt::format("{}_{}", name, i));
  return columns;
}

// name_ij for row i, column j of an n×n matrix stored column-major: name_11, name_21, …, name_nn.
std::vector<std::string> MatrixColumns(const std::string& name, int n) {
  std::vector<std::string> columns;
  for (int j = 1; j <= n; ++j)
    for (int i = 1; i <= n; ++i) columns.push_back(fmt::format("{}_{}{}", name, i, j));
  return columns;
}

// The scenario's URDF loaded by `load`: a gravity the scenario set is named with what the loader could not
// compute with it, and a joint count other than the scenario's is refused naming both.
template <class Load>
auto LoadScenarioUrdf(const Scenario& s, const Load& load) {
  decltype(load()) loaded;
  try {
    loaded = load();
  } catch (const std::invalid_argument& e) {
    // The loader names the URDF; a gravity the scenario set may be what it could not compute with.
    if (s.gravity == Scenario{}.gravity) throw;
    throw std::invalid_argument(fmt::format("{} (with 'plant.gravity' = [{}])", e.what(),
                                            fmt::join(s.gravity.data(), s.gravity.data() + 3, ", ")));
  }
  if (loaded->num_dofs() != s.num_joints()) {
    throw std::invalid_argument(fmt::format(
        "plant URDF '{}' has {} movable joints, but the scenario has {} (the size of initial.q; without it, the "
        "paper's 2): give initial.q {} entries, one per joint (the other joint-sized fields follow its size; in C++, "
        "Scenario::SetNumJoints)",
        s.ResolvedUrdf(), loaded->num_dofs(), s.num_joints(), loaded->num_dofs()));
  }
  return loaded;
}

// The scenario's URDF with its friction velocity, for the plant and the controllers' model alike (an F / v_s
// that overflows is named as the scenario's field).
models::UrdfModel LoadUrdf(const Scenario& s) {
  const models::UrdfModel urdf = models::UrdfModel::FromFile(s.ResolvedUrdf(), s.gravity);
  try {
    return urdf.WithFrictionVelocity(s.friction_velocity);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(fmt::format("{} (the scenario's 'plant.friction_velocity')", e.what()));
  }
}

std::unique_ptr<System> MakePlant(const Scenario& s) {
  if (s.plant == PlantKind::kAnalytic) {
    return std::make_unique<systems::ManipulatorPlant>(std::make_shared<const models::TwoLinkArm>());
  }
  return LoadScenarioUrdf(s, [&] {
    return std::make_unique<systems::SimbodyPlant>(
        LoadUrdf(s).WithJointStops(s.stop_stiffness, s.stop_dissipation).WithFrictionLaw(s.friction_law));
  });
}

// A fixed step must follow the plant's fastest rates, which the Simbody plant's joint forces set (an explicit
// method near its stability bound chatters, and beyond it blows up):
//  - the slope D + F / v_s of damping and regularized friction at q̇ = 0, a real rate
//    (SimbodyDynamics::CalcFrictionRate), against the method's real bound (2.785 for RK4, 2 for Euler);
//  - a joint stop's contact, an oscillation at up to CalcStopFrequency, against the imaginary bound (2√2
//    for RK4; Euler, which follows no oscillation, is refused with stops by Scenario::Validate).
// These are the rates SimbodyPlant declares, which the simulator checks a fixed step against for any
// diagram (LeafSystem::DeclareFastestRate), at the same configurations (SimbodyPlant::RateConfigurations)
// and margin (90% of the bound, which leaves the fast mode damped; at the bound itself nothing decays). Here
// the check runs before the diagram is built, on a plant made from the scenario, naming the scenario's
// fields (a plant of the caller's own gets the simulator's check instead, naming the block) and the values
// that pass as printed: v_s, k, and a step dt / N, N whole, so that
// every period that is a multiple of dt stays one. A necessary condition only: a configuration between the
// samples may be worse, a stop's damping k d x / M grows with a penetration x no check before the run knows
// (a large d chatters under rk4), a damped mode's complex rate is bounded on each axis apart, and the closed
// loop has rates of its own.
void CheckFixedStep(const Scenario& s, const systems::SimbodyPlant& plant) {
  if (s.error_controlled()) return;
  const models::UrdfModel& urdf = plant.model();
  models::SimbodyDynamics dynamics(urdf);
  const int n = urdf.num_dofs();
  const std::vector<Eigen::VectorXd> configurations = systems::SimbodyPlant::RateConfigurations(urdf, s.q0);
  const auto integrator = MakeIntegrator(s.integrator, s.integrator_config());
  // The largest of `rate(q)` over the configurations, and where.
  const auto worst = [&](const auto& rate, Eigen::VectorXd* at) {
    double largest = 0;
    for (const Eigen::VectorXd& q : configurations) {
      const double value = rate(q);
      if (!(value <= largest)) {  // NaN too
        largest = value;
        if (at != nullptr) *at = q;
      }
    }
    return largest;
  };
  const auto where = [&](const Eigen::VectorXd& q) { return fmt::format("{:.4g}", fmt::join(q.data(), q.data() + n, ", ")); };
  const auto smaller_step = [&](double largest, const std::string& what) {
    const long long N = static_cast<long long>(std::ceil(s.dt / largest * (1 + 1e-12)));
    return fmt::format("take a dt of {} s (dt / {}, which keeps the periods that are multiples of dt so){}", s.dt / N, N,
                       what);
  };

  // Damping and friction.
  const double real_bound = integrator->real_stability_bound();
  const double real_allowed = 0.9 * real_bound / s.dt;  // 1/s
  const double v_s = urdf.friction_velocity();
  double largest_friction = 0;
  for (const auto& joint : urdf.joints()) largest_friction = std::max(largest_friction, joint.friction);
  Eigen::VectorXd worst_q = configurations.front();
  const double rate = worst([&](const Eigen::VectorXd& q) { return dynamics.CalcFrictionRate(q, v_s); }, &worst_q);
  if (!(rate <= real_allowed)) {
    // Without friction (F / v_s → 0) the damping's rate alone.
    const double damping_alone =
        worst([&](const Eigen::VectorXd& q) { return dynamics.CalcFrictionRate(q, std::numeric_limits<double>::max()); },
              nullptr);
    if (largest_friction == 0 || damping_alone > real_allowed) {
      throw std::invalid_argument(fmt::format(
          "scenario: the URDF '{}' damps its joints (<dynamics damping>) so strongly that the plant's rate reaches "
          "{:.4g} 1/s at q = [{}], and '{}' at 'simulation.dt' = {} s follows at most {:.4g} 1/s (90% of its "
          "stability bound {:.4g} / dt); {}, or take an error-controlled integrator (dopri5)",
          urdf.source(), damping_alone, where(worst_q), s.integrator, s.dt, real_allowed, real_bound,
          smaller_step(0.9 * real_bound / damping_alone, "")));
    }
    // The rate falls as v_s grows: bisect (in log v) for the smallest v_s that passes, then round it up.
    const auto rate_at = [&](double v) {
      return worst([&](const Eigen::VectorXd& q) { return dynamics.CalcFrictionRate(q, v); }, nullptr);
    };
    double low = v_s, high = v_s;
    while (rate_at(high) > real_allowed) high *= 2;
    for (int turn = 0; turn < 60 && high > low * (1 + 1e-6); ++turn) {
      const double middle = std::sqrt(low * high);
      (rate_at(middle) > real_allowed ? low : high) = middle;
    }
    const std::string suggestion = ThreeDigitsPassing(high, true, [&](double v) { return rate_at(v) <= real_allowed; });
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.friction_velocity' = {} (rad/s; m/s for a prismatic joint) is too small for '{}' at "
        "'simulation.dt' = {} s: the URDF '{}' gives <dynamics friction> up to {} (N·m, or N), whose slope F / v_s at "
        "qdot = 0 (with the damping) makes the plant stiff, with a rate of {:.4g} 1/s at q = [{}], and {} needs "
        "at most {:.4g} 1/s there (90% of its stability bound {:.4g} / dt); raise 'plant.friction_velocity' to at least "
        "{}, {}",
        v_s, s.integrator, s.dt, urdf.source(), largest_friction, rate, where(worst_q), s.integrator, real_allowed,
        real_bound, suggestion,
        smaller_step(0.9 * real_bound / rate, ", or take an error-controlled integrator (dopri5, whose steps the "
                                              "same stiffness keeps small)")));
  }

  // Joint stops.
  if (!dynamics.has_joint_stops()) return;
  const double imaginary_bound = integrator->imaginary_stability_bound(), allowed = 0.9 * imaginary_bound / s.dt;  // rad/s
  const double omega = worst([&](const Eigen::VectorXd& q) { return dynamics.CalcStopFrequency(q); }, &worst_q);
  if (omega <= allowed) return;
  if (!std::isfinite(omega)) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.stop_stiffness' = {} (N·m/rad, or N/m) is too large to compute with: a joint in contact "
        "with its stop would oscillate at a frequency beyond the double range",
        urdf.stop_stiffness()));
  }
  // ω grows as √k: the stiffness that passes is k (allowed / ω)², rounded down to one that does.
  const std::string stiffness = ThreeDigitsPassing(
      urdf.stop_stiffness() * (allowed / omega) * (allowed / omega), false, [&](double k) {
        models::SimbodyDynamics trial(urdf.WithJointStops(k, urdf.stop_dissipation()));
        return worst([&](const Eigen::VectorXd& q) { return trial.CalcStopFrequency(q); }, nullptr) <= allowed;
      });
  throw std::invalid_argument(fmt::format(
      "scenario: 'plant.stop_stiffness' = {} (N·m/rad, or N/m) is too stiff for '{}' at 'simulation.dt' = {} s: a "
      "joint in contact with its stop oscillates at up to {:.4g} rad/s (at q = [{}]), and {} follows at most "
      "{:.4g} rad/s (90% of its bound {:.3g} / dt); lower 'plant.stop_stiffness' to at most {}, {}",
      urdf.stop_stiffness(), s.integrator, s.dt, omega, where(worst_q), s.integrator, allowed, imaginary_bound,
      stiffness,
      smaller_step(0.9 * imaginary_bound / omega, ", or take an error-controlled integrator (dopri5)")));
}

}  // namespace

std::shared_ptr<const models::ManipulatorModel> MakeControllerModel(const Scenario& s) {
  if (s.known_model == KnownModel::kAnalytic) {
    if (s.num_joints() != 2) {
      throw std::invalid_argument(fmt::format(
          "the controllers' model 'analytic' is the paper's two-joint arm; the scenario has {} joints: set "
          "'plant.known_model' to 'urdf', the model of '{}'",
          s.num_joints(), s.urdf));
    }
    return std::make_shared<const models::TwoLinkArm>();
  }
  return LoadScenarioUrdf(s, [&] { return std::make_shared<const models::SimbodyManipulator>(LoadUrdf(s)); });
}

PaperLoop BuildPaperLoop(const Scenario& s, ControllerKind kind, std::unique_ptr<System> plant) {
  s.Validate();
  const int n = s.num_joints(), m = s.num_parameters();
  const auto model = MakeControllerModel(s);
  PaperLoop loop;
  loop.controller_kind = kind;
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem(
      "reference", std::make_unique<systems::TrajectorySource>(n, s.reference.AsFunction()));
  // A plant made here is checked naming the scenario's fields; a plant of the caller's own, naming the block.
  const bool plant_from_scenario = !plant;
  if (!plant) plant = MakePlant(s);
  plant->set_name("plant");
  const System* p = builder.AddSystem(std::move(plant));
  loop.plant = p;
  const auto* simbody = dynamic_cast<const systems::SimbodyPlant*>(p);  // null for another plant block
  if (simbody != nullptr) {
    if (plant_from_scenario) {
      CheckFixedStep(s, *simbody);
    } else {
      // A plant of the caller's own: the simulator's check of the rates it declares, here at q(0), so that a
      // configuration it refuses is refused before anything runs, naming the block.
      auto context = simbody->CreateDefaultContext();
      if (s.q0.size() == simbody->num_dofs()) context->get_mutable_continuous_state().head(s.q0.size()) = s.q0;
      Simulator::CheckFixedStep(*simbody, *context, *MakeIntegrator(s.integrator, s.integrator_config()));
    }
  } else if (s.stop_stiffness > 0) {
    throw std::invalid_argument(fmt::format(
        "scenario: 'plant.stop_stiffness' gives the plant joint stops at its URDF's <limit>s, and the plant block "
        "'{}' is not a SimbodyPlant",
        p->GetDescription()));
  }
  const OutputPortBase& q = p->GetOutputPort("q");
  const OutputPortBase& qdot = p->GetOutputPort("qdot");
  // What the controllers measure: the plant's q and q̇, plus the scenario's sensor noise if it has any (one
  // source of 2n entries, q's then q̇'s; without noise no block at all, the paper's loop exactly).
  const OutputPortBase* q_measured = &q;
  const OutputPortBase* qdot_measured = &qdot;
  if (s.q_noise > 0 || s.qdot_noise > 0) {
    Eigen::VectorXd stddev(2 * n);
    stddev << Eigen::VectorXd::Constant(n, s.q_noise), Eigen::VectorXd::Constant(n, s.qdot_noise);
    auto* noise = builder.AddNamedSystem(
        "sensor_noise", systems::RandomSource::Gaussian(Eigen::VectorXd::Zero(2 * n), stddev, s.noise_period, s.noise_seed));
    auto* split = builder.AddNamedSystem("sensor_noise_split", std::make_unique<systems::Demultiplexer>(std::vector<int>{n, n}));
    auto* q_sensor = builder.AddNamedSystem("q_sensor", std::make_unique<systems::Adder>(n, 2));
    auto* qdot_sensor = builder.AddNamedSystem("qdot_sensor", std::make_unique<systems::Adder>(n, 2));
    builder.Connect(noise->get_output_port(), split->get_input_port());
    builder.Connect(q, q_sensor->get_input_port(0));
    builder.Connect(split->get_output_port(0), q_sensor->get_input_port(1));
    builder.Connect(qdot, qdot_sensor->get_input_port(0));
    builder.Connect(split->get_output_port(1), qdot_sensor->get_input_port(1));
    q_measured = &q_sensor->get_output_port();
    qdot_measured = &qdot_sensor->get_output_port();
  }
  // Where the controllers' torque goes: the plant's tau, or the actuators before it (a lag, then the motors'
  // effort limits), whose output is then the torque logged and monitored.
  const InputPortBase* torque_in = &p->GetInputPort("tau");
  const OutputPortBase* applied = nullptr;
  if (s.actuator_effort_limits) {
    if (simbody == nullptr) {
      throw std::invalid_argument(fmt::format(
          "scenario: 'actuator.effort_limits' clamps the plant's torque to its URDF's <limit effort>, and the plant "
          "block '{}' is not a SimbodyPlant", p->GetDescription()));
    }
    const Eigen::VectorXd effort = simbody->model().joint_limits().effort;
    auto* clamp = builder.AddNamedSystem("effort_limits", systems::Saturation::Box(-effort, effort));
    builder.Connect(clamp->get_output_port(), *torque_in);
    torque_in = &clamp->get_input_port();
    applied = &clamp->get_output_port();
  }
  if (s.actuator_time_constant > 0) {
    auto* lag = builder.AddNamedSystem("actuator", systems::LinearSystem::FirstOrderLag(n, s.actuator_time_constant));
    builder.Connect(lag->get_output_port(), *torque_in);
    torque_in = &lag->get_input_port();
    if (applied == nullptr) applied = &lag->get_output_port();
  }

  const OutputPortBase* tau = nullptr;
  const OutputPortBase* commanded = nullptr;  // the controller's torque, when actuators stand between it and tau
  const OutputPortBase* e = nullptr;
  const OutputPortBase* r = nullptr;
  const OutputPortBase* theta_hat = nullptr;
  struct Logged {
    std::string name;
    const OutputPortBase* port;
    std::vector<std::string> columns;
  };
  // The BLF controller's filter and gain states, logged after θ̂ (docs/paper.md: keep K_d and log it).
  std::vector<Logged> blf_states;
  if (kind == ControllerKind::kBlf) {
    auto* controller = builder.AddNamedSystem(
        "controller", std::make_unique<systems::BlfAdaptiveController>(model, s.blf_gains()));
    auto* saturation = builder.AddNamedSystem("saturation", systems::Saturation::PaperInput(n, s.design.tau_max));
    builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
    builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
    builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
    builder.Connect(*q_measured, controller->get_q_input());
    builder.Connect(*qdot_measured, controller->get_qdot_input());
    builder.Connect(controller->get_v_output(), saturation->get_input_port());
    builder.Connect(saturation->get_output_port(), *torque_in);
    builder.Connect(saturation->get_output_port(), controller->get_tau_input());
    loop.controller = controller;
    tau = &saturation->get_output_port();
    e = &controller->get_e_output();
    r = &controller->get_r_output();
    theta_hat = &controller->get_theta_hat_output();
    blf_states = {{"r1", &controller->get_r1_output(), Columns("r1", n)},
                  {"K_d", &controller->get_K_d_output(), MatrixColumns("K_d", n)},
                  {"K_2", &controller->get_K_2_output(), MatrixColumns("K_2", n)}};
  } else {
    auto* controller = builder.AddNamedSystem(
        "controller", std::make_unique<systems::ClassicalAdaptiveController>(model, s.classical_gains()));
    builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
    builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
    builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
    builder.Connect(*q_measured, controller->get_q_input());
    builder.Connect(*qdot_measured, controller->get_qdot_input());
    builder.Connect(controller->get_tau_output(), *torque_in);
    loop.controller = controller;
    tau = &controller->get_tau_output();
    e = &controller->get_e_output();
    r = &controller->get_r_output();
    theta_hat = &controller->get_theta_hat_output();
  }

  // With actuators the controller's torque is the commanded one, and the plant's (logged and monitored as tau)
  // theirs.
  if (applied != nullptr) {
    commanded = tau;
    tau = applied;
  }
  const double expected_step = s.log_period > 0 ? s.log_period : s.dt;
  std::vector<Logged> logged{{"q", &q, Columns("q", n)},
                             {"qdot", &qdot, Columns("qdot", n)},
                             {"q_d", &reference->get_q_d_output(), Columns("q_d", n)},
                             {"qdot_d", &reference->get_qdot_d_output(), Columns("qdot_d", n)},
                             {"e", e, Columns("e", n)},
                             {"r", r, Columns("r", n)},
                             {"tau", tau, Columns("tau", n)},
                             {"theta_hat", theta_hat, Columns("theta_hat", m)}};
  logged.insert(logged.end(), blf_states.begin(), blf_states.end());
  // With actuators, the torque the controller commands too (the BLF's saturation output), which a lag delays
  // and effort limits clamp: last, so that every other column keeps its place.
  if (commanded != nullptr) logged.push_back({"tau_c", commanded, Columns("tau_c", n)});
  for (const Logged& l : logged) {
    auto* logger = builder.AddNamedSystem(
        fmt::format("log_{}", l.name),
        std::make_unique<systems::VectorLogger>(l.port->size(), s.log_period, l.columns, s.t_final, expected_step));
    builder.Connect(*l.port, logger->get_input_port());
    loop.loggers.push_back(logger);
  }
  auto monitor = [&](const char* name, const OutputPortBase& port, double bound, bool strict) {
    auto* m = builder.AddNamedSystem(fmt::format("monitor_{}", name),
                                     std::make_unique<systems::NormMonitor>(n, bound, strict, false, name));
    builder.Connect(port, m->get_input_port());
    return m;
  };
  loop.monitor_r = monitor("r", *r, s.design.kappa(), true);
  loop.monitor_q = monitor("q", q, s.design.beta1, true);
  loop.monitor_qdot = monitor("qdot", qdot, s.design.beta2, true);
  loop.monitor_tau = monitor("tau", *tau, s.design.tau_max, false);
  // No bound on e: it records ‖e‖'s RMS at every step (the logs' samples made it depend on --log-period).
  loop.monitor_e = monitor("e", *e, std::numeric_limits<double>::infinity(), false);
  if (simbody != nullptr) {
    const models::JointLimits limits = simbody->model().joint_limits();
    auto range = [&](const char* name, const OutputPortBase& port, const Eigen::VectorXd& lower,
                     const Eigen::VectorXd& upper) {
      auto* m = builder.AddNamedSystem(fmt::format("limits_{}", name),
                                       std::make_unique<systems::RangeMonitor>(lower, upper, false, name,
                                                                               simbody->joint_names()));
      builder.Connect(port, m->get_input_port());
      return m;
    };
    loop.limits_q = range("q", q, limits.lower, limits.upper);
    loop.limits_qdot = range("qdot", qdot, -limits.velocity, limits.velocity);
    loop.limits_tau = range("tau", *tau, -limits.effort, limits.effort);
  }
  loop.diagram = builder.Build(fmt::format("paper_loop_{}", ToString(kind)));
  return loop;
}

// A run that failed breached the barrier or could not go on: ‖r‖ < κ is not shown. The other bounds are
// judged on the interval simulated; a bound never checked (a run refused at its start) is not shown to hold.
bool RunResult::satisfied_r() const { return r.samples > 0 && !r.violated() && (completed || interrupted); }
bool RunResult::satisfied_q() const { return q.samples > 0 && !q.violated(); }
bool RunResult::satisfied_qdot() const { return qdot.samples > 0 && !qdot.violated(); }
bool RunResult::satisfied_tau() const { return tau.samples > 0 && !tau.violated(); }

std::unique_ptr<Simulator> MakePaperLoopSimulator(const Scenario& s, const PaperLoop& loop) {
  const Diagram& diagram = *loop.diagram;
  auto simulator = std::make_unique<Simulator>(diagram);
  simulator->set_integrator(MakeIntegrator(s.integrator, s.integrator_config()));
  simulator->set_witness_localization(s.witness_localization);
  Context& context = simulator->get_mutable_context();
  Eigen::VectorXd x0(2 * s.num_joints());
  x0 << s.q0, s.qdot0;
  diagram.GetMutableSubsystemContext(*loop.plant, context).SetContinuousState(x0);
  Context& controller = diagram.GetMutableSubsystemContext(*loop.controller, context);
  if (loop.controller_kind == ControllerKind::kBlf) {
    static_cast<const systems::BlfAdaptiveController&>(*loop.controller).SetThetaHat(controller, s.theta_hat0);
  } else {
    static_cast<const systems::ClassicalAdaptiveController&>(*loop.controller).SetThetaHat(controller, s.theta_hat0);
  }
  return simulator;
}

namespace {
// For a BLF run that failed without a breach (error control needing a step below min_step, a non-finite
// value): ", ||r|| = … within … of kappa" when its last accepted step is that close to the barrier, where
// the term 1/(κ² − rᵀr) grows without bound and steps shrink to nothing; "" otherwise.
std::string NearTheBarrier(const PaperLoop& loop, const Context& context) {
  if (loop.controller_kind != ControllerKind::kBlf) return "";
  const auto& blf = static_cast<const systems::BlfAdaptiveController&>(*loop.controller);
  try {
    const Context& c = loop.diagram->GetSubsystemContext(blf, context);
    loop.diagram->EvalAllOutputs(context);
    const double norm_r = blf.get_r_output().Eval(c).norm();
    const double kappa = c.get_numeric_parameter(blf.GetNumericParameterIndex("kappa"))[0];
    if (!(norm_r > (1 - 1e-3) * kappa && norm_r < kappa)) return "";
    return fmt::format(
        " (at the last accepted step, t = {:.9g} s, ||r|| = {:.12g} is within {:.2g} of kappa = {:.9g}: near the "
        "barrier, whose term 1/(kappa^2 - r^T r) grows without bound)",
        context.get_time(), norm_r, kappa - norm_r, kappa);
  } catch (const std::exception&) {
    return "";  // the outputs at that step cannot be computed: the failure says why
  }
}
}  // namespace

RunResult RunPaperLoop(const Scenario& s, PaperLoop& loop, const std::function<void(double)>& progress,
                       const std::atomic<bool>* stop_requested) {
  RunResult result;
  result.controller = loop.controller_kind;
  const Diagram& diagram = *loop.diagram;
  const std::unique_ptr<Simulator> owned = MakePaperLoopSimulator(s, loop);
  Simulator& simulator = *owned;
  Context& context = simulator.get_mutable_context();

  // The clock runs from before Initialize, and is read on every way out: a failed run reported 0 s.
  const auto start = std::chrono::steady_clock::now();
  try {
    simulator.Initialize();
    // Progress and the stop request from a monitor, not by splitting the run into chunks: an AdvanceTo
    // boundary off the step grid would cut a fixed step short there and shift every later step.
    int reports = 0;  // k-th report once t >= k·5% of the horizon; the last at the end
    double last_reported = -1;
    bool stopped_on_request = false;
    if (progress || stop_requested != nullptr) {
      simulator.set_monitor([&](const Context& c) {
        const double t = c.get_time();
        if (progress && t >= (reports + 1) * 0.05 * s.t_final && t < s.t_final) {
          progress(t);
          last_reported = t;
          while (t >= (reports + 1) * 0.05 * s.t_final) ++reports;
        }
        if (stop_requested != nullptr && stop_requested->load(std::memory_order_relaxed) && t < s.t_final) {
          stopped_on_request = true;
          return EventStatus::ReachedTermination("stop requested");
        }
        return EventStatus::Succeeded();
      });
    }
    const SimulatorStatus status = simulator.AdvanceTo(s.t_final);
    if (progress && context.get_time() != last_reported) progress(context.get_time());
    // The monitor's own stop (a block's, seen at the same step, is a stop of the loop and keeps its reason).
    if (stopped_on_request && status.reached_termination() && status.system == Simulator::kMonitorName) {
      result.interrupted = true;
      result.failure = fmt::format("interrupted at t = {} s (a stop was requested; the run ended at that step)",
                                   context.get_time());
    } else if (status.reached_termination()) {
      result.failure = fmt::format("stopped by '{}' at t = {}: {}", status.system, status.time, status.message);
    }
    result.completed = result.failure.empty();
  } catch (const systems::BarrierBreach& e) {
    result.failure = e.what();
    result.barrier_breach = RunResult::Breach{e.time(), e.norm_r()};
  } catch (const std::exception& e) {
    result.failure = e.what() + NearTheBarrier(loop, context);
  }
  result.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.end_time = context.get_time();
  result.stats = simulator.get_statistics();
  result.r = loop.monitor_r->GetRecord(diagram.GetSubsystemContext(*loop.monitor_r, context));
  result.q = loop.monitor_q->GetRecord(diagram.GetSubsystemContext(*loop.monitor_q, context));
  result.qdot = loop.monitor_qdot->GetRecord(diagram.GetSubsystemContext(*loop.monitor_qdot, context));
  result.tau = loop.monitor_tau->GetRecord(diagram.GetSubsystemContext(*loop.monitor_tau, context));
  if (loop.limits_q != nullptr) {
    const auto& simbody = static_cast<const systems::SimbodyPlant&>(*loop.plant);
    const auto record = [&](const systems::RangeMonitor* m) { return m->GetRecord(diagram.GetSubsystemContext(*m, context)); };
    result.urdf_limits = UrdfLimitsResult{simbody.joint_names(), simbody.model().joint_limits(), record(loop.limits_q),
                                          record(loop.limits_qdot), record(loop.limits_tau)};
  }
  // Both controllers keep θ̂ first in their state.
  result.final_theta_hat = diagram.GetSubsystemContext(*loop.controller, context).get_continuous_state().head(s.num_parameters());

  // Every logger samples at the same events, so their logs line up row by row.
  std::vector<const systems::VectorLog*> logs;
  result.columns = {"t"};
  int samples = -1;
  int e_column = -1;
  const systems::VectorLogger* e_logger = nullptr;
  for (const systems::VectorLogger* logger : loop.loggers) {
    const systems::VectorLog& log = logger->GetLog(diagram.GetSubsystemContext(*logger, context));
    logs.push_back(&log);
    if (logger->get_name() == "log_e") {
      e_column = static_cast<int>(result.columns.size());
      e_logger = logger;
    }
    for (const auto& name : logger->column_names()) result.columns.push_back(name);
    samples = samples < 0 ? log.num_samples() : std::min(samples, log.num_samples());
  }
  // ‖e‖² at the last logged sample, then at the end of a completed run if no sample fell there.
  std::optional<std::pair<double, double>> final_e2;
  for (int k = 0; k < samples; ++k) {
    std::vector<double> row{logs[0]->times[k]};
    for (const systems::VectorLog* log : logs) {
      for (int i = 0; i < log->size; ++i) row.push_back(log->values[static_cast<size_t>(k) * log->size + i]);
    }
    double e2 = 0;
    for (int i = 0; i < s.num_joints(); ++i) e2 += row[e_column + i] * row[e_column + i];
    final_e2.emplace(row[0], e2);
    result.rows.push_back(std::move(row));
  }
  // The final ‖e‖ is at end_time, as θ̂ is, also when the loggers' last sample is earlier (a horizon or a
  // failure off the logging grid): a failed run's context is at its last accepted step, whose outputs can
  // be computed; where they cannot, the last sample's stands. A run refused at its start logged nothing and
  // has no tracking to report.
  const bool logged = final_e2.has_value();
  if ((result.completed || logged) && (!logged || final_e2->first < result.end_time)) {
    try {
      diagram.EvalAllOutputs(context);
      const Eigen::VectorXd& e = e_logger->get_input_port().Eval(diagram.GetSubsystemContext(*e_logger, context));
      final_e2.emplace(result.end_time, e.squaredNorm());
    } catch (const std::exception&) {
      if (result.completed) throw;
    }
  }
  // The RMS is the monitor's, over every accepted step (trapezoids), not over the logged samples.
  const systems::NormRecord& e_record = loop.monitor_e->GetRecord(diagram.GetSubsystemContext(*loop.monitor_e, context));
  if (final_e2 && e_record.samples > 0) {
    result.final_norm_e = std::sqrt(final_e2->second);
    result.final_e_time = final_e2->first;
    result.rms_norm_e = e_record.rms_norm();
    result.has_tracking = true;
  }
  return result;
}

void WriteRunCsv(const RunResult& result, const std::string& path) {
  WriteFileAtomically(path, [&](std::ostream& out) {
    for (size_t i = 0; i < result.columns.size(); ++i) out << (i ? "," : "") << systems::CsvField(result.columns[i]);
    out << '\n';
    for (const auto& row : result.rows) {
      for (size_t i = 0; i < row.size(); ++i) out << (i ? "," : "") << fmt::format("{:.17g}", row[i]);
      out << '\n';
    }
  });
}

bool PlantModelCheck::dynamics_match() const { return max_difference <= 1e-9 * std::max(1.0, max_model_qddot); }

LoopModes LinearizePaperLoop(const Scenario& s, const PaperLoop& loop) {
  LoopModes result;
  const auto* simbody = dynamic_cast<const systems::SimbodyPlant*>(loop.plant);
  if (simbody != nullptr && simbody->model().friction_law() == models::UrdfModel::FrictionLaw::kStickSlip) {
    const auto& joints = simbody->model().joints();
    for (int i = 0; i < simbody->num_dofs(); ++i) {
      if (joints[static_cast<size_t>(i)].friction > 0 && s.qdot0[i] == 0) {
        result.why_not = fmt::format(
            "joint '{}' starts at rest under stick-slip friction, which has no derivative there",
            joints[static_cast<size_t>(i)].name);
        return result;
      }
    }
  }
  const auto simulator = MakePaperLoopSimulator(s, loop);
  const RungeKuttaIntegrator& integrator = simulator->get_integrator();
  std::vector<LinearizedMode> modes;
  try {
    modes = CalcLinearizedModes(*loop.diagram, simulator->get_mutable_context(), integrator);
  } catch (const std::exception& e) {
    result.why_not = fmt::format("the loop's dynamics could not be evaluated there: {}", e.what());
    return result;
  }
  result.computed = true;
  result.size = static_cast<int>(modes.size());
  result.error_controlled = integrator.is_error_controlled();
  if (modes.empty()) return result;
  result.fastest = modes.front().eigenvalue;
  if (result.error_controlled) return result;
  // How much more a step of h multiplies a mode by than the loop's own flow over h, e^(h λ), does, where
  // that grows it: |R(h λ)| / max(1, |e^(h λ)|). Above 1 the step grows the mode where the loop would not (or
  // faster than it would).
  const auto excess = [&](const LinearizedMode& mode, double h) {
    const std::complex<double> z = h * mode.eigenvalue;
    return std::abs(integrator.StabilityFunction(z)) / std::max(1.0, std::exp(z.real()));
  };
  result.worst_excess = 0;
  for (const LinearizedMode& mode : modes) {
    const double e = excess(mode, s.dt);
    if (e > result.worst_excess) {
      result.worst_excess = e;
      result.worst = mode.eigenvalue;
      result.worst_amplification = mode.amplification;
    }
  }
  if (result.amplified()) {
    const auto amplifies = [&](double h) {
      return std::any_of(modes.begin(), modes.end(), [&](const LinearizedMode& mode) { return excess(mode, h) > 1 + 1e-6; });
    };
    // The longest step that amplifies none, by bisection from dt down (a small h λ is inside every explicit
    // method's region), then the whole fraction dt / N at or below it, so that every period that is a
    // multiple of dt stays one (the scenario refuses a log_period or noise_period that dt does not divide).
    double lo = 0, hi = s.dt;
    for (int turn = 0; turn < 200 && hi - lo > 1e-12 * hi; ++turn) (amplifies((lo + hi) / 2) ? hi : lo) = (lo + hi) / 2;
    if (lo > 0) {
      long long N = static_cast<long long>(std::ceil(s.dt / lo));
      while (amplifies(s.dt / static_cast<double>(N)) && N < (1LL << 40)) ++N;
      result.stable_step = s.dt / static_cast<double>(N);
      result.stable_step_fraction = N;
    }
  }
  return result;
}

PlantModelCheck CheckPlantModel(const Scenario& s) {
  s.Validate();
  const int n = s.num_joints();
  const auto model = MakeControllerModel(s);
  const std::unique_ptr<System> plant = MakePlant(s);
  PlantModelCheck check;
  check.model = s.known_model;
  check.same_model = s.known_model == KnownModel::kUrdf && s.plant == PlantKind::kSimbody;
  check.friction_velocity = s.friction_velocity;
  check.friction_law = s.friction_law;
  if (const auto* simbody = dynamic_cast<const systems::SimbodyPlant*>(plant.get())) {
    const auto& joints = simbody->model().joints();
    for (size_t i = 0; i < joints.size(); ++i) {
      const models::UrdfJoint& joint = joints[i];
      if (joint.type == "prismatic") check.prismatic_coordinates.push_back(static_cast<int>(i));
      if (joint.type != "revolute" && joint.type != "continuous") {
        check.non_revolute_joints.push_back(fmt::format("{} ({})", joint.name, joint.type));
      }
      if (joint.friction > 0) check.friction_joints.push_back(fmt::format("{} (friction {:g})", joint.name, joint.friction));
    }
  }
  // The plant block's own derivative, [q̇; q̈] from its state [q; q̇] and input tau, as a diagram sees it.
  auto context = plant->CreateDefaultContext();
  const InputPortBase& tau_port = plant->GetInputPort("tau");
  Eigen::VectorXd x(2 * n), xdot(2 * n), model_qddot(n);
  const auto evaluate = [&](const Eigen::VectorXd& q, const Eigen::VectorXd& qdot, const Eigen::VectorXd& tau) {
    x << q, qdot;
    context->SetContinuousState(x);
    context->FixInputPortValue(tau_port.get_index(), tau);
    // Stick–slip friction's modes, as a simulation starting there would have them.
    if (const auto* simbody = dynamic_cast<const systems::SimbodyPlant*>(plant.get())) simbody->SettleFrictionModes(*context);
    plant->CalcTimeDerivatives(*context, xdot);
    model->CalcForwardDynamics(q, qdot, tau, model_qddot);
    const double difference = (xdot.tail(n) - model_qddot).cwiseAbs().maxCoeff();
    check.max_model_qddot = std::max(check.max_model_qddot, model_qddot.cwiseAbs().maxCoeff());
    if (check.samples == 0 || difference > check.max_difference) {
      check.max_difference = difference;
      check.q = q;
      check.qdot = qdot;
      check.tau = tau;
    }
    ++check.samples;
  };
  // Inscribed cube of the ball ‖v‖ < bound: entries within bound/√n, end points pulled in by 1e-9.
  const auto half_side = [n](double bound) { return (1 - 1e-9) * bound / std::sqrt(static_cast<double>(n)); };
  if (n <= 2) {
    // Every combination of 5 positions, 3 rates and 3 torques per joint.
    const auto grid = [&](double bound, int points) {
      const double a = half_side(bound);
      std::vector<double> values;
      for (int i = 0; i < points; ++i) values.push_back(-a + 2 * a * i / (points - 1));
      return values;
    };
    // Axes q_1 … q_n, q̇_1 … q̇_n, τ_1 … τ_n, the last varying fastest: point k's coordinates are k's digits
    // in their mixed radix.
    std::vector<std::vector<double>> axes(static_cast<size_t>(3 * n));
    for (int i = 0; i < n; ++i) {
      axes[static_cast<size_t>(i)] = grid(s.design.beta1, 5);
      axes[static_cast<size_t>(n + i)] = grid(s.design.beta2, 3);
      axes[static_cast<size_t>(2 * n + i)] = grid(s.design.tau_max, 3);
    }
    size_t points = 1;
    for (const auto& axis : axes) points *= axis.size();
    Eigen::VectorXd point(3 * n);
    for (size_t k = 0; k < points; ++k) {
      size_t rest = k;
      for (size_t d = axes.size(); d-- > 0;) {
        point[static_cast<Eigen::Index>(d)] = axes[d][rest % axes[d].size()];
        rest /= axes[d].size();
      }
      evaluate(point.head(n), point.segment(n, n), point.tail(n));
    }
    return check;
  }
  // A grid grows as 45ⁿ: as many points as the two-joint grid, drawn uniformly, the same every run and on
  // every machine (mt19937_64 is specified to the bit; the standard's distributions are not).
  std::mt19937_64 generator(20261218);
  const auto unit = [&] { return static_cast<double>(generator() >> 11) * 0x1p-52 - 1.0; };  // [-1, 1)
  const auto draw = [&](double bound) {
    Eigen::VectorXd v(n);
    for (int i = 0; i < n; ++i) v[i] = half_side(bound) * unit();
    return v;
  };
  for (int k = 0; k < 2025; ++k) {
    const Eigen::VectorXd q = draw(s.design.beta1), qdot = draw(s.design.beta2), tau = draw(s.design.tau_max);
    evaluate(q, qdot, tau);
  }
  return check;
}

}  // namespace kappa::diagrams
