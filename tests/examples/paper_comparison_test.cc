// End-to-end: runs the paper_comparison binary as a user would and reads what it wrote.

#include <fcntl.h>
#include <sys/file.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support/run_command.h"

namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using nlohmann::json;

using kappa::test_support::Outcome;
using kappa::test_support::ReadFile;

// The example binary with `args`.
Outcome Execute(const std::string& args) {
  return kappa::test_support::RunCommand(std::string(KAPPA_EXAMPLE_BINARY) + " " + args);
}

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("kappa_e2e_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  return dir;
}

class PaperComparisonTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    out_ = new fs::path(TempDir("default"));
    run_ = new Outcome(Execute("--t-final 4 --out " + out_->string()));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*out_);
    delete out_;
    delete run_;
  }
  static fs::path* out_;
  static Outcome* run_;
};
fs::path* PaperComparisonTest::out_ = nullptr;
Outcome* PaperComparisonTest::run_ = nullptr;

TEST_F(PaperComparisonTest, ReportHasTheSchemaAndThePapersVerdicts) {
  ASSERT_EQ(run_->exit_code, 0) << run_->output;
  const json report = json::parse(ReadFile(*out_ / "report.json"));
  ASSERT_TRUE(report.contains("scenario"));
  EXPECT_DOUBLE_EQ(report["design"]["kappa"].get<double>(), 0.5625);
  EXPECT_DOUBLE_EQ(report["design"]["delta"].get<double>(), 1.5);
  ASSERT_TRUE(report["design"]["checks"].is_array());
  for (const auto& check : report["design"]["checks"]) {
    for (const char* key : {"name", "value", "bound", "ok"}) EXPECT_TRUE(check.contains(key)) << key;
  }
  for (const char* c : {"blf", "classical"}) {
    const json& r = report["controllers"][c];
    for (const char* key : {"max_norm_r", "max_norm_q", "max_norm_qdot", "max_norm_tau", "final_norm_e", "rms_norm_e"}) {
      EXPECT_TRUE(r[key].is_number()) << c << "." << key;
    }
    for (const char* key : {"r", "q", "qdot", "tau"}) EXPECT_TRUE(r["satisfied"][key].is_boolean()) << c << "." << key;
    ASSERT_EQ(r["final_theta_hat"].size(), 3u) << c;
    EXPECT_EQ(report["theta"]["model"], "analytic");
    EXPECT_EQ(report["theta"]["names"], json::array({"p₃ (kg·m²)", "fd₁ (N·m·s)", "fd₂ (N·m·s)"}));
    ASSERT_EQ(report["theta"]["true"].size(), 3u);
    for (const auto& v : r["final_theta_hat"]) EXPECT_TRUE(v.is_number()) << c;
    EXPECT_TRUE(r["stats"]["steps"].is_number_integer());
    EXPECT_TRUE(r["stats"]["derivative_evaluations"].is_number_integer());
    EXPECT_TRUE(r["stats"]["wall_s"].is_number());
  }
  const json& blf = report["controllers"]["blf"];
  for (const char* key : {"r", "q", "qdot", "tau"}) EXPECT_TRUE(blf["satisfied"][key].get<bool>()) << key;
  EXPECT_LE(blf["max_norm_tau"].get<double>(), 5.0);
  EXPECT_FALSE(report["controllers"]["classical"]["satisfied"]["tau"].get<bool>());
  EXPECT_GT(report["controllers"]["classical"]["max_norm_tau"].get<double>(), 5.0);
  // 4 s at 1 ms: at least 4000 steps.
  EXPECT_GE(blf["stats"]["steps"].get<long>(), 4000);
}

// docs/paper.md: report each design check, with its value, before simulating. Only the failed
// ones were printed then; the rest waited for report.md.
TEST_F(PaperComparisonTest, PrintsEveryDesignCheckWithItsValueBeforeSimulating) {
  ASSERT_EQ(run_->exit_code, 0) << run_->output;
  const json report = json::parse(ReadFile(*out_ / "report.json"));
  const std::string& out = run_->output;
  const std::size_t first_progress = out.find("paper_comparison: blf: t = ");
  ASSERT_NE(first_progress, std::string::npos) << out;
  EXPECT_LT(out.find("paper_comparison: design: delta1 = 1.6, delta2 = 1.5, delta = 1.5, kappa = 0.5625"), first_progress);
  ASSERT_GE(report["design"]["checks"].size(), 5u);
  int failed = 0;
  for (const auto& check : report["design"]["checks"]) {
    const bool ok = check["ok"].get<bool>();
    failed += !ok;
    const std::string line = fmt::format("paper_comparison: design check {}: {}: {:.6g} vs bound {:.6g}\n", ok ? "ok" : "failed",
                                         check["name"].get<std::string>(), check["value"].get<double>(),
                                         check["bound"].get<double>());
    const std::size_t at = out.find(line);
    EXPECT_NE(at, std::string::npos) << line << out;
    EXPECT_LT(at, first_progress) << line;
  }
  // Over 4 s the paper's own reference breaks Assumption 1 (‖q̇_d‖ > α₂ = 0.6 from t = 2.99 s; README).
  EXPECT_EQ(failed, 1) << out;
  // The plant against the controllers' model, before simulating too: the paper's URDF is the paper's arm.
  const std::size_t plant = out.find("paper_comparison: plant check ok: the plant's qddot matches the controllers' model");
  EXPECT_LT(plant, first_progress) << out;
  const json& check = report["plant_check"];
  EXPECT_TRUE(check["matches"].get<bool>());
  EXPECT_EQ(check["samples"].get<int>(), 2025);
  EXPECT_LT(check["max_qddot_difference"].get<double>(), 1e-12);
  EXPECT_TRUE(check["non_revolute_joints"].empty());
  EXPECT_THAT(ReadFile(*out_ / "report.md"), HasSubstr("## The plant against the controllers' model (before simulating)\n\n"
                                                       "The plant's qddot matches the controllers' model"));
}

// The paper's URDF gives <limit lower="-3.14159" upper="3.14159" effort="5" velocity="10"/> on both joints.
// The Simbody plant does not enforce them; the report says whether each run kept them. The BLF loop does
// (its τ is saturated inside ‖τ‖ ≤ 5); the classical one asks the shoulder for 13.94 N·m at t = 0, which
// its log shows too.
TEST_F(PaperComparisonTest, ReportsTheUrdfsJointLimits) {
  ASSERT_EQ(run_->exit_code, 0) << run_->output;
  const json report = json::parse(ReadFile(*out_ / "report.json"));
  const json& limits = report["urdf_limits"];
  EXPECT_EQ(limits["joints"], json::array({"shoulder", "elbow"}));
  EXPECT_EQ(limits["lower"], json::array({-3.14159, -3.14159}));
  EXPECT_EQ(limits["upper"], json::array({3.14159, 3.14159}));
  EXPECT_EQ(limits["velocity"], json::array({10.0, 10.0}));
  EXPECT_EQ(limits["effort"], json::array({5.0, 5.0}));
  for (const char* quantity : {"q", "qdot", "tau"}) {
    EXPECT_TRUE(report["controllers"]["blf"]["urdf_limits"][quantity]["held"].get<bool>()) << quantity;
  }
  const json& classical = report["controllers"]["classical"]["urdf_limits"];
  EXPECT_TRUE(classical["q"]["held"].get<bool>());
  const json& tau = classical["tau"];
  EXPECT_FALSE(tau["held"].get<bool>());
  EXPECT_EQ(tau["first_violation"]["joint"], "shoulder");
  EXPECT_EQ(tau["first_violation"]["t"].get<double>(), 0.0);
  // The log's first row (t = 0) holds the same τ.
  const std::string csv = ReadFile(*out_ / "classical.csv");
  const std::string header = csv.substr(0, csv.find('\n'));
  const std::string first_row = csv.substr(header.size() + 1, csv.find('\n', header.size() + 1) - header.size() - 1);
  std::vector<std::string> names, values;
  for (std::stringstream h(header); h.good();) names.emplace_back(), std::getline(h, names.back(), ',');
  for (std::stringstream v(first_row); v.good();) values.emplace_back(), std::getline(v, values.back(), ',');
  const auto column = std::find(names.begin(), names.end(), "tau_1") - names.begin();
  ASSERT_LT(static_cast<size_t>(column), values.size());
  const double tau_1 = std::stod(values[column]);
  EXPECT_EQ(tau["first_violation"]["value"].get<double>(), tau_1);
  EXPECT_GT(tau_1, 5.0);
  // The largest excess is at t = 0 too (the classical τ only falls from there): the log's τ₁ less 5.
  EXPECT_EQ(tau["max_excess"]["t"].get<double>(), 0.0);
  EXPECT_EQ(tau["max_excess"]["by"].get<double>(), tau_1 - 5.0);
  EXPECT_THAT(ReadFile(*out_ / "report.md"),
              AllOf(HasSubstr("| q (rad) | shoulder [-3.14159, 3.14159], elbow [-3.14159, 3.14159] | yes | yes |"),
                    HasSubstr(fmt::format("| τ (N·m) | shoulder [-5, 5], elbow [-5, 5] | yes | **no**: 'shoulder' = {:.4g} "
                                          "at t = 0.0000 s",
                                          tau_1))));
}

// <dynamics friction> is Coulomb friction on the plant's joint: the program says how it is applied and whether
// the controllers' model knows it (the paper's does not: model error, which the plant check measures; the
// URDF's own does, as its known forces). Until 2026-12-19 the plant left it out, and said so.
TEST(PaperComparisonOptionsTest, FrictionTheUrdfGivesIsAppliedAndReported) {
  const fs::path dir = TempDir("friction");
  fs::create_directories(dir);
  std::string urdf = ReadFile(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf");
  const std::string damping = R"(<dynamics damping="5.3"/>)";
  ASSERT_NE(urdf.find(damping), std::string::npos);
  urdf.replace(urdf.find(damping), damping.size(), R"(<dynamics damping="5.3" friction="3"/>)");
  std::ofstream(dir / "friction.urdf") << urdf;
  std::ofstream(dir / "s.json") << R"({"plant": {"urdf": "friction.urdf"}})";
  const Outcome run = Execute(fmt::format("--scenario {} --t-final 0.01 --friction-velocity 0.05 --no-plots --out {}",
                                          (dir / "s.json").string(), (dir / "out").string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("plant check: joint shoulder (friction 3) has Coulomb friction, applied as -F "
                                    "tanh(qdot / v_s) with v_s = 0.05 rad/s (m/s for a prismatic joint); the controllers' model (the paper's arm) "
                                    "leaves it out"));
  const json report = json::parse(ReadFile(dir / "out" / "report.json"));
  // 3 N·m of friction against the paper's frictionless model: the shoulder's q̈ differs by 3 (M⁻¹)₁₁ ≥ 3 / 3.96
  // (M₁₁ ≤ p1 + 2 p3 = 3.96) wherever q̇₁ is far from 0, as at the grid's ±β₂ / √2 corners.
  EXPECT_FALSE(report["plant_check"]["matches"].get<bool>());
  EXPECT_GT(report["plant_check"]["max_qddot_difference"].get<double>(), 0.75);
  EXPECT_EQ(report["plant_check"]["friction_joints"], json::array({"shoulder (friction 3)"}));
  EXPECT_EQ(report["plant_check"]["friction_velocity"].get<double>(), 0.05);
  EXPECT_EQ(report["scenario"]["plant"]["friction_velocity"].get<double>(), 0.05);
  EXPECT_THAT(ReadFile(dir / "out" / "report.md"),
              HasSubstr("Joint shoulder (friction 3) has Coulomb friction (`<dynamics friction>`), which the plant "
                        "applies as −F tanh(q̇ / v_s) with v_s = 0.05 rad/s (m/s for a prismatic joint"));

  // The URDF's own model knows the friction (h0): no model error.
  const Outcome known = Execute(fmt::format("--scenario {} --known-model urdf --t-final 0.01 --no-plots --out {}",
                                            (dir / "s.json").string(), (dir / "known").string()));
  ASSERT_EQ(known.exit_code, 0) << known.output;
  EXPECT_THAT(known.output, HasSubstr("the controllers' model (the URDF's) knows it, as its known forces h0"));
  const json known_report = json::parse(ReadFile(dir / "known" / "report.json"));
  EXPECT_TRUE(known_report["plant_check"]["matches"].get<bool>()) << known_report["plant_check"].dump();

  // A v_s the fixed step cannot resolve is refused before anything is written, naming the option's field.
  const Outcome stiff = Execute(fmt::format("--scenario {} --friction-velocity 1e-6 --no-plots --out {}",
                                            (dir / "s.json").string(), (dir / "stiff").string()));
  EXPECT_EQ(stiff.exit_code, 2) << stiff.output;
  EXPECT_THAT(stiff.output, AllOf(HasSubstr("'plant.friction_velocity' = 1e-06 (rad/s; m/s for a prismatic joint) is too small for 'rk4'"),
                                  HasSubstr("--friction-velocity")));
  EXPECT_FALSE(fs::exists(dir / "stiff" / "report.json"));
  for (const char* bad : {"0", "-1", "inf", "nan"}) {
    const Outcome refused = Execute(fmt::format("--friction-velocity {} --no-plots --out {}", bad, (dir / "bad").string()));
    EXPECT_EQ(refused.exit_code, 2) << bad << ": " << refused.output;
    EXPECT_THAT(refused.output, HasSubstr("--friction-velocity")) << bad;
  }

  // Stick-slip friction adds no stiffness: the v_s refused above is no matter to it (the controllers' model,
  // the URDF's own, keeps the smooth law over v_s, which the plant check then sees as model error).
  const Outcome stick = Execute(fmt::format(
      "--scenario {} --friction-law stick_slip --friction-velocity 1e-6 --t-final 0.01 --no-plots --out {}",
      (dir / "s.json").string(), (dir / "stick").string()));
  ASSERT_EQ(stick.exit_code, 0) << stick.output;
  EXPECT_THAT(stick.output, HasSubstr("plant check: joint shoulder (friction 3) has Coulomb friction, applied by "
                                      "stick-slip: -F sign(qdot) while sliding, and a joint whose qdot reaches 0 "
                                      "sticks until the force holding it reaches F"));
  const json stick_report = json::parse(ReadFile(dir / "stick" / "report.json"));
  EXPECT_EQ(stick_report["plant_check"]["friction_law"], "stick_slip");
  EXPECT_EQ(stick_report["scenario"]["plant"]["friction_law"], "stick_slip");
  EXPECT_THAT(ReadFile(dir / "stick" / "report.md"), HasSubstr("which the plant applies by stick-slip (`plant.friction_law`)"));
  const Outcome unknown = Execute(fmt::format("--friction-law sticky --no-plots --out {}", (dir / "bad").string()));
  EXPECT_EQ(unknown.exit_code, 2) << unknown.output;
  EXPECT_THAT(unknown.output, HasSubstr("--friction-law: unknown friction law 'sticky' (known: smooth"));
  const Outcome analytic = Execute(fmt::format("--plant analytic --friction-law stick_slip --no-plots --out {}",
                                               (dir / "bad").string()));
  EXPECT_EQ(analytic.exit_code, 2) << analytic.output;
  EXPECT_THAT(analytic.output, HasSubstr("'plant.friction_law' 'stick_slip'"));
  fs::remove_all(dir);
}

// The closed loops linearized before the runs: reported for each; a step too long for the loop's gains is
// named as a warning with the step that is not, which then runs.
TEST(PaperComparisonOptionsTest, TheLinearizationWarnsOfAStepTooLongForTheLoopsGains) {
  const fs::path dir = TempDir("linearization");
  fs::create_directories(dir);
  const Outcome plain = Execute(fmt::format("--t-final 0.01 --no-plots --out {}", (dir / "plain").string()));
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  EXPECT_THAT(plain.output, HasSubstr("paper_comparison: linearization: the blf loop at t = 0: 17 modes, the fastest "
                                      "lambda = "));
  const json report = json::parse(ReadFile(dir / "plain" / "report.json"));
  EXPECT_EQ(report["linearization"]["classical"]["modes"], 7);
  EXPECT_EQ(report["linearization"]["classical"]["amplified"], false);
  EXPECT_THAT(ReadFile(dir / "plain" / "report.md"), HasSubstr("## The closed loops linearized (before simulating)"));

  std::ofstream(dir / "stiff.json") << R"({"classical": {"K1": [[10000, 0], [0, 10000]]}})";
  const Outcome stiff = Execute(fmt::format("--scenario {} --controller classical --t-final 0.01 --no-plots --out {}",
                                            (dir / "stiff.json").string(), (dir / "stiff").string()));
  EXPECT_EQ(stiff.exit_code, 1) << stiff.output;  // the run blows up, as warned
  EXPECT_THAT(stiff.output, HasSubstr("paper_comparison: linearization warning: the classical loop at t = 0"));
  const json stiff_report = json::parse(ReadFile(dir / "stiff" / "report.json"));
  EXPECT_EQ(stiff_report["linearization"]["classical"]["amplified"], true);
  const double step = stiff_report["linearization"]["classical"]["stable_step"];
  EXPECT_THAT(stiff.output, HasSubstr(fmt::format("take a dt of {} s (dt / ", step)));
  EXPECT_THAT(stiff.output, HasSubstr("(--dt), or --integrator dopri5"));
  // The step as printed, typed back with the default logging period: it runs.
  const std::string printed = fmt::format("{}", step);
  const Outcome taken = Execute(fmt::format("--scenario {} --controller classical --t-final 0.01 --dt {} --no-plots --out {}",
                                            (dir / "stiff.json").string(), printed, (dir / "taken").string()));
  EXPECT_EQ(taken.exit_code, 0) << taken.output;
  EXPECT_THAT(taken.output, ::testing::Not(HasSubstr("linearization warning")));
  fs::remove_all(dir);
}

TEST(PaperComparisonOptionsTest, TheAnalyticPlantHasNoUrdfLimits) {
  const fs::path dir = TempDir("analytic_limits");
  const Outcome run = Execute(fmt::format("--plant analytic --t-final 0.01 --no-plots --out {}", dir.string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_TRUE(report["urdf_limits"].is_null());
  EXPECT_TRUE(report["controllers"]["blf"]["urdf_limits"].is_null());
  EXPECT_THAT(ReadFile(dir / "report.md"), ::testing::Not(HasSubstr("joint limits")));
  fs::remove_all(dir);
}

// Another arm's URDF runs, but as a test of the controllers under model error, and the report says so; a
// prismatic joint is named with the units that then apply.
TEST(PaperComparisonOptionsTest, AnotherArmsUrdfIsReportedAsAModelError) {
  const fs::path dir = TempDir("slider");
  fs::create_directories(dir);
  std::string urdf = ReadFile(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf");
  const std::string revolute = R"(<joint name="elbow" type="revolute">)";
  ASSERT_NE(urdf.find(revolute), std::string::npos);
  urdf.replace(urdf.find(revolute), revolute.size(), R"(<joint name="elbow" type="prismatic">)");
  std::ofstream(dir / "slider.urdf") << urdf;
  std::ofstream(dir / "s.json") << R"({"plant": {"urdf": "slider.urdf"}})";
  const Outcome run = Execute(fmt::format("--scenario {} --t-final 0.01 --out {}", (dir / "s.json").string(),
                                          (dir / "out").string()));
  EXPECT_EQ(run.exit_code, 0) << run.output;
  // The figures are drawn with the prismatic joint's axes in m, m/s and N (the plot script is told which).
  EXPECT_THAT(run.output, ::testing::Not(HasSubstr("drawing the figures failed")));
  EXPECT_TRUE(fs::exists(dir / "out" / "fig3_position.png"));
  EXPECT_THAT(run.output, HasSubstr("paper_comparison: plant check warning: the plant's qddot differs from the "
                                    "controllers' model"));
  EXPECT_THAT(run.output, HasSubstr("joint elbow (prismatic) is not revolute: its q, qdot and tau are in m, m/s and N"));
  const json report = json::parse(ReadFile(dir / "out" / "report.json"));
  EXPECT_FALSE(report["plant_check"]["matches"].get<bool>());
  EXPECT_GT(report["plant_check"]["max_qddot_difference"].get<double>(), 1.0);
  EXPECT_EQ(report["plant_check"]["non_revolute_joints"], json::array({"elbow (prismatic)"}));
  EXPECT_THAT(ReadFile(dir / "out" / "report.md"), HasSubstr("**Model error**: the plant's qddot differs"));
  fs::remove_all(dir);
}

// The bundled three-link scenario, end to end: every output at the arm's size, θ named as its model's.
TEST(PaperComparisonOptionsTest, TheThreeLinkScenarioRunsWithOutputsOfItsSize) {
  const fs::path dir = TempDir("three_link");
  const Outcome run = Execute(fmt::format(
      "--scenario {}/examples/paper_comparison/scenarios/planar_three_link.json --t-final 0.5 --q0 0.1,0.5,0.12 --out {}",
      KAPPA_SOURCE_DIR, dir.string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, ::testing::Not(HasSubstr("drawing the figures failed")));
  EXPECT_TRUE(fs::exists(dir / "fig6_estimates.png"));
  const std::string md = ReadFile(dir / "report.md");
  EXPECT_THAT(md, HasSubstr("q(0) = [0.1, 0.5, 0.12] rad · q̇(0) = [0.5, 0, 0.4] rad/s"));
  EXPECT_THAT(md, HasSubstr("| θ̂ = [β̂, d̂1, d̂2, d̂3] at the end (the URDF's θ = [1, 0.5, 0.3, 0.2]) |"));
  EXPECT_THAT(md, HasSubstr("matches the controllers' model (the plant URDF's own Simbody model)"));
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_EQ(report["controllers"]["blf"]["final_theta_hat"].size(), 4u);
  EXPECT_EQ(report["plant_check"]["at"]["q"].size(), 3u);
  EXPECT_EQ(report["scenario"]["initial"]["q"], json::array({0.1, 0.5, 0.12}));
  std::istringstream csv(ReadFile(dir / "blf.csv"));
  std::string header;
  std::getline(csv, header);
  EXPECT_THAT(header, HasSubstr(",q_1,q_2,q_3,qdot_1,"));
  EXPECT_THAT(header, HasSubstr(",theta_hat_1,theta_hat_2,theta_hat_3,theta_hat_4,r1_1,"));
  // --q0 takes one number per joint of the scenario's arm.
  const Outcome two = Execute(fmt::format(
      "--scenario {}/examples/paper_comparison/scenarios/planar_three_link.json --q0 0.1,0.5 --out {}",
      KAPPA_SOURCE_DIR, (dir / "bad").string()));
  EXPECT_EQ(two.exit_code, 2);
  EXPECT_THAT(two.output, HasSubstr("--q0: expected 3 comma-separated finite numbers (one per joint of the scenario's "
                                    "arm), got '0.1,0.5'"));
  fs::remove_all(dir);
}

// One joint: every figure is drawn (a single row of axes is not a list in matplotlib), and report.json says
// what θ̂ estimates.
TEST(PaperComparisonOptionsTest, AOneJointArmGetsEveryFigure) {
  const fs::path dir = TempDir("one_joint");
  fs::create_directories(dir);
  std::ofstream(dir / "s.json") << R"({"reference": {"a1": 0.5, "w1": 1.0},
    "constraints": {"alpha1": 0.9, "alpha2": 0.75, "beta1": 2.0, "beta2": 1.5, "tau_max": 30.0},
    "blf": {"Gamma": 1}, "classical": {"Gamma": 1},
    "initial": {"q": [0.1], "qdot": [0.5]},
    "plant": {"urdf": "models/urdf/pendulum.urdf", "gravity": [0, -9.81, 0]}})";
  const Outcome run = Execute(fmt::format("--scenario {} --t-final 0.5 --out {}", (dir / "s.json").string(),
                                          (dir / "out").string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (const char* figure : {"fig1_filtered_error.png", "fig2_tracking_error.png", "fig3_position.png",
                             "fig4_velocity.png", "fig5_input.png", "fig6_estimates.png"}) {
    EXPECT_TRUE(fs::exists(dir / "out" / figure)) << figure;
  }
  const json report = json::parse(ReadFile(dir / "out" / "report.json"));
  EXPECT_EQ(report["theta"]["model"], "urdf");
  EXPECT_EQ(report["theta"]["names"], json::array({"β (scale on Coriolis + gravity, 1)", "d1 (N·m·s)"}));
  EXPECT_EQ(report["theta"]["true"], json::array({1.0, 0.3}));
  EXPECT_EQ(report["controllers"]["blf"]["final_theta_hat"].size(), 2u);
  fs::remove_all(dir);
}

TEST_F(PaperComparisonTest, WritesCsvFiguresReportAndDiagram) {
  ASSERT_EQ(run_->exit_code, 0) << run_->output;
  std::ifstream csv(*out_ / "blf.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header,
            "t,q_1,q_2,qdot_1,qdot_2,q_d_1,q_d_2,qdot_d_1,qdot_d_2,e_1,e_2,r_1,r_2,tau_1,tau_2,theta_hat_1,theta_hat_2,"
            "theta_hat_3,r1_1,r1_2,K_d_11,K_d_21,K_d_12,K_d_22,K_2_11,K_2_21,K_2_12,K_2_22");
  std::ifstream classical_csv(*out_ / "classical.csv");
  std::getline(classical_csv, header);
  EXPECT_EQ(header, "t,q_1,q_2,qdot_1,qdot_2,q_d_1,q_d_2,qdot_d_1,qdot_d_2,e_1,e_2,r_1,r_2,tau_1,tau_2,theta_hat_1,"
                    "theta_hat_2,theta_hat_3");
  for (const char* file : {"classical.csv", "report.md", "diagram.dot", "diagram.png", "fig1_filtered_error.png",
                           "fig2_tracking_error.png", "fig3_position.png", "fig4_velocity.png", "fig5_input.png",
                           "fig6_estimates.png"}) {
    EXPECT_TRUE(fs::exists(*out_ / file)) << file;
    EXPECT_GT(fs::file_size(*out_ / file), 100u) << file;
  }
  EXPECT_THAT(ReadFile(*out_ / "report.md"), HasSubstr("| ‖τ‖ (N·m) | ≤ τ_max = 5 |"));
  EXPECT_THAT(ReadFile(*out_ / "report.md"), HasSubstr("(the analytic arm's θ = [0.242, 5.3, 1.1]) | ["));
  // Both loops are in the picture: the BLF controller has the applied-torque input, the classical one not.
  const std::string dot = ReadFile(*out_ / "diagram.dot");
  EXPECT_THAT(dot, HasSubstr("subgraph cluster_blf {"));
  EXPECT_THAT(dot, HasSubstr("label=\"blf controller\";"));
  EXPECT_THAT(dot, HasSubstr("subgraph cluster_classical {"));
  EXPECT_THAT(dot, HasSubstr("label=\"classical controller\";"));
  EXPECT_THAT(dot, HasSubstr("<TD PORT=\"i5\">tau</TD></TR></TABLE></TD><TD CELLPADDING=\"4\">controller</TD>"));
  for (const auto& entry : fs::directory_iterator(*out_)) {
    EXPECT_THAT(entry.path().string(), ::testing::Not(HasSubstr(".tmp"))) << "a temporary file was left";
  }
}

TEST_F(PaperComparisonTest, PrintedScenarioReadBackGivesTheSameReport) {
  ASSERT_EQ(run_->exit_code, 0) << run_->output;
  const fs::path dir = TempDir("roundtrip");
  fs::create_directories(dir);
  const Outcome printed = Execute("--t-final 4 --print-scenario");
  ASSERT_EQ(printed.exit_code, 0) << printed.output;
  std::ofstream(dir / "scenario.json") << printed.output;
  const Outcome again = Execute("--scenario " + (dir / "scenario.json").string() + " --no-plots --out " + (dir / "out").string());
  ASSERT_EQ(again.exit_code, 0) << again.output;
  json a = json::parse(ReadFile(*out_ / "report.json"));
  json b = json::parse(ReadFile(dir / "out" / "report.json"));
  for (json* j : {&a, &b}) {
    for (const char* c : {"blf", "classical"}) (*j)["controllers"][c]["stats"].erase("wall_s");
  }
  EXPECT_EQ(a, b);
  fs::remove_all(dir);
}

TEST(PaperComparisonOutputTest, AnyFolderNameIsSafeAndARunReplacesTheLastRunsFiles) {
  const fs::path root = TempDir("folder_name");
  // A name that closed the single quotes of the shell command the figures were once drawn with, running
  // what followed: the folder name is only ever a file name now.
  const fs::path out = root / ("it's;touch " + (root / "PWNED").string() + ";'");
  const Outcome first = Execute("--t-final 0.2 --out \"" + out.string() + "\"");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_FALSE(fs::exists(root / "PWNED"));
  for (const char* file : {"blf.csv", "classical.csv", "report.json", "diagram.png", "fig1_filtered_error.png", "fig5_input.png"}) {
    EXPECT_TRUE(fs::exists(out / file)) << file;
  }
  // A second run into the same folder, one controller and no figures: nothing of the first run is left
  // beside its files to be read as its own.
  const Outcome second = Execute("--t-final 0.3 --controller blf --no-plots --out \"" + out.string() + "\"");
  ASSERT_EQ(second.exit_code, 0) << second.output;
  for (const char* file : {"blf.csv", "report.json", "report.md", "diagram.dot"}) EXPECT_TRUE(fs::exists(out / file)) << file;
  for (const char* file : {"classical.csv", "diagram.png", "fig1_filtered_error.png", "fig5_input.png"}) {
    EXPECT_FALSE(fs::exists(out / file)) << file << " of the first run was left";
  }
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_EQ(report["scenario"]["simulation"]["t_final"].get<double>(), 0.3);
  EXPECT_FALSE(report["controllers"].contains("classical"));
  for (const auto& entry : fs::directory_iterator(out)) {
    EXPECT_THAT(entry.path().string(), ::testing::Not(HasSubstr(".tmp"))) << "a staging file was left";
  }
  // A folder where an output goes: nothing is moved (not half the set), and the message says where the
  // outputs are.
  fs::create_directories(out / "classical.csv" / "inside");
  const std::string before = ReadFile(out / "report.json");
  const Outcome blocked = Execute("--t-final 0.2 --no-plots --out \"" + out.string() + "\"");
  EXPECT_EQ(blocked.exit_code, 1) << blocked.output;
  EXPECT_THAT(blocked.output, HasSubstr("classical.csv' is in the way of an output file"));
  EXPECT_EQ(ReadFile(out / "report.json"), before);
  // A staging folder of a run that was killed is removed by the next run.
  fs::create_directories(out / ".paper_comparison.tmp-999999999" / "x");
  fs::remove_all(out / "classical.csv");
  for (const auto& entry : fs::directory_iterator(out)) {
    if (entry.path().filename().string().rfind(".paper_comparison.tmp-", 0) == 0 &&
        entry.path().filename() != ".paper_comparison.tmp-999999999") {
      fs::remove_all(entry.path());  // the blocked run's, kept on purpose
    }
  }
  const Outcome after = Execute("--t-final 0.2 --no-plots --out \"" + out.string() + "\"");
  EXPECT_EQ(after.exit_code, 0) << after.output;
  EXPECT_FALSE(fs::exists(out / ".paper_comparison.tmp-999999999"));
  EXPECT_TRUE(fs::exists(out / "classical.csv"));
  fs::remove_all(root);
}

TEST(PaperComparisonOptionsTest, BadOptionsExitTwoWithAMessage) {
  const std::pair<const char*, const char*> cases[] = {
      {"--dt -1", "--dt: must be > 0, got -1"},
      {"--t-final abc", "--t-final"},
      {"--q0 1", "--q0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm), got '1'"},
      {"--qdot0 1,nan", "--qdot0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm)"},
      {"--plant mujoco", "--plant: unknown plant 'mujoco'"},
      {"--integrator rk45", "--integrator: unknown integrator 'rk45'"},
      {"--controller pid", "--controller: expected blf, classical or both, got 'pid'"},
      {"--scenario /nonexistent.json", "'/nonexistent.json' cannot be read"},
      {"--no-such-option", "no-such-option"},
      {"--out /proc/kappa", "--out: cannot create folder '/proc/kappa'"},
      {"--q-noise -1", "--q-noise: must be >= 0 and finite (0 = no noise), got -1"},
      {"--qdot-noise inf", "--qdot-noise: must be >= 0 and finite (0 = no noise), got inf"},
      {"--noise-period 0", "--noise-period: must be > 0, got 0"},
      {"--noise-seed -1", "--noise-seed: must be a whole number from 0 to 18446744073709551615, got '-1'"},
      {"--noise-seed 18446744073709551616", "--noise-seed: must be a whole number from 0 to 18446744073709551615"},
      {"--actuator-lag -0.1", "--actuator-lag: must be >= 0 and finite (0 = an ideal actuator), got -0.1"},
      {"--actuator-lag 0.0002", "'actuator.time_constant' (0.0002 s) must be at least 'simulation.dt' (0.001 s)"},
      {"--actuator-lag 0.0002", "(from --actuator-lag; also settable: --dt)"},
      {"--q-noise 1e-4 --noise-period 0.0015", "'sensors.noise_period' (0.0015 s) must be a whole multiple of 'simulation.dt'"},
      {"--q-noise 1e-4 --noise-period 0.0015", "from --noise-period"},
      {"--sigma -1", "--sigma: must be >= 0 and finite (0 = the paper's laws), got -1"},
  };
  for (const auto& [args, message] : cases) {
    const Outcome run = Execute(args);
    EXPECT_EQ(run.exit_code, 2) << args << "\n" << run.output;
    EXPECT_THAT(run.output, HasSubstr(message)) << args;
  }
}

TEST(PaperComparisonOptionsTest, AFailedRunExitsOneAndStillWritesItsReport) {
  const fs::path dir = TempDir("failed");
  const Outcome run = Execute("--q0 0.5,2 --qdot0 2,0 --controller blf --no-plots --t-final 1 --out " + dir.string());
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_THAT(run.output, HasSubstr("blf run failed at t = 0"));
  EXPECT_THAT(run.output, HasSubstr("||r(0)|| = 1.8"));
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_FALSE(report["controllers"]["blf"]["completed"].get<bool>());
  EXPECT_THAT(report["controllers"]["blf"]["failure"].get<std::string>(), HasSubstr("barrier set"));
  EXPECT_FALSE(report["controllers"].contains("classical"));
  // Refused at its start: the URDF's limits were never checked, which is not a breach of them.
  EXPECT_TRUE(report["controllers"]["blf"]["urdf_limits"]["q"]["held"].is_null());
  EXPECT_THAT(ReadFile(dir / "report.md"), HasSubstr("| not checked | – |"));
  fs::remove_all(dir);
}

// A run that fails between two log samples (the README's breach, at 2.806 s with samples every 10 ms): the
// report's final ‖e‖ is at the run's end, where θ̂ is taken, not at the last sample 6 ms before it (a user
// review found the two rows of one table 6 ms apart, neither saying when). The table says when.
TEST(PaperComparisonOptionsTest, AFailedRunsFinalErrorIsAtItsEndAsThetaHatIs) {
  const fs::path dir = TempDir("failed_end");
  const Outcome run = Execute("--q0 0,2 --qdot0 0,0 --controller blf --plant analytic --t-final 3 --out " + dir.string());
  ASSERT_EQ(run.exit_code, 1) << run.output;
  // The figures are drawn, fig1 with the breach marked (the plotting script is given where).
  EXPECT_THAT(run.output, ::testing::Not(HasSubstr("drawing the figures failed")));
  EXPECT_TRUE(fs::exists(dir / "fig1_filtered_error.png"));
  const json blf = json::parse(ReadFile(dir / "report.json"))["controllers"]["blf"];
  ASSERT_FALSE(blf["completed"].get<bool>());
  const double end = blf["end_time"].get<double>();
  EXPECT_NEAR(end, 2.806, 1e-9);
  EXPECT_EQ(blf["final_e_time"].get<double>(), end);
  EXPECT_THAT(ReadFile(dir / "report.md"),
              HasSubstr("| end of the run: t (s), where θ̂ and the final ‖e‖ are taken | 2.8060 | – |"));
  fs::remove_all(dir);
}

// Ctrl-C during a long run: the run in progress stops at its next step and the program writes everything
// it simulated (it lost the whole run, and left its staging folder behind). The rows written are the
// rows an uninterrupted run of that length writes.
TEST(PaperComparisonOptionsTest, CtrlCStopsTheRunAndKeepsWhatWasSimulated) {
  const fs::path dir = TempDir("interrupted");
  const auto run = kappa::test_support::RunAndSignal(
      {KAPPA_EXAMPLE_BINARY, "--plant", "analytic", "--no-plots", "--t-final", "300", "--out", dir.string()},
      "blf: t = ", {SIGINT});
  ASSERT_TRUE(run.sent) << run.output;
  EXPECT_EQ(run.exit_code, 130) << run.output;
  EXPECT_THAT(run.output, HasSubstr("blf run interrupted by SIGINT at t = "));
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_EQ(report["interrupted"]["signal"], "SIGINT");
  EXPECT_EQ(report["interrupted"]["controller"], "blf");
  EXPECT_EQ(report["interrupted"]["not_run"], json::array({"classical"}));
  EXPECT_FALSE(report["controllers"].contains("classical"));
  const json blf = report["controllers"]["blf"];
  EXPECT_FALSE(blf["completed"].get<bool>());
  EXPECT_TRUE(blf["interrupted"].get<bool>());
  EXPECT_FALSE(blf.contains("failure")) << "interrupted, not failed";
  // Interrupted, not failed: the constraints held over what was simulated.
  EXPECT_TRUE(blf["satisfied"]["r"].get<bool>());
  const double end = blf["end_time"].get<double>();
  // After the progress line the signal was sent on: at a quarter of 300 s, or at an earlier 5% mark on a
  // slow host (a line every 10 s of wall-clock time); CI's sanitizer build stopped at 60 s.
  const size_t line = run.output.find("blf: t = ");
  ASSERT_NE(line, std::string::npos) << run.output;
  const double signalled_at = std::stod(run.output.substr(line + std::string("blf: t = ").size()));
  EXPECT_GT(signalled_at, 0.0) << run.output;
  EXPECT_GE(end, signalled_at) << run.output;
  EXPECT_LT(end, 300.0);
  EXPECT_EQ(report["interrupted"]["t"].get<double>(), end);
  // Steps of 1 ms to end_time, and one more at each witness crossing (a saturation corner splits its step).
  EXPECT_EQ(blf["stats"]["steps"].get<long>() - blf["stats"]["witness_triggers"].get<long>(), std::lround(end / 1e-3));
  EXPECT_THAT(ReadFile(dir / "report.md"), HasSubstr("**Interrupted**: SIGINT stopped the blf run at t = "));
  EXPECT_THAT(ReadFile(dir / "report.md"), HasSubstr("not run: classical."));
  EXPECT_THAT(ReadFile(dir / "report.md"), HasSubstr("- **blf**: interrupted at t = "));
  EXPECT_THAT(run.output, HasSubstr("classical run not started: a stop signal came"));
  for (const auto& entry : fs::directory_iterator(dir)) {
    EXPECT_EQ(entry.path().filename().string().rfind(".paper_comparison.tmp-", 0), std::string::npos)
        << "staging folder left: " << entry.path();
  }

  // The same rows as a run that was not interrupted, to its last logged sample.
  const std::string csv = ReadFile(dir / "blf.csv");
  const fs::path whole = TempDir("interrupted_whole");
  const Outcome reference = Execute(fmt::format("--plant analytic --no-plots --controller blf --t-final {:.17g} --out {}",
                                                std::ceil(end), whole.string()));
  ASSERT_EQ(reference.exit_code, 0) << reference.output;
  const std::string whole_csv = ReadFile(whole / "blf.csv");
  ASSERT_GT(csv.size(), 1000u);
  EXPECT_EQ(whole_csv.compare(0, csv.size(), csv), 0);
  const std::string last_row = csv.substr(csv.rfind('\n', csv.size() - 2) + 1);
  EXPECT_NEAR(std::stod(last_row), end, 0.01 + 1e-9);  // logged every 10 ms
  fs::remove_all(dir);
  fs::remove_all(whole);
}

// Two runs into one folder at once publish one after the other (their files were renamed into place
// interleaved, leaving a mix of both). The test holds the lock the program takes: the run waits, says so,
// and publishes once the lock is released; while it waits, nothing of it is in --out.
TEST(PaperComparisonOutputTest, RunsIntoOneFolderPublishOneAfterTheOther) {
  const fs::path dir = TempDir("publish_lock");
  fs::create_directories(dir);
  const int lock = ::open((dir / ".paper_comparison.lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  ASSERT_GE(lock, 0);
  ASSERT_EQ(::flock(lock, LOCK_EX), 0);
  bool absent_while_waiting = false;
  const auto run = kappa::test_support::RunWithTrigger(
      {KAPPA_EXAMPLE_BINARY, "--plant", "analytic", "--no-plots", "--t-final", "0.1", "--out", dir.string()},
      "waiting for another run to finish publishing into", [&](pid_t) {
        absent_while_waiting = !fs::exists(dir / "report.json") && !fs::exists(dir / "blf.csv");
        ::close(lock);  // releases it
      });
  ASSERT_TRUE(run.sent) << run.output;
  EXPECT_TRUE(absent_while_waiting);
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(fs::exists(dir / "report.json"));
  EXPECT_TRUE(fs::exists(dir / "classical.csv"));
  fs::remove_all(dir);
}

// A lock file that cannot be had (here a symlink planted in --out, which is not followed) costs the lock,
// with a warning, not the outputs; and the symlink's target is not created.
TEST(PaperComparisonOutputTest, ALockThatCannotBeHadStillPublishes) {
  const fs::path dir = TempDir("lock_symlink");
  fs::create_directories(dir);
  const fs::path target = dir.string() + "_target";
  fs::remove(target);
  fs::create_symlink(target, dir / ".paper_comparison.lock");
  const Outcome run = Execute("--plant analytic --no-plots --t-final 0.1 --out " + dir.string());
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("warning: cannot lock"));
  EXPECT_THAT(run.output, HasSubstr("publishing without it"));
  EXPECT_TRUE(fs::exists(dir / "report.json"));
  EXPECT_FALSE(fs::exists(target));
  fs::remove_all(dir);
}

// A symlink in --out is followed, as WriteCsv follows one: the file it names gets this run's output and the
// link stays (the publication's rename replaced the link with the file). A link into a folder that does not
// exist stops the publication before anything is moved.
TEST(PaperComparisonOutputTest, SymlinksInOutAreFollowedAndKept) {
  const fs::path dir = TempDir("out_links"), figures = TempDir("out_links_figures");
  fs::create_directories(dir);
  fs::create_directories(figures);
  std::ofstream(figures / "blf.csv") << "an older run";
  fs::permissions(figures / "blf.csv", fs::perms::owner_read | fs::perms::owner_write);
  fs::create_symlink(figures / "blf.csv", dir / "blf.csv");
  fs::create_symlink(figures / "report.json", dir / "report.json");  // dangling: created
  const Outcome run = Execute("--plant analytic --no-plots --t-final 0.1 --out " + dir.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (const char* name : {"blf.csv", "report.json"}) {
    EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / name))) << name << " was replaced";
  }
  EXPECT_THAT(ReadFile(figures / "blf.csv"), ::testing::StartsWith("t,"));
  EXPECT_EQ(fs::status(figures / "blf.csv").permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_EQ(json::parse(ReadFile(figures / "report.json"))["scenario"]["simulation"]["t_final"].get<double>(), 0.1);
  EXPECT_TRUE(fs::is_regular_file(dir / "classical.csv"));
  // A link into a missing folder: nothing moved, the message names the link and its target.
  const std::string before = ReadFile(figures / "blf.csv");
  fs::create_symlink(figures / "missing" / "classical.csv", dir / "classical_link");
  fs::remove(dir / "classical.csv");
  fs::rename(dir / "classical_link", dir / "classical.csv");
  const Outcome blocked = Execute("--plant analytic --no-plots --t-final 0.2 --out " + dir.string());
  EXPECT_EQ(blocked.exit_code, 1) << blocked.output;
  EXPECT_THAT(blocked.output, HasSubstr("classical.csv' is a link to '" + (figures / "missing" / "classical.csv").string() +
                                        "', in a folder that does not exist"));
  EXPECT_EQ(ReadFile(figures / "blf.csv"), before);
  fs::remove_all(dir);
  fs::remove_all(figures);
}

// --help lists every option and says what the exit codes mean.
TEST(PaperComparisonOptionsTest, HelpListsTheOptionsAndTheExitCodes) {
  const Outcome run = Execute("--help");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  for (const char* option : {"--out", "--scenario", "--t-final", "--q0", "--qdot0", "--plant", "--integrator", "--dt",
                             "--rtol", "--atol", "--log-period", "--controller", "--print-scenario", "--no-plots"}) {
    EXPECT_THAT(run.output, HasSubstr(option));
  }
  // Each option's default, the scenario's (which --print-scenario prints as JSON).
  const json scenario = json::parse(Execute("--print-scenario").output);
  EXPECT_THAT(run.output, HasSubstr(fmt::format("simulated horizon, s (default {:g})", scenario["simulation"]["t_final"].get<double>())));
  EXPECT_THAT(run.output, HasSubstr(fmt::format("(default {})", scenario["simulation"]["integrator"].get<std::string>())));
  EXPECT_THAT(run.output, HasSubstr(fmt::format("default {:g})", scenario["simulation"]["dt"].get<double>())));
  EXPECT_THAT(run.output, HasSubstr(fmt::format("default: the scenario's, {:g},{:g} for the paper's arm)",
                                                scenario["initial"]["q"][0].get<double>(),
                                                scenario["initial"]["q"][1].get<double>())));
  EXPECT_THAT(run.output, HasSubstr("Exit codes: 0 every run completed; 1 a run failed"));
  EXPECT_THAT(run.output, HasSubstr("130 / 143 stopped by Ctrl-C / SIGTERM"));
  EXPECT_THAT(run.output, HasSubstr("2 bad input, an --out that cannot be created included"));
}

// A second signal, of either kind, ends the program at once: nothing is written, and the previous run's
// outputs in --out stay as they were.
TEST(PaperComparisonOptionsTest, ASecondSignalQuitsAtOnceAndLeavesTheOutputsAlone) {
  const fs::path dir = TempDir("second_signal");
  fs::create_directories(dir);
  { std::ofstream(dir / "report.json") << "{\"earlier\": true}\n"; }
  const auto run = kappa::test_support::RunAndSignal(
      {KAPPA_EXAMPLE_BINARY, "--plant", "analytic", "--no-plots", "--t-final", "300", "--out", dir.string()},
      "blf: t = ", {SIGINT, SIGTERM});
  ASSERT_TRUE(run.sent) << run.output;
  EXPECT_EQ(run.exit_code, -1) << run.output;
  EXPECT_TRUE(run.term_signal == SIGINT || run.term_signal == SIGTERM) << run.term_signal;
  EXPECT_EQ(ReadFile(dir / "report.json"), "{\"earlier\": true}\n");
  EXPECT_FALSE(fs::exists(dir / "blf.csv"));
  fs::remove_all(dir);
}

// A run of many steps says how many before it starts, and how to stop it; stopped at once, it keeps its
// first steps. (The signal may arrive before the run's first step: the first run always starts, and
// stops after that step; under the sanitizers it did arrive first, and nothing was written.)
TEST(PaperComparisonOptionsTest, ALongRunSaysHowLongAndCanBeStoppedAtOnce) {
  const fs::path dir = TempDir("long_run");
  const auto run = kappa::test_support::RunAndSignal({KAPPA_EXAMPLE_BINARY, "--plant", "analytic", "--no-plots",
                                                      "--controller", "blf", "--dt", "1e-6", "--log-period", "1e-4",
                                                      "--t-final", "20", "--out", dir.string()},
                                                     "Ctrl-C stops a run and keeps what it simulated", {SIGINT});
  ASSERT_TRUE(run.sent) << run.output;
  EXPECT_THAT(run.output, HasSubstr("each run takes 20000000 steps of 1e-06 s"));
  EXPECT_EQ(run.exit_code, 130) << run.output;
  const json blf = json::parse(ReadFile(dir / "report.json"))["controllers"]["blf"];
  EXPECT_TRUE(blf["interrupted"].get<bool>());
  EXPECT_GT(blf["end_time"].get<double>(), 0.0);
  EXPECT_LT(blf["end_time"].get<double>(), 20.0);
  fs::remove_all(dir);
}

// SIGTERM (what `timeout` and service managers send) is handled the same way, with its own exit code.
TEST(PaperComparisonOptionsTest, SigtermStopsTheRunToo) {
  const fs::path dir = TempDir("terminated");
  const auto run = kappa::test_support::RunAndSignal({KAPPA_EXAMPLE_BINARY, "--plant", "analytic", "--no-plots",
                                                      "--controller", "classical", "--t-final", "300", "--out",
                                                      dir.string()},
                                                     "classical: t = ", {SIGTERM});
  ASSERT_TRUE(run.sent) << run.output;
  EXPECT_EQ(run.exit_code, 143) << run.output;
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_EQ(report["interrupted"]["signal"], "SIGTERM");
  EXPECT_EQ(report["interrupted"]["not_run"], json::array());
  EXPECT_TRUE(report["controllers"]["classical"]["interrupted"].get<bool>());
  EXPECT_TRUE(fs::exists(dir / "classical.csv"));
  fs::remove_all(dir);
}

// The README's dopri5 case: ‖r‖ climbs to within 3e-10 of κ and error control needs a step below min_step
// at t = 2.871 s. No breach is found, but the ‖r‖ row said only "**no**" with no time; it says why.
TEST(PaperComparisonOptionsTest, ARunThatFailsShortOfTheBarrierSaysSoInTheRRow) {
  const fs::path dir = TempDir("dopri5_min_step");
  const Outcome run = Execute("--integrator dopri5 --rtol 1e-10 --q0 0,2 --qdot0 0,0 --controller blf --plant analytic "
                              "--t-final 3 --no-plots --out " + dir.string());
  ASSERT_EQ(run.exit_code, 1) << run.output;
  const json blf = json::parse(ReadFile(dir / "report.json"))["controllers"]["blf"];
  EXPECT_TRUE(blf["barrier_breach"].is_null());
  EXPECT_THAT(blf["failure"].get<std::string>(), HasSubstr("below min_step 1e-12 s"));
  // and why: the last accepted step is within 3e-10 of the barrier.
  EXPECT_THAT(blf["failure"].get<std::string>(),
              AllOf(HasSubstr("(at the last accepted step, t = 2.87"), HasSubstr("is within "),
                    HasSubstr("of kappa = 0.5625: near the barrier, whose term 1/(kappa^2 - r^T r) grows without bound)")));
  EXPECT_NEAR(blf["end_time"].get<double>(), 2.871, 5e-4);
  EXPECT_GT(blf["max_norm_r"].get<double>(), 0.5625 - 1e-9);
  EXPECT_LT(blf["max_norm_r"].get<double>(), 0.5625);
  EXPECT_THAT(ReadFile(dir / "report.md"), HasSubstr("| **no**: the run failed at t = 2.8710 s (see Runs) |"));
  fs::remove_all(dir);
}

// A subnormal initial value is a number (strtod's ERANGE for it is an underflow, not an overflow).
TEST(PaperComparisonOptionsTest, ASubnormalInitialValueIsANumber) {
  const fs::path dir = TempDir("subnormal");
  const Outcome run = Execute("--qdot0 1e-320,0 --plant analytic --no-plots --t-final 0.01 --out " + dir.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_EQ(report["scenario"]["initial"]["qdot"][0].get<double>(), 1e-320);
  fs::remove_all(dir);
}

// Command-line options apply before the scenario is validated: a file whose horizon is shorter than the
// default dt was refused before --dt could apply.
TEST(PaperComparisonOptionsTest, OptionsCanMendAScenarioFile) {
  const fs::path dir = TempDir("mend");
  fs::create_directories(dir);
  std::ofstream(dir / "s.json") << R"({"simulation": {"t_final": 0.0005}})";
  const Outcome run = Execute("--scenario " + (dir / "s.json").string() + " --dt 0.0001 --print-scenario");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const json printed = json::parse(run.output);
  EXPECT_EQ(printed["simulation"]["t_final"].get<double>(), 0.0005);
  EXPECT_EQ(printed["simulation"]["dt"].get<double>(), 0.0001);
  fs::remove_all(dir);
}

// The --out write test was a probe file '.write_test': a user's file of that name was overwritten and
// deleted, and a folder of that name made --out "not writable".
TEST(PaperComparisonOutputTest, TheWriteTestLeavesTheUsersFilesAlone) {
  const fs::path out = TempDir("probe");
  fs::create_directories(out / "sub");
  std::ofstream(out / ".write_test") << "mine";
  const Outcome run = Execute("--plant analytic --no-plots --t-final 0.1 --out " + out.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(ReadFile(out / ".write_test"), "mine");
  fs::remove(out / ".write_test");
  fs::create_directories(out / ".write_test");
  const Outcome again = Execute("--plant analytic --no-plots --t-final 0.1 --out " + out.string());
  EXPECT_EQ(again.exit_code, 0) << again.output;
  EXPECT_TRUE(fs::is_directory(out / ".write_test"));
  fs::remove_all(out);
}

// report.md gave "integrator dopri5 (dt 0.001 s)", a dt the run never used.
TEST(PaperComparisonOutputTest, TheReportGivesTheSettingsOfTheIntegratorUsed) {
  const fs::path out = TempDir("dopri5");
  const Outcome run = Execute("--plant analytic --no-plots --t-final 0.1 --integrator dopri5 --rtol 1e-7 --out " + out.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string md = ReadFile(out / "report.md");
  EXPECT_THAT(md, HasSubstr("integrator dopri5 (rtol 1e-07, atol 1e-10, max step 0.01 s)"));
  EXPECT_THAT(md, ::testing::Not(HasSubstr("dt 0.001")));
  const Outcome fixed = Execute("--plant analytic --no-plots --t-final 0.1 --out " + out.string());
  ASSERT_EQ(fixed.exit_code, 0) << fixed.output;
  EXPECT_THAT(ReadFile(out / "report.md"), HasSubstr("integrator rk4 (dt 0.001 s)"));
  fs::remove_all(out);
}

TEST(PaperComparisonOutputTest, WitnessLocalizationCanBeTurnedOffAndTheReportSaysSo) {
  const fs::path out = TempDir("no_witness");
  const Outcome run = Execute("--plant analytic --no-plots --t-final 1 --controller blf --no-witness-localization --out " +
                              out.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string md = ReadFile(out / "report.md");
  EXPECT_THAT(md, HasSubstr("integrator rk4 (dt 0.001 s, witness localization off)"));
  EXPECT_THAT(md, HasSubstr("1000 steps, 4000 derivative evaluations, 0 witness crossings"));
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_EQ(report["scenario"]["simulation"]["witness_localization"], false);
  fs::remove_all(out);
}

// Sensor noise and an actuator lag from the command line: into the scenario the report records, said in the
// report's first lines (every number then is of that loop), and the figures drawn; without them, not a word.
TEST(PaperComparisonOutputTest, SensorNoiseAndAnActuatorLagReachTheScenarioAndTheReportSaysSo) {
  const fs::path out = TempDir("noise_lag");
  // With the figures: fig2 is then labelled the controllers' measured e (the script's --measured-e).
  const Outcome run = Execute("--plant analytic --t-final 0.5 --q-noise 1e-4 --qdot-noise 2e-3 --noise-period "
                              "0.002 --noise-seed 42 --actuator-lag 0.005 --out " + out.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(fs::is_regular_file(out / "fig2_tracking_error.png"));
  const std::string md = ReadFile(out / "report.md");
  EXPECT_THAT(md, HasSubstr("Sensor noise (not in the paper): Gaussian, σ = 0.0001 on each measured q and 0.002 on each "
                            "q̇, drawn every 0.002 s (seed 42)"));
  EXPECT_THAT(md, HasSubstr("Actuator lag (not in the paper): T = 0.005 s per joint"));
  EXPECT_THAT(md, ::testing::Not(HasSubstr("σ-modification")));
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_EQ(report["scenario"]["sensors"]["q_noise"], 1e-4);
  EXPECT_EQ(report["scenario"]["sensors"]["qdot_noise"], 2e-3);
  EXPECT_EQ(report["scenario"]["sensors"]["noise_period"], 0.002);
  EXPECT_EQ(report["scenario"]["sensors"]["noise_seed"], 42u);
  EXPECT_EQ(report["scenario"]["actuator"]["time_constant"], 0.005);
  // The logged τ is the lag's: 0 at t = 0.
  const std::string csv = ReadFile(out / "blf.csv");
  const auto header_end = csv.find('\n');
  const std::string header = csv.substr(0, header_end);
  const std::string first_row = csv.substr(header_end + 1, csv.find('\n', header_end + 1) - header_end - 1);
  std::vector<std::string> names, values;
  std::stringstream hs(header), rs(first_row);
  for (std::string cell; std::getline(hs, cell, ',');) names.push_back(cell);
  for (std::string cell; std::getline(rs, cell, ',');) values.push_back(cell);
  ASSERT_EQ(names.size(), values.size());
  const auto tau_1 = std::find(names.begin(), names.end(), "tau_1");
  ASSERT_NE(tau_1, names.end());
  EXPECT_EQ(std::stod(values[static_cast<size_t>(tau_1 - names.begin())]), 0.0);
  const Outcome leaky = Execute("--plant analytic --no-plots --t-final 0.1 --sigma 0.1 --out " + out.string());
  ASSERT_EQ(leaky.exit_code, 0) << leaky.output;
  EXPECT_THAT(ReadFile(out / "report.md"), HasSubstr("σ-modification (not in the paper): θ̂̇ gains −σ Γ θ̂, σ = 0.1 (BLF) and 0.1 (classical)"));
  EXPECT_EQ(json::parse(ReadFile(out / "report.json"))["scenario"]["blf"]["sigma"], 0.1);
  const Outcome plain = Execute("--plant analytic --no-plots --t-final 0.1 --out " + out.string());
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  EXPECT_THAT(ReadFile(out / "report.md"),
              ::testing::AllOf(::testing::Not(HasSubstr("Sensor noise")), ::testing::Not(HasSubstr("Actuator lag"))));
  fs::remove_all(out);
}

// --effort-limits: the plant's torque clamped to the URDF's <limit effort> (5 N·m a joint on the paper's arm):
// said in the report, in the scenario it records, the classical run's τ within the limits (and its URDF
// effort limits kept), and refused with the analytic plant, naming the option.
TEST(PaperComparisonOutputTest, EffortLimitsClampThePlantsTorqueAndTheReportSaysSo) {
  const fs::path out = TempDir("effort_limits");
  const Outcome run = Execute("--effort-limits --t-final 0.5 --no-plots --out " + out.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(ReadFile(out / "report.md"),
              HasSubstr("Effort limits (not in the paper): the torque the plant receives is clamped to the URDF's "
                        "`<limit effort>` per joint"));
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_EQ(report["scenario"]["actuator"]["effort_limits"], true);
  EXPECT_THAT(ReadFile(out / "classical.csv").substr(0, 2000), HasSubstr("tau_c_1,tau_c_2\n"));
  const Outcome analytic = Execute("--effort-limits --plant analytic --no-plots --out " + out.string() + "_analytic");
  EXPECT_EQ(analytic.exit_code, 2) << analytic.output;
  EXPECT_THAT(analytic.output, AllOf(HasSubstr("'plant.model' 'analytic' has no URDF"),
                                     HasSubstr("from --plant, --effort-limits")));
  EXPECT_FALSE(fs::exists(out.string() + "_analytic"));
  fs::remove_all(out);
}

// --stop-stiffness, --stop-dissipation: the report says the plant has joint stops, the scenario records them,
// and a stiffness the step cannot follow is refused naming the option.
TEST(PaperComparisonOutputTest, JointStopsReachTheScenarioAndTheReport) {
  const fs::path out = TempDir("joint_stops");
  const Outcome run = Execute("--stop-stiffness 1e4 --stop-dissipation 0.5 --t-final 0.2 --no-plots --out " + out.string());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string md = ReadFile(out / "report.md");
  EXPECT_THAT(md, HasSubstr("Joint stops (not in the paper): the plant pushes a joint back past its URDF's position "
                            "`<limit>` with −k x (1 + d q̇), k = 10000 N·m/rad, d = 0.5 s/rad (N/m and s/m for a prismatic joint"));
  EXPECT_THAT(md, HasSubstr("(`<limit>`; the plant holds joints at the position limits with compliant stops (a little "
                            "past them) and enforces no others"));
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_EQ(report["scenario"]["plant"]["stop_stiffness"], 1e4);
  EXPECT_EQ(report["scenario"]["plant"]["stop_dissipation"], 0.5);
  const Outcome stiff = Execute("--stop-stiffness 1e8 --no-plots --out " + out.string() + "_stiff");
  EXPECT_EQ(stiff.exit_code, 2) << stiff.output;
  EXPECT_THAT(stiff.output, AllOf(HasSubstr("'plant.stop_stiffness' = 100000000"), HasSubstr("(from --stop-stiffness")));
  EXPECT_FALSE(fs::exists(out.string() + "_stiff"));
  const Outcome negative = Execute("--stop-stiffness -1 --no-plots --out " + out.string() + "_bad");
  EXPECT_EQ(negative.exit_code, 2);
  EXPECT_THAT(negative.output, HasSubstr("--stop-stiffness: must be >= 0 and finite (0 = no joint stops), got -1"));
  fs::remove_all(out);
}

// An empty value ("--dt ''", as from an unset shell variable) is refused, a number's as a text's: a number's
// ran with the default before.
TEST(PaperComparisonOptionsTest, AnEmptyNumberIsRefused) {
  for (const char* option :
       {"--dt", "--t-final", "--sigma", "--friction-velocity", "--stop-stiffness", "--q-noise", "--q0", "--scenario"}) {
    const Outcome run = Execute(fmt::format("{} '' --no-plots --out {}", option, TempDir("empty_number").string()));
    EXPECT_EQ(run.exit_code, 2) << option << ": " << run.output;
    EXPECT_THAT(run.output, HasSubstr(fmt::format("{}: empty value", option))) << option;
  }
}

// The bundled scenario of the plant's additions (friction in the URDF, joint stops, effort limits, the URDF's
// own model, a σ-modification) runs, and its report says each.
TEST(PaperComparisonOutputTest, TheFrictionStopsAndEffortScenarioRuns) {
  const fs::path out = TempDir("friction_stops_effort");
  const Outcome run = Execute(fmt::format(
      "--scenario {}/examples/paper_comparison/scenarios/friction_stops_effort.json --t-final 0.5 --no-plots --out {}",
      KAPPA_SOURCE_DIR, out.string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string md = ReadFile(out / "report.md");
  for (const char* line : {"Joint stops (not in the paper)", "Effort limits (not in the paper)",
                           "Joint shoulder (friction 0.5) has Coulomb friction", "σ-modification (not in the paper)",
                           "the controllers' model (the URDF's) knows it, as its known forces h0"}) {
    EXPECT_THAT(md, HasSubstr(line));
  }
  EXPECT_EQ(json::parse(ReadFile(out / "report.json"))["plant_check"]["matches"], true);
  fs::remove_all(out);
}

// The bundled stick-slip scenario (the friction arm, the paper's model) runs, and its report says how the
// friction is applied and why the loops are not linearized.
TEST(PaperComparisonOutputTest, TheStickSlipScenarioRuns) {
  const fs::path out = TempDir("stick_slip");
  const Outcome run = Execute(fmt::format(
      "--scenario {}/examples/paper_comparison/scenarios/stick_slip.json --t-final 0.5 --no-plots --out {}",
      KAPPA_SOURCE_DIR, out.string()));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string md = ReadFile(out / "report.md");
  EXPECT_THAT(md, HasSubstr("Joint shoulder (friction 0.5) has Coulomb friction (`<dynamics friction>`), which the plant "
                            "applies by stick-slip"));
  EXPECT_THAT(md, HasSubstr("not computed (joint 'shoulder' starts at rest under stick-slip friction"));
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_EQ(report["scenario"]["plant"]["friction_law"], "stick_slip");
  EXPECT_EQ(report["linearization"]["blf"]["computed"], false);
  fs::remove_all(out);
}

// A scenario file in a folder whose name is not UTF-8 (Latin-1 "é"): its URDF's absolute path made
// nlohmann's dump() throw, an abort in --print-scenario and a finished run's outputs deleted.
TEST(PaperComparisonOutputTest, APathThatIsNotUtf8IsReportedNotFatal) {
  const fs::path root = TempDir("latin1");
  const fs::path dir = root / "caf\xe9";
  fs::create_directories(dir);
  fs::copy_file(fs::path(KAPPA_SOURCE_DIR) / "models/urdf/two_link_arm.urdf", dir / "arm.urdf");
  std::ofstream(dir / "s.json") << R"({"plant": {"urdf": "arm.urdf"}})";
  const std::string scenario = "--scenario \"" + (dir / "s.json").string() + "\"";
  const Outcome printed = Execute(scenario + " --print-scenario");
  ASSERT_EQ(printed.exit_code, 0) << printed.output;
  // The path stays as written (JSON holds UTF-8 only), so the printed scenario reads back to the same run.
  EXPECT_EQ(json::parse(printed.output)["plant"]["urdf"].get<std::string>(), "arm.urdf");
  std::ofstream(dir / "printed.json") << printed.output;
  const Outcome run = Execute("--scenario \"" + (dir / "printed.json").string() + "\" --no-plots --t-final 0.05 --out \"" +
                              (root / "out").string() + "\"");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(fs::exists(root / "out" / "blf.csv"));
  // The report shows the file used, its undecodable byte as U+FFFD.
  const json report = json::parse(ReadFile(root / "out" / "report.json"));
  EXPECT_THAT(report["urdf_resolved"].get<std::string>(), HasSubstr("caf\uFFFD/arm.urdf"));
  fs::remove_all(root);
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// A stop signal after a failed run: the exit code is the signal's (128 + it), over the failed run's 1, as
// the help says; the report has both.
TEST(PaperComparisonOptionsTest, ASignalAfterAFailedRunExitsWithTheSignalsCode) {
  const fs::path dir = TempDir("failed_then_interrupted");
  const auto run = kappa::test_support::RunAndSignal(
      {KAPPA_EXAMPLE_BINARY, "--q0", "0.5,2", "--qdot0", "2,0", "--plant", "analytic", "--no-plots", "--t-final", "300",
       "--out", dir.string()},
      "classical: t = ", {SIGINT});
  ASSERT_TRUE(run.sent) << run.output;
  EXPECT_THAT(run.output, HasSubstr("blf run failed at t = 0"));
  EXPECT_EQ(run.exit_code, 130) << run.output;
  const json report = json::parse(ReadFile(dir / "report.json"));
  EXPECT_FALSE(report["controllers"]["blf"]["completed"].get<bool>());
  EXPECT_EQ(report["interrupted"]["controller"], "classical");
  fs::remove_all(dir);
}

}  // namespace
