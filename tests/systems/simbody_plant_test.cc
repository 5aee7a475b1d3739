#include "kappa/systems/simbody_plant.h"

#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/diagrams/paper_loop.h"
#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/random_source.h"
#include "kappa/systems/range_monitor.h"
#include "kappa/systems/sources.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

const std::string kArm = std::string(KAPPA_URDF_DIR) + "/two_link_arm.urdf";

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TEST(SimbodyPlantTest, PortsStateAndFeedthrough) {
  SimbodyPlant plant(kArm);
  EXPECT_EQ(plant.num_dofs(), 2);
  EXPECT_EQ(plant.num_continuous_states(), 4);
  EXPECT_EQ(plant.get_tau_input().size(), 2);
  EXPECT_EQ(plant.get_q_output().get_name(), "q");
  EXPECT_EQ(plant.get_qdot_output().get_name(), "qdot");
  EXPECT_FALSE(plant.HasDirectFeedthrough(0, 0));
  EXPECT_FALSE(plant.HasDirectFeedthrough(0, 1));
}

TEST(SimbodyPlantTest, DerivativesMatchTheAnalyticArmAtRandomStates) {
  SimbodyPlant plant(kArm);
  const models::TwoLinkArm arm;
  auto context = plant.CreateDefaultContext();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  Eigen::VectorXd x(4), xdot(4), qddot(2);
  for (int trial = 0; trial < 100; ++trial) {
    for (int i = 0; i < 4; ++i) x[i] = u(rng);
    const Eigen::Vector2d tau(u(rng), u(rng));
    context->SetContinuousState(x);
    context->FixInputPortValue(0, tau);
    plant.CalcTimeDerivatives(*context, xdot);
    arm.CalcForwardDynamics(x.head(2), x.tail(2), tau, qddot);
    EXPECT_NEAR((xdot.head(2) - x.tail(2)).norm(), 0.0, 0.0);
    EXPECT_LT((xdot.tail(2) - qddot).cwiseAbs().maxCoeff(), 1e-10) << "state " << x.transpose();
    EXPECT_EQ(plant.EvalVectorOutput(*context, 0), x.head(2));
  }
}

TEST(SimbodyPlantTest, ClosedLoopMatchesTheAnalyticPlantOverThirtySeconds) {
  diagrams::Scenario scenario;
  scenario.t_final = 30.0;
  scenario.log_period = 0.01;
  diagrams::RunResult runs[2];
  for (int i = 0; i < 2; ++i) {
    scenario.plant = i == 0 ? diagrams::PlantKind::kSimbody : diagrams::PlantKind::kAnalytic;
    auto loop = diagrams::BuildPaperLoop(scenario, diagrams::ControllerKind::kBlf);
    runs[i] = diagrams::RunPaperLoop(scenario, loop);
    ASSERT_TRUE(runs[i].completed) << runs[i].failure;
  }
  ASSERT_EQ(runs[0].rows.size(), runs[1].rows.size());
  ASSERT_EQ(runs[0].columns[1], "q_1");
  double max_dq = 0;
  for (size_t k = 0; k < runs[0].rows.size(); ++k) {
    EXPECT_EQ(runs[0].rows[k][0], runs[1].rows[k][0]);
    max_dq = std::max({max_dq, std::abs(runs[0].rows[k][1] - runs[1].rows[k][1]),
                       std::abs(runs[0].rows[k][2] - runs[1].rows[k][2])});
  }
  EXPECT_LT(max_dq, 1e-6);
  EXPECT_GT(runs[0].rows.size(), 3000u);
}

// The README's joint-limit monitors on the paper's arm (<limit lower="-3.14159" upper="3.14159" effort="5">):
// a free shoulder spun from q = 3 at 2 rad/s passes its upper limit within a step of it and stays past it
// (damping slows it, never turns it back); τ = [6, −5] is out of the effort range in entry 0 alone (−5 is on
// the bound). The plant itself goes on through the limit: it does not enforce it.
TEST(SimbodyPlantTest, RangeMonitorsReportARunPastTheUrdfsJointLimits) {
  DiagramBuilder b;
  auto* plant = b.AddNamedSystem("plant", std::make_unique<SimbodyPlant>(kArm, models::UrdfModel::DefaultGravity(),
                                                                         Eigen::Vector2d(3.0, 0.0), Eigen::Vector2d(2.0, 0.0)));
  auto* torque = b.AddNamedSystem("torque", std::make_unique<ConstantSource>(Eigen::Vector2d(6.0, -5.0)));
  const models::JointLimits limits = plant->model().joint_limits();
  auto* q_limits = b.AddNamedSystem(
      "q_limits", std::make_unique<RangeMonitor>(limits.lower, limits.upper, false, "q", plant->joint_names()));
  auto* tau_limits = b.AddNamedSystem(
      "tau_limits", std::make_unique<RangeMonitor>(-limits.effort, limits.effort, false, "tau", plant->joint_names()));
  // The plant is driven by zero torque; the τ monitor watches the constant source.
  auto* zero = b.AddNamedSystem("zero", std::make_unique<ConstantSource>(Eigen::Vector2d::Zero()));
  b.Connect(zero->get_output_port(), plant->get_tau_input());
  b.Connect(plant->get_q_output(), q_limits->get_input_port());
  b.Connect(torque->get_output_port(), tau_limits->get_input_port());
  auto diagram = b.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  ASSERT_FALSE(simulator.AdvanceTo(1.0).reached_termination());

  const RangeRecord& q = q_limits->GetRecord(diagram->GetSubsystemContext(*q_limits, simulator.get_context()));
  ASSERT_TRUE(q.violated());
  EXPECT_EQ(q.first_entry, 0);
  EXPECT_GT(q.first_value, 3.14159);
  EXPECT_LT(q.first_value, 3.14159 + 2.0 * 1e-3) << "|q̇| <= 2: within a step of the limit";
  EXPECT_GT(q.first_violation, 0.0);
  // Out of range from then to the end: the steps that started in violation.
  EXPECT_NEAR(q.violation_duration, 1.0 - q.first_violation, 1e-9);
  EXPECT_EQ(q.max_excess_entry, 0);
  const double q_end = simulator.get_context().get_continuous_state()[0];
  EXPECT_EQ(q.max[0], q_end) << "the shoulder only moves forward";
  EXPECT_NEAR(q.max_excess, q_end - 3.14159, 1e-15);
  EXPECT_LT(q.max[1], 3.14159);
  EXPECT_GT(q.min[1], -3.14159);

  const RangeRecord& tau = tau_limits->GetRecord(diagram->GetSubsystemContext(*tau_limits, simulator.get_context()));
  EXPECT_EQ(tau.first_violation, 0.0);
  EXPECT_EQ(tau.first_entry, 0);
  EXPECT_EQ(tau.max_excess, 1.0);
  EXPECT_EQ(tau.min[1], -5.0);
}

// One pin about z, I = 0.22 kg m^2 about it (mass 2 at 0.3 m, izz 0.04), gravity along the axis, Coulomb
// friction F = 0.7 N m and no damping.
models::UrdfModel FrictionPin() {
  return models::UrdfModel::FromString(R"(<robot name="pin"><link name="world"/>
      <joint name="hinge" type="continuous"><parent link="world"/><child link="body"/><axis xyz="0 0 1"/>
      <dynamics friction="0.7"/></joint>
      <link name="body"><inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link></robot>)",
                                       "pin.urdf");
}

// A SimbodyPlant of `model` from (q0, q̇0) (empty: zeros) driven by `torque`'s output 0, as a diagram.
struct PlantUnder {
  std::unique_ptr<Diagram> diagram;
  const SimbodyPlant* plant;
};
PlantUnder BuildPlantUnder(models::UrdfModel model, std::unique_ptr<System> torque, const Eigen::VectorXd& q0 = {},
                           const Eigen::VectorXd& qdot0 = {}) {
  DiagramBuilder b;
  auto* plant = b.AddNamedSystem("plant", std::make_unique<SimbodyPlant>(std::move(model), q0, qdot0));
  auto* source = b.AddNamedSystem("torque", std::move(torque));
  b.Connect(source->get_output_port(0), plant->get_tau_input());
  return {b.Build(), plant};
}

// A one-joint plant of `model` from q = 0 at rate qdot0 under a constant torque tau, simulated by `method`
// (rk4 at 1 ms, or error control at tight tolerances): its state [q, q̇] at each of `times`, and the statistics.
struct PinRun {
  std::vector<Eigen::Vector2d> states;
  SimulatorStatistics stats;
};
// The same under a torque tau(t).
PinRun SimulatePinUnder(models::UrdfModel model, double qdot0, FunctionSource::Function tau,
                        const std::vector<double>& times, const char* method = "dopri5") {
  const PlantUnder pin = BuildPlantUnder(std::move(model), std::make_unique<FunctionSource>(1, std::move(tau)),
                                         Eigen::VectorXd::Zero(1), Eigen::VectorXd::Constant(1, qdot0));
  Simulator simulator(*pin.diagram);
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  config.rtol = 1e-11;
  config.atol = 1e-13;
  simulator.set_integrator(MakeIntegrator(method, config));
  PinRun run;
  for (const double t : times) {
    simulator.AdvanceTo(t);
    run.states.emplace_back(simulator.get_context().get_continuous_state());
  }
  run.stats = simulator.get_statistics();
  return run;
}
PinRun SimulatePin(models::UrdfModel model, double qdot0, double tau, const std::vector<double>& times,
                   const char* method = "dopri5") {
  return SimulatePinUnder(std::move(model), qdot0, [tau](double, Eigen::VectorXd& y) { y[0] = tau; }, times, method);
}

// The friction pin's rate under torque tau from qdot0 at each of `times`.
std::vector<double> PinRates(double v_s, double qdot0, double tau, const std::vector<double>& times) {
  std::vector<double> rates;
  for (const Eigen::Vector2d& x : SimulatePin(FrictionPin().WithFrictionVelocity(v_s), qdot0, tau, times).states) {
    rates.push_back(x[1]);
  }
  return rates;
}

// Sliding to a stop: I q̈ = −F tanh(q̇ / v_s) integrates in closed form, v_s ln sinh(q̇ / v_s) falling at F / I,
// so q̇(t) = v_s asinh(sinh(q̇0 / v_s) exp(−F t / (I v_s))): while |q̇| ≫ v_s the rate falls at F / I exactly as
// under unregularized friction, and it stops within a few v_s I / F (3 ms) of t = I q̇0 / F = 0.314 s.
TEST(SimbodyPlantTest, CoulombFrictionStopsASlidingJointAsItsClosedFormSays) {
  const double I = 0.22, F = 0.7, v_s = 0.01, qdot0 = 1.0;
  const std::vector<double> times{0.05, 0.1, 0.2, 0.3, 0.31, 0.32, 0.35, 0.5};
  const std::vector<double> rates = PinRates(v_s, qdot0, 0.0, times);
  for (size_t k = 0; k < times.size(); ++k) {
    const double expected = v_s * std::asinh(std::sinh(qdot0 / v_s) * std::exp(-F * times[k] / (I * v_s)));
    EXPECT_NEAR(rates[k], expected, 1e-8) << "t = " << times[k];
  }
  // While sliding, the deceleration is F / I: hard Coulomb friction's line, to e^(−2 q̇ / v_s).
  EXPECT_NEAR(rates[1], qdot0 - F * 0.1 / I, 1e-9);
  EXPECT_LT(std::abs(rates.back()), 1e-12) << "stopped";
}

// Under a net torque below F the joint does not stick but creeps, at q̇ = v_s atanh(τ / F): the price of the
// smooth law, which the friction velocity sets (UrdfModel::friction_velocity).
TEST(SimbodyPlantTest, BelowItsFrictionAJointCreepsAtTheRegularizedRate) {
  for (const double v_s : {1e-2, 1e-3}) {
    const std::vector<double> rates = PinRates(v_s, 0.0, 0.35, {0.5, 1.0});
    EXPECT_NEAR(rates[0], v_s * std::atanh(0.35 / 0.7), 1e-10 * v_s) << v_s;
    EXPECT_NEAR(rates[1], rates[0], 1e-12) << v_s;
  }
}

// A pin about z (I = 0.22 kg m^2) limited to [-0.5, 0.5] rad, with joint stops of stiffness k, dissipation d.
models::UrdfModel StoppedPin(double k, double d) {
  return models::UrdfModel::FromString(R"(<robot name="pin"><link name="world"/>
      <joint name="hinge" type="revolute"><parent link="world"/><child link="body"/><axis xyz="0 0 1"/>
      <limit lower="-0.5" upper="0.5" effort="10" velocity="10"/></joint>
      <link name="body"><inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link></robot>)",
                                       "pin.urdf")
      .WithJointStops(k, d);
}

// The stopped pin's final [q, q̇] and statistics.
struct PinEnd {
  double q, qdot;
  SimulatorStatistics stats;
};
PinEnd RunStoppedPin(double k, double d, double qdot0, double tau, double t_final, const char* method) {
  const PinRun run = SimulatePin(StoppedPin(k, d), qdot0, tau, {t_final}, method);
  return {run.states.back()[0], run.states.back()[1], run.stats};
}

// The plant declares its fastest rates (LeafSystem::DeclareFastestRate) for the simulator's fixed-step check:
// for the friction pin the decay F / (v_s I) (Coulomb friction's slope at q̇ = 0, over the pin's inertia,
// the same in every configuration), for a pin with stops the contact frequency √(k / I); none without
// damping, friction or stops. Under rk4 at 1 ms, v_s = 1e-4 (a rate of 3.18e4 1/s, past 90% of 2.785 / h) is
// refused by the simulator, naming the plant and the step that passes.
TEST(SimbodyPlantTest, ItDeclaresTheFastestRatesOfItsFrictionAndStopsForTheFixedStepCheck) {
  const double I = 0.22, F = 0.7;
  for (const double v_s : {1e-2, 1e-4}) {
    const SimbodyPlant plant(FrictionPin().WithFrictionVelocity(v_s));
    ASSERT_EQ(plant.fastest_rates().size(), 1u);
    EXPECT_EQ(plant.fastest_rates()[0].name, "damping and Coulomb friction at qdot = 0");
    EXPECT_EQ(plant.fastest_rates()[0].kind, RateKind::kDecay);
    auto context = plant.CreateDefaultContext();
    EXPECT_NEAR(plant.fastest_rates()[0].rate(*context), F / (v_s * I), 1e-9 * F / (v_s * I)) << v_s;
    EXPECT_NEAR(plant.CalcFastestDecayRate(Eigen::VectorXd::Constant(1, 2.0)), F / (v_s * I), 1e-9 * F / (v_s * I));
    EXPECT_EQ(plant.CalcFastestOscillation(Eigen::VectorXd::Zero(1)), 0.0);
  }
  const double k = 1e4;
  const SimbodyPlant stopped(StoppedPin(k, 0.5));
  ASSERT_EQ(stopped.fastest_rates().size(), 1u);
  EXPECT_EQ(stopped.fastest_rates()[0].name, "joint-stop contact");
  EXPECT_EQ(stopped.fastest_rates()[0].kind, RateKind::kOscillation);
  EXPECT_NEAR(stopped.fastest_rates()[0].rate(*stopped.CreateDefaultContext()), std::sqrt(k / I), 1e-9 * std::sqrt(k / I));
  EXPECT_TRUE(SimbodyPlant(StoppedPin(0, 0)).fastest_rates().empty());

  EXPECT_THAT([&] { SimulatePin(FrictionPin().WithFrictionVelocity(1e-4), 0, 0, {0.01}, "rk4"); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(
                  HasSubstr("system 'plant' declares a decay rate 'damping and Coulomb friction at qdot = 0' of "
                            "3.182e+04 1/s"),
                  HasSubstr("take a fixed step of at most 7.87e-05 s"))));
  EXPECT_NO_THROW(SimulatePin(FrictionPin().WithFrictionVelocity(1e-2), 0, 0, {0.01}, "rk4"));

  // Damping and stops together: both rates. On the paper's arm, whose M(q) changes with q₂, the rate at a
  // context is at least that at its own q, and the sample's part does not depend on which context asks.
  const SimbodyPlant arm(models::UrdfModel::FromFile(kArm).WithJointStops(1e4, 0));
  ASSERT_EQ(arm.fastest_rates().size(), 2u);
  models::SimbodyDynamics dynamics(arm.model());
  auto first = arm.CreateDefaultContext(), second = arm.CreateDefaultContext();
  first->get_mutable_continuous_state().head(2) << 0.3, 0.0;
  second->get_mutable_continuous_state().head(2) << 0.3, 3.1;
  const double sampled = arm.CalcFastestDecayRate(Eigen::VectorXd());
  for (auto* c : {first.get(), second.get()}) {
    const Eigen::VectorXd q = c->get_continuous_state().head(2);
    EXPECT_EQ(arm.fastest_rates()[0].rate(*c), std::max(sampled, dynamics.CalcFrictionRate(q)));
    EXPECT_GE(arm.fastest_rates()[1].rate(*c), dynamics.CalcStopFrequency(q));
  }
  EXPECT_EQ(arm.CalcFastestDecayRate(Eigen::VectorXd()), sampled);
}

// The configurations the rates are taken at: q0 first (when it has n entries), then the straight arm
// clamped into the limits, then 64 within them, the same sample every time.
TEST(SimbodyPlantTest, TheRatesConfigurationsLieWithinTheLimitsAndRepeat) {
  const models::UrdfModel pin = StoppedPin(1e3, 0);
  const auto with_q0 = SimbodyPlant::RateConfigurations(pin, Eigen::VectorXd::Constant(1, 0.25));
  const auto without = SimbodyPlant::RateConfigurations(pin, {});
  ASSERT_EQ(with_q0.size(), 66u);
  ASSERT_EQ(without.size(), 65u);
  EXPECT_EQ(with_q0[0][0], 0.25);
  EXPECT_EQ(with_q0[1][0], 0.0);
  for (size_t k = 0; k < without.size(); ++k) {
    EXPECT_EQ(without[k], with_q0[k + 1]);
    EXPECT_GE(without[k][0], -0.5);
    EXPECT_LE(without[k][0], 0.5);
  }
  EXPECT_EQ(SimbodyPlant::RateConfigurations(pin, {}), without);
}

// Stick–slip friction on the friction pin (F = 0.7 N m, I = 0.22 kg m^2, no damping), where each phase is a
// constant or linear torque and so a polynomial in t that rk4 integrates exactly: the closed forms hold to
// rounding and the witnesses' 1e-10 s, under rk4 at 1 ms (the law adds no stiffness) and dopri5.
models::UrdfModel StickSlipPin() { return FrictionPin().WithFrictionLaw(models::UrdfModel::FrictionLaw::kStickSlip); }

// Sliding from 1 rad/s with no torque: decelerates at F / I, stops at t = I q̇0 / F = 0.3143 s at
// q* = I q̇0² / (2 F), and stays there exactly: no creep.
TEST(SimbodyPlantTest, StickSlipFrictionStopsASlidingJointAndHoldsItExactly) {
  const double I = 0.22, F = 0.7, q_stop = I / (2 * F);
  for (const char* method : {"rk4", "dopri5"}) {
    const PinRun run = SimulatePin(StickSlipPin(), 1.0, 0.0, {0.2, 0.5, 2.0}, method);
    EXPECT_NEAR(run.states[0][1], 1 - F / I * 0.2, 1e-12) << method;
    EXPECT_NEAR(run.states[0][0], 0.2 - F / (2 * I) * 0.04, 1e-12) << method;
    EXPECT_NEAR(run.states[1][0], q_stop, 1e-12) << method;
    EXPECT_EQ(run.states[1][1], 0.0) << method << ": stuck";
    EXPECT_EQ(run.states[2], run.states[1]) << method << ": held, exactly";
    EXPECT_EQ(run.stats.witness_triggers, 1) << method;
  }
  // Held at rest under a torque below F: no motion at all (the smooth law creeps at v_s atanh(τ / F)).
  const PinRun held = SimulatePin(StickSlipPin(), 0.0, 0.35, {1.0}, "rk4");
  EXPECT_EQ(held.states[0], Eigen::Vector2d::Zero());
}

// A torque ramp τ = c t from rest: stuck until τ reaches F at t0 = F / c, then I q̈ = c t − F, so
// q̇ = c (t − t0)² / (2 I) and q = c (t − t0)³ / (6 I).
TEST(SimbodyPlantTest, StickSlipFrictionBreaksFreeWhenTheTorqueReachesIt) {
  const double I = 0.22, F = 0.7, c = 1.0, t0 = F / c;
  for (const char* method : {"rk4", "dopri5"}) {
    const PinRun run = SimulatePinUnder(StickSlipPin(), 0.0, [c](double t, Eigen::VectorXd& y) { y[0] = c * t; },
                                        {0.5, 1.0, 1.5}, method);
    EXPECT_EQ(run.states[0], Eigen::Vector2d::Zero()) << method;
    for (size_t k = 1; k < 3; ++k) {
      const double dt = (k == 1 ? 1.0 : 1.5) - t0;
      EXPECT_NEAR(run.states[k][1], c * dt * dt / (2 * I), 1e-9) << method;
      EXPECT_NEAR(run.states[k][0], c * dt * dt * dt / (6 * I), 1e-9) << method;
    }
    EXPECT_EQ(run.stats.witness_triggers, 1) << method;
  }
}

// Pushed back by a torque larger than F: the joint decelerates at (τ + F) / I to rest at t1 = I q̇0 / (τ + F),
// where its friction cannot hold it, and slides back at (τ − F) / I, friction now the other way.
TEST(SimbodyPlantTest, StickSlipFrictionReversesAJointItCannotHold) {
  const double I = 0.22, F = 0.7, tau = 1.0, t1 = I / (tau + F), q1 = I / (2 * (tau + F));
  for (const char* method : {"rk4", "dopri5"}) {
    const PinRun run = SimulatePin(StickSlipPin(), 1.0, -tau, {0.1, 0.5}, method);
    EXPECT_NEAR(run.states[0][1], 1 - (tau + F) / I * 0.1, 1e-12) << method;
    const double back = 0.5 - t1;
    EXPECT_NEAR(run.states[1][1], -(tau - F) / I * back, 1e-9) << method;
    EXPECT_NEAR(run.states[1][0], q1 - (tau - F) / (2 * I) * back * back, 1e-9) << method;
    EXPECT_EQ(run.stats.witness_triggers, 1) << method;
  }
}

// Two joints, one stuck: the paper's arm (which turns about z: no gravity work) with Coulomb friction F₁ at the
// shoulder only, from rest under τ = (0, c t). While the shoulder is held, the elbow turns about a fixed axis,
// p₂ q̈₂ + fd₂ q̇₂ = c t, so with k = fd₂ / p₂: q̈₂ = (c / fd₂)(1 − e^(−k t)), q̇₂ = (c / fd₂)(t − (1 − e^(−k t)) / k),
// q₂ = q₂₀ + (c / fd₂)(t² / 2 − t / k + (1 − e^(−k t)) / k²); and the friction holding the shoulder, from the
// analytic arm's row 1 with q̈₁ = q̇₁ = 0, is h₁ = −(p₂ + p₃ cos q₂) q̈₂ + p₃ sin q₂ q̇₂². The shoulder breaks
// free, toward h₁, at the first t with |h₁(t)| = F₁, found here by bisection on those closed forms alone.
TEST(SimbodyPlantTest, StickSlipHoldsOneJointWhileTheOtherMovesAndReleasesItWhenTheAnalyticArmSays) {
  const models::TwoLinkArm::Parameters p;
  const double c = 4.0, q10 = 0.2, q20 = 1.8, k = p.fd2 / p.p2;
  const auto elbow = [&](double t) {  // q₂, q̇₂, q̈₂
    const double rise = 1 - std::exp(-k * t);
    return std::array<double, 3>{q20 + c / p.fd2 * (t * t / 2 - t / k + rise / (k * k)), c / p.fd2 * (t - rise / k),
                                 c / p.fd2 * rise};
  };
  const auto holding = [&](double t) {
    const auto [q2, qdot2, qddot2] = elbow(t);
    return -(p.p2 + p.p3 * std::cos(q2)) * qddot2 + p.p3 * std::sin(q2) * qdot2 * qdot2;
  };
  // |h₁| grows from 0 at t = 0 to 0.314 N m at 0.2 s: F₁ = 0.25 N m is reached first at about 0.12 s.
  const double F1 = 0.25;
  double t_free = 0.5;
  for (double t = 1e-3; t < 0.5; t += 1e-3) {
    if (std::abs(holding(t)) >= F1) {
      t_free = t;
      break;
    }
  }
  double lo = t_free - 1e-3, hi = t_free;
  while (hi - lo > 1e-14) (std::abs(holding((lo + hi) / 2)) >= F1 ? hi : lo) = (lo + hi) / 2;
  t_free = hi;
  ASSERT_GT(t_free, 0.1);
  std::string urdf = ReadText(kArm);
  const std::string shoulder = R"(<dynamics damping="5.3"/>)";
  ASSERT_NE(urdf.find(shoulder), std::string::npos);
  urdf.replace(urdf.find(shoulder), shoulder.size(), fmt::format(R"(<dynamics damping="5.3" friction="{:.17g}"/>)", F1));
  const auto model = models::UrdfModel::FromString(urdf, "arm.urdf").WithFrictionLaw(models::UrdfModel::FrictionLaw::kStickSlip);
  for (const char* method : {"rk4", "dopri5"}) {
    // Named copies, not structured bindings: C++17 lambdas cannot capture those (clang refuses).
    const PlantUnder built = BuildPlantUnder(
        model, std::make_unique<FunctionSource>(2, [c](double t, Eigen::VectorXd& y) { y << 0, c * t; }),
        Eigen::Vector2d(q10, q20));
    const Diagram* diagram = built.diagram.get();
    const SimbodyPlant* plant = built.plant;
    Simulator simulator(*diagram);
    IntegratorConfig config;
    config.rtol = 1e-12;
    config.atol = 1e-14;
    simulator.set_integrator(MakeIntegrator(method, config));
    for (const double t : {0.05, t_free - 1e-6}) {
      simulator.AdvanceTo(t);
      const Eigen::VectorXd x = simulator.get_context().get_continuous_state();
      EXPECT_EQ(x[0], q10) << method << " t = " << t << ": held";
      EXPECT_EQ(x[2], 0.0) << method << " t = " << t;
      EXPECT_NEAR(x[1], elbow(t)[0], 1e-9) << method << " t = " << t;
      EXPECT_NEAR(x[3], elbow(t)[1], 1e-9) << method << " t = " << t;
    }
    EXPECT_EQ(simulator.get_statistics().witness_triggers, 0) << method;
    simulator.AdvanceTo(t_free + 1e-6);
    const Eigen::VectorXd x = simulator.get_context().get_continuous_state();
    const double toward = holding(t_free) > 0 ? 1 : -1;
    EXPECT_GT(toward * x[2], 0.0) << method << ": free, moving toward h1";
    EXPECT_EQ(plant->GetFrictionModes(diagram->GetSubsystemContext(*plant, simulator.get_context()))[0], toward);
    EXPECT_EQ(simulator.get_statistics().witness_triggers, 1) << method;
  }
}

// The stick-slip pin (F = 0.7 N m, I = 0.22 kg m^2) from rest under the torque of `source` (its output 0),
// simulated by `method` (rk4 at 1 ms; error control at tight tolerances, its steps bounded by 10 ms). After
// every step, the modes are checked against the state and torque from the outside: a stuck joint at rest and
// held within F, a sliding one not moving against its friction. Returns [q, q̇] at each of `times`.
struct StickSlipRun {
  std::vector<Eigen::Vector2d> states;
  SimulatorStatistics stats;
  int disagreements = 0;
};
StickSlipRun SimulateStickSlipPin(std::unique_ptr<System> source, const std::vector<double>& times, const char* method) {
  // Named copies, not structured bindings: C++17 lambdas cannot capture those (clang refuses).
  const PlantUnder built = BuildPlantUnder(StickSlipPin(), std::move(source));
  const Diagram* diagram = built.diagram.get();
  const SimbodyPlant* plant = built.plant;
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.rtol = 1e-12;
  config.atol = 1e-14;
  config.max_step = 1e-2;
  simulator.set_integrator(MakeIntegrator(method, config));
  StickSlipRun run;
  simulator.set_monitor([&](const Context& root) {
    const Context& c = diagram->GetSubsystemContext(*plant, root);
    const double qdot = c.get_continuous_state()[1];
    const double tau = plant->get_tau_input().Eval(c)[0];
    const signed char mode = plant->GetFrictionModes(c)[0];
    const bool agrees = mode == 0 ? qdot == 0 && std::abs(tau) < 0.7 : mode * qdot >= -1e-12;
    run.disagreements += agrees ? 0 : 1;
    return EventStatus::Succeeded();
  });
  for (const double t : times) {
    simulator.AdvanceTo(t);
    run.states.emplace_back(simulator.get_context().get_continuous_state().tail(2));
  }
  run.stats = simulator.get_statistics();
  return run;
}

// A torque that steps from 0.35 to 1 N m at 0.5 s, at an event that no witness sees: the joint, held until
// then, breaks free at the step (the modes are settled after each step's events) and accelerates at
// (1 − F) / I: q(2 s) = (0.3 / 0.22) 1.5² / 2.
TEST(SimbodyPlantTest, StickSlipFrictionReleasesAJointWhenItsTorqueJumpsPastIt) {
  for (const char* method : {"rk4", "dopri5"}) {
    const StickSlipRun run = SimulateStickSlipPin(std::make_unique<StepSource>(0.5, 0.35, 1.0), {0.5, 2.0}, method);
    EXPECT_EQ(run.states[0], Eigen::Vector2d::Zero()) << method;
    EXPECT_NEAR(run.states[1][0], 0.3 / 0.22 * 1.5 * 1.5 / 2, 1e-12) << method;
    EXPECT_NEAR(run.states[1][1], 0.3 / 0.22 * 1.5, 1e-12) << method;
    EXPECT_EQ(run.disagreements, 0) << method;
  }
  // Noise sampled every 5 ms about 0.6 N m, up to 0.8: each sample past F frees the joint at once, and it
  // sticks again once it stops. Every step's modes agree with the state and the torque.
  for (const char* method : {"rk4", "dopri5"}) {
    const StickSlipRun run = SimulateStickSlipPin(
        RandomSource::Uniform(Eigen::VectorXd::Constant(1, 0.4), Eigen::VectorXd::Constant(1, 0.8), 5e-3, 3), {2.0},
        method);
    EXPECT_EQ(run.disagreements, 0) << method;
    EXPECT_GT(run.states[0][0], 0.0) << method << ": it moved";
    EXPECT_GT(run.stats.witness_triggers, 10) << method << ": and stopped, again and again";
  }
}

// Repeated stick and slip under τ = A sin ωt, A = 1 > F: against an integration of the same hybrid law event by
// event in closed form (sliding with s = ±1: I q̈ = A sin ωt − F s, integrated exactly; stops where q̇ = 0, found by
// bisection; stuck while |A sin ωt| < F).
TEST(SimbodyPlantTest, StickSlipUnderASineTorqueFollowsTheEventByEventClosedForm) {
  const double I = 0.22, F = 0.7, A = 1.0, w = 2 * M_PI, t_end = 3.0;
  // The closed form: phases from (t0, q0, v0) with mode s.
  double t0 = 0, q0 = 0, v0 = 0;
  int s = 0, switches = 0;
  const auto v_at = [&](double t) { return v0 + (A / w * (std::cos(w * t0) - std::cos(w * t)) - F * s * (t - t0)) / I; };
  const auto q_at = [&](double t) {
    return q0 + v0 * (t - t0) +
           (A / w * (std::cos(w * t0) * (t - t0) - (std::sin(w * t) - std::sin(w * t0)) / w) - F * s * (t - t0) * (t - t0) / 2) / I;
  };
  // The first t in (t0, t_end] where f turns non-positive from positive (bisection after a scan of 1e-4 s).
  const auto first = [&](const std::function<double(double)>& f) {
    for (double t = t0 + 1e-4; t <= t_end; t += 1e-4) {
      if (f(t) <= 0) {
        double lo = t - 1e-4, hi = t;
        while (hi - lo > 1e-15) (f((lo + hi) / 2) <= 0 ? hi : lo) = (lo + hi) / 2;
        return hi;
      }
    }
    return t_end + 1;
  };
  while (true) {
    if (s == 0) {
      const double t = first([&](double t) { return F - std::abs(A * std::sin(w * t)); });
      if (t > t_end) break;
      t0 = t;
      s = std::sin(w * t) > 0 ? 1 : -1;
    } else {
      const double t = first([&](double t) { return s * v_at(t); });
      if (t > t_end) break;
      q0 = q_at(t);
      v0 = 0;
      t0 = t;
      const double push = A * std::sin(w * t);
      s = std::abs(push) < F ? 0 : (push > 0 ? 1 : -1);
    }
    ++switches;
  }
  const double q_end = s == 0 ? q0 : q_at(t_end), v_end = s == 0 ? 0.0 : v_at(t_end);
  ASSERT_GT(switches, 8);
  for (const char* method : {"rk4", "dopri5"}) {
    const StickSlipRun run = SimulateStickSlipPin(
        std::make_unique<FunctionSource>(1, [&](double t, Eigen::VectorXd& y) { y[0] = A * std::sin(w * t); }), {t_end},
        method);
    EXPECT_NEAR(run.states[0][0], q_end, 1e-8) << method;
    EXPECT_NEAR(run.states[0][1], v_end, 1e-8) << method;
    EXPECT_EQ(run.disagreements, 0) << method;
  }
}

// The paper's arm with friction at both joints (two_link_arm_friction.urdf: 0.5 and 0.1 N m) under sine
// torques that stop and free each joint many times: after every step the modes agree with the state and with
// the holding forces an independent SimbodyDynamics computes, and the kinetic energy's change is the work
// τ·q̇ less the damping's D q̇² and the sliding friction's F |q̇| (the arm turns about z: gravity does no work),
// integrated by trapezoids over the steps.
TEST(SimbodyPlantTest, StickSlipOnTwoJointsKeepsItsModesConsistentAndItsEnergyBalance) {
  const auto model = models::UrdfModel::FromFile(std::string(KAPPA_URDF_DIR) + "/two_link_arm_friction.urdf")
                         .WithFrictionLaw(models::UrdfModel::FrictionLaw::kStickSlip);
  models::SimbodyDynamics check(model);
  const Eigen::Vector2d F = check.frictions(), D = check.dampings();
  ASSERT_GT(F.minCoeff(), 0.0);
  // Named copies, not structured bindings: C++17 lambdas cannot capture those (clang refuses).
  const PlantUnder built = BuildPlantUnder(model, std::make_unique<FunctionSource>(2, [](double t, Eigen::VectorXd& y) {
    y << 0.8 * std::sin(3 * t), 0.15 * std::sin(7 * t + 1);
  }), Eigen::Vector2d(0.2, 1.8));
  const Diagram* diagram = built.diagram.get();
  const SimbodyPlant* plant = built.plant;
  Simulator simulator(*diagram);
  int disagreements = 0, stuck_steps = 0;
  double work = 0, friction_work = 0, t_last = 0, power_last = 0, friction_last = 0;
  const auto friction_power = [&](const Context& c) {
    return (F.array() * c.get_continuous_state().tail(2).array().abs()).sum();
  };
  const auto power = [&](const Context& c) {
    const Eigen::Vector2d qdot = c.get_continuous_state().tail(2);
    const Eigen::Vector2d tau = plant->get_tau_input().Eval(c);
    return tau.dot(qdot) - (D.array() * qdot.array().square()).sum() - friction_power(c);
  };
  const auto energy = [&](const Context& c) {
    return check.CalcKineticEnergy(c.get_continuous_state().head(2), c.get_continuous_state().tail(2));
  };
  const Context& c0 = diagram->GetSubsystemContext(*plant, simulator.get_context());
  simulator.Initialize();
  const double e0 = energy(c0);
  power_last = power(c0);
  friction_last = friction_power(c0);
  simulator.set_monitor([&](const Context& root) {
    const Context& c = diagram->GetSubsystemContext(*plant, root);
    const Eigen::VectorXd x = c.get_continuous_state();
    const Eigen::VectorXd tau = plant->get_tau_input().Eval(c);
    const std::vector<signed char>& modes = plant->GetFrictionModes(c);
    Eigen::Vector2d qddot, holding;
    check.CalcStickSlipAcceleration(x.data(), x.data() + 2, tau.data(), modes.data(), qddot.data(), holding.data());
    for (int i = 0; i < 2; ++i) {
      const bool agrees = modes[i] == 0 ? x[2 + i] == 0 && std::abs(holding[i]) < F[i] : modes[i] * x[2 + i] >= -1e-12;
      disagreements += agrees ? 0 : 1;
      stuck_steps += modes[i] == 0 ? 1 : 0;
    }
    const double p_now = power(c), f_now = friction_power(c);
    work += (c.get_time() - t_last) * (p_now + power_last) / 2;
    friction_work += (c.get_time() - t_last) * (f_now + friction_last) / 2;
    t_last = c.get_time();
    power_last = p_now;
    friction_last = f_now;
    return EventStatus::Succeeded();
  });
  simulator.AdvanceTo(10.0);
  EXPECT_EQ(disagreements, 0);
  EXPECT_GT(stuck_steps, 500) << "the joints stuck for a while";
  EXPECT_GT(simulator.get_statistics().witness_triggers, 10);
  // The friction dissipates 0.06 J, so that friction of the wrong sign for even 1e-4 of it would show: the
  // balance holds to the trapezoids' error, 1e-6 J.
  const double e1 = energy(c0);
  EXPECT_GT(friction_work, 0.05);
  EXPECT_NEAR(e1 - e0, work, 1e-6);
}

// Settled at rest on the paper's arm with friction (0.5 and 0.1 N m), over random configurations and torques:
// every stuck joint is held within F by the holding force an independent SimbodyDynamics computes, and every
// sliding one accelerates with its mode (a review found [1, 1] with q̈₀ = −0.345 at the state below, the
// tentative stick having restored the mode it had instead of the one toward h).
TEST(SimbodyPlantTest, StickSlipModesSettledAtRestAgreeWithTheDynamics) {
  const auto model = models::UrdfModel::FromFile(std::string(KAPPA_URDF_DIR) + "/two_link_arm_friction.urdf")
                         .WithFrictionLaw(models::UrdfModel::FrictionLaw::kStickSlip);
  const SimbodyPlant plant(model);
  models::SimbodyDynamics check(model);
  auto context = plant.CreateDefaultContext();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), torque(-0.8, 0.8);
  int disagreements = 0, stuck = 0, sliding = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector2d q = k == 0 ? Eigen::Vector2d(-0.188, -0.411) : Eigen::Vector2d(angle(rng), angle(rng));
    const Eigen::Vector2d tau = k == 0 ? Eigen::Vector2d(0.51432, 0.595863) : Eigen::Vector2d(torque(rng), torque(rng));
    context->get_mutable_continuous_state() << q, 0, 0;
    context->FixInputPortValue(plant.get_tau_input().get_index(), tau);
    plant.SettleFrictionModes(*context);
    const std::vector<signed char>& modes = plant.GetFrictionModes(*context);
    const Eigen::Vector2d qdot = Eigen::Vector2d::Zero();
    Eigen::Vector2d qddot, holding;
    check.CalcStickSlipAcceleration(q.data(), qdot.data(), tau.data(), modes.data(), qddot.data(), holding.data());
    for (int i = 0; i < 2; ++i) {
      const bool agrees = modes[i] == 0 ? std::abs(holding[i]) < check.frictions()[i] : qddot[i] * modes[i] >= 0;
      disagreements += agrees ? 0 : 1;
      (modes[i] == 0 ? stuck : sliding) += 1;
    }
  }
  EXPECT_EQ(disagreements, 0);
  EXPECT_GT(stuck, 100);
  EXPECT_GT(sliding, 100);
}

// With witness localization off no witness ends a step at a stop: the per-step settling stops the joint at
// the end of the step that carried it past rest, within a step of the closed form's q*, and holds it there
// (the modes used to flip at every step instead). The paper's scenarios refuse the combination.
TEST(SimbodyPlantTest, StickSlipWithoutWitnessLocalizationStopsAtAStepsEnd) {
  const PlantUnder pin = BuildPlantUnder(StickSlipPin(), std::make_unique<ConstantSource>(Eigen::VectorXd::Zero(1)),
                                         Eigen::VectorXd::Zero(1), Eigen::VectorXd::Constant(1, 1.0));
  Simulator simulator(*pin.diagram);
  simulator.set_witness_localization(false);
  simulator.AdvanceTo(2.0);
  const Eigen::VectorXd x = simulator.get_context().get_continuous_state();
  EXPECT_EQ(x[1], 0.0);
  EXPECT_NEAR(x[0], 0.22 / (2 * 0.7), 1e-6);  // a step of 1 ms past rest at 3.18 rad/s², q off by ~(1e-3)² F / I
  diagrams::Scenario s;
  s.friction_law = models::UrdfModel::FrictionLaw::kStickSlip;
  s.witness_localization = false;
  EXPECT_THAT([&] { s.Validate(); }, ::testing::ThrowsMessage<std::invalid_argument>(
                                         HasSubstr("'plant.friction_law' 'stick_slip' switches a joint")));
}

// The modes, settled from the state and input as at a segment's start: stuck at rest under a torque within
// F, sliding toward a larger one, and with the direction of a nonzero q̇.
TEST(SimbodyPlantTest, StickSlipModesSettleFromTheStateAndTheTorque) {
  const SimbodyPlant plant(StickSlipPin());
  auto context = plant.CreateDefaultContext();
  const auto modes_under = [&](double qdot, double tau) {
    context->get_mutable_continuous_state() << 0.0, qdot;
    context->FixInputPortValue(plant.get_tau_input().get_index(), Eigen::VectorXd::Constant(1, tau));
    plant.SettleFrictionModes(*context);
    return static_cast<int>(plant.GetFrictionModes(*context)[0]);
  };
  EXPECT_EQ(modes_under(0, 0.35), 0);
  EXPECT_EQ(modes_under(0, -0.7 * (1 - 1e-9)), 0) << "just within F";
  EXPECT_EQ(modes_under(0, 0.7 * (1 + 1e-9)), 1);
  EXPECT_EQ(modes_under(0, -0.7 * (1 + 1e-9)), -1);
  EXPECT_EQ(modes_under(-2, 5), -1);
  EXPECT_TRUE(SimbodyPlant(FrictionPin()).GetFrictionModes(*context).empty()) << "the smooth law has none";
  // Without friction there is nothing to switch: no witness, no mode.
  EXPECT_TRUE(SimbodyPlant(StoppedPin(0, 0).WithFrictionLaw(models::UrdfModel::FrictionLaw::kStickSlip))
                  .witness_functions()
                  .empty());
}

// An elastic stop (d = 0) returns the joint at the speed it came: from q = 0 at 1 rad/s, it touches the limit
// 0.5 at t = 0.5 s (a witness ends a step there), stays in contact half a period π / ω, ω = √(k / I), and
// leaves at −1 rad/s, so that q(1 s) = π / ω exactly in closed form.
TEST(SimbodyPlantTest, AnElasticJointStopReturnsTheJointAtItsSpeed) {
  const double k = 1000, I = 0.22, omega = std::sqrt(k / I);
  for (const char* method : {"dopri5", "rk4"}) {
    const PinEnd run = RunStoppedPin(k, 0, 1.0, 0, 1.0, method);
    const double tolerance = std::string(method) == "rk4" ? 1e-5 : 1e-8;
    EXPECT_NEAR(run.qdot, -1.0, tolerance) << method;
    EXPECT_NEAR(run.q, M_PI / omega, tolerance) << method;
    EXPECT_GE(run.stats.witness_triggers, 2) << method << ": touching and leaving";
  }
}

// With dissipation the joint leaves slower, the more so the larger d: to first order in d v the stop
// dissipates k d ∫ x ẋ² dt = (2/3) I d v³ over the half period (x = (v / ω) sin ωt), so the restitution is
// e ≈ 1 − (2/3) d v. Pushed into the stop by a steady torque τ, the joint comes to rest at x = τ / k past the
// limit, whatever d.
TEST(SimbodyPlantTest, ADissipativeJointStopAbsorbsTheImpactAndHoldsASteadyPush) {
  const double k = 1000;
  const double lossless = -RunStoppedPin(k, 0.0, 1.0, 0, 1.0, "dopri5").qdot;
  EXPECT_NEAR(lossless, 1.0, 1e-8);
  double previous = lossless;
  for (const double d : {0.02, 0.05, 0.2, 1.0}) {
    const double e = -RunStoppedPin(k, d, 1.0, 0, 1.0, "dopri5").qdot;  // impact at 1 rad/s
    EXPECT_LT(e, previous) << d;
    EXPECT_GT(e, 0.0) << d;
    if (d <= 0.2) {
      EXPECT_NEAR(e, 1 - 2.0 / 3.0 * d, 0.5 * d * d) << d;  // first order, with a second-order error
    }
    previous = e;
  }
  for (const double d : {2.0, 5.0}) {
    const PinEnd held = RunStoppedPin(k, d, 0.0, 3.0, 5.0, "dopri5");
    EXPECT_NEAR(held.q, 0.5 + 3.0 / k, 1e-9) << d;
    EXPECT_NEAR(held.qdot, 0.0, 1e-9) << d;
  }
}

TEST(SimbodyPlantTest, BadInputsAreNamed) {
  EXPECT_THAT([] { SimbodyPlant("/nonexistent/arm.urdf"); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("/nonexistent/arm.urdf")));
  EXPECT_THAT([] { SimbodyPlant(kArm, models::UrdfModel::DefaultGravity(), Eigen::Vector3d::Zero()); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("q0 has 3 entries"), HasSubstr("2 movable joints"))));
  EXPECT_THAT([] { SimbodyPlant(kArm, models::UrdfModel::DefaultGravity(), Eigen::Vector2d(0, std::nan(""))); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("q0[1] is nan")));
}

}  // namespace
}  // namespace kappa::systems
