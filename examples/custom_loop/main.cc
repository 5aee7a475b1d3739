// The README's "your own diagram" example, compiled and run by ctest so that it stays true, with what a
// program around it adds: errors are reported (not aborted on), a run that fails still writes what it
// logged, and the URDF may be given. Run from the source tree: ./build/examples/custom_loop [q.csv [arm.urdf]].

#include <cstdio>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/simbody_plant.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"

int main(int argc, char** argv) try {
  using namespace kappa;
  const std::string csv = argc > 1 ? argv[1] : "q.csv";
  const std::string urdf = argc > 2 ? argv[2] : "models/urdf/two_link_arm.urdf";
  auto arm = std::make_shared<models::TwoLinkArm>();  // the controller's model: known M(q), regressor
  DiagramBuilder b;
  auto* ref = b.AddNamedSystem("reference", std::make_unique<systems::TrajectorySource>(2, systems::SinusoidalReference{}.AsFunction()));
  auto* ctrl = b.AddNamedSystem("controller", std::make_unique<systems::BlfAdaptiveController>(arm));
  auto* sat = b.AddNamedSystem("saturation", systems::Saturation::PaperInput(2, /*tau_max=*/5.0));
  auto* plant = b.AddNamedSystem("plant", std::make_unique<systems::SimbodyPlant>(urdf));
  auto* log = b.AddNamedSystem("log_q", std::make_unique<systems::VectorLogger>(2, /*period=*/0.01,
                                                                              std::vector<std::string>{"q1", "q2"}));
  b.Connect(ref->get_q_d_output(), ctrl->get_q_d_input());
  b.Connect(ref->get_qdot_d_output(), ctrl->get_qdot_d_input());
  b.Connect(ref->get_qddot_d_output(), ctrl->get_qddot_d_input());
  b.Connect(plant->get_q_output(), ctrl->get_q_input());
  b.Connect(plant->get_qdot_output(), ctrl->get_qdot_input());
  b.Connect(ctrl->get_v_output(), sat->get_input_port());
  b.Connect(sat->get_output_port(), plant->get_tau_input());
  b.Connect(sat->get_output_port(), ctrl->get_tau_input());  // saturated τ fed back: no algebraic loop
  b.Connect(plant->get_q_output(), log->get_input_port());
  auto diagram = b.Build("my_loop");
  Simulator sim(*diagram);
  diagram->GetMutableSubsystemContext(*plant, sim.get_mutable_context()).SetContinuousState(Eigen::Vector4d(0.2, 1.8, 0, 0));
  std::string failure;
  try {
    const SimulatorStatus status = sim.AdvanceTo(30.0);
    if (status.reached_termination()) failure = status.system + " stopped the run: " + status.message;
  } catch (const std::exception& e) {
    failure = e.what();  // the log keeps what was recorded up to the failure: written below all the same
  }
  log->WriteCsv(diagram->GetSubsystemContext(*log, sim.get_context()), csv);
  // The plant's own state [q, q̇], through its subsystem context: its offset in the diagram's state depends
  // on the blocks before it (the controller's 13 entries here).
  const auto x = diagram->GetSubsystemContext(*plant, sim.get_context()).get_continuous_state();
  const double t = sim.get_context().get_time();
  std::printf("q(%g) = [%.4f, %.4f] rad after %ld steps\n", t, x[0], x[1], sim.get_statistics().steps);
  if (!failure.empty()) {
    std::fprintf(stderr, "custom_loop: the run failed at t = %g s: %s\n", t, failure.c_str());
    return 1;
  }
  return 0;
} catch (const std::exception& e) {
  std::fprintf(stderr, "custom_loop: error: %s\n", e.what());
  return 2;
}
