// paper_comparison: the paper's closed loop (Ghosh & Bhasin, Section IV) with the proposed BLF controller
// and the classical adaptive one, compared on the same scenario. Writes report.json, report.md, CSV logs,
// the six figures and the diagram picture into --out. Exit codes: 0 success, 1 a run failed or an output
// could not be made (a figure, the publication into --out), 2 bad input (refused before --out is touched;
// an --out that cannot be created is one),
// 128 + the signal (130 for Ctrl-C, 143 for SIGTERM) when interrupted during the runs, whatever else failed:
// the run in progress stops at its next step and everything simulated until then is written, as for a
// failed run; a signal while the outputs are written ends the program and leaves --out as it was.

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <csignal>
#include <cctype>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "kappa/diagrams/paper_loop.h"
#include "kappa/diagrams/scenario.h"
#include "kappa/framework/atomic_file.h"
#include "kappa/systems/design_check.h"

namespace {

// SIGINT (Ctrl-C) and SIGTERM during the runs: the handler asks the run in progress to stop at its next step
// (RunPaperLoop's stop_requested), and the program writes what was simulated. The handler is installed for
// the runs alone: a signal while the outputs are written or drawn takes its default action and ends the
// program, leaving --out as it was (the staging folder it leaves is removed by the next run into that
// folder). Its first signal puts both back to their default action, so that a second one, of either
// kind, ends the program at once.
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free,
              "the signal handler sets them");
std::atomic<int> g_stop_signal{0};  // the first signal caught, or 0
std::atomic<bool> g_stop_requested{false};
constexpr int kStopSignals[] = {SIGINT, SIGTERM};
struct sigaction g_previous_action[2];
std::atomic<bool> g_handler_installed[2];  // read by the handler (static: they start false)

extern "C" void OnStopSignal(int signal) {
  // Only async-signal-safe calls (sigaction is one) and lock-free atomics.
  struct sigaction default_action {};
  default_action.sa_handler = SIG_DFL;
  sigemptyset(&default_action.sa_mask);
  for (int k = 0; k < 2; ++k) {
    if (g_handler_installed[k]) sigaction(kStopSignals[k], &default_action, nullptr);
  }
  int none = 0;
  g_stop_signal.compare_exchange_strong(none, signal);
  g_stop_requested.store(true);
}

void InstallStopHandlers() {
  for (int k = 0; k < 2; ++k) {
    // A signal ignored by whoever started the program (nohup, a background job of a script) stays ignored.
    if (sigaction(kStopSignals[k], nullptr, &g_previous_action[k]) != 0 || g_previous_action[k].sa_handler == SIG_IGN) {
      continue;
    }
    struct sigaction action {};
    action.sa_handler = OnStopSignal;
    sigemptyset(&action.sa_mask);
    for (int signal : kStopSignals) sigaddset(&action.sa_mask, signal);
    action.sa_flags = SA_RESTART;  // a write or wait it lands in goes on (the handler only sets flags)
    // Marked first: a signal the moment the handler is in place finds it marked, and resets it.
    g_handler_installed[k] = true;
    if (sigaction(kStopSignals[k], &action, nullptr) != 0) g_handler_installed[k] = false;
  }
}

// Back to what they were before InstallStopHandlers (unless a signal already reset them to the default).
void RestoreStopHandlers() {
  sigset_t both, previous_mask;
  sigemptyset(&both);
  for (int signal : kStopSignals) sigaddset(&both, signal);
  sigprocmask(SIG_BLOCK, &both, &previous_mask);
  if (g_stop_signal.load() == 0) {
    for (int k = 0; k < 2; ++k) {
      if (g_handler_installed[k]) sigaction(kStopSignals[k], &g_previous_action[k], nullptr);
    }
  }
  g_handler_installed[0] = false;
  g_handler_installed[1] = false;
  sigprocmask(SIG_SETMASK, &previous_mask, nullptr);
}

// A wall-clock duration for progress lines: "0.41 s", "12 s", "3 min 20 s", "2 h 05 min".
std::string Duration(double seconds) {
  if (!(seconds < 3.6e7)) return fmt::format("{:.3g} h", seconds / 3600);
  if (seconds < 10) return fmt::format("{:.2g} s", seconds);
  const long s = std::lround(seconds);
  if (s < 60) return fmt::format("{} s", s);
  if (s < 3600) return fmt::format("{} min {:02} s", s / 60, s % 60);
  return fmt::format("{} h {:02} min", s / 3600, (s % 3600) / 60);
}

std::string SignalName(int signal) {
  if (signal == SIGINT) return "SIGINT";
  if (signal == SIGTERM) return "SIGTERM";
  return fmt::format("signal {}", signal);
}

using kappa::diagrams::ControllerKind;
using kappa::diagrams::RunResult;
using kappa::diagrams::Scenario;
using nlohmann::json;

struct BadInput : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// The options that set a scenario's fields, and those fields as the library's messages quote them.
constexpr std::pair<const char*, std::string_view> kScenarioOptions[] = {
    {"--t-final", "'simulation.t_final'"}, {"--dt", "'simulation.dt'"},
    {"--rtol", "'simulation.rtol'"},       {"--atol", "'simulation.atol'"},
    {"--log-period", "'simulation.log_period'"}, {"--integrator", "'simulation.integrator'"},
    {"--q0", "'initial.q'"},               {"--qdot0", "'initial.qdot'"},
    {"--plant", "'plant.model'"},         {"--known-model", "'plant.known_model'"},
    {"--q-noise", "'sensors.q_noise'"},   {"--qdot-noise", "'sensors.qdot_noise'"},
    {"--noise-period", "'sensors.noise_period'"}, {"--noise-seed", "'sensors.noise_seed'"},
    {"--actuator-lag", "'actuator.time_constant'"}, {"--sigma", "sigma'"},
    {"--friction-velocity", "'plant.friction_velocity'"}, {"--friction-law", "'plant.friction_law'"},
    {"--effort-limits", "'actuator.effort_limits'"},
    {"--stop-stiffness", "'plant.stop_stiffness'"}, {"--stop-dissipation", "'plant.stop_dissipation'"}};

// θ of the controllers' model, which θ̂ estimates (the report's row and fig6): [p3, fd1, fd2] of the paper's
// arm, or [β, d1, …, dn] of the URDF's own model.
Eigen::VectorXd TrueTheta(const Scenario& s) { return kappa::diagrams::MakeControllerModel(s)->true_parameters(); }

bool KnowsThePapersArm(const Scenario& s) { return s.known_model == kappa::diagrams::KnownModel::kAnalytic; }

// The names of θ's entries: with hats as the report writes the estimates, or plain with units as fig6 labels
// its axes (matplotlib's fonts render no combining hat). `prismatic`: 0-based coordinates whose damping is
// in N·s/m.
std::vector<std::string> ThetaNames(const Scenario& s, bool hats, const std::vector<int>& prismatic = {}) {
  if (KnowsThePapersArm(s)) {
    return hats ? std::vector<std::string>{"p̂₃", "f̂d₁", "f̂d₂"}
                : std::vector<std::string>{"p₃ (kg·m²)", "fd₁ (N·m·s)", "fd₂ (N·m·s)"};
  }
  std::vector<std::string> names{hats ? "β̂" : "β (scale on Coriolis + gravity, 1)"};
  for (int i = 1; i <= s.num_joints(); ++i) {
    const bool slides = std::find(prismatic.begin(), prismatic.end(), i - 1) != prismatic.end();
    names.push_back(hats ? fmt::format("d̂{}", i) : fmt::format("d{} ({})", i, slides ? "N·s/m" : "N·m·s"));
  }
  return names;
}

// v's entries, each formatted by `format`, separated by ", ".
std::string JoinNumbers(const Eigen::VectorXd& v, const char* format = "{}") {
  return fmt::format(fmt::runtime(format), fmt::join(v.data(), v.data() + v.size(), ", "));
}

// One number per joint of the scenario's arm, comma-separated.
Eigen::VectorXd ParseJointVector(const std::string& option, const std::string& text, int n) {
  const auto bad = [&] {
    return BadInput(fmt::format("{}: expected {} comma-separated finite numbers (one per joint of the scenario's "
                                "arm), got '{}'",
                                option, n, text));
  };
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  // getline drops an empty last field ("0.1,1.9,"): a trailing comma is refused here.
  if (!text.empty() && text.back() == ',') throw bad();
  while (std::getline(in, item, ',')) {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(item.c_str(), &end);
    // ERANGE with a result of at most DBL_MIN is an underflow (1e-320 is a subnormal, 0 for any purpose
    // here), not the overflow that strtod also reports with ERANGE.
    const bool overflow = errno == ERANGE && !(std::abs(v) <= DBL_MIN);
    if (item.empty() || end == item.c_str() || *end != '\0' || overflow || !std::isfinite(v)) throw bad();
    values.push_back(v);
  }
  if (static_cast<int>(values.size()) != n) throw bad();
  return Eigen::Map<const Eigen::VectorXd>(values.data(), n);
}

void RequirePositive(const std::string& option, double value) {
  if (!(value > 0) || !std::isfinite(value)) {
    throw BadInput(fmt::format("{}: must be > 0{}, got {}", option, std::isinf(value) ? " and finite" : "", value));
  }
}

// A vector's entries, with null for an infinite one (JSON has no infinity).
json VectorJson(const Eigen::VectorXd& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(std::isfinite(v[i]) ? json(v[i]) : json(nullptr));
  return a;
}

json ControllerJson(const RunResult& r) {
  json c;
  // null where nothing was measured (a run refused at its start), not a 0 that would read as a result.
  const auto norm = [](const kappa::systems::NormRecord& rec) { return rec.samples > 0 ? json(rec.max_norm) : json(nullptr); };
  c["max_norm_r"] = norm(r.r);
  c["max_norm_q"] = norm(r.q);
  c["max_norm_qdot"] = norm(r.qdot);
  c["max_norm_tau"] = norm(r.tau);
  c["final_norm_e"] = r.has_tracking ? json(r.final_norm_e) : json(nullptr);
  c["final_e_time"] = r.has_tracking ? json(r.final_e_time) : json(nullptr);
  c["rms_norm_e"] = r.has_tracking ? json(r.rms_norm_e) : json(nullptr);
  c["final_theta_hat"] = std::vector<double>(r.final_theta_hat.data(), r.final_theta_hat.data() + r.final_theta_hat.size());
  c["satisfied"] = {{"r", r.satisfied_r()}, {"q", r.satisfied_q()}, {"qdot", r.satisfied_qdot()}, {"tau", r.satisfied_tau()}};
  c["stats"] = {{"steps", r.stats.steps},
                {"derivative_evaluations", r.stats.derivative_evaluations},
                {"rejected_steps", r.stats.rejected_steps},
                {"witness_triggers", r.stats.witness_triggers},
                {"wall_s", r.wall_s}};
  c["completed"] = r.completed;
  c["interrupted"] = r.interrupted;
  c["end_time"] = r.end_time;
  if (!r.completed && !r.interrupted) c["failure"] = r.failure;
  auto first = [](const kappa::systems::NormRecord& rec) { return rec.violated() ? json(rec.first_violation) : json(nullptr); };
  c["first_violation"] = {{"r", first(r.r)}, {"q", first(r.q)}, {"qdot", first(r.qdot)}, {"tau", first(r.tau)}};
  // The monitors above see accepted steps; a breach is found at an integrator stage, which may be past the
  // last of them (max_norm_r then stays below κ while satisfied.r is false).
  c["barrier_breach"] = r.barrier_breach ? json{{"t", r.barrier_breach->time}, {"norm_r", r.barrier_breach->norm_r},
                                                {"where", r.breach_at_stage() ? "integrator stage" : "accepted step"}}
                                         : json(nullptr);
  // The plant URDF's joint limits, which the Simbody plant does not enforce (null with the analytic plant).
  c["urdf_limits"] = nullptr;
  if (r.urdf_limits) {
    const auto& joints = r.urdf_limits->joints;
    const auto range = [&](const kappa::systems::RangeRecord& rec) {
      // held: null when nothing was checked (a run refused at its start), not a false that reads as a breach.
      return json{{"held", rec.samples > 0 ? json(!rec.violated()) : json(nullptr)},
                  {"first_violation", rec.violated() ? json{{"t", rec.first_violation},
                                                            {"joint", joints.at(rec.first_entry)},
                                                            {"value", rec.first_value}}
                                                     : json(nullptr)},
                  {"max_excess", rec.violated() ? json{{"by", rec.max_excess},
                                                       {"joint", joints.at(rec.max_excess_entry)},
                                                       {"t", rec.time_of_max_excess}}
                                                : json(nullptr)},
                  {"violation_duration", rec.violation_duration},
                  {"min", rec.samples > 0 ? VectorJson(rec.min) : json(nullptr)},
                  {"max", rec.samples > 0 ? VectorJson(rec.max) : json(nullptr)}};
    };
    c["urdf_limits"] = {{"q", range(r.urdf_limits->q)}, {"qdot", range(r.urdf_limits->qdot)}, {"tau", range(r.urdf_limits->tau)}};
  }
  return c;
}

// The limits themselves, with null for "no limit".
json UrdfLimitsJson(const kappa::diagrams::UrdfLimitsResult& u) {
  return {{"joints", u.joints},
          {"lower", VectorJson(u.limits.lower)},
          {"upper", VectorJson(u.limits.upper)},
          {"velocity", VectorJson(u.limits.velocity)},
          {"effort", VectorJson(u.limits.effort)}};
}

std::string Yes(bool b) { return b ? "yes" : "**no**"; }

// Four decimals, or four digits for a value too large for that to read (a diverged run's ‖τ‖ of 1e106
// printed as 107 digits).
std::string Decimals4(double x) { return std::abs(x) < 1e6 ? fmt::format("{:.4f}", x) : fmt::format("{:.4g}", x); }

// One line on how the plant compares with the controllers' model, for stderr and report.md.
std::string PlantCheckText(const kappa::diagrams::PlantModelCheck& c) {
  const bool paper = c.model == kappa::diagrams::KnownModel::kAnalytic;
  const std::string model = paper ? "the paper's analytic arm" : "the plant URDF's own Simbody model";
  if (c.dynamics_match()) {
    return fmt::format("the plant's qddot matches the controllers' model ({}) to {:.2g} over {} points of the "
                       "constraint set{}",
                       model, c.max_difference, c.samples,
                       c.same_model ? " (no model error by construction: the runs test the estimation of θ alone)" : "");
  }
  return fmt::format("the plant's qddot differs from the controllers' model ({}) by up to {:.4g} (against a largest "
                     "qddot of {:.4g}) at q = [{}], qdot = [{}], tau = [{}], over {} points of the constraint set: the "
                     "runs test the controllers under model error",
                     model, c.max_difference, c.max_model_qddot, JoinNumbers(c.q, "{:.4g}"),
                     JoinNumbers(c.qdot, "{:.4g}"), JoinNumbers(c.tau, "{:.4g}"), c.samples);
}

// Whether the controllers' model knows the plant's Coulomb friction.
// How the plant applies the friction, for the report (`markdown`: with the scenario's fields) and the console:
// `smooth` is the smooth law's formula, `qdot` the rate's name.
std::string FrictionLawText(const kappa::diagrams::PlantModelCheck& c, bool markdown) {
  const char* qdot = markdown ? "q̇" : "qdot";
  if (c.friction_law == kappa::models::UrdfModel::FrictionLaw::kStickSlip) {
    return fmt::format("by stick-slip{}: {}F sign({}) while sliding, and a joint whose {} reaches 0 sticks until the "
                       "force holding it reaches F",
                       markdown ? " (`plant.friction_law`)" : "", markdown ? "−" : "-", qdot, qdot);
  }
  return fmt::format("as {}F tanh({} / v_s) with v_s = {:g} rad/s (m/s for a prismatic joint{})", markdown ? "−" : "-",
                     qdot, c.friction_velocity, markdown ? "; `plant.friction_velocity`" : "");
}

std::string FrictionKnowledge(const kappa::diagrams::PlantModelCheck& c) {
  if (c.model != kappa::diagrams::KnownModel::kUrdf) {
    return "the controllers' model (the paper's arm) leaves it out: model error, part of the difference above";
  }
  return c.friction_law == kappa::models::UrdfModel::FrictionLaw::kStickSlip
             ? "the controllers' model (the URDF's) knows it smoothed, as its known forces h0 = F tanh(qdot / v_s): "
               "near qdot = 0 and where a joint sticks, model error, part of the difference above"
             : "the controllers' model (the URDF's) knows it, as its known forces h0";
}

// The closed loop's linearization at t = 0 (LinearizePaperLoop), in a sentence for the report (`markdown`) or
// the console.
using Linearization = std::pair<ControllerKind, kappa::diagrams::LoopModes>;
std::string LinearizationText(const Scenario& s, const Linearization& l, bool markdown) {
  const kappa::diagrams::LoopModes& m = l.second;
  const char* lambda = markdown ? "λ" : "lambda";
  const std::string loop = fmt::format("the {} loop at t = 0", kappa::diagrams::ToString(l.first));
  if (!m.computed) return fmt::format("{}: not computed ({})", loop, m.why_not);
  const auto value = [](std::complex<double> z) {
    if (z.imag() == 0) return fmt::format("{:.4g}", z.real());
    return fmt::format("{:.4g} {} {:.4g}i", z.real(), z.imag() < 0 ? '-' : '+', std::abs(z.imag()));
  };
  std::string text = fmt::format("{}: {} modes, the fastest {} = {} 1/s", loop, m.size, lambda, value(m.fastest));
  if (m.error_controlled) return text + fmt::format("; {} adapts its steps to them", s.integrator);
  if (!m.amplified()) {
    return text + fmt::format("; {} at dt = {} s amplifies none beyond the loop's own flow (largest |R(h {})| = {:.6g})",
                              s.integrator, s.dt, lambda, m.worst_amplification);
  }
  const std::string instead =
      std::isnan(m.stable_step)
          ? std::string("take a smaller dt")
          : fmt::format("take a dt of {} s (dt / {}, which keeps the periods that are multiples of dt so)", m.stable_step,
                        m.stable_step_fraction);
  return text + fmt::format("; but {} at dt = {} s multiplies the mode {} = {} 1/s by {:.4g} each step, {:.4g} times what "
                            "the loop's own flow does: the run may grow it without bound; {} ({}), or {}",
                            s.integrator, s.dt, lambda, value(m.worst), m.worst_amplification, m.worst_excess, instead,
                            markdown ? "`--dt`" : "--dt", markdown ? "`--integrator dopri5`" : "--integrator dopri5");
}

// `interruption`: what a stop signal cut short, for a line at the top ("" if none). `theta`: TrueTheta(s).
std::string ReportMarkdown(const Scenario& s, const std::string& urdf_resolved,
                           const kappa::systems::DesignReport& design, const kappa::diagrams::PlantModelCheck& plant_check,
                           const std::vector<Linearization>& linearizations,
                           const Eigen::VectorXd& theta, const std::vector<RunResult>& runs,
                           const std::string& interruption) {
  const RunResult* blf = nullptr;
  const RunResult* classical = nullptr;
  for (const auto& r : runs) (r.controller == ControllerKind::kBlf ? blf : classical) = &r;
  std::string md = "# Paper comparison: BLF adaptive controller with input saturation vs classical adaptive\n\n";
  const std::string plant = s.plant == kappa::diagrams::PlantKind::kSimbody
                                ? fmt::format("{} ({})", kappa::diagrams::ToString(s.plant), urdf_resolved)
                                : kappa::diagrams::ToString(s.plant);
  // The settings that apply to this integrator: dopri5 was reported with a dt it never used.
  const std::string settings = s.error_controlled()
                                   ? fmt::format("rtol {}, atol {}, max step {} s", s.rtol, s.atol, s.max_step)
                                   : fmt::format("dt {} s", s.dt);
  const std::string witnesses = s.witness_localization ? "" : ", witness localization off";
  md += fmt::format("Plant: {} · integrator {} ({}{}) · horizon {} s · q(0) = [{}] rad · q̇(0) = [{}] rad/s\n\n",
                    plant, s.integrator, settings, witnesses, s.t_final, JoinNumbers(s.q0), JoinNumbers(s.qdot0));
  // Not in the paper: said whenever on, since every number below is then of that loop.
  if (s.q_noise > 0 || s.qdot_noise > 0) {
    md += fmt::format("Sensor noise (not in the paper): Gaussian, σ = {} on each measured q and {} on each q̇, drawn "
                      "every {} s (seed {}); the controllers see the measured signals. The ‖q‖ and ‖q̇‖ bounds below are "
                      "on the plant's own q and q̇; e, r and the ‖r‖ bound are the controllers', from the measured "
                      "signals; the design checks are of the noise-free start.\n\n",
                      s.q_noise, s.qdot_noise, s.noise_period, s.noise_seed);
  }
  if (s.blf_sigma > 0 || s.classical_sigma > 0) {
    md += fmt::format("σ-modification (not in the paper): θ̂̇ gains −σ Γ θ̂, σ = {} (BLF) and {} (classical).\n\n",
                      s.blf_sigma, s.classical_sigma);
  }
  if (s.actuator_time_constant > 0) {
    md += fmt::format("Actuator lag (not in the paper): T = {} s per joint between the controller's torque and the "
                      "plant; τ below is the torque the plant receives.\n\n",
                      s.actuator_time_constant);
  }
  if (s.stop_stiffness > 0) {
    md += fmt::format("Joint stops (not in the paper): the plant pushes a joint back past its URDF's position `<limit>` "
                      "with −k x (1 + d q̇), k = {} N·m/rad, d = {} s/rad (N/m and s/m for a prismatic joint; Hunt and "
                      "Crossley); the controllers' model leaves them out.\n\n",
                      s.stop_stiffness, s.stop_dissipation);
  }
  if (s.actuator_effort_limits) {
    md += "Effort limits (not in the paper): the torque the plant receives is clamped to the URDF's `<limit "
          "effort>` per joint (a joint without one is not clamped), after any lag; τ below is the plant's, and the "
          "CSVs' τ_c the controller's.\n\n";
  }
  if (!interruption.empty()) md += "**Interrupted**: " + interruption + "\n\n";
  md += "## Constraints (maxima over every integrator step)\n\n";
  md += "| constraint | bound | BLF | held? | classical | held? |\n|---|---|---|---|---|---|\n";
  auto row = [&](const char* name, const std::string& bound_text, const kappa::systems::NormRecord RunResult::*record,
                 bool (RunResult::*held)() const) {
    std::string line = fmt::format("| {} | {} |", name, bound_text);
    for (const RunResult* r : {blf, classical}) {
      if (r == nullptr) {
        line += " – | – |";
      } else if ((r->*record).samples == 0) {
        line += " – | **no** |";  // never checked: the run was refused at its start
      } else if (record == &RunResult::r && r->barrier_breach) {
        line += fmt::format(" {} | **no**: ‖r‖ = {:.4f} at t = {:.4f} s, {} |", Decimals4((r->*record).max_norm),
                            r->barrier_breach->norm_r, r->barrier_breach->time,
                            r->breach_at_stage() ? "an integrator stage" : "an accepted step");
      } else if (record == &RunResult::r && !r->completed && !r->interrupted && !(r->*record).violated()) {
        // Failed otherwise (the integrator's minimum step, a NaN): the bound held as far as the run went.
        line += fmt::format(" {} | **no**: the run failed at t = {:.4f} s (see Runs) |", Decimals4((r->*record).max_norm),
                            r->end_time);
      } else {
        line += fmt::format(" {} | {} |", Decimals4((r->*record).max_norm), Yes((r->*held)()));
      }
    }
    md += line + "\n";
  };
  const std::string kappa_text = fmt::format("< κ = {:.4f}", s.design.kappa());
  const std::string beta1_text = fmt::format("< β₁ = {}", s.design.beta1);
  const std::string beta2_text = fmt::format("< β₂ = {}", s.design.beta2);
  const std::string tau_text = fmt::format("≤ τ_max = {}", s.design.tau_max);
  row("‖r‖ (filtered error)", kappa_text, &RunResult::r, &RunResult::satisfied_r);
  row("‖q‖ (rad)", beta1_text, &RunResult::q, &RunResult::satisfied_q);
  row("‖q̇‖ (rad/s)", beta2_text, &RunResult::qdot, &RunResult::satisfied_qdot);
  row("‖τ‖ (N·m)", tau_text, &RunResult::tau, &RunResult::satisfied_tau);
  const RunResult* with_limits = blf != nullptr && blf->urdf_limits ? blf : classical != nullptr && classical->urdf_limits ? classical : nullptr;
  if (with_limits != nullptr) {
    const auto& u = *with_limits->urdf_limits;
    md += fmt::format("\n**The URDF's joint limits** (`<limit>`; the plant {}, monitors watch them at every step):\n\n"
                      "| limit | bound | BLF | classical |\n|---|---|---|---|\n",
                      s.stop_stiffness > 0 && s.actuator_effort_limits
                          ? "stops joints past the position limits and clamps its torque to the effort limits"
                      : s.stop_stiffness > 0     ? "holds joints at the position limits with compliant stops (a "
                                                   "little past them) and enforces no others"
                      : s.actuator_effort_limits ? "clamps its torque to the effort limits and enforces no others"
                                                 : "does not enforce them");
    const auto bound = [&](const Eigen::VectorXd& lower, const Eigen::VectorXd& upper) {
      std::string text;
      for (size_t i = 0; i < u.joints.size(); ++i) {
        const auto end = [](double x) { return std::isfinite(x) ? fmt::format("{:g}", x) : std::string(x < 0 ? "-∞" : "∞"); };
        text += fmt::format("{}{} [{}, {}]", i ? ", " : "", u.joints[i], end(lower[i]), end(upper[i]));
      }
      return text;
    };
    const auto cell = [&](const RunResult* r, const kappa::systems::RangeRecord kappa::diagrams::UrdfLimitsResult::*field) {
      if (r == nullptr || !r->urdf_limits) return std::string("–");
      const auto& rec = r->urdf_limits.value().*field;
      if (rec.samples == 0) return std::string("not checked");  // the run was refused at its start
      if (!rec.violated()) return std::string("yes");
      return fmt::format("**no**: '{}' = {:.4g} at t = {:.4f} s; by up to {:.4g} ('{}', t = {:.4f} s); {:.3f} s out of range",
                         u.joints.at(rec.first_entry), rec.first_value, rec.first_violation, rec.max_excess,
                         u.joints.at(rec.max_excess_entry), rec.time_of_max_excess, rec.violation_duration);
    };
    using kappa::diagrams::UrdfLimitsResult;
    md += fmt::format("| q (rad) | {} | {} | {} |\n", bound(u.limits.lower, u.limits.upper), cell(blf, &UrdfLimitsResult::q),
                      cell(classical, &UrdfLimitsResult::q));
    md += fmt::format("| q̇ (rad/s) | {} | {} | {} |\n", bound(-u.limits.velocity, u.limits.velocity),
                      cell(blf, &UrdfLimitsResult::qdot), cell(classical, &UrdfLimitsResult::qdot));
    md += fmt::format("| τ (N·m) | {} | {} | {} |\n", bound(-u.limits.effort, u.limits.effort),
                      cell(blf, &UrdfLimitsResult::tau), cell(classical, &UrdfLimitsResult::tau));
  }
  md += "\n| tracking | BLF | classical |\n|---|---|---|\n";
  auto value = [](const RunResult* r, double RunResult::*field) {
    return r && r->has_tracking ? fmt::format("{:.3e}", r->*field) : std::string("–");
  };
  const auto at = [](const RunResult* r) { return r ? fmt::format("{:.4f}", r->end_time) : std::string("–"); };
  md += fmt::format("| end of the run: t (s), where θ̂ and the final ‖e‖ are taken | {} | {} |\n", at(blf), at(classical));
  const auto final_e = [&](const RunResult* r) {
    std::string text = value(r, &RunResult::final_norm_e);
    if (r && r->has_tracking && r->final_e_time != r->end_time) text += fmt::format(" (at t = {:.4f} s)", r->final_e_time);
    return text;
  };
  md += fmt::format("| final ‖e‖ (rad) | {} | {} |\n", final_e(blf), final_e(classical));
  md += fmt::format("| RMS ‖e‖ over time, every step (rad) | {} | {} |\n", value(blf, &RunResult::rms_norm_e), value(classical, &RunResult::rms_norm_e));
  const auto theta_hat = [&](const RunResult* r) {
    if (r == nullptr || r->final_theta_hat.size() != theta.size()) return std::string("–");
    return "[" + JoinNumbers(r->final_theta_hat, "{:.4g}") + "]";
  };
  md += fmt::format("| θ̂ = [{}] at the end ({} θ = [{}]) | {} | {} |\n", fmt::join(ThetaNames(s, true), ", "),
                    KnowsThePapersArm(s) ? "the analytic arm's" : "the URDF's", JoinNumbers(theta, "{:g}"),
                    theta_hat(blf), theta_hat(classical));
  md += "\n## Design checks (before simulating)\n\n";
  md += fmt::format("δ₁ = {:.4f}, δ₂ = {:.4f}, δ = {:.4f}, κ = αδ/(1+α) = {:.4f}\n\n", design.delta1, design.delta2,
                    design.delta, design.kappa);
  md += "| check | value | bound | ok |\n|---|---|---|---|\n";
  for (const auto& c : design.checks) md += fmt::format("| {} | {:.4f} | {:.4f} | {} |\n", c.name, c.value, c.bound, Yes(c.ok));
  md += "\n## The plant against the controllers' model (before simulating)\n\n";
  std::string check_text = PlantCheckText(plant_check);
  if (plant_check.dynamics_match()) {
    check_text[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(check_text[0])));  // a sentence
  } else {
    check_text = "**Model error**: " + check_text;
  }
  md += check_text + ".\n";
  for (const auto& joint : plant_check.non_revolute_joints) {
    md += fmt::format("Joint {} is not revolute: its entries of q, q̇ and τ are in m, m/s and N, not rad, rad/s and N·m.\n",
                      joint);
  }
  for (const auto& joint : plant_check.friction_joints) {
    md += fmt::format("Joint {} has Coulomb friction (`<dynamics friction>`), which the plant applies {}; {}.\n", joint,
                      FrictionLawText(plant_check, true), FrictionKnowledge(plant_check));
  }
  if (s.stop_stiffness > 0) {
    md += "The plant's joint stops act past the URDF's position limits, where the controllers' model (the free arm) "
          "has none: where the check's points lie past a limit, that is part of the difference above.\n";
  }
  md += "\n## The closed loops linearized (before simulating)\n\n";
  md += "The modes λ of ∂ẋ/∂x at the initial state and the factor |R(h λ)| by which a fixed step multiplies each: "
        "a diagnostic at one state of a nonlinear loop.\n\n";
  for (const auto& l : linearizations) {
    std::string line = LinearizationText(s, l, true);
    line[0] = static_cast<char>(std::toupper(static_cast<unsigned char>(line[0])));
    md += fmt::format("- {}{}.\n", l.second.amplified() ? "**Amplified**: " : "", line);
  }
  md += "\n## Runs\n\n";
  for (const auto& r : runs) {
    md += fmt::format("- **{}**: {} at t = {:.4f} s; {} steps, {} derivative evaluations, {} witness crossings, "
                      "{:.3f} s of wall-clock time{}\n",
                      kappa::diagrams::ToString(r.controller),
                      r.completed ? "completed" : r.interrupted ? "interrupted" : "FAILED", r.end_time,
                      r.stats.steps, r.stats.derivative_evaluations, r.stats.witness_triggers, r.wall_s,
                      r.completed || r.interrupted ? "" : " — " + r.failure);
  }
  return md;
}

/// Runs `args` (args[0] looked up in PATH) directly, without a shell, so that no folder name is ever read as
/// shell syntax. Returns its exit code, or -1 if it could not be started or did not exit normally.
int RunProgram(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawnp(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// `args` as one line for messages, each argument in single quotes.
std::string CommandLine(const std::vector<std::string>& args) {
  std::string line;
  for (const auto& a : args) line += (line.empty() ? "'" : " '") + a + "'";
  return line;
}

namespace fs = std::filesystem;

/// Every file this program writes into --out. A run's set replaces the previous run's as a whole: a file
/// this run did not write (another controller, --no-plots) is removed rather than left beside it.
constexpr const char* kOutputs[] = {"report.json", "report.md", "diagram.dot", "diagram.png", "blf.csv", "classical.csv",
                                    "fig1_filtered_error.png", "fig2_tracking_error.png", "fig3_position.png",
                                    "fig4_velocity.png", "fig5_input.png", "fig6_estimates.png"};

/// Holds an exclusive flock on `out`/.paper_comparison.lock while it lives: two runs into one folder at
/// once publish one after the other, so that the folder holds one run's set, not a mix of both. Opened
/// read-only (flock needs no write access: a lock file another user left in a shared folder still works)
/// and not through a symlink. Where it cannot be had (a filesystem without flock), the run publishes
/// without it, with a warning, rather than not at all.
class PublishLock {
 public:
  explicit PublishLock(const fs::path& out) : path_((out / kLockName).string()) {
    fd_ = ::open(path_.c_str(), O_RDONLY | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
    if (fd_ < 0) {
      Warn(errno);
      return;
    }
    if (Lock(LOCK_EX | LOCK_NB) == 0) return;
    if (errno == EWOULDBLOCK) {
      std::cerr << fmt::format("paper_comparison: waiting for another run to finish publishing into '{}'\n",
                               out.string());
      if (Lock(LOCK_EX) == 0) return;
    }
    Warn(errno);
    ::close(fd_);
    fd_ = -1;
  }
  ~PublishLock() {
    if (fd_ >= 0) ::close(fd_);  // closing releases the lock
  }
  PublishLock(const PublishLock&) = delete;
  PublishLock& operator=(const PublishLock&) = delete;
  static constexpr const char* kLockName = ".paper_comparison.lock";

 private:
  void Warn(int error) const {
    std::cerr << fmt::format("paper_comparison: warning: cannot lock '{}' ({}): publishing without it, so a run into "
                             "the same folder at this moment could mix its files with these\n",
                             path_, std::strerror(error));
  }
  int Lock(int operation) {
    int result = 0;
    while ((result = ::flock(fd_, operation)) != 0 && errno == EINTR) {
    }
    return result;
  }
  std::string path_;
  int fd_ = -1;
};

/// Moves this run's outputs from `staging` into `out` and removes the earlier run's that it did not write.
/// A symlink in `out` is followed, as every file this program writes (the file it names is replaced, the
/// link kept: a link from --out into a paper's figure folder keeps the figure current; renaming replaced
/// the link with the file). Every target is checked first (absent or a file, through its links, in a folder
/// that exists), so that a folder in the way stops the publication before anything is moved, not halfway.
/// Under PublishLock.
void Publish(const fs::path& staging, const fs::path& out) {
  const PublishLock lock(out);
  for (const char* name : kOutputs) {
    std::error_code ec;
    const fs::path path = out / name;
    const fs::file_status status = fs::status(path, ec);
    if (fs::exists(status) && !fs::is_regular_file(status)) {
      throw std::runtime_error(fmt::format("--out: '{}' is in the way of an output file (it is not a file); the "
                                           "outputs are left in '{}'",
                                           path.string(), staging.string()));
    }
    // A dangling link: the file it names must be creatable (weakly_canonical stops at the link itself).
    const fs::path named = kappa::FileNamedBy(path.string());
    if (!fs::exists(status) && named != path && !fs::is_directory(named.parent_path(), ec)) {
      throw std::runtime_error(fmt::format("--out: '{}' is a link to '{}', in a folder that does not exist; the "
                                           "outputs are left in '{}'",
                                           path.string(), named.string(), staging.string()));
    }
  }
  for (const char* name : kOutputs) {
    if (fs::exists(staging / name)) {
      kappa::MoveFileAtomically((staging / name).string(), (out / name).string());
    } else {
      fs::remove(out / name);  // a link itself, not the file it names
    }
  }
}

/// Removes a folder and what is left in it when it goes out of scope, however main ends (unless `keep`).
struct RemovedOnExit {
  std::string dir;
  bool keep = false;
  ~RemovedOnExit() {
    std::error_code ec;
    if (!dir.empty() && !keep) fs::remove_all(dir, ec);
  }
};

constexpr const char* kStagingPrefix = ".paper_comparison.tmp-";

/// Removes the staging folders in `out` of runs that were killed (their process is gone).
void RemoveDeadStaging(const fs::path& out) {
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(out, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(kStagingPrefix, 0) != 0) continue;
    char* end = nullptr;
    const long pid = std::strtol(name.c_str() + std::strlen(kStagingPrefix), &end, 10);
    if (pid <= 0 || *end != '\0') continue;
    if (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) fs::remove_all(entry.path(), ec);
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"The paper's closed loop: BLF adaptive controller with input saturation vs classical adaptive control"};
  std::string out_dir = "results/paper";
  std::string scenario_file, q0_text, qdot0_text, plant, known_model, friction_law, integrator, controller = "both";
  std::optional<double> t_final, dt, rtol, atol, log_period, q_noise, qdot_noise, noise_period, actuator_lag, sigma,
      friction_velocity, stop_stiffness, stop_dissipation;
  std::string noise_seed;  // digits, parsed below (CLI11 wrapped -1 to 18446744073709551615)
  bool print_scenario = false, no_plots = false, no_witness_localization = false, effort_limits = false;
  // CLI11 takes the token after an option as its value even when it is another option: `--out --no-plots`
  // made a folder named --no-plots and drew the plots. A path rarely starts with '-' on purpose.
  const auto path_value = [](const char* what) {
    return CLI::Validator(
        [what](std::string& value) -> std::string {
          if (!value.empty() && value[0] == '-') {
            return fmt::format("got '{}', which reads as an option, not a {} (for one of that name, write ./{})", value,
                               what, value);
          }
          return "";
        },
        "PATH");
  };
  app.add_option("--out", out_dir, "output folder")->capture_default_str()->check(path_value("folder"));
  app.add_option("--scenario", scenario_file, "scenario JSON (the schema --print-scenario prints)")
      ->check(path_value("file"));
  // The scenario's defaults, which a --scenario file replaces (--print-scenario prints them all).
  const Scenario defaults;
  app.add_option("--t-final", t_final, fmt::format("simulated horizon, s (default {:g})", defaults.t_final));
  app.add_option("--q0", q0_text,
                 fmt::format("initial joint angles 'a,b,…', one per joint of the scenario's arm (rad, m for a prismatic "
                             "joint; default: the scenario's, {:g},{:g} for the paper's arm)",
                             defaults.q0[0], defaults.q0[1]));
  app.add_option("--qdot0", qdot0_text,
                 fmt::format("initial joint rates 'a,b,…', one per joint (rad/s, m/s; default: the scenario's, {:g},{:g} "
                             "for the paper's arm)",
                             defaults.qdot0[0], defaults.qdot0[1]));
  app.add_option("--plant", plant,
                 fmt::format("simbody|analytic (default {}; analytic is the paper's two-joint arm only; another arm's "
                             "URDF: 'plant.urdf' in a --scenario file, whose initial.q has one entry per joint)",
                             kappa::diagrams::ToString(defaults.plant)));
  app.add_option("--known-model", known_model,
                 "the model the controllers know: analytic (the paper's two-joint arm, the default for two joints) or "
                 "urdf (the plant URDF's own, theta = [beta, d1..dn]; the default for any other number)");
  app.add_option("--friction-velocity", friction_velocity,
                 fmt::format("v_s, rad/s: the Simbody plant applies each joint's <dynamics friction> F as -F tanh(qdot "
                             "/ v_s) (default {:g}; unused without friction; rk4 and euler refuse one their --dt cannot "
                             "resolve)",
                             defaults.friction_velocity));
  app.add_option("--friction-law", friction_law,
                 "smooth|stick_slip: how the Simbody plant applies <dynamics friction> F: smooth, -F tanh(qdot / v_s) "
                 "(the default); stick_slip, -F sign(qdot) while sliding, and a joint that stops sticks, exactly, until "
                 "the force holding it reaches F (no stiffness; the controllers' model keeps the smooth law)");
  app.add_option("--integrator", integrator, fmt::format("rk4|dopri5|bs3|euler (default {})", defaults.integrator));
  app.add_option("--dt", dt, fmt::format("fixed step, s (rk4, euler; default {:g})", defaults.dt));
  app.add_option("--rtol", rtol, fmt::format("relative tolerance (dopri5, bs3; default {:g})", defaults.rtol));
  app.add_option("--atol", atol, fmt::format("absolute tolerance (dopri5, bs3; default {:g})", defaults.atol));
  app.add_option("--log-period", log_period,
                 fmt::format("logging period, s (0: every step; a multiple of --dt for rk4, euler; default {:g})",
                             defaults.log_period));
  app.add_option("--q-noise", q_noise,
                 "sensor noise: the standard deviation of Gaussian noise on each measured joint angle (rad; not in the "
                 "paper; default 0, none)");
  app.add_option("--qdot-noise", qdot_noise,
                 "sensor noise: the same on each measured joint rate (rad/s; default 0, none)");
  app.add_option("--noise-period", noise_period,
                 fmt::format("how often the sensor noise is drawn, s (held between draws; a multiple of --dt for rk4, "
                             "euler; default {:g})",
                             defaults.noise_period));
  app.add_option("--noise-seed", noise_seed,
                 fmt::format("the sensor noise's seed (the same noise on every machine; default {})", defaults.noise_seed));
  app.add_option("--actuator-lag", actuator_lag,
                 "the actuators' time constant T, s: T dtau/dt = tau_c - tau between the controller and the plant (not "
                 "in the paper; default 0, ideal; at least --dt for rk4, euler)");
  app.add_option("--sigma", sigma,
                 "both controllers' sigma-modification of their estimates: dtheta_hat/dt gains -sigma Gamma theta_hat, "
                 "which bounds the drift sensor noise drives (not in the paper; default 0, the paper's laws; "
                 "'blf.sigma' and 'classical.sigma' apart in a --scenario file)");
  app.add_option("--stop-stiffness", stop_stiffness,
                 "joint stops at the URDF's position <limit>s: the Simbody plant pushes a joint back past one with "
                 "-k x (1 + d qdot), k this stiffness, N m/rad (not in the paper; default 0, none; rk4 refuses a k its "
                 "--dt cannot follow, euler any)");
  app.add_option("--stop-dissipation", stop_dissipation,
                 "the joint stops' dissipation d, s/rad (Hunt and Crossley's: no force at first touch; default 0)");
  app.add_flag("--effort-limits", effort_limits,
               "clamp the torque the plant receives to its URDF's <limit effort> per joint, as motors would (not in "
               "the paper; the Simbody plant only; 'actuator.effort_limits' in a --scenario file)");
  app.add_option("--controller", controller, "blf|classical|both")->capture_default_str();
  app.add_flag("--no-witness-localization", no_witness_localization,
               "end steps only on the integrator's own times, not also at the saturations' corners and the joint stops' "
               "limits (the same steps as a plain fixed-step loop; 'simulation.witness_localization' in a --scenario "
               "file)");
  app.add_flag("--print-scenario", print_scenario, "print the scenario as JSON and exit");
  app.add_flag("--no-plots", no_plots, "skip the figures and the diagram picture");
  app.footer(
      "Defaults are the paper's example's; a --scenario file's values replace them, and the options replace both.\n"
      "Writes report.md (also printed), report.json, blf.csv, classical.csv, fig1..fig6, diagram.dot and diagram.png\n"
      "into --out, replacing the previous run's files as a whole.\n"
      "Exit codes: 0 every run completed; 1 a run failed (its outputs are still written) or an output could not be\n"
      "made; 2 bad input, an --out that cannot be created included (nothing written);\n"
      "130 / 143 stopped by Ctrl-C / SIGTERM during the runs (what was simulated is written; a second signal\n"
      "quits at once and writes nothing; a signal ignored by whoever started the program, as nohup or a\n"
      "script's background job ignores SIGINT, stays ignored).");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "paper_comparison: error: " << e.what() << "\n";
    return 2;
  }

  Scenario scenario;
  std::vector<ControllerKind> kinds;
  std::vector<kappa::diagrams::PaperLoop> loops;
  std::optional<kappa::systems::DesignReport> design;
  std::optional<kappa::diagrams::PlantModelCheck> plant_check;
  std::vector<Linearization> linearizations;
  std::optional<Eigen::VectorXd> true_theta;  // of the controllers' model: what θ̂ estimates
  std::string urdf_resolved;  // empty for the analytic plant
  try {
    // An option given an empty value ("--scenario $UNSET", "--dt ''") was taken as not given: the defaults
    // ran. CLI11 counts such an option but keeps no result for it (a flag's result is "true").
    for (const CLI::Option* option : app.get_options()) {
      const auto& results = option->results();
      const bool empty = results.empty() || std::any_of(results.begin(), results.end(), [](const std::string& r) { return r.empty(); });
      if (option->count() > 0 && empty) throw BadInput(fmt::format("{}: empty value", option->get_name()));
    }
    // Validated once the options are applied: a file may need them ("t_final": 0.0005 with --dt 1e-4 was
    // refused for the default dt before --dt could apply).
    if (!scenario_file.empty()) scenario = kappa::diagrams::ReadScenarioFile(scenario_file, /*validate=*/false);
    const std::pair<const char*, std::pair<std::optional<double>*, double*>> numbers[] = {
        {"--t-final", {&t_final, &scenario.t_final}},
        {"--dt", {&dt, &scenario.dt}},
        {"--rtol", {&rtol, &scenario.rtol}},
        {"--atol", {&atol, &scenario.atol}},
        {"--friction-velocity", {&friction_velocity, &scenario.friction_velocity}}};
    for (const auto& [option, target] : numbers) {
      if (!*target.first) continue;
      RequirePositive(option, **target.first);
      *target.second = **target.first;
    }
    if (log_period) {
      if (!(*log_period >= 0) || !std::isfinite(*log_period)) {
        throw BadInput(fmt::format("--log-period: must be >= 0{} (0 = every step), got {}",
                                   std::isinf(*log_period) ? " and finite" : "", *log_period));
      }
      scenario.log_period = *log_period;
    }
    if (no_witness_localization) scenario.witness_localization = false;
    if (effort_limits) scenario.actuator_effort_limits = true;
    struct AtLeastZero {
      const char* option;
      std::optional<double>* value;
      double* field;
      const char* zero;  // what 0 means
    };
    const AtLeastZero at_least_zero[] = {{"--q-noise", &q_noise, &scenario.q_noise, "no noise"},
                                         {"--qdot-noise", &qdot_noise, &scenario.qdot_noise, "no noise"},
                                         {"--actuator-lag", &actuator_lag, &scenario.actuator_time_constant, "an ideal actuator"},
                                         {"--stop-stiffness", &stop_stiffness, &scenario.stop_stiffness, "no joint stops"},
                                         {"--stop-dissipation", &stop_dissipation, &scenario.stop_dissipation, "elastic stops"}};
    for (const AtLeastZero& o : at_least_zero) {
      if (!*o.value) continue;
      if (!(**o.value >= 0) || !std::isfinite(**o.value)) {
        throw BadInput(fmt::format("{}: must be >= 0 and finite (0 = {}), got {}", o.option, o.zero, **o.value));
      }
      *o.field = **o.value;
    }
    if (sigma) {
      if (!(*sigma >= 0) || !std::isfinite(*sigma)) {
        throw BadInput(fmt::format("--sigma: must be >= 0 and finite (0 = the paper's laws), got {}", *sigma));
      }
      scenario.blf_sigma = scenario.classical_sigma = *sigma;
    }
    if (noise_period) {
      RequirePositive("--noise-period", *noise_period);
      scenario.noise_period = *noise_period;
    }
    if (!noise_seed.empty()) {
      std::uint64_t seed = 0;
      const char* end = noise_seed.data() + noise_seed.size();
      const auto [stop, error] = std::from_chars(noise_seed.data(), end, seed);
      if (noise_seed.find_first_not_of("0123456789") != std::string::npos || error != std::errc() || stop != end) {
        throw BadInput(fmt::format("--noise-seed: must be a whole number from 0 to {}, got '{}'",
                                   std::numeric_limits<std::uint64_t>::max(), noise_seed));
      }
      scenario.noise_seed = seed;
    }
    if (!q0_text.empty()) scenario.q0 = ParseJointVector("--q0", q0_text, scenario.num_joints());
    if (!qdot0_text.empty()) scenario.qdot0 = ParseJointVector("--qdot0", qdot0_text, scenario.num_joints());
    if (!plant.empty()) {
      try {
        scenario.plant = kappa::diagrams::ParsePlantKind(plant);
      } catch (const std::invalid_argument& e) {
        throw BadInput(fmt::format("--plant: {}", e.what()));
      }
    }
    if (!known_model.empty()) {
      try {
        scenario.known_model = kappa::diagrams::ParseKnownModel(known_model);
      } catch (const std::invalid_argument& e) {
        throw BadInput(fmt::format("--known-model: {}", e.what()));
      }
    }
    if (!friction_law.empty()) {
      try {
        scenario.friction_law = kappa::diagrams::ParseFrictionLaw(friction_law);
      } catch (const std::invalid_argument& e) {
        throw BadInput(fmt::format("--friction-law: {}", e.what()));
      }
    }
    if (!integrator.empty()) {
      try {
        kappa::MakeIntegrator(integrator);
      } catch (const std::invalid_argument& e) {
        throw BadInput(fmt::format("--integrator: {}", e.what()));
      }
      scenario.integrator = integrator;
    }
    if (controller == "blf" || controller == "both") kinds.push_back(ControllerKind::kBlf);
    if (controller == "classical" || controller == "both") kinds.push_back(ControllerKind::kClassical);
    if (kinds.empty()) throw BadInput(fmt::format("--controller: expected blf, classical or both, got '{}'", controller));
    // The library names the scenario's fields; the program adds the options that gave them ("from") and
    // those that could change the others ("also settable"). One list of both read as if the user had given
    // options they never did. For what Validate refuses, and what building the loops does (the plant's
    // fixed-step check: a friction velocity, stop stiffness or damping the step cannot follow).
    const auto scenario_error = [&](const std::invalid_argument& e) {
      std::vector<std::string> given, settable;
      bool options = false;
      for (const auto& [option, field] : kScenarioOptions) {
        const bool was_given = app.count(option) > 0;
        options |= was_given;
        if (std::string_view(e.what()).find(field) != std::string_view::npos) {
          (was_given ? given : settable).push_back(option);
        }
      }
      std::string hint;
      if (!given.empty()) hint = fmt::format("from {}", fmt::join(given, ", "));
      if (!settable.empty()) {
        hint += fmt::format("{}settable: {}", given.empty() ? "" : "; also ", fmt::join(settable, ", "));
      }
      if (!hint.empty()) hint = " (" + hint + ")";
      if (scenario_file.empty()) return BadInput(fmt::format("{}{}", e.what(), hint));
      return BadInput(fmt::format("scenario '{}'{}: {}{}", scenario_file, options ? " with the command-line options" : "",
                                  e.what(), hint));
    };
    try {
      scenario.Validate();
    } catch (const std::invalid_argument& e) {
      throw scenario_error(e);
    }
    // A step option the integrator does not use was accepted and ignored (and --dt then printed in the report).
    const bool error_controlled = scenario.error_controlled();
    for (const char* option : error_controlled ? std::vector<const char*>{"--dt"} : std::vector<const char*>{"--rtol", "--atol"}) {
      if (app.count(option) > 0) {
        throw BadInput(fmt::format("{}: does not apply to the {} integrator '{}' ({})", option,
                                   error_controlled ? "error-controlled" : "fixed-step", scenario.integrator,
                                   error_controlled ? "it takes --rtol and --atol" : "it takes --dt"));
      }
    }
    if (print_scenario) {
      std::cout << kappa::diagrams::ScenarioToJson(scenario) << "\n";
      return 0;
    }
    // Resolved here, before the runs, for the reports: they used to resolve it after the runs, and a URDF
    // moved during a long run discarded the finished outputs. (BuildPaperLoop resolves it the same way for
    // each loop, also before any run.)
    if (scenario.plant == kappa::diagrams::PlantKind::kSimbody) urdf_resolved = scenario.ResolvedUrdf();
    // Building the loops loads the scenario's URDF: a missing or malformed one is bad input, refused before
    // the output folder is touched.
    for (ControllerKind kind : kinds) {
      try {
        loops.push_back(kappa::diagrams::BuildPaperLoop(scenario, kind));
      } catch (const std::invalid_argument& e) {
        // What the plant's step checks refuse names a field an option sets: hint at it, as for Validate.
        const auto names_a_field = [&](const auto& entry) {
          return std::string_view(e.what()).find(entry.second) != std::string_view::npos;
        };
        if (std::none_of(std::begin(kScenarioOptions), std::end(kScenarioOptions), names_a_field)) throw;
        throw scenario_error(e);
      }
    }
    // The design check refuses some scenarios too (a horizon it cannot sample): before --out is touched.
    kappa::systems::TrajectorySource reference(scenario.num_joints(), scenario.reference.AsFunction());
    design = kappa::systems::CheckDesign(scenario.design, reference, scenario.q0, scenario.qdot0, scenario.t_final,
                                         kappa::systems::DesignSampleStep(scenario.t_final));
    plant_check = kappa::diagrams::CheckPlantModel(scenario);
    for (size_t k = 0; k < loops.size(); ++k) {
      linearizations.emplace_back(kinds[k], kappa::diagrams::LinearizePaperLoop(scenario, loops[k]));
    }
    true_theta = TrueTheta(scenario);
  } catch (const std::exception& e) {
    std::cerr << "paper_comparison: error: " << e.what() << "\n";
    return 2;
  }

  // Outputs are written into a staging folder inside --out and moved into place once all are written: a
  // program killed before that (a second Ctrl-C, a crash) leaves the previous run's outputs as they were,
  // not a mix of two runs. (A stop signal during the runs writes what was simulated, in full.)
  RemovedOnExit staging_dir;
  try {
    std::error_code ec;
    fs::create_directories(out_dir, ec);
    if (ec) throw BadInput(fmt::format("--out: cannot create folder '{}': {}", out_dir, ec.message()));
    // The staging folder is the write test: a probe file '.write_test' overwrote and deleted a user's file
    // of that name, and called the folder unwritable when a folder had that name.
    RemoveDeadStaging(out_dir);
    staging_dir.dir = (fs::path(out_dir) / fmt::format("{}{}", kStagingPrefix, getpid())).string();
    fs::remove_all(staging_dir.dir, ec);
    fs::create_directory(staging_dir.dir, ec);
    if (ec) {
      throw BadInput(fmt::format("--out: folder '{}' is not writable (cannot create '{}': {})", out_dir,
                                 staging_dir.dir, ec.message()));
    }
  } catch (const std::exception& e) {
    std::cerr << "paper_comparison: error: " << e.what() << "\n";
    return 2;
  }
  const std::string& staging = staging_dir.dir;
  const auto path = [&](const std::string& name) { return (fs::path(staging) / name).string(); };

  int exit_code = 0;
  try {
    // Every check with its value, before simulating (docs/paper.md); report.md has them too.
    std::cerr << fmt::format("paper_comparison: design: delta1 = {:.6g}, delta2 = {:.6g}, delta = {:.6g}, kappa = {:.6g}\n",
                             design->delta1, design->delta2, design->delta, design->kappa);
    for (const auto& c : design->checks) {
      std::cerr << fmt::format("paper_comparison: design check {}: {}: {:.6g} vs bound {:.6g}\n", c.ok ? "ok" : "failed",
                               c.name, c.value, c.bound);
    }
    // A URDF of another arm runs: the controllers still know the paper's arm, and the report says so.
    std::cerr << fmt::format("paper_comparison: plant check {}: {}\n", plant_check->matches() ? "ok" : "warning",
                             PlantCheckText(*plant_check));
    for (const auto& joint : plant_check->non_revolute_joints) {
      std::cerr << fmt::format("paper_comparison: plant check warning: joint {} is not revolute: its q, qdot and tau "
                               "are in m, m/s and N, not rad, rad/s and N m\n",
                               joint);
    }
    for (const auto& joint : plant_check->friction_joints) {
      std::cerr << fmt::format("paper_comparison: plant check: joint {} has Coulomb friction, applied {}; {}\n", joint,
                               FrictionLawText(*plant_check, false), FrictionKnowledge(*plant_check));
    }
    for (const auto& l : linearizations) {
      std::cerr << fmt::format("paper_comparison: linearization{}: {}\n", l.second.amplified() ? " warning" : "",
                               LinearizationText(scenario, l, false));
    }

    std::vector<RunResult> runs;
    // One picture of every loop run, side by side (they differ in the controller block).
    std::string dot = "digraph \"paper_comparison\" {\n  rankdir=LR;\n  node [shape=plaintext, fontsize=10];\n";
    for (const auto& loop : loops) {
      const std::string name = kappa::diagrams::ToString(loop.controller_kind);
      dot += loop.diagram->ToDotSubgraph(name, fmt::format("{} controller", name));
    }
    dot += "}\n";
    InstallStopHandlers();
    // A run of many steps says so before it starts (and how to stop it).
    if (!scenario.error_controlled() && scenario.t_final / scenario.dt > 1e7) {
      // The count as the steps fall (the last one shorter when t_final is not a multiple), not rounded to
      // "1e+07" for 1.001e7.
      const auto steps = static_cast<long long>(std::ceil(scenario.t_final / scenario.dt * (1 - 1e-12)));
      std::cerr << fmt::format("paper_comparison: each run takes {} steps of {:g} s; progress lines estimate the "
                               "time left, and Ctrl-C stops a run and keeps what it simulated\n",
                               steps, scenario.dt);
    }
    std::vector<std::string> not_run;  // the controllers a stop signal left out
    for (auto& loop : loops) {
      const ControllerKind kind = loop.controller_kind;
      const std::string name = kappa::diagrams::ToString(kind);
      // The first run always starts, so that a signal from the moment the handlers are in place gives a
      // report: one before its first step stops it after that step.
      if (!runs.empty() && g_stop_requested.load()) {
        std::cerr << fmt::format("paper_comparison: {} run not started: a stop signal came\n", name);
        not_run.push_back(name);
        continue;
      }
      // A line at each quarter of the horizon, and one at the end; three significant digits keep the times
      // of a short horizon apart (0.1 s printed with one decimal gave "0.0, 0.0, 0.1, 0.1, 0.1"). A slow run
      // (a tiny --dt: 3e8 steps ran for an hour without a word) also reports at the 5% marks once 10 s of
      // wall-clock time have passed since its last line, each line with the time taken and an estimate of
      // the time left.
      double last_report = 0;
      const auto started = std::chrono::steady_clock::now();
      auto last_line = started;
      RunResult run = kappa::diagrams::RunPaperLoop(scenario, loop, [&](double t) {
        const auto now = std::chrono::steady_clock::now();
        const bool slow = now - last_line >= std::chrono::seconds(10);
        if (t - last_report >= 0.25 * scenario.t_final || t >= scenario.t_final || slow) {
          const double elapsed = std::chrono::duration<double>(now - started).count();
          const std::string left =
              t < scenario.t_final && t > 0 ? fmt::format(", about {} left", Duration(elapsed / t * (scenario.t_final - t))) : "";
          std::cerr << fmt::format("paper_comparison: {}: t = {:.3g} / {:g} s ({} of wall-clock time{})\n", name, t,
                                   scenario.t_final, Duration(elapsed), left);
          last_report = t;
          last_line = now;
        }
      }, &g_stop_requested);
      kappa::diagrams::WriteRunCsv(run, path(name + ".csv"));
      if (run.interrupted) {
        std::cerr << fmt::format("paper_comparison: {} run interrupted by {} at t = {:.6g} s: writing what was "
                                 "simulated (a second one quits at once)\n",
                                 name, SignalName(g_stop_signal.load()), run.end_time);
      } else if (!run.completed) {
        // end_time is the last accepted step's; the failure may be at a stage past it, at its own time.
        std::cerr << fmt::format("paper_comparison: {} run failed at t = {:.6g} s (its last accepted step): {}\n", name,
                                 run.end_time, run.failure);
        exit_code = 1;
      }
      runs.push_back(std::move(run));
    }
    RestoreStopHandlers();

    // 128 + the signal, also over a failed run's 1 (the report says both). One that came as the last run
    // ended stops nothing (the outputs are whole), but the exit code still says it came.
    const int stop_signal = g_stop_signal.load();
    if (stop_signal != 0) exit_code = 128 + stop_signal;
    json interrupted = nullptr;
    std::string interruption;
    for (const auto& r : runs) {
      if (!r.interrupted) continue;
      const std::string name = kappa::diagrams::ToString(r.controller);
      interrupted = {{"signal", SignalName(stop_signal)}, {"controller", name}, {"t", r.end_time}, {"not_run", not_run}};
      interruption = fmt::format("{} stopped the {} run at t = {:.4f} s of {} s; its tables and curves end there",
                                 SignalName(stop_signal), name, r.end_time, scenario.t_final);
      if (!not_run.empty()) interruption += fmt::format("; not run: {}", fmt::join(not_run, ", "));
      interruption += ".";
    }
    if (interrupted.is_null() && !not_run.empty()) {
      // Between two runs: the one before it completed.
      interrupted = {{"signal", SignalName(stop_signal)}, {"controller", nullptr}, {"t", nullptr}, {"not_run", not_run}};
      interruption = fmt::format("{} came between the runs; not run: {}.", SignalName(stop_signal), fmt::join(not_run, ", "));
    }

    json report;
    report["interrupted"] = interrupted;
    report["scenario"] = json::parse(kappa::diagrams::ScenarioToJson(scenario));
    // Which file a relative plant.urdf named on this run (it depends on where the scenario file is).
    report["urdf_resolved"] = urdf_resolved.empty() ? json(nullptr) : json(urdf_resolved);
    report["design"] = {{"delta", design->delta}, {"kappa", design->kappa}, {"delta1", design->delta1}, {"delta2", design->delta2}};
    report["design"]["checks"] = json::array();
    for (const auto& c : design->checks) {
      report["design"]["checks"].push_back({{"name", c.name}, {"value", c.value}, {"bound", c.bound}, {"ok", c.ok}});
    }
    report["linearization"] = json::object();
    for (const auto& [kind, m] : linearizations) {
      const auto pair = [](std::complex<double> z) { return json::array({z.real(), z.imag()}); };
      const auto number = [](double x) { return std::isnan(x) ? json(nullptr) : json(x); };
      json entry = {{"computed", m.computed}, {"why_not", m.why_not}, {"modes", m.size}};
      if (m.computed) {
        entry["error_controlled"] = m.error_controlled;
        entry["fastest"] = m.size > 0 ? pair(m.fastest) : json(nullptr);
        const bool judged = !m.error_controlled && m.size > 0;
        entry["worst"] = judged ? pair(m.worst) : json(nullptr);
        entry["amplification"] = judged ? number(m.worst_amplification) : json(nullptr);
        entry["excess"] = judged ? json(m.worst_excess) : json(nullptr);
        entry["amplified"] = m.amplified();
        entry["stable_step"] = number(m.stable_step);
      }
      report["linearization"][kappa::diagrams::ToString(kind)] = entry;
    }
    report["plant_check"] = {{"matches", plant_check->matches()},
                             {"samples", plant_check->samples},
                             {"max_qddot_difference", plant_check->max_difference},
                             {"max_model_qddot", plant_check->max_model_qddot},
                             {"at", {{"q", VectorJson(plant_check->q)},
                                     {"qdot", VectorJson(plant_check->qdot)},
                                     {"tau", VectorJson(plant_check->tau)}}},
                             {"non_revolute_joints", plant_check->non_revolute_joints},
                             {"friction_joints", plant_check->friction_joints},
                             {"friction_velocity", plant_check->friction_velocity},
                             {"friction_law", kappa::diagrams::ToString(plant_check->friction_law)}};
    // What final_theta_hat estimates: its entries' names, and their true values in the controllers' model.
    report["theta"] = {{"model", kappa::diagrams::ToString(scenario.known_model)},
                       {"names", ThetaNames(scenario, false, plant_check->prismatic_coordinates)},
                       {"true", VectorJson(*true_theta)}};
    report["urdf_limits"] = nullptr;
    for (const auto& r : runs) {
      if (r.urdf_limits) report["urdf_limits"] = UrdfLimitsJson(*r.urdf_limits);
    }
    report["controllers"] = json::object();
    for (const auto& r : runs) report["controllers"][kappa::diagrams::ToString(r.controller)] = ControllerJson(r);
    kappa::WriteFileAtomically(path("report.json"), [&](std::ostream& o) { o << report.dump(2, ' ', false, json::error_handler_t::replace) << "\n"; });
    const std::string markdown = ReportMarkdown(scenario, urdf_resolved, *design, *plant_check, linearizations, *true_theta, runs,
                                               interruption);
    kappa::WriteFileAtomically(path("report.md"), [&](std::ostream& o) { o << markdown; });
    kappa::WriteFileAtomically(path("diagram.dot"), [&](std::ostream& o) { o << dot; });

    if (!no_plots) {
      std::vector<std::string> plot = {"/usr/bin/python3", KAPPA_PLOT_SCRIPT, "--out", staging,
                                       "--kappa", fmt::format("{:.17g}", scenario.design.kappa()),
                                       "--beta1", fmt::format("{:.17g}", scenario.design.beta1),
                                       "--beta2", fmt::format("{:.17g}", scenario.design.beta2),
                                       "--tau-max", fmt::format("{:.17g}", scenario.design.tau_max)};
      if (!plant_check->prismatic_coordinates.empty()) {
        // Their axes are in m, m/s and N, not rad, rad/s and N·m.
        std::string list;
        for (int i : plant_check->prismatic_coordinates) list += fmt::format("{}{}", list.empty() ? "" : ",", i + 1);
        plot.push_back("--prismatic");
        plot.push_back(list);
      }
      plot.push_back("--theta");
      plot.push_back(JoinNumbers(*true_theta, "{:.17g}"));
      plot.push_back("--theta-names");
      plot.push_back(fmt::format("{}", fmt::join(ThetaNames(scenario, false, plant_check->prismatic_coordinates), ";")));
      plot.push_back("--theta-source");
      plot.push_back(KnowsThePapersArm(scenario) ? "analytic arm" : "URDF");
      // With sensor noise the logged e is the controllers' measured one, not q − q_d of the logged q.
      if (scenario.q_noise > 0) plot.push_back("--measured-e");
      for (const auto& r : runs) {
        const std::string name = kappa::diagrams::ToString(r.controller);
        plot.push_back("--" + name);
        plot.push_back(path(name + ".csv"));
        // A failed run's curves end at its failure: every figure marks where, fig1 the breach if there was one.
        if (r.interrupted) {
          plot.push_back("--" + name + "-interrupted");
          plot.push_back(fmt::format("{:.17g}", r.end_time));
        } else if (!r.completed) {
          plot.push_back("--" + name + "-failed");
          plot.push_back(r.barrier_breach ? fmt::format("{:.17g},{:.17g}", r.barrier_breach->time, r.barrier_breach->norm_r)
                                          : fmt::format("{:.17g}", r.end_time));
        }
      }
      if (RunProgram(plot) != 0) {
        std::cerr << "paper_comparison: drawing the figures failed (command: " << CommandLine(plot) << ")\n";
        exit_code = 1;
      }
      // Like every other output, the picture appears whole or not at all: drawn into a temporary, then renamed.
      const std::string png = path("diagram.png");
      if (RunProgram({"dot", "-Tpng", path("diagram.dot"), "-o", png + ".tmp"}) != 0 ||
          std::rename((png + ".tmp").c_str(), png.c_str()) != 0) {
        std::remove((png + ".tmp").c_str());
        std::cerr << "paper_comparison: graphviz 'dot' failed to draw diagram.png\n";
        exit_code = 1;
      }
    }
    try {
      Publish(staging, out_dir);
    } catch (...) {
      staging_dir.keep = true;  // this run's outputs, where the message says they are
      throw;
    }
    std::cout << markdown;
  } catch (const std::exception& e) {
    std::cerr << "paper_comparison: error: " << e.what() << "\n";
    return dynamic_cast<const std::invalid_argument*>(&e) ? 2 : 1;
  }
  return exit_code;
}
