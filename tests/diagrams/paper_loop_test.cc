#include "kappa/diagrams/paper_loop.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/diagrams/scenario.h"
#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/models/urdf_loader.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/simbody_plant.h"
#include "kappa/systems/sources.h"

namespace kappa::diagrams {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

Scenario Short(double t_final) {
  Scenario s;
  s.plant = PlantKind::kAnalytic;
  s.t_final = t_final;
  return s;
}

// What BuildPaperLoop refuses `s` with (std::invalid_argument); a failure of the test if it builds.
std::string Refusal(const Scenario& s, ControllerKind kind = ControllerKind::kBlf) {
  try {
    BuildPaperLoop(s, kind);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  ADD_FAILURE() << "BuildPaperLoop took the scenario";
  return "(built)";
}

TEST(PaperLoopTest, BothLoopsBuildWithTheExpectedBlocks) {
  const Scenario s = Short(1.0);
  auto blf = BuildPaperLoop(s, ControllerKind::kBlf);
  auto classical = BuildPaperLoop(s, ControllerKind::kClassical);
  EXPECT_NO_THROW(blf.diagram->GetSubsystemByName("saturation"));
  EXPECT_THAT([&] { classical.diagram->GetSubsystemByName("saturation"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("no subsystem named 'saturation'")));
  // q, q̇, q_d, q̇_d, e, r, τ, θ̂; the BLF controller's r₁, K_d, K₂ too.
  EXPECT_EQ(blf.loggers.size(), 11u);
  EXPECT_EQ(classical.loggers.size(), 8u);
  // The BLF loop's state: controller θ̂ (3) + r₁ (2) + K_d (4) + K₂ (4), plant (4).
  EXPECT_EQ(blf.diagram->num_continuous_states(), 17);
  EXPECT_EQ(classical.diagram->num_continuous_states(), 7);
  const std::string dot = blf.diagram->ToDot();
  EXPECT_THAT(dot, AllOf(HasSubstr("saturation"), HasSubstr("controller"), HasSubstr("<TD PORT=\"i5\">tau</TD>")));
}

TEST(PaperLoopTest, ShortRunsShowTheVerdictsOfThePaper) {
  const Scenario s = Short(5.0);
  auto blf_loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult blf = RunPaperLoop(s, blf_loop);
  ASSERT_TRUE(blf.completed) << blf.failure;
  EXPECT_TRUE(blf.satisfied_r() && blf.satisfied_q() && blf.satisfied_qdot() && blf.satisfied_tau());
  EXPECT_LE(blf.tau.max_norm, 5.0 + 1e-12);
  auto classical_loop = BuildPaperLoop(s, ControllerKind::kClassical);
  const RunResult classical = RunPaperLoop(s, classical_loop);
  ASSERT_TRUE(classical.completed) << classical.failure;
  EXPECT_FALSE(classical.satisfied_tau());
  EXPECT_GT(classical.tau.max_norm, 5.0);
  // Logged rows every 10 ms, the header naming every column.
  EXPECT_EQ(blf.rows.size(), 501u);
  EXPECT_EQ(blf.columns.front(), "t");
  EXPECT_THAT(blf.columns, ::testing::Contains("tau_2"));
  EXPECT_EQ(blf.rows.back()[0], 5.0);
}

TEST(PaperLoopTest, InitialStateOutsideTheBarrierIsRefused) {
  Scenario s = Short(1.0);
  s.q0 = Eigen::Vector2d(0.5, 2.0);
  s.qdot0 = Eigen::Vector2d(2.0, 0.0);
  // q_d(0) = [0, 2], q̇_d(0) = [0.5, 0]: r(0) = ė(0) + α e(0) = [1.5, 0] + 0.6·[0.5, 0] = [1.8, 0], outside κ = 0.5625.
  auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult run = RunPaperLoop(s, loop);
  EXPECT_FALSE(run.completed);
  EXPECT_THAT(run.failure, AllOf(HasSubstr("||r(0)|| = 1.8"), HasSubstr("kappa = 0.5625")));
  EXPECT_EQ(run.end_time, 0.0);
}

TEST(PaperLoopTest, ABarrierBreachStopsTheRunAndKeepsItsLogs) {
  // A saturation far below what the loop needs lets r drift out of its barrier.
  Scenario s = Short(20.0);
  s.design.tau_max = 0.05;
  auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult run = RunPaperLoop(s, loop);
  ASSERT_FALSE(run.completed);
  EXPECT_THAT(run.failure, AllOf(HasSubstr("barrier is breached at t = "), HasSubstr("kappa^2 = 0.31640625")));
  EXPECT_GT(run.rows.size(), 1u);
  EXPECT_LT(run.end_time, 20.0);
  EXPECT_NEAR(run.rows.back()[0], run.end_time, 0.011);
}

// The README's breach from rest at [0, 2], at a stage past the last accepted step, 2.806 s, between two
// log samples (10 ms apart): the final ‖e‖ is at that step, where θ̂ is taken, not at the sample at 2.80 s.
// Checked against q − q_d from the plant's state there and the reference's formula.
TEST(PaperLoopTest, AFailedRunsFinalErrorIsAtItsLastAcceptedStep) {
  Scenario s = Short(3.0);
  s.plant = PlantKind::kAnalytic;
  s.q0 = Eigen::Vector2d(0.0, 2.0);
  s.qdot0 = Eigen::Vector2d(0.0, 0.0);
  auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult run = RunPaperLoop(s, loop);
  ASSERT_FALSE(run.completed);
  ASSERT_TRUE(run.barrier_breach.has_value());
  EXPECT_LT(run.rows.back()[0], run.end_time) << "the last sample is before the end";
  EXPECT_EQ(run.final_e_time, run.end_time);
  // The same run driven by hand: it stops at the same step.
  auto simulator = MakePaperLoopSimulator(s, loop);
  EXPECT_THROW(simulator->AdvanceTo(s.t_final), kappa::systems::BarrierBreach);
  const Context& context = simulator->get_context();
  ASSERT_EQ(context.get_time(), run.end_time);
  const auto x = loop.diagram->GetSubsystemContext(*loop.plant, context).get_continuous_state();
  const double t = run.end_time;
  const kappa::systems::SinusoidalReference ref;
  const Eigen::Vector2d e(x[0] - ref.a[0] * std::sin(ref.w[0] * t), x[1] - ref.a[1] * std::cos(ref.w[1] * t));
  EXPECT_NEAR(run.final_norm_e, e.norm(), 1e-15);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(run.final_theta_hat[k], loop.diagram->GetSubsystemContext(*loop.controller, context).get_continuous_state()[k]);
  }
}

// The column of `name` in a run's rows.
int Column(const RunResult& run, const std::string& name) {
  const auto it = std::find(run.columns.begin(), run.columns.end(), name);
  if (it == run.columns.end()) throw std::invalid_argument("no column " + name);
  return static_cast<int>(it - run.columns.begin());
}

TEST(PaperLoopTest, TheAdaptiveStateIsLoggedAsTheControllerHoldsIt) {
  // From rest at e(0) = 0 (README): τ₁ saturates at once and r₁ = ∫ K₂ Δτ grows while ‖r‖ stays small.
  Scenario s = Short(0.3);
  s.q0 = Eigen::Vector2d(0.0, 2.0);
  s.qdot0 = Eigen::Vector2d(0.0, 0.0);
  auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult run = RunPaperLoop(s, loop);
  ASSERT_TRUE(run.completed) << run.failure;
  ASSERT_EQ(run.rows.back()[0], 0.3);
  // The last row against the controller's state at the end: θ̂ (0..2), r₁ (3, 4), K_d (5..8), K₂ (9..12).
  ASSERT_EQ(run.final_theta_hat.size(), 3);
  const auto& last = run.rows.back();
  const std::vector<std::string> state_columns{"theta_hat_1", "theta_hat_2", "theta_hat_3", "r1_1", "r1_2",
                                               "K_d_11", "K_d_21", "K_d_12", "K_d_22",
                                               "K_2_11", "K_2_21", "K_2_12", "K_2_22"};
  auto simulator = MakePaperLoopSimulator(s, loop);
  simulator->AdvanceTo(s.t_final);
  const auto x = loop.diagram->GetSubsystemContext(*loop.controller, simulator->get_context()).get_continuous_state();
  for (int k = 0; k < 13; ++k) EXPECT_EQ(last[Column(run, state_columns[k])], x[k]) << state_columns[k];
  for (int k = 0; k < 3; ++k) EXPECT_EQ(run.final_theta_hat[k], x[k]) << k;
  // The mechanism the README describes: at 0.3 s r₁ is ~33 (an independent Python RK4 of the paper's laws
  // gave 33) while ‖r‖ < 0.4, and K₂ has grown from 0 with Δτ's sign.
  const double r1 = std::hypot(last[Column(run, "r1_1")], last[Column(run, "r1_2")]);
  const double r = std::hypot(last[Column(run, "r_1")], last[Column(run, "r_2")]);
  EXPECT_GT(r1, 25.0);
  EXPECT_LT(r, 0.4);
  EXPECT_GT(std::abs(last[Column(run, "K_2_11")]), 10.0);
  // The classical controller logs θ̂ alone.
  auto classical = BuildPaperLoop(s, ControllerKind::kClassical);
  const RunResult c = RunPaperLoop(s, classical);
  EXPECT_NO_THROW(Column(c, "theta_hat_3"));
  EXPECT_THROW(Column(c, "r1_1"), std::invalid_argument);
  EXPECT_EQ(c.final_theta_hat[2], c.rows.back()[Column(c, "theta_hat_3")]);
}

// initial.theta_hat is each controller's θ̂(0), and only that: the first logged row holds it, the rest of the
// BLF controller's state starts at zero, and θ̂(0) = θ (the arm's true parameters) gives another run than 0.
TEST(PaperLoopTest, TheScenariosInitialEstimateIsEachControllersThetaHatAtTheStart) {
  Scenario s = Short(0.05);
  s.log_period = 0.01;
  s.theta_hat0 = Eigen::Vector3d(0.242, 5.3, 1.1);
  for (const ControllerKind kind : {ControllerKind::kBlf, ControllerKind::kClassical}) {
    SCOPED_TRACE(ToString(kind));
    auto loop = BuildPaperLoop(s, kind);
    auto simulator = MakePaperLoopSimulator(s, loop);
    const auto x = loop.diagram->GetSubsystemContext(*loop.controller, simulator->get_context()).get_continuous_state();
    for (int k = 0; k < 3; ++k) EXPECT_EQ(x[k], s.theta_hat0[k]) << k;
    for (Eigen::Index k = 3; k < x.size(); ++k) EXPECT_EQ(x[k], 0.0) << k;
    const RunResult run = RunPaperLoop(s, loop);
    ASSERT_TRUE(run.completed) << run.failure;
    ASSERT_EQ(run.rows.front()[0], 0.0);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(run.rows.front()[Column(run, fmt::format("theta_hat_{}", k + 1))], s.theta_hat0[k]) << k;
    }
    Scenario from_zero = s;
    from_zero.theta_hat0.setZero();
    auto other = BuildPaperLoop(from_zero, kind);
    const RunResult zero = RunPaperLoop(from_zero, other);
    ASSERT_TRUE(zero.completed) << zero.failure;
    EXPECT_GT((run.final_theta_hat - zero.final_theta_hat).norm(), 1.0);
  }
}

// The dependency check after every step (a debugging aid) changes no result: the BLF loop, whose
// controller keeps tracking terms in a cache entry and whose v is checked against its τ input each step,
// ends on the same bits, with rk4 and with dopri5 (which carries a derivative between steps).
TEST(PaperLoopTest, TheDependencyCheckAfterEveryStepChangesNoResult) {
  for (const char* integrator : {"rk4", "dopri5"}) {
    SCOPED_TRACE(integrator);
    Scenario s = Short(0.5);
    s.integrator = integrator;
    const auto run = [&](bool every_step) {
      auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
      auto simulator = MakePaperLoopSimulator(s, loop);
      simulator->set_dependency_check_every_step(every_step);
      simulator->AdvanceTo(s.t_final);
      return std::make_pair(Eigen::VectorXd(simulator->get_context().get_continuous_state()),
                            simulator->get_statistics().derivative_evaluations);
    };
    const auto plain = run(false), checked = run(true);
    EXPECT_EQ(plain.first, checked.first);
    EXPECT_GT(plain.second, 0);
  }
}

TEST(PaperLoopTest, ProgressReportsDoNotChangeTheSteps) {
  // 1.0007 s at 1 ms: 1000 full steps and one of 0.7 ms. Progress reports used to split the run into 20
  // AdvanceTo calls, cutting a step short at each boundary off the grid (1020 steps).
  Scenario s = Short(1.0007);
  auto loop = BuildPaperLoop(s, ControllerKind::kClassical);
  std::vector<double> reports;
  const RunResult run = RunPaperLoop(s, loop, [&](double t) { reports.push_back(t); });
  ASSERT_TRUE(run.completed) << run.failure;
  EXPECT_EQ(run.stats.steps, 1001);
  EXPECT_EQ(run.end_time, 1.0007);
  // About every 5% of the horizon, in order, the last at the end.
  EXPECT_GE(reports.size(), 19u);
  EXPECT_LE(reports.size(), 21u);
  EXPECT_TRUE(std::is_sorted(reports.begin(), reports.end()));
  EXPECT_EQ(reports.back(), 1.0007);
}

TEST(PaperLoopTest, FinalErrorIsAtTheEndAndTheRmsIsOverEveryStepWhateverTheLogging) {
  // Logs every 0.7 s end at 4.9 of 5 s; with a sample at 5 (period 1) the logger itself records e(5).
  Scenario coarse = Short(5.0), aligned = Short(5.0), per_step = Short(5.0);
  coarse.log_period = 0.7;
  aligned.log_period = 1.0;
  per_step.log_period = 0;
  auto coarse_loop = BuildPaperLoop(coarse, ControllerKind::kClassical);
  auto aligned_loop = BuildPaperLoop(aligned, ControllerKind::kClassical);
  auto per_step_loop = BuildPaperLoop(per_step, ControllerKind::kClassical);
  const RunResult a = RunPaperLoop(coarse, coarse_loop), b = RunPaperLoop(aligned, aligned_loop);
  const RunResult c = RunPaperLoop(per_step, per_step_loop);
  ASSERT_TRUE(a.completed && b.completed && c.completed);
  ASSERT_EQ(b.rows.back()[0], 5.0);
  const double e1 = b.rows.back()[9], e2 = b.rows.back()[10];  // columns t, q(2), qdot(2), q_d(2), qdot_d(2), e(2)
  ASSERT_EQ(b.columns[9], "e_1");
  EXPECT_NEAR(a.final_norm_e, std::hypot(e1, e2), 1e-12);
  EXPECT_NEAR(b.final_norm_e, std::hypot(e1, e2), 1e-15);
  // The RMS is the e monitor's, over the same 1 ms steps in all three: the same number (from the logs'
  // samples it moved with the logging period, by 1.6e-5 between 10 ms and every step). To the bit where
  // the logging times are the grid's; the steps that end at k·0.7 (2.0999999999999996 for 2.1) move by
  // an ulp.
  EXPECT_EQ(b.rms_norm_e, c.rms_norm_e);
  EXPECT_NEAR(a.rms_norm_e, c.rms_norm_e, 1e-15 * c.rms_norm_e);
  // It is the trapezoidal mean of ‖e‖² over the steps: recomputed from the per-step log's rows.
  double integral = 0;
  const auto e_squared = [](const std::vector<double>& row) { return row[9] * row[9] + row[10] * row[10]; };
  for (size_t k = 1; k < c.rows.size(); ++k) {
    integral += 0.5 * (e_squared(c.rows[k]) + e_squared(c.rows[k - 1])) * (c.rows[k][0] - c.rows[k - 1][0]);
  }
  ASSERT_EQ(c.rows.size(), 5001u);
  EXPECT_NEAR(c.rms_norm_e, std::sqrt(integral / 5.0), 1e-14 * c.rms_norm_e);
  // dopri5's uneven steps against rk4's 1 ms: the same RMS over time to 0.2%.
  Scenario adaptive = Short(5.0);
  adaptive.integrator = "dopri5";
  auto adaptive_loop = BuildPaperLoop(adaptive, ControllerKind::kClassical);
  const RunResult d = RunPaperLoop(adaptive, adaptive_loop);
  ASSERT_TRUE(d.completed);
  EXPECT_NEAR(d.rms_norm_e / c.rms_norm_e, 1.0, 2e-3);
  EXPECT_TRUE(c.has_tracking && d.has_tracking);
}

TEST(ScenarioTest, RelativeUrdfIsFoundNextToTheScenarioFile) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / fmt::format("kappa_scenario_{}", ::getpid());
  fs::create_directories(dir / "arms");
  fs::copy_file(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf", dir / "arms" / "mine.urdf",
                fs::copy_options::overwrite_existing);
  std::ofstream(dir / "scenario.json") << R"({"plant": {"urdf": "arms/mine.urdf"}})";
  const Scenario s = ReadScenarioFile((dir / "scenario.json").string());
  EXPECT_EQ(s.ResolvedUrdf(), (dir / "arms" / "mine.urdf").string());
  // Made absolute on reading: a printed scenario (--print-scenario, report.json) names the same file.
  EXPECT_EQ(s.urdf, (dir / "arms" / "mine.urdf").string());
  EXPECT_THAT(ScenarioToJson(s), HasSubstr((dir / "arms" / "mine.urdf").string()));
  // Not next to it (nor in the working directory): the source tree's bundled arms.
  std::ofstream(dir / "bundled.json") << R"({"plant": {"urdf": "models/urdf/two_link_arm.urdf"}})";
  EXPECT_EQ(ReadScenarioFile((dir / "bundled.json").string()).ResolvedUrdf(),
            (fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf").string());
  fs::remove_all(dir);
}

// An installed kappa's URDFs (KAPPA_URDF_DIR, share/kappa/urdf): after the working directory, before the
// source tree, with the bundled arms' names (models/urdf/...) looked for there by their file name.
TEST(ScenarioTest, TheInstalledUrdfFolderIsLookedInBeforeTheSourceTree) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / fmt::format("kappa_urdf_dir_{}", ::getpid());
  fs::create_directories(dir / "installed");
  fs::create_directories(dir / "work" / "models" / "urdf");
  for (const char* name : {"two_link_arm.urdf", "mine.urdf"}) {
    fs::copy_file(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf", dir / "installed" / name,
                  fs::copy_options::overwrite_existing);
  }
  // The variable (as the caller had it) and the working directory are restored however the test ends.
  struct Restore {
    fs::path cwd = fs::current_path();
    const char* before = std::getenv(Scenario::kUrdfDirVariable);
    std::string value = before != nullptr ? before : "";
    bool was_set = before != nullptr;
    ~Restore() {
      if (was_set) {
        ::setenv(Scenario::kUrdfDirVariable, value.c_str(), 1);
      } else {
        ::unsetenv(Scenario::kUrdfDirVariable);
      }
      fs::current_path(cwd);
    }
  } restore;
  fs::current_path(dir / "work");
  const auto resolved = [](const std::string& urdf) {
    Scenario s;
    s.urdf = urdf;
    return s.ResolvedUrdf();
  };
  const std::string source_arm = (fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf").string();
  ASSERT_EQ(::unsetenv(Scenario::kUrdfDirVariable), 0);
  EXPECT_EQ(Scenario{}.ResolvedUrdf(), source_arm);
  EXPECT_THAT([&] { resolved("mine.urdf"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("('" + (dir / "work").string() +
                                                             "') (KAPPA_URDF_DIR is not set) and in kappa's source tree")));

  ASSERT_EQ(::setenv(Scenario::kUrdfDirVariable, (dir / "installed").c_str(), 1), 0);
  // The default scenario's arm, and one of the user's, from the installed folder.
  EXPECT_EQ(Scenario{}.ResolvedUrdf(), (dir / "installed" / "two_link_arm.urdf").string());
  EXPECT_EQ(resolved("mine.urdf"), (dir / "installed" / "mine.urdf").string());
  EXPECT_EQ(resolved("./models/urdf/mine.urdf"), (dir / "installed" / "mine.urdf").string());
  // A relative folder is the working directory's, and the path found is absolute all the same.
  ASSERT_EQ(::setenv(Scenario::kUrdfDirVariable, "../installed/", 1), 0);
  EXPECT_EQ(resolved("mine.urdf"), (dir / "installed" / "mine.urdf").string());
  ASSERT_EQ(::setenv(Scenario::kUrdfDirVariable, (dir / "installed").c_str(), 1), 0);
  // A bundled name the installed folder lacks falls through to the source tree; a name in neither names both.
  EXPECT_EQ(resolved("models/urdf/spatial_arm.urdf"), (fs::path(KAPPA_SOURCE_DIR) / "models/urdf/spatial_arm.urdf").string());
  EXPECT_THAT([&] { resolved("models/urdf/absent.urdf"); },
              ThrowsMessage<std::invalid_argument>(AllOf(
                  HasSubstr("in KAPPA_URDF_DIR ('" + (dir / "installed" / "absent.urdf").string() + "')"),
                  HasSubstr("kappa's source tree"))));
  // The working directory comes first.
  fs::copy_file(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf", dir / "work" / "models" / "urdf" / "two_link_arm.urdf");
  EXPECT_EQ(Scenario{}.ResolvedUrdf(), (dir / "work" / "models" / "urdf" / "two_link_arm.urdf").string());
  // An empty variable is as if unset.
  ASSERT_EQ(::setenv(Scenario::kUrdfDirVariable, "", 1), 0);
  EXPECT_THAT([&] { resolved("mine.urdf"); }, ThrowsMessage<std::invalid_argument>(HasSubstr("(KAPPA_URDF_DIR is not set)")));
  fs::current_path(restore.cwd);
  fs::remove_all(dir);
}

// blf_gains() derives κ from the constraints, and names a bad one by its scenario field even when called
// without Validate.
TEST(ScenarioTest, BlfGainsNameTheScenariosFields) {
  Scenario s;
  EXPECT_NEAR(s.blf_gains().kappa, 0.5625, 1e-15);
  s.design.beta1 = 3.0;
  EXPECT_NEAR(s.blf_gains().kappa, 0.375, 1e-15);
  s.design.alpha2 = s.design.beta2;
  EXPECT_THAT([&] { s.blf_gains(); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("scenario: the design's bounds leave no barrier"),
                                                         HasSubstr("constraints.alpha2 = 2.1"))));
  s.design.alpha2 = 0.6;
  s.design.tau_max = -1;
  EXPECT_THAT([&] { s.blf_gains(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("scenario: 'constraints.tau_max' must be > 0")));
}

TEST(ScenarioTest, DtIsCheckedAgainstTheHorizonForFixedStepIntegratorsOnly) {
  Scenario s = Short(5e-4);
  EXPECT_THAT([&] { s.Validate(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("'simulation.dt' (0.001) exceeds")));
  s.integrator = "dopri5";
  EXPECT_NO_THROW(s.Validate());
}

// max_step applies to error control only: a fixed-step scenario with max_step 1e-13 is valid (it was
// refused naming a field that does not apply to rk4).
TEST(ScenarioTest, MaxStepIsCheckedForErrorControlledIntegratorsOnly) {
  Scenario s;
  s.max_step = 1e-13;
  EXPECT_NO_THROW(s.Validate());
  s.integrator = "bs3";
  EXPECT_THAT([&] { s.Validate(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("'simulation.max_step' must be >= 1e-12 s")));
}

// Logging at k·log_period between fixed steps cut the steps short; whole multiples pass whatever their
// rounding (0.3 / 0.1 is 2.9999999999999996), and a near-multiple off by more than rounding does not.
TEST(ScenarioTest, LogPeriodIsAWholeMultipleOfAFixedStep) {
  Scenario s;
  s.t_final = 1000;
  for (const auto& [log_period, dt] : std::vector<std::pair<double, double>>{
           {0.01, 1e-3}, {0.01, 1e-4}, {0.3, 0.1}, {0.7, 0.1}, {1.0, 1.0 / 3.0}, {100.0, 1e-4}, {0.03, 0.003}}) {
    s.log_period = log_period;
    s.dt = dt;
    EXPECT_NO_THROW(s.Validate()) << log_period << " / " << dt;
  }
  for (const auto& [log_period, dt] : std::vector<std::pair<double, double>>{
           {0.01, 0.003}, {0.0015, 1e-3}, {1e-4, 1e-3}, {100.0000001, 1e-4}}) {
    s.log_period = log_period;
    s.dt = dt;
    EXPECT_THAT([&] { s.Validate(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("must be a whole multiple")))
        << log_period << " / " << dt;
  }
  // Every step, or an error-controlled integrator: any period (100 s at 1e-4 s: 1e6 samples, within the cap).
  s.t_final = 100;
  s.log_period = 0;
  EXPECT_NO_THROW(s.Validate());
  s.log_period = 0.0015;
  s.integrator = "dopri5";
  EXPECT_NO_THROW(s.Validate());
}

TEST(ScenarioTest, JsonRoundTripKeepsEveryField) {
  Scenario s;
  s.q0 = Eigen::Vector2d(0.1, 1.9);
  s.blf_Gamma(0, 1) = s.blf_Gamma(1, 0) = 0.5;
  s.integrator = "dopri5";
  s.plant = PlantKind::kAnalytic;
  s.log_period = 0;
  s.witness_localization = false;
  const Scenario back = ReadScenarioJson(ScenarioToJson(s), "roundtrip");
  Scenario vertical;
  vertical.gravity = Eigen::Vector3d(0, -9.81, 0.5);
  EXPECT_EQ(ReadScenarioJson(ScenarioToJson(vertical), "roundtrip").gravity, vertical.gravity);
  EXPECT_EQ(back.q0, s.q0);
  EXPECT_EQ(back.blf_Gamma, s.blf_Gamma);
  EXPECT_EQ(back.integrator, "dopri5");
  EXPECT_EQ(back.plant, PlantKind::kAnalytic);
  EXPECT_EQ(back.log_period, 0.0);
  EXPECT_FALSE(back.witness_localization);
  EXPECT_TRUE(Scenario{}.witness_localization);
  EXPECT_EQ(ScenarioToJson(back), ScenarioToJson(s));
}

// Sensor noise and an actuator lag (not in the paper): read, printed and read back; off by default, and a
// noise period or lag that only matters when on is not checked against dt then.
TEST(ScenarioTest, SensorNoiseAndActuatorLagRoundTrip) {
  const Scenario defaults;
  EXPECT_EQ(defaults.q_noise, 0.0);
  EXPECT_EQ(defaults.qdot_noise, 0.0);
  EXPECT_EQ(defaults.actuator_time_constant, 0.0);
  const Scenario s = ReadScenarioJson(
      R"({"sensors": {"q_noise": 1e-4, "qdot_noise": 2e-3, "noise_period": 0.002, "noise_seed": 18446744073709551615},
          "actuator": {"time_constant": 0.005}})",
      "noise.json");
  EXPECT_EQ(s.q_noise, 1e-4);
  EXPECT_EQ(s.qdot_noise, 2e-3);
  EXPECT_EQ(s.noise_period, 0.002);
  EXPECT_EQ(s.noise_seed, 18446744073709551615u);
  EXPECT_EQ(s.actuator_time_constant, 0.005);
  const Scenario back = ReadScenarioJson(ScenarioToJson(s), "roundtrip");
  EXPECT_EQ(back.noise_seed, s.noise_seed);
  EXPECT_EQ(ScenarioToJson(back), ScenarioToJson(s));
  EXPECT_THAT(ScenarioToJson(defaults), AllOf(HasSubstr("\"sensors\""), HasSubstr("\"actuator\"")));
  // The σ-modifications, each controller's, into their gains.
  const Scenario leaky = ReadScenarioJson(R"({"blf": {"sigma": 0.1}, "classical": {"sigma": 0.02}})", "sigma.json");
  EXPECT_EQ(leaky.blf_gains().sigma, 0.1);
  EXPECT_EQ(leaky.classical_gains().sigma, 0.02);
  EXPECT_EQ(defaults.blf_gains().sigma, 0.0);
  EXPECT_EQ(ReadScenarioJson(ScenarioToJson(leaky), "roundtrip").classical_sigma, 0.02);
  // A period that is no multiple of dt is of no concern without noise.
  EXPECT_NO_THROW(ReadScenarioJson(R"({"sensors": {"noise_period": 0.0015}})", "quiet.json"));
}

// Off, the loop has no noise or lag block (the paper's loop, as before); on, the controllers see q + noise
// and the plant gets the lag's torque, which is what is logged and monitored: it starts at 0 whatever the
// controller asks, and never exceeds the saturation's bound.
TEST(PaperLoopTest, SensorNoiseAndAnActuatorLagAreInTheLoopOnlyWhenAsked) {
  Scenario s = Short(2.0);
  auto plain = BuildPaperLoop(s, ControllerKind::kBlf);
  for (const char* name : {"sensor_noise", "actuator", "q_sensor"}) {
    EXPECT_THROW(plain.diagram->GetSubsystemByName(name), std::invalid_argument) << name;
  }
  EXPECT_EQ(plain.diagram->num_continuous_states(), 17);
  const RunResult plain_run = RunPaperLoop(s, plain);
  ASSERT_TRUE(plain_run.completed) << plain_run.failure;

  s.q_noise = 1e-4;
  s.qdot_noise = 1e-3;
  s.actuator_time_constant = 0.005;
  auto noisy = BuildPaperLoop(s, ControllerKind::kBlf);
  for (const char* name : {"sensor_noise", "sensor_noise_split", "q_sensor", "qdot_sensor", "actuator"}) {
    EXPECT_NO_THROW(noisy.diagram->GetSubsystemByName(name)) << name;
  }
  EXPECT_EQ(noisy.diagram->num_continuous_states(), 17 + 2);  // the lag's two torques
  const RunResult run = RunPaperLoop(s, noisy);
  ASSERT_TRUE(run.completed) << run.failure;
  EXPECT_TRUE(run.satisfied_r() && run.satisfied_q() && run.satisfied_qdot() && run.satisfied_tau());
  EXPECT_LE(run.tau.max_norm, s.design.tau_max);
  const auto column = [&](const RunResult& r, const std::string& name) {
    const auto it = std::find(r.columns.begin(), r.columns.end(), name);
    EXPECT_NE(it, r.columns.end()) << name;
    return static_cast<size_t>(it - r.columns.begin());
  };
  // τ at t = 0: the lag's, 0; without it the saturation's, not 0. With the lag the commanded torque is logged
  // too, last (every other column keeps its place).
  EXPECT_EQ(run.rows.front()[column(run, "tau_1")], 0.0);
  EXPECT_NE(plain_run.rows.front()[column(plain_run, "tau_1")], 0.0);
  EXPECT_EQ(run.columns.back(), "tau_c_2");
  EXPECT_EQ(std::vector<std::string>(run.columns.begin(), run.columns.end() - 2), plain_run.columns);
  EXPECT_EQ(std::count(plain_run.columns.begin(), plain_run.columns.end(), "tau_c_1"), 0);
  EXPECT_NE(run.rows.front()[column(run, "tau_c_1")], 0.0);
  // A lag of a signal stays within its range: each applied τ_i within the commanded τ_c,i's extremes.
  for (const char* joint : {"1", "2"}) {
    double lo = 0, hi = 0, applied_lo = 0, applied_hi = 0;  // τ(0) = 0
    for (const auto& row : run.rows) {
      lo = std::min(lo, row[column(run, std::string("tau_c_") + joint)]);
      hi = std::max(hi, row[column(run, std::string("tau_c_") + joint)]);
      applied_lo = std::min(applied_lo, row[column(run, std::string("tau_") + joint)]);
      applied_hi = std::max(applied_hi, row[column(run, std::string("tau_") + joint)]);
    }
    EXPECT_GE(applied_lo, lo) << joint;
    EXPECT_LE(applied_hi, hi) << joint;
    EXPECT_GT(applied_hi - applied_lo, 0.5 * (hi - lo)) << joint;  // and follows it
  }
  // The logged q is the plant's: at t = 0 both runs log q(0) exactly, while the controllers' e already
  // differ (one of them saw noise).
  EXPECT_EQ(run.rows.front()[column(run, "q_1")], s.q0[0]);
  EXPECT_NE(run.rows.front()[column(run, "e_1")], plain_run.rows.front()[column(plain_run, "e_1")]);
  // Small noise and a short lag change the tracking little.
  EXPECT_NEAR(run.final_norm_e, plain_run.final_norm_e, 0.02);
  EXPECT_NE(run.final_norm_e, plain_run.final_norm_e);
  EXPECT_EQ(run.stats.discrete_updates, plain_run.stats.discrete_updates + 2001);  // a draw every ms, 0 … 2 s
}

// The motors' effort limits (the URDF's <limit effort>, 5 N·m per joint on the paper's arm) clamp what the
// plant receives: the classical controller, which asks for up to 13.96 N·m, then drives the arm with at most
// 5 N·m per joint, and its torque is logged as tau_c; the BLF's saturation (±3.54 N·m) never reaches them, so
// its run is the same step for step. The analytic plant, with no URDF, is refused.
TEST(PaperLoopTest, EffortLimitsClampTheTorqueThePlantReceives) {
  Scenario s = Short(1.0);
  s.plant = PlantKind::kSimbody;
  s.log_period = 0;
  const auto column = [](const RunResult& r, const std::string& name) {
    const auto it = std::find(r.columns.begin(), r.columns.end(), name);
    EXPECT_NE(it, r.columns.end()) << name;
    return static_cast<size_t>(it - r.columns.begin());
  };
  auto free_loop = BuildPaperLoop(s, ControllerKind::kClassical);
  const RunResult free_run = RunPaperLoop(s, free_loop);
  ASSERT_TRUE(free_run.completed) << free_run.failure;
  EXPECT_GT(free_run.tau.max_norm, 10.0);
  s.actuator_effort_limits = true;
  auto clamped_loop = BuildPaperLoop(s, ControllerKind::kClassical);
  EXPECT_NO_THROW(clamped_loop.diagram->GetSubsystemByName("effort_limits"));
  const RunResult clamped = RunPaperLoop(s, clamped_loop);
  ASSERT_TRUE(clamped.completed) << clamped.failure;
  double largest_applied = 0, largest_commanded = 0;
  for (const auto& row : clamped.rows) {
    for (const char* joint : {"1", "2"}) {
      largest_applied = std::max(largest_applied, std::abs(row[column(clamped, std::string("tau_") + joint)]));
      largest_commanded = std::max(largest_commanded, std::abs(row[column(clamped, std::string("tau_c_") + joint)]));
    }
  }
  EXPECT_EQ(largest_applied, 5.0);  // reached, exactly, and never passed
  EXPECT_GT(largest_commanded, 5.0);
  EXPECT_LE(clamped.tau.max_norm, 5.0 * std::sqrt(2.0) * (1 + 1e-15));
  ASSERT_TRUE(clamped.urdf_limits.has_value());
  EXPECT_FALSE(clamped.urdf_limits->tau.violated());
  ASSERT_TRUE(free_run.urdf_limits.has_value());
  EXPECT_TRUE(free_run.urdf_limits->tau.violated());
  EXPECT_EQ(clamped.columns.back(), "tau_c_2");
  EXPECT_GT(clamped.stats.witness_triggers, 0);  // the clamp's corners, located

  s.actuator_effort_limits = false;
  auto blf_loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult blf = RunPaperLoop(s, blf_loop);
  s.actuator_effort_limits = true;
  auto blf_clamped_loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult blf_clamped = RunPaperLoop(s, blf_clamped_loop);
  ASSERT_TRUE(blf.completed && blf_clamped.completed);
  ASSERT_EQ(blf.rows.size(), blf_clamped.rows.size());
  for (size_t k = 0; k < blf.rows.size(); ++k) {
    for (const char* name : {"q_1", "q_2", "tau_1", "tau_2", "theta_hat_1"}) {
      ASSERT_EQ(blf.rows[k][column(blf, name)], blf_clamped.rows[k][column(blf_clamped, name)]) << name << " row " << k;
    }
  }

  s.plant = PlantKind::kAnalytic;
  EXPECT_THAT([&] { s.Validate(); }, ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr(
                                         "'actuator.effort_limits' clamps the plant's torque to its URDF's <limit "
                                         "effort>, and 'plant.model' 'analytic' has no URDF")));
  const Scenario read = ReadScenarioJson(R"({"actuator": {"effort_limits": true}})", "effort.json");
  EXPECT_TRUE(read.actuator_effort_limits);
  EXPECT_TRUE(ReadScenarioJson(ScenarioToJson(read), "roundtrip").actuator_effort_limits);
  EXPECT_FALSE(Scenario{}.actuator_effort_limits);
  EXPECT_THAT([] { ReadScenarioJson(R"({"actuator": {"effort_limits": "yes"}})", "effort.json"); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("actuator.effort_limits")));
}

// Joint stops: into the scenario and its JSON, refused where they cannot act or be integrated (the analytic
// plant has no URDF; euler follows no oscillation; a dissipation without a stiffness), and with rk4 refused
// when the contact's oscillation is faster than the step can follow, naming a stiffness and a dt that pass.
// The paper's runs never reach the arm's ±π limits: with stops their logs are the same.
TEST(PaperLoopTest, JointStopsAreInTheScenarioAndTheStepMustFollowThem) {
  Scenario s = Short(0.5);
  s.plant = PlantKind::kSimbody;
  const Scenario read = ReadScenarioJson(R"({"plant": {"stop_stiffness": 1e4, "stop_dissipation": 0.5}})", "stops.json");
  EXPECT_EQ(read.stop_stiffness, 1e4);
  EXPECT_EQ(read.stop_dissipation, 0.5);
  EXPECT_EQ(ScenarioToJson(ReadScenarioJson(ScenarioToJson(read), "roundtrip")), ScenarioToJson(read));
  EXPECT_EQ(Scenario{}.stop_stiffness, 0.0);
  const auto refused = [](Scenario bad, const std::string& expected) {
    EXPECT_THAT([&] { bad.Validate(); }, ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr(expected)));
  };
  Scenario bad = s;
  bad.stop_stiffness = -1;
  refused(bad, "'plant.stop_stiffness' must be >= 0 and finite (0 = no joint stops), got -1");
  bad.stop_stiffness = 0;
  bad.stop_dissipation = 1;
  refused(bad, "'plant.stop_dissipation' = 1 acts only in a stop, and 'plant.stop_stiffness' is 0");
  bad = s;
  bad.stop_stiffness = 1e4;
  bad.plant = PlantKind::kAnalytic;
  refused(bad, "'plant.model' 'analytic' has no URDF");
  bad.plant = PlantKind::kSimbody;
  bad.integrator = "euler";
  refused(bad, "'simulation.integrator' 'euler' amplifies every undamped oscillation");

  s.log_period = 0;
  auto free_loop = BuildPaperLoop(s, ControllerKind::kClassical);
  const RunResult free_run = RunPaperLoop(s, free_loop);
  s.stop_stiffness = 1e4;
  s.stop_dissipation = 1;
  auto stopped_loop = BuildPaperLoop(s, ControllerKind::kClassical);
  const RunResult stopped = RunPaperLoop(s, stopped_loop);
  ASSERT_TRUE(free_run.completed && stopped.completed);
  EXPECT_EQ(free_run.rows, stopped.rows);

  s.stop_stiffness = 1e8;
  const std::string message = Refusal(s);
  EXPECT_THAT(message, AllOf(HasSubstr("'plant.stop_stiffness' = 100000000 (N·m/rad, or N/m) is too stiff for 'rk4' "
                                       "at 'simulation.dt' = 0.001 s"),
                             HasSubstr("rk4 follows at most 2546 rad/s (90% of its bound 2.83 / dt)")));
  std::smatch stiffness, dt;
  ASSERT_TRUE(std::regex_search(message, stiffness, std::regex("to at most ([0-9.e+-]+),"))) << message;
  ASSERT_TRUE(std::regex_search(message, dt, std::regex("a dt of ([0-9.e+-]+) s \\(dt / "))) << message;
  s.stop_stiffness = std::stod(stiffness[1]);
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kBlf)) << s.stop_stiffness;
  s.stop_stiffness = 1.1 * std::stod(stiffness[1]);
  EXPECT_THROW(BuildPaperLoop(s, ControllerKind::kBlf), std::invalid_argument);
  s.stop_stiffness = 1e8;
  s.dt = std::stod(dt[1]);
  s.log_period = 0.01;  // the refused dt's multiple, and the suggested one's
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kBlf)) << s.dt;
  // A stiffness the eigensolver overflows on is refused too (it slipped through as a frequency of 0).
  s.dt = 1e-3;
  s.stop_stiffness = 5e307;
  EXPECT_THAT([&] { BuildPaperLoop(s, ControllerKind::kBlf); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  HasSubstr("'plant.stop_stiffness' = 5e+307 (N·m/rad, or N/m) is too large to compute with")));
  s.integrator = "dopri5";
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kBlf));
}

// The step checks' suggestions against closed forms, on one pin of inertia I = 0.22 kg m^2 about its axis
// (damping D = 0.5, friction F = 0.7, limits ±0.5): its rate (D + F / v_s) / I is under 90% of RK4's real bound
// 2.785 / dt for v_s ≥ F / (0.9 · 2.785 / dt · I − D), and its stop's frequency √(k / I) under 90% of 2√2 / dt
// for k ≤ I (0.9 · 2√2 / dt)². Each suggestion is that value rounded to three digits the way that passes.
TEST(PaperLoopTest, TheStepChecksSuggestTheClosedFormsLimits) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / fmt::format("kappa_pin_step_{}", ::getpid());
  fs::create_directories(dir);
  std::ofstream(dir / "pin.urdf") << R"(<robot name="pin"><link name="world"/>
      <joint name="hinge" type="revolute"><parent link="world"/><child link="body"/><axis xyz="0 0 1"/>
      <limit lower="-0.5" upper="0.5" effort="10" velocity="10"/><dynamics damping="0.5" friction="0.7"/></joint>
      <link name="body"><inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link></robot>)";
  Scenario s = Short(0.1);
  s.SetNumJoints(1);
  s.plant = PlantKind::kSimbody;
  s.urdf = (dir / "pin.urdf").string();
  s.q0 = Eigen::VectorXd::Zero(1);
  const double I = 0.22, D = 0.5, F = 0.7;
  const auto message = [&] { return Refusal(s, ControllerKind::kClassical); };
  const auto number_after = [](const std::string& text, const std::string& before) {
    std::smatch match;
    EXPECT_TRUE(std::regex_search(text, match, std::regex(before + "([0-9.e+-]+)"))) << text;
    return match.size() > 1 ? std::stod(match[1]) : 0.0;
  };
  s.friction_velocity = 1e-4;
  const double v_min = F / (0.9 * 2.785 / s.dt * I - D);
  const double v_suggested = number_after(message(), "raise 'plant.friction_velocity' to at least ");
  EXPECT_GE(v_suggested, v_min);
  EXPECT_LE(v_suggested, v_min * 1.01);
  EXPECT_NEAR(number_after(message(), "with a rate of "), (D + F / 1e-4) / I, 1e-3 * (D + F / 1e-4) / I);
  // An F / v_s that overflows is named as the scenario's field also where the controllers' model (the URDF's,
  // built first) meets it.
  s.friction_velocity = 1e-320;
  EXPECT_THAT(Refusal(s), AllOf(HasSubstr("joint 'hinge''s <dynamics friction> 0.7 / v_s overflows"),
                                HasSubstr("(the scenario's 'plant.friction_velocity')")));
  s.friction_velocity = 1e-2;
  s.stop_stiffness = 1e7;
  const double k_max = I * std::pow(0.9 * 2 * std::sqrt(2.0) / s.dt, 2);
  const double k_suggested = number_after(message(), "lower 'plant.stop_stiffness' to at most ");
  EXPECT_LE(k_suggested, k_max);
  EXPECT_GE(k_suggested, k_max * 0.99);
  EXPECT_NEAR(number_after(message(), "oscillates at up to "), std::sqrt(1e7 / I), 1e-3 * std::sqrt(1e7 / I));
  // A damping alone too fast for the step is blamed on the damping (with friction or without), not on v_s.
  std::ofstream(dir / "pin.urdf", std::ios::trunc) << R"(<robot name="pin"><link name="world"/>
      <joint name="hinge" type="revolute"><parent link="world"/><child link="body"/><axis xyz="0 0 1"/>
      <limit lower="-0.5" upper="0.5" effort="10" velocity="10"/><dynamics damping="800"/></joint>
      <link name="body"><inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link></robot>)";
  s.stop_stiffness = 0;
  EXPECT_THAT(message(), AllOf(HasSubstr("damps its joints (<dynamics damping>) so strongly that the plant's rate "
                                         "reaches 3636 1/s"),
                               HasSubstr("take a dt of 0.0005 s (dt / 2")));
  fs::remove_all(dir);
}

// The README's noise limit: the paper's laws have no robust modification, so noise on q̇ makes the estimates
// drift. At σ_q̇ = 0.04 rad/s (σ_q = 1e-3 rad) the BLF run completes; at 0.05 rad/s f̂d₁ drifts far past the
// arm's 5.3 and the run breaches the barrier near 16 s, while the classical controller completes.
TEST(PaperLoopTest, NoiseOnQdotMakesTheBlfEstimatesDriftUntilTheBarrierBreaks) {
  Scenario s = Short(30.0);
  s.q_noise = 1e-3;
  s.qdot_noise = 0.04;
  auto quiet = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult held = RunPaperLoop(s, quiet);
  EXPECT_TRUE(held.completed) << held.failure;
  EXPECT_LT(held.r.max_norm, s.design.kappa());
  s.qdot_noise = 0.05;
  auto noisy = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult drifted = RunPaperLoop(s, noisy);
  EXPECT_FALSE(drifted.completed);
  ASSERT_TRUE(drifted.barrier_breach.has_value()) << drifted.failure;
  EXPECT_GT(drifted.barrier_breach->time, 15.0);
  EXPECT_LT(drifted.barrier_breach->time, 17.5);
  EXPECT_GT(drifted.final_theta_hat[1], 20.0);  // f̂d₁; the arm's fd1 is 5.3
  auto classical = BuildPaperLoop(s, ControllerKind::kClassical);
  EXPECT_TRUE(RunPaperLoop(s, classical).completed);
  // A σ-modification (not in the paper) bounds the drift: at σ = 0.1 the same noise leaves the run inside its
  // barrier, at the price of a bias (f̂d₁ is pulled toward 0, far below the arm's 5.3).
  s.blf_sigma = 0.1;
  auto leaky = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult bounded = RunPaperLoop(s, leaky);
  EXPECT_TRUE(bounded.completed) << bounded.failure;
  EXPECT_LT(bounded.r.max_norm, s.design.kappa());
  EXPECT_LT(bounded.final_theta_hat[1], 2.0);
}

// The BLF loop from its default start leaves τ₁'s saturation once in the first second (at t = 0.394 s):
// located, that is a step of its own; without localization the steps are rk4's 1 ms alone, as in a loop
// written by hand, and the run differs from the located one by the corner's smearing only.
TEST(PaperLoopTest, WitnessLocalizationOffKeepsTheFixedStepsAlone) {
  Scenario located = Short(1.0), plain = Short(1.0);
  plain.witness_localization = false;
  auto located_loop = BuildPaperLoop(located, ControllerKind::kBlf);
  auto plain_loop = BuildPaperLoop(plain, ControllerKind::kBlf);
  const RunResult a = RunPaperLoop(located, located_loop), b = RunPaperLoop(plain, plain_loop);
  ASSERT_TRUE(a.completed && b.completed);
  EXPECT_EQ(a.stats.witness_triggers, 1);
  EXPECT_EQ(a.stats.steps, 1001);
  EXPECT_EQ(b.stats.witness_triggers, 0);
  EXPECT_EQ(b.stats.steps, 1000);
  EXPECT_EQ(b.stats.derivative_evaluations, 4000);
  // The same loop: the final θ̂ apart by far less than it moved, but not equal (the corner was smeared).
  const double apart = (a.final_theta_hat - b.final_theta_hat).cwiseAbs().maxCoeff();
  EXPECT_GT(apart, 0.0);
  EXPECT_LT(apart, 1e-6 * a.final_theta_hat.cwiseAbs().maxCoeff());
}

TEST(ScenarioTest, PartialFilesKeepDefaultsAndMatricesHaveShortForms) {
  const Scenario s = ReadScenarioJson(R"({"blf": {"K1": 4, "Gamma": [1, 2, 3]}, "initial": {"q": [0.1, 1.9]}})", "partial");
  EXPECT_EQ(s.blf_K1, 4 * Eigen::MatrixXd::Identity(2, 2));
  EXPECT_EQ(s.blf_Gamma, Eigen::Vector3d(1, 2, 3).asDiagonal().toDenseMatrix());
  EXPECT_EQ(s.q0, Eigen::Vector2d(0.1, 1.9));
  EXPECT_EQ(s.design.tau_max, 5.0);
  EXPECT_EQ(s.t_final, 30.0);
}

TEST(ScenarioTest, BadFilesNameTheFieldAndTheValue) {
  const std::pair<const char*, const char*> cases[] = {
      {R"({"blf": {"Gama": 1}})", "blf.Gama: unknown key"},
      {R"({"simulatoin": {}})", "simulatoin: unknown key"},
      {R"({"constraints": {"tau_max": "five"}})", "constraints.tau_max: must be a number, got \"five\""},
      {R"({"initial": {"qdot": [0.1]}})", "initial.qdot: must have 2 entries, got 1"},
      {R"({"reference": {"a1": 0.5, "w1": 1, "a2": 0.6, "w2": 0.5, "a3": 0.4, "w3": 1}, "initial": {"q": [0.1, 0.2, 0.3], "qdot": [0, 0]}})",
       "initial.qdot: must have 3 entries, got 2 (one per joint: the arm has 3, the size of initial.q)"},
      {R"({"reference": {"a1": 0.5, "w1": 1, "a2": 0.6, "w2": 0.5, "a3": 0.4, "w3": 1}, "initial": {"q": [0.1, 0.2, 0.3]}, "blf": {"Gamma": [1, 2, 3]}})",
       "blf.Gamma: must have 4 entries, got 3 (one per parameter: m = n + 1 = 4 for an arm of 3 joints"},
      {R"({"initial": {"q": []}})", "initial.q: must be an array of 1 to 8 numbers (one per joint"},
      {R"({"initial": {"q": [1, 2, 3, 4, 5, 6, 7, 8, 9]}})", "initial.q: must be an array of 1 to 8 numbers"},
      // The sections the joint count is read from are checked before anything it implies.
      {R"({"reference": null, "initial": {"q": [0, 0, 0]}})", "reference: must be an object, got null"},
      {R"({"initial": {"q": ["x", "y", "z"]}})", "initial.q[0]: must be a number, got \"x\""},
      {R"({"initial": null, "reference": {"a3": 1}})", "initial: must be an object, got null"},
      {R"({"initial": {"q": [0, 0, 0], "qd": [0, 0, 0]}})", "initial.qd: unknown key"},
      {R"({"initial": {"q": [0, 0, 0]}, "reference": {"amp1": 1}})", "reference.amp1: unknown key"},
      {R"({"initial": {"q": [0]}, "reference": {"a1": 1}})",
       "reference.w1: missing: an arm of 1 joint (the size of initial.q) gives every a_i and w_i, a1 and w1"},
      {R"({"reference": {"a3": 0.1}})", "reference.a3: the scenario has 2 joints (the paper's arm: initial.q is not given, and its size sets the "
       "number), so the reference's fields are a1 … a2 and w1 … w2"},
      {R"({"initial": {"q": [0.1, 0.2, 0.3]}, "reference": {"a1": 0.5, "w1": 1, "a2": 0.6, "w2": 0.5, "w3": 1}})",
       "reference.a3: missing: an arm of 3 joints (the size of initial.q) gives every a_i and w_i, a1 … a3 and w1 … w3"},
      {R"({"initial": {"q": [0.1]}})", "reference.a1: missing: an arm of 1 joint (the size of initial.q)"},
      {R"({"initial": {"theta_hat": [0, 0, 0, 0]}})",
       "initial.theta_hat: must have 3 entries, got 4 (one per parameter: m = n + 1 = 3 for an arm of 2 joints, the "
       "paper's arm: initial.q is not given, and its size sets the number)"},
      {R"({"initial": {"q": [0.1, 0.2, 0.3]}, "reference": {"w4": 1}})", "reference.w4: the scenario has 3 joints (the size of initial.q)"},
      {R"({"initial": {"q": [0.1, "x"]}})", "initial.q[1]: must be a number"},
      {R"({"blf": {"Gamma": [[1, 0, 0], [0, 1, 0]]}})", "blf.Gamma: must be a number"},
      {R"({"blf": {"K1": [[1, 2], [2, 1]]}})", "'blf.K1' must be positive definite"},
      {R"({"constraints": {"alpha": 0.7}})", "'constraints.alpha' must lie in (0, 0.618034)"},
      {R"({"constraints": {"tau_max": -5}})", "'constraints.tau_max' must be > 0 and finite, got -5"},
      {R"({"simulation": {"integrator": "rk45"}})", "unknown integrator 'rk45'"},
      {R"({"plant": {"model": "mujoco"}})", "plant.model: unknown plant 'mujoco'"},
      {R"({"plant": {"gravity": [0, -9.81]}})", "plant.gravity: must have 3 entries, got 2"},
      {R"({"plant": {"model": "analytic", "gravity": [0, -9.81, 0]}})",
       "'plant.gravity' = [0, -9.81, 0] has a component in the arm's plane, which 'plant.model' 'analytic' cannot "
       "model"},
      {R"({"simulation": {"dt": NaN}})", "malformed JSON"},
      {R"({"simulation": )", "malformed JSON"},
      {R"([1, 2])", "(top level): must be an object"},
      {R"({"sensors": {"q_noise": -1e-4}})", "'sensors.q_noise' must be >= 0 and finite (a standard deviation; 0 = no noise), got -0.0001"},
      {R"({"sensors": {"qdot_noise": "big"}})", "sensors.qdot_noise: must be a number, got \"big\""},
      {R"({"sensors": {"noise_period": 0}})", "'sensors.noise_period' must be > 0 and finite, got 0"},
      {R"({"sensors": {"noise_seed": -1}})", "sensors.noise_seed: must be a whole number from 0 to 18446744073709551615, got -1"},
      {R"({"sensors": {"noise_seed": 1.5}})", "sensors.noise_seed: must be a whole number from 0 to 18446744073709551615, got 1.5"},
      {R"({"sensors": {"sigma": 1}})", "sensors.sigma: unknown key (known here: noise_period, noise_seed, q_noise, qdot_noise)"},
      {R"({"sensors": {"q_noise": 1e-4, "noise_period": 0.0015}})",
       "'sensors.noise_period' (0.0015 s) must be a whole multiple of 'simulation.dt' (0.001 s) with the fixed-step "
       "integrator 'rk4'"},
      {R"({"sensors": {"q_noise": 1e-4, "noise_period": 1e-12}, "simulation": {"integrator": "dopri5"}})",
       "'sensors.noise_period' = 1e-12 s over 'simulation.t_final' = 30 s is 3e+13 draws; at most 1e+10"},
      {R"({"actuator": {"time_constant": -0.01}})", "'actuator.time_constant' must be >= 0 and finite (s; 0 = an ideal actuator), got -0.01"},
      {R"({"actuator": {"time_constant": 0.0005}})",
       "'actuator.time_constant' (0.0005 s) must be at least 'simulation.dt' (0.001 s) with the fixed-step integrator 'rk4'"},
      {R"({"actuator": {"time_constant": 1e-320}, "simulation": {"integrator": "dopri5"}})",
       "'actuator.time_constant' = 1e-320 s is too small (its inverse is not finite)"},
      {R"({"actuator": {"lag": 0.01}})", "actuator.lag: unknown key (known here: effort_limits, time_constant)"},
      {R"({"blf": {"sigma": -0.1}})", "'blf.sigma' must be >= 0 and finite (a sigma-modification's leak; 0 = the paper's law), got -0.1"},
      {R"({"classical": {"sigma": "x"}})", "classical.sigma: must be a number, got \"x\""},
  };
  for (const auto& [text, message] : cases) {
    // C++17 lambdas cannot capture a structured binding (GCC allows it, clang does not): copy it first.
    const std::string json = text;
    EXPECT_THAT([&] { ReadScenarioJson(json, "bad.json"); },
                ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("'bad.json'"), HasSubstr(message))))
        << text;
  }
  EXPECT_THAT([] { ReadScenarioFile("/nonexistent/scenario.json"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("'/nonexistent/scenario.json' cannot be read")));
}

// The scenario's default gravity is the URDF loader's, so a scenario that does not name it changes nothing.
TEST(ScenarioTest, DefaultGravityIsTheLoadersAndIsChecked) {
  EXPECT_EQ(Scenario{}.gravity, models::UrdfModel::DefaultGravity());
  Scenario s;
  s.gravity[1] = std::nan("");
  EXPECT_THAT([&] { s.Validate(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("'plant.gravity[1]' is nan")));
  // Along z it does no work on the analytic arm (which turns about z): none, or the Moon's, is accepted.
  s.plant = PlantKind::kAnalytic;
  for (const double gz : {0.0, -1.62}) {
    s.gravity = Eigen::Vector3d(0, 0, gz);
    EXPECT_NO_THROW(s.Validate()) << gz;
  }
}

// The paper's URDF is the paper's arm to rounding; the analytic plant is the model itself.
TEST(PlantModelCheckTest, ThePapersArmMatchesTheControllersModel) {
  Scenario s;
  const PlantModelCheck simbody = CheckPlantModel(s);
  EXPECT_EQ(simbody.samples, 2025);
  EXPECT_LT(simbody.max_difference, 1e-12);
  EXPECT_GT(simbody.max_model_qddot, 10.0);
  EXPECT_TRUE(simbody.non_revolute_joints.empty());
  EXPECT_TRUE(simbody.matches());
  s.plant = PlantKind::kAnalytic;
  const PlantModelCheck analytic = CheckPlantModel(s);
  EXPECT_EQ(analytic.max_difference, 0.0);
  EXPECT_EQ(analytic.max_model_qddot, simbody.max_model_qddot);
  EXPECT_TRUE(analytic.matches());
}

// Another arm: gravity in the arm's plane (−y, the joints turning about z) adds G(q) to the plant only, so
// the difference at the reported point is ‖M(q)⁻¹ G(q)‖∞ with, for the URDF's m1 = 4, lc1 = 0.25, l1 = 0.5,
// m2 = 2.42, lc2 = 0.2: G = g [(m1 lc1 + m2 l1) cos q1 + m2 lc2 cos(q1 + q2), m2 lc2 cos(q1 + q2)].
TEST(PlantModelCheckTest, GravityInThePlaneIsAModelErrorOfMInverseG) {
  Scenario s;
  s.gravity = Eigen::Vector3d(0, -9.81, 0);
  const PlantModelCheck check = CheckPlantModel(s);
  EXPECT_FALSE(check.dynamics_match());
  EXPECT_FALSE(check.matches());
  const double g = 9.81, m1 = 4.0, lc1 = 0.25, l1 = 0.5, m2 = 2.42, lc2 = 0.2;
  const auto minv_g = [&](const Eigen::Vector2d& q) {
    const Eigen::Vector2d G(g * ((m1 * lc1 + m2 * l1) * std::cos(q[0]) + m2 * lc2 * std::cos(q[0] + q[1])),
                            g * m2 * lc2 * std::cos(q[0] + q[1]));
    Eigen::Matrix2d M;
    models::TwoLinkArm().CalcMassMatrix(q, M);
    return (M.inverse() * G).cwiseAbs().maxCoeff();
  };
  EXPECT_NEAR(check.max_difference, minv_g(check.q), 1e-9);
  // The largest over the grid is at least the value at its point q = 0 (q̇ and τ do not enter M⁻¹G).
  EXPECT_GE(check.max_difference, minv_g(Eigen::Vector2d::Zero()) - 1e-9);
}

// A prismatic elbow is named, and its dynamics differ.
TEST(PlantModelCheckTest, NonRevoluteJointsAreNamed) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / fmt::format("kappa_plant_check_{}", ::getpid());
  fs::create_directories(dir);
  std::ifstream in(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string revolute = R"(<joint name="elbow" type="revolute">)";
  ASSERT_NE(text.find(revolute), std::string::npos);
  text.replace(text.find(revolute), revolute.size(), R"(<joint name="elbow" type="prismatic">)");
  std::ofstream(dir / "slider.urdf") << text;
  Scenario s;
  s.urdf = (dir / "slider.urdf").string();
  const PlantModelCheck check = CheckPlantModel(s);
  EXPECT_EQ(check.non_revolute_joints, std::vector<std::string>{"elbow (prismatic)"});
  EXPECT_FALSE(check.dynamics_match());
  fs::remove_all(dir);
}

// A fixed step must resolve the friction's regularized slope F / v_s at q̇ = 0: rk4 and euler refuse a
// friction velocity whose rate (the largest λ of diag(F / v_s) x = λ M(q) x, over q(0) and configurations
// drawn within the joints' limits) puts dt λ past their stability bound, naming the field, the rate and the
// smallest v_s that passes; that v_s builds, and an error-controlled integrator takes any.
TEST(PaperLoopTest, AFrictionVelocityTheFixedStepCannotResolveIsRefused) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / fmt::format("kappa_friction_step_{}", ::getpid());
  fs::create_directories(dir);
  std::ifstream in(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string damping = R"(<dynamics damping="5.3"/>)";
  ASSERT_NE(text.find(damping), std::string::npos);
  text.replace(text.find(damping), damping.size(), R"(<dynamics damping="5.3" friction="3"/>)");
  std::ofstream(dir / "friction.urdf") << text;
  Scenario s = Short(0.01);
  s.plant = PlantKind::kSimbody;
  s.urdf = (dir / "friction.urdf").string();
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kBlf)) << "the default v_s = 0.01 at dt = 1 ms";

  // The worst rate is at least q(0)'s.
  models::SimbodyDynamics dynamics(models::UrdfModel::FromFile(s.urdf).WithFrictionVelocity(1e-5));
  const double rate_at_q0 = dynamics.CalcFrictionRate(s.q0);
  ASSERT_GT(1e-3 * rate_at_q0, 2.785);
  s.friction_velocity = 1e-5;
  const std::string message = Refusal(s);
  EXPECT_THAT(message, AllOf(HasSubstr("'plant.friction_velocity' = 1e-05 (rad/s; m/s for a prismatic joint) is "
                                       "too small for 'rk4' at 'simulation.dt' = 0.001 s"),
                             HasSubstr("gives <dynamics friction> up to 3 (N·m, or N)"),
                             HasSubstr("rk4 needs at most 2507 1/s there (90% of its stability bound 2.785 / dt)"),
                             HasSubstr("or take an error-controlled integrator (dopri5")));
  std::smatch rate, least, dt;
  ASSERT_TRUE(std::regex_search(message, rate, std::regex("with a rate of ([0-9.e+]+) 1/s"))) << message;
  EXPECT_GE(std::stod(rate[1]), rate_at_q0 * (1 - 1e-4));
  ASSERT_TRUE(std::regex_search(message, least, std::regex("to at least ([0-9.e+-]+),"))) << message;
  ASSERT_TRUE(std::regex_search(message, dt, std::regex("a dt of ([0-9.e+-]+) s \\(dt / "))) << message;
  // The suggestions pass as printed (v_s rounded up; dt a whole fraction of the refused one, so that the
  // logging period stays a multiple of it), and v_s is within a rounding of the least that does.
  const double smallest = std::stod(least[1]);
  s.friction_velocity = smallest;
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kBlf)) << smallest;
  s.friction_velocity = 0.95 * smallest;
  EXPECT_THROW(BuildPaperLoop(s, ControllerKind::kBlf), std::invalid_argument) << smallest;
  s.friction_velocity = 1e-5;
  s.dt = std::stod(dt[1]);
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kBlf)) << s.dt;
  s.dt = 1e-3;
  // Euler's bound is 2.
  s.friction_velocity = smallest;
  s.integrator = "euler";
  EXPECT_THAT([&] { BuildPaperLoop(s, ControllerKind::kBlf); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  HasSubstr("euler needs at most 1800 1/s there (90% of its stability bound 2 / dt)")));
  s.integrator = "dopri5";
  s.friction_velocity = 1e-5;
  EXPECT_NO_THROW(BuildPaperLoop(s, ControllerKind::kClassical));

  // A plant of the caller's own, with its own v_s (the scenario's is the passing default): not the
  // scenario's fields to blame. BuildPaperLoop runs the simulator's check of the rates the plant declares,
  // naming the block, at the same bound; a v_s that passes here passes there, and so does the simulation.
  s.integrator = "rk4";
  s.friction_velocity = models::UrdfModel::kDefaultFrictionVelocity;
  const auto own_plant = [&](double v_s) {
    return std::make_unique<systems::SimbodyPlant>(models::UrdfModel::FromFile(s.urdf).WithFrictionVelocity(v_s));
  };
  EXPECT_THAT([&] { BuildPaperLoop(s, ControllerKind::kBlf, own_plant(1e-5)); },
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("Simulator: system 'plant' declares a decay rate 'damping and Coulomb friction at "
                                  "qdot = 0' of"),
                        HasSubstr("'rk4' at its fixed step of 0.001 s follows at most 2507 1/s"),
                        ::testing::Not(HasSubstr("plant.friction_velocity")))));
  auto passing = BuildPaperLoop(s, ControllerKind::kBlf, own_plant(smallest));
  EXPECT_NO_THROW(MakePaperLoopSimulator(s, passing)->Initialize());
  EXPECT_THROW(BuildPaperLoop(s, ControllerKind::kBlf, own_plant(0.95 * smallest)), std::invalid_argument);
  // Its stops under euler, which follows no oscillation: refused by the block too.
  s.integrator = "euler";
  EXPECT_THAT([&] {
    BuildPaperLoop(s, ControllerKind::kBlf,
                   std::make_unique<systems::SimbodyPlant>(models::UrdfModel::FromFile(s.urdf).WithJointStops(100, 0)));
  },
              ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("Simulator: system 'plant' declares an oscillation 'joint-stop contact' of "),
                        HasSubstr("'euler' follows none at any fixed step"))));
  // Stick-slip friction adds no stiffness: the v_s that rk4 refused is no matter to it, and the run is of the
  // plant's own law (the same steps as without friction but for the witnesses of its stops and releases).
  s.integrator = "rk4";
  s.friction_velocity = 1e-5;
  s.friction_law = models::UrdfModel::FrictionLaw::kStickSlip;
  auto sticky = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult sticky_run = RunPaperLoop(s, sticky);
  EXPECT_TRUE(sticky_run.completed) << sticky_run.failure;
  fs::remove_all(dir);
}

// The loop linearized at its initial state: the paper's loops amplify none of their decaying modes at dt = 1 ms.
// The classical controller with K₁ = 10⁴ I has a mode near −K₁ (ṙ ≈ −K₁ r), which rk4 at 1 ms multiplies by
// about 290 each step: the run blows up at once. The step the linearization names (the longest dt / N that
// amplifies no mode) runs with the scenario's logging period; dt / (N − 1) is amplified again. Stick-slip at rest has no linearization.
TEST(PaperLoopTest, TheLinearizationFlagsAStepTooLongForTheLoopsGains) {
  Scenario s = Short(0.1);
  for (const auto kind : {ControllerKind::kBlf, ControllerKind::kClassical}) {
    auto loop = BuildPaperLoop(s, kind);
    const LoopModes modes = LinearizePaperLoop(s, loop);
    ASSERT_TRUE(modes.computed) << modes.why_not;
    EXPECT_EQ(modes.size, kind == ControllerKind::kBlf ? 17 : 7);
    EXPECT_FALSE(modes.amplified()) << modes.worst_amplification;
    EXPECT_TRUE(std::isnan(modes.stable_step));
  }
  s.classical_K1 = 1e4 * Eigen::MatrixXd::Identity(2, 2);
  auto stiff = BuildPaperLoop(s, ControllerKind::kClassical);
  const LoopModes modes = LinearizePaperLoop(s, stiff);
  ASSERT_TRUE(modes.amplified());
  EXPECT_NEAR(modes.worst.real(), -1e4, 0.01e4);
  // rk4's R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 at z = h λ.
  const std::complex<double> z = 1e-3 * modes.worst;
  EXPECT_NEAR(modes.worst_amplification, std::abs(1.0 + z + z * z / 2.0 + z * z * z / 6.0 + z * z * z * z / 24.0), 1e-12);
  EXPECT_GT(modes.worst_amplification, 100);
  EXPECT_FALSE(RunPaperLoop(s, stiff).completed);
  // The step named is dt / N, N whole: the logging period (a multiple of dt) stays a multiple of it.
  const double step = modes.stable_step;
  // The longest step that damps the mode is 0.278 ms (h λ at rk4's bound 2.785): 1 ms / 4.
  EXPECT_EQ(modes.stable_step_fraction, 4);
  EXPECT_EQ(step, 1e-3 / 4);
  s.log_period = 0.01;
  s.dt = step;
  EXPECT_NO_THROW(s.Validate());
  auto passing = BuildPaperLoop(s, ControllerKind::kClassical);
  EXPECT_FALSE(LinearizePaperLoop(s, passing).amplified());
  const RunResult run = RunPaperLoop(s, passing);
  EXPECT_TRUE(run.completed) << run.failure;
  s.log_period = 0;
  s.dt = 1e-3 / static_cast<double>(modes.stable_step_fraction - 1);  // the next longer whole fraction
  auto longer = BuildPaperLoop(s, ControllerKind::kClassical);
  EXPECT_TRUE(LinearizePaperLoop(s, longer).amplified());
  s.integrator = "dopri5";
  auto adaptive = BuildPaperLoop(s, ControllerKind::kClassical);
  const LoopModes adapted = LinearizePaperLoop(s, adaptive);
  EXPECT_TRUE(adapted.error_controlled);
  EXPECT_TRUE(std::isnan(adapted.worst_amplification));
  EXPECT_FALSE(adapted.amplified());

  Scenario sticky = Short(0.1);
  sticky.plant = PlantKind::kSimbody;
  sticky.urdf = "models/urdf/two_link_arm_friction.urdf";
  sticky.friction_law = models::UrdfModel::FrictionLaw::kStickSlip;
  auto sticky_loop = BuildPaperLoop(sticky, ControllerKind::kBlf);
  const LoopModes none = LinearizePaperLoop(sticky, sticky_loop);
  EXPECT_FALSE(none.computed);
  EXPECT_THAT(none.why_not, HasSubstr("joint 'shoulder' starts at rest under stick-slip friction"));
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// A horizon of one fixed step is a valid run: dt = t_final is not "dt exceeds t_final".
TEST(ScenarioTest, DtEqualToTheHorizonIsOneStep) {
  Scenario s = Short(0.01);
  s.dt = 0.01;
  s.log_period = 0.01;
  EXPECT_NO_THROW(s.Validate());
  auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult run = RunPaperLoop(s, loop);
  ASSERT_TRUE(run.completed) << run.failure;
  EXPECT_EQ(run.stats.steps, 1);
}

// Each bound must exceed its reference bound: alpha2 >= beta2 (delta2 <= 0) is named, as alpha1 >= beta1 is.
TEST(ScenarioTest, ConstraintBoundsMustExceedTheReferenceBounds) {
  for (const auto& [alpha1, alpha2] : std::vector<std::pair<double, double>>{{3.6, 0.6}, {2.0, 2.1}, {2.0, 2.5}}) {
    Scenario s = Short(1.0);
    s.design.alpha1 = alpha1;
    s.design.alpha2 = alpha2;
    EXPECT_THAT([&] { s.Validate(); },
                ThrowsMessage<std::invalid_argument>(HasSubstr("need alpha1 < beta1 and alpha2 < beta2")))
        << alpha1 << ", " << alpha2;
  }
}

// The loop's monitors: r, q and q̇ within open balls (the barrier and the paper's constraints), τ within
// the closed one that the saturation keeps it in (its corner can sit on the sphere ‖τ‖ = τ_max itself).
TEST(PaperLoopTest, TheMonitorsHaveThePapersBoundsAndStrictness) {
  const Scenario s = Short(1.0);
  for (const ControllerKind kind : {ControllerKind::kBlf, ControllerKind::kClassical}) {
    const PaperLoop loop = BuildPaperLoop(s, kind);
    EXPECT_EQ(loop.monitor_r->bound(), s.design.kappa());
    EXPECT_TRUE(loop.monitor_r->strict());
    EXPECT_EQ(loop.monitor_q->bound(), s.design.beta1);
    EXPECT_TRUE(loop.monitor_q->strict());
    EXPECT_EQ(loop.monitor_qdot->bound(), s.design.beta2);
    EXPECT_TRUE(loop.monitor_qdot->strict());
    EXPECT_EQ(loop.monitor_tau->bound(), s.design.tau_max);
    EXPECT_FALSE(loop.monitor_tau->strict());
  }
}

// The plant check's "dynamics match" is to 1e-9 relative to max(1, the largest model q̈).
TEST(PlantModelCheckTest, DynamicsMatchToOnePartInABillion) {
  PlantModelCheck check;
  check.max_model_qddot = 0.5;
  check.max_difference = 1e-9;
  EXPECT_TRUE(check.dynamics_match());
  check.max_difference = 1e-8;
  EXPECT_FALSE(check.dynamics_match());
  check.max_model_qddot = 1e3;
  check.max_difference = 1e-6;
  EXPECT_TRUE(check.dynamics_match());
  check.max_difference = 2e-6;
  EXPECT_FALSE(check.dynamics_match());
}

// A URDF that cannot be loaded under the default gravity is the loader's error as it is: the gravity is
// named only when the scenario set one (it may be what the loader could not compute with).
TEST(PaperLoopTest, TheGravityIsNamedInAPlantErrorOnlyWhenTheScenarioSetsIt) {
  namespace fs = std::filesystem;
  const fs::path urdf = fs::temp_directory_path() / fmt::format("kappa_bad_arm_{}.urdf", ::getpid());
  std::ofstream(urdf) << "<robot name=\"broken\"><link name=\"a\"/>";
  Scenario s;
  s.t_final = 1.0;
  s.urdf = urdf.string();
  EXPECT_THAT([&] { BuildPaperLoop(s, ControllerKind::kBlf); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr(urdf.string()), ::testing::Not(HasSubstr("plant.gravity")))));
  s.gravity = Eigen::Vector3d(0, 0, -1.62);
  EXPECT_THAT([&] { BuildPaperLoop(s, ControllerKind::kBlf); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr(urdf.string()),
                                                         HasSubstr("(with 'plant.gravity' = [0, 0, -1.62])"))));
  fs::remove(urdf);
}

// A stop requested during the last step stops nothing: the run completed and is not reported interrupted.
// (The flag is raised by the plant when a stage reaches the horizon, so only the monitor's call at
// t = t_final sees it.)
class StopAtTheEnd final : public LeafSystem {
 public:
  StopAtTheEnd(double t_raise, std::atomic<bool>* flag) : t_raise_(t_raise), flag_(flag) {
    DeclareVectorInputPort("tau", 2);
    DeclareContinuousState(Eigen::VectorXd::Zero(4));
    DeclareStateOutputPort("q", 0, 2);
    DeclareStateOutputPort("qdot", 2, 2);
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    if (c.get_time() >= t_raise_) flag_->store(true);
    d.head(2) = c.get_continuous_state().tail(2);
    d.tail(2) = EvalVectorInput(c, 0);
  }
  double t_raise_;
  std::atomic<bool>* flag_;
};

TEST(PaperLoopTest, AStopRequestedDuringTheLastStepLeavesTheRunCompleted) {
  Scenario s = Short(0.01);  // 10 steps of 1 ms; the last one's stages at 9, 9.5 and 10 ms
  s.log_period = 0.001;
  s.q0 = Eigen::Vector2d(0.0, 2.0);
  s.qdot0 = Eigen::Vector2d(0.5, 0.0);
  std::atomic<bool> stop{false};
  auto late = BuildPaperLoop(s, ControllerKind::kClassical, std::make_unique<StopAtTheEnd>(0.0099, &stop));
  const RunResult completed = RunPaperLoop(s, late, nullptr, &stop);
  EXPECT_TRUE(stop.load());
  EXPECT_TRUE(completed.completed) << completed.failure;
  EXPECT_FALSE(completed.interrupted);
  EXPECT_EQ(completed.end_time, 0.01);
  // Raised a step earlier, it stops the run at the step that saw it.
  stop = false;
  auto early = BuildPaperLoop(s, ControllerKind::kClassical, std::make_unique<StopAtTheEnd>(0.0089, &stop));
  const RunResult interrupted = RunPaperLoop(s, early, nullptr, &stop);
  EXPECT_TRUE(interrupted.interrupted);
  EXPECT_FALSE(interrupted.completed);
  EXPECT_LT(interrupted.end_time, 0.01);
}

// ---------------------------------------------------------------------------------------------------------
// Arms of other than two joints.

const std::string kThreeLinkScenario =
    std::string(KAPPA_SOURCE_DIR) + "/examples/paper_comparison/scenarios/planar_three_link.json";

TEST(ScenarioTest, SetNumJointsSizesEveryJointSizedField) {
  Scenario s;
  s.SetNumJoints(3);
  EXPECT_EQ(s.num_joints(), 3);
  EXPECT_EQ(s.num_parameters(), 4);
  EXPECT_EQ(s.reference.a, Eigen::Vector3d(0.5, 2.0, 0.0));
  EXPECT_EQ(s.reference.w, Eigen::Vector3d(1.0, 0.25, 1.0));
  EXPECT_EQ(s.blf_K1, 10 * Eigen::MatrixXd::Identity(3, 3));
  EXPECT_EQ(s.blf_Gamma, 10 * Eigen::MatrixXd::Identity(4, 4));
  EXPECT_EQ(s.blf_Gamma_d, 5 * Eigen::MatrixXd::Identity(3, 3));
  EXPECT_EQ(s.blf_Gamma_2, 5 * Eigen::MatrixXd::Identity(3, 3));
  EXPECT_EQ(s.classical_K1, 10 * Eigen::MatrixXd::Identity(3, 3));
  EXPECT_EQ(s.classical_Gamma, 100 * Eigen::MatrixXd::Identity(4, 4));
  EXPECT_EQ(s.q0, Eigen::Vector3d(0.2, 1.8, 0.0));
  EXPECT_EQ(s.qdot0, Eigen::Vector3d::Zero());
  EXPECT_EQ(s.theta_hat0, Eigen::Vector4d::Zero());
  // A gain already of the size is kept; back at two joints the vectors keep their first entries.
  s.blf_K1(2, 2) = 7;
  s.q0[1] = 1.5;
  s.SetNumJoints(3);
  EXPECT_EQ(s.blf_K1(2, 2), 7);
  s.SetNumJoints(2);
  EXPECT_EQ(s.q0, Eigen::Vector2d(0.2, 1.5));
  EXPECT_EQ(s.blf_K1, 10 * Eigen::MatrixXd::Identity(2, 2));
  Scenario paper;
  paper.SetNumJoints(2);
  EXPECT_EQ(ScenarioToJson(paper), ScenarioToJson(Scenario{}));
  // The controllers' model follows: the URDF's for another size, the paper's arm again back at two joints,
  // and a choice made for two joints is kept while they stay two.
  Scenario sized;
  sized.SetNumJoints(3);
  EXPECT_EQ(sized.known_model, KnownModel::kUrdf);
  sized.SetNumJoints(2);
  EXPECT_EQ(sized.known_model, KnownModel::kAnalytic);
  sized.known_model = KnownModel::kUrdf;
  sized.SetNumJoints(2);
  EXPECT_EQ(sized.known_model, KnownModel::kUrdf);
  for (int bad : {0, 9}) {
    EXPECT_THAT([&] { paper.SetNumJoints(bad); },
                ThrowsMessage<std::invalid_argument>(HasSubstr(fmt::format("an arm of 1 to 8 joints, got {}", bad))));
  }
}

TEST(ScenarioTest, EveryJointSizedFieldMustMatchInitialQ) {
  Scenario s;
  s.q0 = Eigen::Vector3d(0.1, 0.2, 0.3);  // without SetNumJoints: the reference is still the paper's
  EXPECT_THAT([&] { s.Validate(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr(
                  "'reference' has 2 amplitudes a_i and 2 frequencies w_i; the arm has 3 joints (the size of initial.q)")));
  s.reference.Resize(3);
  EXPECT_THAT([&] { s.Validate(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("'blf.K1' must be 3x3, got 2x2")));
  s.SetNumJoints(3);
  s.theta_hat0 = Eigen::Vector3d::Zero();
  EXPECT_THAT([&] { s.Validate(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("'initial.theta_hat' must have 4 entries, got 3")));
  s.theta_hat0 = Eigen::Vector4d::Zero();
  EXPECT_NO_THROW(s.Validate());
  s.plant = PlantKind::kAnalytic;
  EXPECT_THAT([&] { s.Validate(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr(
                  "'plant.model' 'analytic' is the paper's two-joint arm, but the scenario has 3 joints")));
}

TEST(ScenarioTest, TheThreeLinkScenarioReadsAtItsSizeAndRoundTrips) {
  const Scenario s = ReadScenarioFile(kThreeLinkScenario);
  ASSERT_EQ(s.num_joints(), 3);
  EXPECT_EQ(s.reference.a, Eigen::Vector3d(0.5, 0.6, 0.4));
  EXPECT_EQ(s.reference.w, Eigen::Vector3d(1.0, 0.5, 1.0));
  // Given as a number: that multiple of I at the parameters' size; absent: SetNumJoints's default.
  EXPECT_EQ(s.blf_Gamma, Eigen::MatrixXd::Identity(4, 4));
  EXPECT_EQ(s.blf_Gamma_d, 5 * Eigen::MatrixXd::Identity(3, 3));
  EXPECT_EQ(s.gravity, Eigen::Vector3d(0, -9.81, 0));
  const std::string json = ScenarioToJson(s);
  EXPECT_THAT(json, HasSubstr("\"a3\": 0.4"));
  EXPECT_THAT(json, HasSubstr("\"w3\": 1.0"));
  EXPECT_EQ(ScenarioToJson(ReadScenarioJson(json, "roundtrip")), json);
}

TEST(PaperLoopTest, TheControllersModelIsThePapersArmForTwoJointsAndTheUrdfsOwnOtherwise) {
  EXPECT_EQ(MakeControllerModel(Scenario{})->true_parameters(), models::TwoLinkArm().true_parameters());
  const Scenario s = ReadScenarioFile(kThreeLinkScenario);
  const auto model = MakeControllerModel(s);
  ASSERT_EQ(model->num_dofs(), 3);
  // θ = [β, d₁, d₂, d₃]: a unit scale on C(q, q̇)q̇ + G(q) and the URDF's dampings 0.5, 0.3, 0.2.
  EXPECT_EQ(model->true_parameters(), Eigen::Vector4d(1.0, 0.5, 0.3, 0.2));
  Scenario mismatched = s;
  mismatched.urdf = std::string(KAPPA_SOURCE_DIR) + "/models/urdf/two_link_arm.urdf";
  EXPECT_THAT([&] { BuildPaperLoop(mismatched, ControllerKind::kBlf); },
              ThrowsMessage<std::invalid_argument>(HasSubstr(
                  "has 2 movable joints, but the scenario has 3 (the size of initial.q; without it, the paper's 2): give "
                  "initial.q 2 entries")));
}

// The planar three-link arm, its dampings and the gravity scale unknown: the classical controller's
// filtered error leaves the barrier set in its first transient, the BLF controller's stays inside, as the
// paper finds for its arm. Loggers and state have the arm's sizes.
TEST(PaperLoopTest, AThreeLinkArmRunsTheLoopAndShowsThePapersVerdict) {
  Scenario s = ReadScenarioFile(kThreeLinkScenario);
  s.t_final = 2.0;
  auto blf_loop = BuildPaperLoop(s, ControllerKind::kBlf);
  auto classical_loop = BuildPaperLoop(s, ControllerKind::kClassical);
  // Controller θ̂ (4) + r₁ (3) + K_d (9) + K₂ (9), plant (6).
  EXPECT_EQ(blf_loop.diagram->num_continuous_states(), 31);
  EXPECT_EQ(classical_loop.diagram->num_continuous_states(), 10);
  const RunResult blf = RunPaperLoop(s, blf_loop);
  const RunResult classical = RunPaperLoop(s, classical_loop);
  ASSERT_TRUE(blf.completed) << blf.failure;
  ASSERT_TRUE(classical.completed) << classical.failure;
  EXPECT_TRUE(blf.satisfied_r());
  EXPECT_LT(blf.r.max_norm, s.design.kappa());
  EXPECT_GT(classical.r.max_norm, s.design.kappa());
  EXPECT_TRUE(blf.satisfied_tau());
  EXPECT_EQ(blf.final_theta_hat.size(), 4);
  for (const char* column : {"q_3", "qdot_3", "q_d_3", "tau_3", "theta_hat_4", "r1_3", "K_d_33", "K_2_33"}) {
    ASSERT_NE(std::find(blf.columns.begin(), blf.columns.end(), column), blf.columns.end()) << column;
  }
  // t, then 7 logs of 3, θ̂ of 4, r₁ of 3, K_d and K₂ of 9.
  EXPECT_EQ(blf.columns.size(), 1u + 7 * 3 + 4 + 3 + 9 + 9);
  // The first row: the initial state and the reference at t = 0, q_d(0) = [0, a2, 0], q̇_d(0) = [a1 w1, 0, a3 w3].
  const auto at = [&](const char* column) {
    return blf.rows.front()[static_cast<size_t>(std::find(blf.columns.begin(), blf.columns.end(), column) - blf.columns.begin())];
  };
  EXPECT_EQ(at("q_3"), 0.1);
  EXPECT_EQ(at("q_d_2"), 0.6);
  EXPECT_EQ(at("q_d_3"), 0.0);
  EXPECT_EQ(at("qdot_d_3"), 0.4);
  // The tracking error shrinks from ‖e(0)‖ = ‖[0.1, -0.1, 0.1]‖.
  EXPECT_LT(blf.final_norm_e, 0.1 * std::sqrt(3.0));
}

// The paper's arm in a vertical plane: with the analytic model gravity is a model error (above); known as
// its own URDF, the controllers estimate θ = [β, d₁, d₂] of a model with gravity, and the plant check finds
// none.
TEST(PaperLoopTest, ATwoJointArmCanBeKnownByItsOwnUrdf) {
  Scenario s;
  s.gravity = Eigen::Vector3d(0, -9.81, 0);
  s.known_model = KnownModel::kUrdf;
  s.design.tau_max = 60;  // its gravity torques at q(0) are ~14 N·m
  s.t_final = 2.0;
  // θ = [a unit scale on C(q, q̇)q̇ + G(q), the URDF's dampings 5.3 and 1.1 N·m·s].
  EXPECT_EQ(MakeControllerModel(s)->true_parameters(), Eigen::Vector3d(1.0, 5.3, 1.1));
  const PlantModelCheck check = CheckPlantModel(s);
  EXPECT_EQ(check.model, KnownModel::kUrdf);
  EXPECT_TRUE(check.matches());
  auto loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const RunResult run = RunPaperLoop(s, loop);
  ASSERT_TRUE(run.completed) << run.failure;
  EXPECT_TRUE(run.satisfied_r());
  EXPECT_TRUE(run.satisfied_tau());
  // JSON names it; the analytic arm is refused for another number of joints, and so is an unknown name.
  EXPECT_EQ(ReadScenarioJson(ScenarioToJson(s), "roundtrip").known_model, KnownModel::kUrdf);
  EXPECT_EQ(ReadScenarioJson(R"({"plant": {"known_model": "urdf"}})", "j").known_model, KnownModel::kUrdf);
  EXPECT_EQ(ReadScenarioJson("{}", "j").known_model, KnownModel::kAnalytic);
  EXPECT_EQ(ReadScenarioFile(kThreeLinkScenario).known_model, KnownModel::kUrdf);
  EXPECT_THAT([&] { ReadScenarioJson(R"({"plant": {"known_model": "exact"}})", "j"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("plant.known_model: unknown model 'exact'")));
  // The friction law likewise (it is the plant's: the controllers' model keeps the smooth law).
  using Law = models::UrdfModel::FrictionLaw;
  Scenario sticky = s;
  sticky.friction_law = Law::kStickSlip;
  EXPECT_EQ(ReadScenarioJson(ScenarioToJson(sticky), "roundtrip").friction_law, Law::kStickSlip);
  EXPECT_EQ(ReadScenarioJson("{}", "j").friction_law, Law::kSmooth);
  EXPECT_THAT([&] { ReadScenarioJson(R"({"plant": {"friction_law": "sticky"}})", "j"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("plant.friction_law: unknown friction law 'sticky'")));
  Scenario three = ReadScenarioFile(kThreeLinkScenario);
  three.known_model = KnownModel::kAnalytic;
  EXPECT_THAT([&] { three.Validate(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr(
                  "'plant.known_model' 'analytic' is the paper's two-joint arm, but the scenario has 3 joints")));
}

// Known as a URDF but integrated by the analytic plant: the two are compared, not assumed equal. The
// paper's URDF under gravity along z is the analytic arm, θ = [1, its dampings] matching fd₁ = 5.3, fd₂ = 1.1.
TEST(PlantModelCheckTest, TheUrdfsModelAgainstTheAnalyticPlantIsCompared) {
  Scenario s;
  s.plant = PlantKind::kAnalytic;
  s.known_model = KnownModel::kUrdf;
  const PlantModelCheck check = CheckPlantModel(s);
  EXPECT_EQ(check.model, KnownModel::kUrdf);
  EXPECT_FALSE(check.same_model);
  EXPECT_EQ(check.samples, 2025);
  EXPECT_TRUE(check.dynamics_match());
  EXPECT_GT(check.max_difference, 0.0);  // two different codes: rounding apart
  EXPECT_TRUE(CheckPlantModel(ReadScenarioFile(kThreeLinkScenario)).same_model);
  // Without Validate, the model itself refuses a size it does not have.
  Scenario three = ReadScenarioFile(kThreeLinkScenario);
  three.known_model = KnownModel::kAnalytic;
  EXPECT_THAT([&] { MakeControllerModel(three); },
              ThrowsMessage<std::invalid_argument>(HasSubstr(
                  "the controllers' model 'analytic' is the paper's two-joint arm; the scenario has 3 joints: set "
                  "'plant.known_model' to 'urdf'")));
}

// One joint: every combination of 5 positions, 3 rates and 3 torques, on the grid's points.
TEST(PlantModelCheckTest, AOneJointArmIsCheckedOnAGrid) {
  Scenario s;
  s.SetNumJoints(1);
  s.urdf = std::string(KAPPA_SOURCE_DIR) + "/models/urdf/pendulum.urdf";
  s.gravity = Eigen::Vector3d(0, -9.81, 0);
  const PlantModelCheck check = CheckPlantModel(s);
  EXPECT_EQ(check.samples, 45);
  EXPECT_TRUE(check.same_model);
  EXPECT_TRUE(check.matches());
  ASSERT_EQ(check.q.size(), 1);
  // On the grid: q ∈ {±a, ±a/2, 0} with a just inside β₁ (a 1-ball's inscribed cube is the ball).
  const double a = (1 - 1e-9) * s.design.beta1;
  const double q = std::abs(check.q[0]);
  EXPECT_TRUE(q == 0 || q == a / 2 || q == a) << q;
}

TEST(PlantModelCheckTest, AThreeLinkArmIsCheckedAgainstItsOwnUrdfInsideTheConstraintSet) {
  const Scenario s = ReadScenarioFile(kThreeLinkScenario);
  const PlantModelCheck check = CheckPlantModel(s);
  EXPECT_EQ(check.samples, 2025);
  EXPECT_TRUE(check.matches());
  EXPECT_LE(check.max_difference, 1e-12 * check.max_model_qddot);
  ASSERT_EQ(check.q.size(), 3);
  // Drawn from the cubes inscribed in the bounds' balls.
  EXPECT_LT(check.q.cwiseAbs().maxCoeff(), s.design.beta1 / std::sqrt(3.0));
  EXPECT_LT(check.qdot.cwiseAbs().maxCoeff(), s.design.beta2 / std::sqrt(3.0));
  EXPECT_LT(check.tau.cwiseAbs().maxCoeff(), s.design.tau_max / std::sqrt(3.0));
  // The same points every time.
  EXPECT_EQ(CheckPlantModel(s).q, check.q);
}

}  // namespace
}  // namespace kappa::diagrams
