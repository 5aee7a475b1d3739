// One hour of simulated time of the paper's closed loop (analytic arm, RK4 at 1 ms, loggers every 1 s): what
// a run holds in memory is set by the logging period, not by the number of steps. 3.6 million steps leave
// 3601 samples per logger, in storage reserved before the first step, and the process's peak resident set
// barely moves between a 10-minute and a 60-minute run. No wall-clock assertions.

#include <sys/resource.h>

#include <algorithm>
#include <memory>
#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "kappa/diagrams/paper_loop.h"
#include "kappa/diagrams/scenario.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/vector_logger.h"

namespace kappa::diagrams {
namespace {

/// Peak resident set size of this process so far, in KiB (Linux reports ru_maxrss in KiB).
long PeakRssKiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss;
}

struct LongRun {
  bool reached_end = false;
  double end_time = 0;
  SimulatorStatistics stats;
  int min_samples = 0, max_samples = 0;  // over the seven loggers
  size_t max_capacity = 0;               // largest storage (in samples) any logger's log holds
  double last_sample_time = 0;
  bool monitors_held = false;
};

LongRun Simulate(double t_final) {
  Scenario s;
  s.plant = PlantKind::kAnalytic;
  s.t_final = t_final;
  s.log_period = 1.0;
  PaperLoop loop = BuildPaperLoop(s, ControllerKind::kBlf);
  const Diagram& diagram = *loop.diagram;
  const std::unique_ptr<Simulator> owned = MakePaperLoopSimulator(s, loop);
  Simulator& simulator = *owned;
  Context& context = simulator.get_mutable_context();

  LongRun run;
  const SimulatorStatus status = simulator.AdvanceTo(t_final);
  run.reached_end = !status.reached_termination();
  run.end_time = context.get_time();
  run.stats = simulator.get_statistics();
  run.min_samples = 1 << 30;
  for (const systems::VectorLogger* logger : loop.loggers) {
    const systems::VectorLog& log = logger->GetLog(diagram.GetSubsystemContext(*logger, context));
    run.min_samples = std::min(run.min_samples, log.num_samples());
    run.max_samples = std::max(run.max_samples, log.num_samples());
    run.max_capacity = std::max(run.max_capacity, log.times.capacity());
    run.max_capacity = std::max(run.max_capacity, log.values.capacity() / static_cast<size_t>(log.size));
    run.last_sample_time = log.times.back();
  }
  run.monitors_held = true;
  for (const systems::NormMonitor* m : {loop.monitor_r, loop.monitor_q, loop.monitor_qdot, loop.monitor_tau}) {
    run.monitors_held &= !m->GetRecord(diagram.GetSubsystemContext(*m, context)).violated();
  }
  return run;
}

// Under AddressSanitizer (./scripts/test's second stage) the hour takes minutes: the same checks run on a
// sixth of the horizons there, 10 and 60 simulated minutes becoming 100 s and 600 s.
#if defined(__SANITIZE_ADDRESS__)  // GCC
#define KAPPA_UNDER_ASAN 1
#elif defined(__has_feature)  // clang
#if __has_feature(address_sanitizer)
#define KAPPA_UNDER_ASAN 1
#endif
#endif
#ifdef KAPPA_UNDER_ASAN
constexpr double kHour = 600.0;
#else
constexpr double kHour = 3600.0;
#endif
constexpr double kTenMinutes = kHour / 6;
constexpr int kHourSamples = static_cast<int>(kHour) + 1;        // 3601 at t = 0, 1, ..., 3600 s
constexpr int kTenMinuteSamples = static_cast<int>(kTenMinutes) + 1;
constexpr long kHourSteps = static_cast<long>(kHour) * 1000;     // 3.6 million at 1 ms

TEST(LongRunTest, AnHourOfSimulatedTimeHoldsOnlyTheLoggedSamples) {
  const LongRun ten_minutes = Simulate(kTenMinutes);
  const long rss_after_ten_minutes = PeakRssKiB();
  const LongRun hour = Simulate(kHour);
  const long rss_after_hour = PeakRssKiB();

  // In the XML report (--gtest_output=xml), not on the console.
  RecordProperty("steps_hour", std::to_string(hour.stats.steps));
  RecordProperty("witness_triggers_hour", std::to_string(hour.stats.witness_triggers));
  RecordProperty("peak_rss_kib_after_10_min", std::to_string(rss_after_ten_minutes));
  RecordProperty("peak_rss_kib_after_60_min", std::to_string(rss_after_hour));

  for (const LongRun* run : {&ten_minutes, &hour}) {
    EXPECT_TRUE(run->reached_end);
    EXPECT_TRUE(run->monitors_held);
  }
  EXPECT_DOUBLE_EQ(hour.end_time, kHour);
  // Every logger sampled t = 0, 1, ..., 3600 s: 3601 samples, no more, in the storage reserved up front
  // (horizon / period + 2 samples), so nothing grew while stepping.
  EXPECT_EQ(hour.min_samples, kHourSamples);
  EXPECT_EQ(hour.max_samples, kHourSamples);
  EXPECT_DOUBLE_EQ(hour.last_sample_time, kHour);
  EXPECT_LE(hour.max_capacity, static_cast<size_t>(kHourSamples) + 1);
  EXPECT_EQ(ten_minutes.min_samples, kTenMinuteSamples);
  EXPECT_EQ(ten_minutes.max_samples, kTenMinuteSamples);
  // 3600 s at 1 ms is 3.6 million steps; a located witness crossing (the saturation switching) splits one.
  EXPECT_GE(hour.stats.steps, kHourSteps);
  EXPECT_LE(hour.stats.steps, kHourSteps + 2 * hour.stats.witness_triggers + 10);
  EXPECT_GE(ten_minutes.stats.steps, kHourSteps / 6);

  // Six times the steps, the same peak memory: the hour's loggers hold 3000 samples of 14 numbers more
  // (≈ 0.4 MB) than the ten minutes'; memory growing with the steps would cost tens of MB.
  EXPECT_LT(rss_after_hour - rss_after_ten_minutes, 4 * 1024)
      << "peak RSS " << rss_after_ten_minutes << " KiB after 10 min, " << rss_after_hour << " KiB after 60 min";
}

}  // namespace
}  // namespace kappa::diagrams
