// AdvanceTo must not allocate after Initialize. This binary replaces the global operator new to count
// allocations, so it holds this test alone.

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/classical_adaptive_controller.h"
#include "kappa/systems/linear_system.h"
#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/norm_monitor.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/random_source.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"
#include "tests/framework/test_systems.h"

namespace {
std::atomic<long> g_allocations{0};
std::atomic<bool> g_counting{false};
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
// GCC 12 inlines these into callers and then, seeing malloc's block freed by what it still takes for
// operator delete's pair, warns of a mismatch that is not there (-Wmismatched-new-delete, at these lines).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wpragmas"
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace kappa {
namespace {

long CountAllocationsDuring(Simulator& simulator, double t_final) {
  g_allocations = 0;
  g_counting = true;
  simulator.AdvanceTo(t_final);
  g_counting = false;
  return g_allocations.load();
}

TEST(AllocationTest, AdvanceToAllocatesNothingWithStateEventsWitnessesAndALogger) {
  // Oscillator → saturation (witnesses at ±0.5) → zero-order hold (periodic) → logger (every step).
  DiagramBuilder builder;
  auto* osc = builder.AddNamedSystem("osc", std::make_unique<test::Oscillator>(3.0));
  auto* saturation = builder.AddNamedSystem("saturation", systems::Saturation::Symmetric(1, 0.5));
  auto* hold = builder.AddNamedSystem("hold", std::make_unique<systems::ZeroOrderHold>(1, 0.01));
  auto* logger = builder.AddNamedSystem("logger", std::make_unique<systems::VectorLogger>(1, 0.0, std::vector<std::string>{},
                                                                                          10.0, 1e-3));
  builder.Connect(osc->get_output_port(0), saturation->get_input_port());
  builder.Connect(saturation->get_output_port(), hold->get_input_port());
  builder.Connect(hold->get_output_port(), logger->get_input_port());
  auto diagram = builder.Build();
  for (const char* method : {"rk4", "dopri5"}) {
    Simulator simulator(*diagram);
    IntegratorConfig config;
    config.fixed_step = 1e-3;
    config.max_step = 1e-3;  // keeps the logger within its reservation
    simulator.set_integrator(MakeIntegrator(method, config));
    simulator.Initialize();
    EXPECT_EQ(CountAllocationsDuring(simulator, 5.0), 0) << method;
    // cos(3t) crosses ±0.5 four times per period 2π/3: 10 times in 5 s.
    EXPECT_EQ(simulator.get_statistics().witness_triggers, 10) << method;
    EXPECT_EQ(simulator.get_statistics().discrete_updates, 501) << method;
  }
}

// Sampled noise (its generator is abstract state, drawn into in place) through an actuator-like lag, a
// feedthrough system and a digital filter: none allocates per step or per update, under rk4 and dopri5.
TEST(AllocationTest, NoiseThroughALinearSystemAllocatesNothing) {
  for (const char* method : {"rk4", "dopri5"}) {
    DiagramBuilder builder;
    auto* noise = builder.AddNamedSystem("noise", systems::RandomSource::Gaussian(2, 0.1, 0.01, 3));
    auto* lag = builder.AddNamedSystem("lag", systems::LinearSystem::FirstOrderLag(2, 0.05));
    auto* filter = builder.AddNamedSystem(
        "filter", std::make_unique<systems::LinearSystem>(Eigen::Matrix2d(Eigen::Vector2d(-1.0, -2.0).asDiagonal()),
                                                          Eigen::Matrix2d::Identity(), Eigen::Matrix2d::Identity(),
                                                          Eigen::Matrix2d::Identity()));
    // A digital filter of 10 states: Eigen's general products in its update.
    auto* digital = builder.AddNamedSystem(
        "digital", std::make_unique<systems::DiscreteLinearSystem>(0.5 * Eigen::MatrixXd::Identity(10, 10),
                                                                   Eigen::MatrixXd::Ones(10, 2), Eigen::MatrixXd::Ones(1, 10),
                                                                   Eigen::MatrixXd::Ones(1, 2), 0.02));
    builder.Connect(noise->get_output_port(), lag->get_input_port());
    builder.Connect(lag->get_output_port(), filter->get_input_port());
    builder.Connect(filter->get_output_port(), digital->get_input_port());
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    IntegratorConfig config;
    config.fixed_step = 1e-3;
    config.max_step = 1e-3;
    simulator.set_integrator(MakeIntegrator(method, config));
    simulator.Initialize();
    EXPECT_EQ(CountAllocationsDuring(simulator, 2.0), 0) << method;
    EXPECT_EQ(simulator.get_statistics().discrete_updates, 201 + 101) << method;
  }
}

TEST(AllocationTest, PaperClosedLoopAllocatesNothing) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem(
      "reference", std::make_unique<systems::TrajectorySource>(2, systems::SinusoidalReference{}.AsFunction()));
  auto* controller = builder.AddNamedSystem("controller", std::make_unique<systems::BlfAdaptiveController>(arm));
  auto* saturation = builder.AddNamedSystem("saturation", systems::Saturation::PaperInput(2, 5.0));
  auto* plant = builder.AddNamedSystem(
      "plant", std::make_unique<systems::ManipulatorPlant>(arm, Eigen::Vector2d(0.2, 1.8), Eigen::Vector2d::Zero()));
  auto* monitor = builder.AddNamedSystem("monitor", std::make_unique<systems::NormMonitor>(2, 5.0, false));
  builder.Connect(reference->get_q_d_output(), controller->get_q_d_input());
  builder.Connect(reference->get_qdot_d_output(), controller->get_qdot_d_input());
  builder.Connect(reference->get_qddot_d_output(), controller->get_qddot_d_input());
  builder.Connect(plant->get_q_output(), controller->get_q_input());
  builder.Connect(plant->get_qdot_output(), controller->get_qdot_input());
  builder.Connect(controller->get_v_output(), saturation->get_input_port());
  builder.Connect(saturation->get_output_port(), plant->get_tau_input());
  builder.Connect(saturation->get_output_port(), controller->get_tau_input());
  builder.Connect(saturation->get_output_port(), monitor->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.Initialize();
  EXPECT_EQ(CountAllocationsDuring(simulator, 2.0), 0);
  // Segment starts allocate nothing either: the clock moved by the reference's period 8π (the tracking
  // error stays inside the barrier), then the plant's state nudged.
  simulator.get_mutable_context().SetTime(2.0 + 8 * M_PI);
  EXPECT_EQ(CountAllocationsDuring(simulator, 2.5 + 8 * M_PI), 0);
  diagram->GetMutableSubsystemContext(*plant, simulator.get_mutable_context()).get_mutable_continuous_state()[0] += 1e-3;
  EXPECT_EQ(CountAllocationsDuring(simulator, 3.0 + 8 * M_PI), 0);
  // The monitor's handler at Initialize, at each step end (2000, ~500, ~500) and at the two segment starts.
  EXPECT_GE(simulator.get_statistics().publishes, 1 + 2000 + 1 + 500 + 1 + 500);
  EXPECT_LE(simulator.get_statistics().publishes, 1 + 2000 + 1 + 501 + 1 + 501);
}

// Both controllers with their σ-modification (the leak's branch of θ̂̇), the classical one unsaturated as in
// the paper: nothing allocated either.
TEST(AllocationTest, BothControllersWithTheSigmaModificationAllocateNothing) {
  auto arm = std::make_shared<models::TwoLinkArm>();
  systems::BlfGains blf_gains;
  blf_gains.sigma = 0.1;
  systems::ClassicalGains classical_gains;
  classical_gains.sigma = 0.1;
  DiagramBuilder builder;
  auto* reference = builder.AddNamedSystem(
      "reference", std::make_unique<systems::TrajectorySource>(2, systems::SinusoidalReference{}.AsFunction()));
  auto* blf = builder.AddNamedSystem("blf", std::make_unique<systems::BlfAdaptiveController>(arm, blf_gains));
  auto* classical =
      builder.AddNamedSystem("classical", std::make_unique<systems::ClassicalAdaptiveController>(arm, classical_gains));
  auto* saturation = builder.AddNamedSystem("saturation", systems::Saturation::PaperInput(2, 5.0));
  auto* blf_plant = builder.AddNamedSystem(
      "blf_plant", std::make_unique<systems::ManipulatorPlant>(arm, Eigen::Vector2d(0.2, 1.8), Eigen::Vector2d::Zero()));
  auto* classical_plant = builder.AddNamedSystem(
      "classical_plant", std::make_unique<systems::ManipulatorPlant>(arm, Eigen::Vector2d(0.2, 1.8), Eigen::Vector2d::Zero()));
  builder.Connect(reference->get_q_d_output(), blf->get_q_d_input());
  builder.Connect(reference->get_qdot_d_output(), blf->get_qdot_d_input());
  builder.Connect(reference->get_qddot_d_output(), blf->get_qddot_d_input());
  builder.Connect(blf_plant->get_q_output(), blf->get_q_input());
  builder.Connect(blf_plant->get_qdot_output(), blf->get_qdot_input());
  builder.Connect(blf->get_v_output(), saturation->get_input_port());
  builder.Connect(saturation->get_output_port(), blf_plant->get_tau_input());
  builder.Connect(saturation->get_output_port(), blf->get_tau_input());
  builder.Connect(reference->get_q_d_output(), classical->get_q_d_input());
  builder.Connect(reference->get_qdot_d_output(), classical->get_qdot_d_input());
  builder.Connect(reference->get_qddot_d_output(), classical->get_qddot_d_input());
  builder.Connect(classical_plant->get_q_output(), classical->get_q_input());
  builder.Connect(classical_plant->get_qdot_output(), classical->get_qdot_input());
  builder.Connect(classical->get_tau_output(), classical_plant->get_tau_input());
  auto diagram = builder.Build();
  for (const char* method : {"rk4", "dopri5"}) {
    Simulator simulator(*diagram);
    simulator.set_integrator(MakeIntegrator(method));
    simulator.Initialize();
    EXPECT_EQ(CountAllocationsDuring(simulator, 2.0), 0) << method;
    // Both laws ran (their estimates moved from θ̂(0) = 0); what the leak's branch computes is pinned by the
    // controllers' own tests, this one is about allocations.
    const auto& context = simulator.get_context();
    EXPECT_GT(classical->get_theta_hat_output().Eval(diagram->GetSubsystemContext(*classical, context)).norm(), 0.0) << method;
    EXPECT_GT(blf->get_theta_hat_output().Eval(diagram->GetSubsystemContext(*blf, context)).norm(), 0.0) << method;
  }
}

}  // namespace
}  // namespace kappa
