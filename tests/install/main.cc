// Built against an installed kappa (find_package(kappa)): the paper's loop composed by hand from the blocks,
// on the Simbody plant of the installed two_link_arm.urdf, and the same loop as kappa::diagrams builds it.
// Exits 0 when both run 2 s inside the barrier, track (‖e‖ at least halves), and end at the same ‖e‖ (to
// 1e-12); 1 otherwise. It also multiplies two dynamic matrices of its own, as a program's own Eigen code
// does: built with -march=native, that took Eigen's AVX kernels over blocks that kappa's exported Eigen
// settings once left 16-byte aligned (a segfault).

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "kappa/diagrams/paper_loop.h"
#include "kappa/diagrams/scenario.h"
#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/simbody_plant.h"
#include "kappa/systems/sources.h"

int main() try {
  using namespace kappa;
  const std::string urdf = std::string(KAPPA_URDF_DIR) + "/two_link_arm.urdf";
  const double t_final = 2.0;
  diagrams::Scenario scenario;
  scenario.urdf = urdf;
  scenario.t_final = t_final;

  DiagramBuilder b;
  auto* ref = b.AddNamedSystem("reference", std::make_unique<systems::TrajectorySource>(2, scenario.reference.AsFunction()));
  auto* ctrl = b.AddNamedSystem("controller", std::make_unique<systems::BlfAdaptiveController>(
                                                  std::make_shared<models::TwoLinkArm>(), scenario.blf_gains()));
  auto* sat = b.AddNamedSystem("saturation", systems::Saturation::PaperInput(2, scenario.design.tau_max));
  auto* plant = b.AddNamedSystem("plant", std::make_unique<systems::SimbodyPlant>(urdf));
  b.Connect(ref->get_q_d_output(), ctrl->get_q_d_input());
  b.Connect(ref->get_qdot_d_output(), ctrl->get_qdot_d_input());
  b.Connect(ref->get_qddot_d_output(), ctrl->get_qddot_d_input());
  b.Connect(plant->get_q_output(), ctrl->get_q_input());
  b.Connect(plant->get_qdot_output(), ctrl->get_qdot_input());
  b.Connect(ctrl->get_v_output(), sat->get_input_port());
  b.Connect(sat->get_output_port(), plant->get_tau_input());
  b.Connect(sat->get_output_port(), ctrl->get_tau_input());
  auto diagram = b.Build("by_hand");
  Simulator simulator(*diagram);
  auto& context = simulator.get_mutable_context();
  diagram->GetMutableSubsystemContext(*plant, context).SetContinuousState(Eigen::Vector4d(0.2, 1.8, 0, 0));
  const auto e_at = [&] {
    return ctrl->get_e_output().Eval(diagram->GetSubsystemContext(*ctrl, simulator.get_context())).norm();
  };
  simulator.Initialize();
  const double e0 = e_at();
  simulator.AdvanceTo(t_final);
  const double e_by_hand = e_at();

  auto loop = diagrams::BuildPaperLoop(scenario, diagrams::ControllerKind::kBlf);
  const diagrams::RunResult run = diagrams::RunPaperLoop(scenario, loop);
  std::printf("by hand: ||e(0)|| = %.6f, ||e(%g)|| = %.6f\n", e0, t_final, e_by_hand);
  std::printf("kappa::diagrams: %s, ||e(%g)|| = %.6f (%.1e from the loop by hand), ||r|| < kappa throughout: %s\n",
              run.completed ? "completed" : run.failure.c_str(), run.end_time, run.final_norm_e,
              std::abs(run.final_norm_e - e_by_hand),
              run.satisfied_r() ? "yes" : "no");
  const Eigen::MatrixXd a = Eigen::MatrixXd::Random(200, 200), identity = Eigen::MatrixXd::Identity(200, 200);
  const Eigen::MatrixXd product = a * identity;
  int failed = 0;
  const auto check = [&](bool ok, const char* what) {
    if (!ok) std::fprintf(stderr, "consumer: FAILED: %s\n", what);
    failed |= !ok;
  };
  check(run.completed && run.satisfied_r(), "the packaged loop completes inside the barrier");
  check(e_by_hand < 0.5 * e0, "the loop by hand tracks: ||e|| at least halves");
  check(std::abs(run.final_norm_e - e_by_hand) < 1e-12, "both loops end at the same ||e|| (to rounding)");
  check(product == a, "a dynamic matrix product of the program's own (A I = A)");
  // With KAPPA_URDF_DIR naming the installed URDFs, the default scenario's arm is the installed one (the
  // source tree it was built from is not looked in first).
  ::setenv(diagrams::Scenario::kUrdfDirVariable, KAPPA_URDF_DIR, 1);
  check(std::filesystem::equivalent(diagrams::Scenario{}.ResolvedUrdf(), urdf),
        "KAPPA_URDF_DIR finds the installed two_link_arm.urdf for the default scenario");
  return failed;
} catch (const std::exception& e) {
  std::fprintf(stderr, "consumer: error: %s\n", e.what());
  return 2;
}
