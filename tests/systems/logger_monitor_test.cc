#include <sys/stat.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/norm_monitor.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/range_monitor.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"
#include "tests/support/vectors.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

using test_support::Vec;

// u(t) = [t, cos t]: a clock and a signal whose value at any time is known.
TrajectorySource::Function ClockAndCosine() {
  return [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd, Eigen::Ref<Eigen::VectorXd> qdd) {
    q << t, std::cos(t);
    qd << 1.0, -std::sin(t);
    qdd << 0.0, -std::cos(t);
  };
}

// u(t) = [sin t, 0]: ‖u‖ = |sin t|.
TrajectorySource::Function SineAndZero() {
  return [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd, Eigen::Ref<Eigen::VectorXd> qdd) {
    q << std::sin(t), 0.0;
    qd << std::cos(t), 0.0;
    qdd << -std::sin(t), 0.0;
  };
}

struct LoggedDiagram {
  std::unique_ptr<Diagram> diagram;
  const VectorLogger* logger;
};

// A diagram in which `f`'s first output (2 entries) feeds `block`, named `name`.
template <class Block>
std::pair<std::unique_ptr<Diagram>, const Block*> SourceInto(const char* name, TrajectorySource::Function f,
                                                             std::unique_ptr<Block> block) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("source", std::make_unique<TrajectorySource>(2, std::move(f)));
  auto* b = builder.AddNamedSystem(name, std::move(block));
  builder.Connect(source->get_q_d_output(), b->get_input_port());
  return {builder.Build(), b};
}

LoggedDiagram LogSignal(TrajectorySource::Function f, std::unique_ptr<VectorLogger> logger) {
  auto [diagram, log] = SourceInto("logger", std::move(f), std::move(logger));
  return {std::move(diagram), log};
}

std::unique_ptr<Simulator> MakeSimulator(const System& system, double step) {
  auto simulator = std::make_unique<Simulator>(system);
  IntegratorConfig config;
  config.fixed_step = step;
  simulator->set_integrator(MakeIntegrator("rk4", config));
  return simulator;
}

std::string TempPath(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  return (std::filesystem::path(::testing::TempDir()) / (std::string(info->name()) + "_" + name)).string();
}

// ---------------------------------------------------------------------------------------------------------
// VectorLogger

TEST(VectorLoggerTest, PortsAndDefaults) {
  VectorLogger logger(3);
  ASSERT_EQ(logger.num_input_ports(), 1);
  EXPECT_EQ(logger.num_output_ports(), 0);
  EXPECT_EQ(logger.get_input_port().get_name(), "u");
  EXPECT_EQ(logger.get_input_port().size(), 3);
  EXPECT_EQ(logger.period(), 0.0);
  EXPECT_EQ(logger.column_names(), (std::vector<std::string>{"u_1", "u_2", "u_3"}));
  EXPECT_EQ(logger.per_step_publish_events().size(), 1u);
  EXPECT_TRUE(logger.periodic_events().empty());
  auto context = logger.CreateDefaultContext();
  EXPECT_EQ(logger.GetLog(*context).num_samples(), 0);
  EXPECT_EQ(logger.GetLog(*context).size, 3);

  VectorLogger periodic(2, 0.25, {"a", "b"});
  EXPECT_EQ(periodic.column_names(), (std::vector<std::string>{"a", "b"}));
  EXPECT_TRUE(periodic.per_step_publish_events().empty());
  ASSERT_EQ(periodic.periodic_events().size(), 1u);
  EXPECT_EQ(periodic.periodic_events()[0].period, 0.25);
  EXPECT_EQ(periodic.periodic_events()[0].offset, 0.0);
}

TEST(VectorLoggerTest, PerStepRecordsEveryStepAndTheInitialState) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2, 0.0, std::vector<std::string>{}, 0.5));
  auto simulator = MakeSimulator(*logged.diagram, 1e-3);
  simulator->AdvanceTo(0.5);
  const auto& context = logged.diagram->GetSubsystemContext(*logged.logger, simulator->get_context());
  const Eigen::VectorXd times = logged.logger->GetTimes(context);
  const Eigen::MatrixXd samples = logged.logger->GetSamples(context);
  ASSERT_EQ(times.size(), 501);
  EXPECT_EQ(simulator->get_statistics().steps + 1, times.size());
  ASSERT_EQ(samples.rows(), 2);
  ASSERT_EQ(samples.cols(), 501);
  EXPECT_EQ(times[0], 0.0);
  EXPECT_EQ(times[500], 0.5);
  for (Eigen::Index k = 0; k < times.size(); ++k) {
    EXPECT_NEAR(times[k], 1e-3 * static_cast<double>(k), 1e-12) << k;
    // The sample is the input at the sample's own time.
    EXPECT_EQ(samples(0, k), times[k]) << k;
    EXPECT_EQ(samples(1, k), std::cos(times[k])) << k;
  }
  const VectorLog& log = logged.logger->GetLog(context);
  EXPECT_EQ(log.sample(250)[1], std::cos(times[250]));
  EXPECT_EQ(log.sample(500)[0], 0.5);
  // Out of range: an error, not the reserved memory past the last sample.
  EXPECT_THAT([&] { log.sample(501); }, ThrowsMessage<std::out_of_range>(HasSubstr("VectorLog: no sample 501; the log holds 501")));
  EXPECT_THAT([&] { log.sample(-1); }, ThrowsMessage<std::out_of_range>(HasSubstr("no sample -1")));
  EXPECT_THAT([] { VectorLog().sample(0); }, ThrowsMessage<std::out_of_range>(HasSubstr("no sample 0; the log holds 0")));
}

// After a jump of the clock the log went on from the first step's end: the input at the time the run
// resumed from was never recorded.
TEST(VectorLoggerTest, PerStepRecordsTheStartOfARunMovedInTime) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2));
  auto simulator = MakeSimulator(*logged.diagram, 0.25);
  simulator->AdvanceTo(0.5);
  simulator->get_mutable_context().SetTime(7.0);
  simulator->AdvanceTo(7.5);
  const auto& context = logged.diagram->GetSubsystemContext(*logged.logger, simulator->get_context());
  const Eigen::VectorXd times = logged.logger->GetTimes(context);
  ASSERT_EQ(times.size(), 6);
  const std::vector<double> expected = {0.0, 0.25, 0.5, 7.0, 7.25, 7.5};
  for (Eigen::Index k = 0; k < times.size(); ++k) {
    EXPECT_EQ(times[k], expected[k]) << k;
    EXPECT_EQ(logged.logger->GetLog(context).sample(static_cast<int>(k))[1], std::cos(expected[k])) << k;
  }
}

TEST(VectorLoggerTest, PeriodicRecordsAtExactMultiplesOfThePeriod) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2, 0.1));
  auto simulator = MakeSimulator(*logged.diagram, 3e-3);  // steps do not divide the period
  simulator->AdvanceTo(1.0);
  const auto& context = logged.diagram->GetSubsystemContext(*logged.logger, simulator->get_context());
  const Eigen::VectorXd times = logged.logger->GetTimes(context);
  const Eigen::MatrixXd samples = logged.logger->GetSamples(context);
  ASSERT_EQ(times.size(), 11);
  for (int k = 0; k <= 10; ++k) {
    EXPECT_EQ(times[k], k * 0.1) << k;
    EXPECT_EQ(samples(0, k), k * 0.1) << k;
    EXPECT_EQ(samples(1, k), std::cos(k * 0.1)) << k;
  }
  // Continuing the run keeps the grid: 1.1, …, 2.0.
  simulator->AdvanceTo(2.0);
  const Eigen::VectorXd more = logged.logger->GetTimes(context);
  ASSERT_EQ(more.size(), 21);
  for (int k = 0; k <= 20; ++k) EXPECT_EQ(more[k], k * 0.1) << k;
}

TEST(VectorLoggerTest, WriteCsvHasAHeaderAndRoundTripsTheValues) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2, 0.05, std::vector<std::string>{"clock", "c"}));
  auto simulator = MakeSimulator(*logged.diagram, 1e-2);
  simulator->AdvanceTo(0.5);
  const auto& context = logged.diagram->GetSubsystemContext(*logged.logger, simulator->get_context());
  const std::string path = TempPath("log.csv");
  logged.logger->WriteCsv(context, path);
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(path).parent_path())) {
    EXPECT_EQ(entry.path().string().rfind(path + ".tmp", 0), std::string::npos) << "the temporary is renamed into place";
  }

  std::ifstream in(path);
  ASSERT_TRUE(in) << path;
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "t,clock,c");
  int k = 0;
  while (std::getline(in, line)) {
    std::stringstream row(line);
    std::string field;
    std::vector<double> values;
    while (std::getline(row, field, ',')) values.push_back(std::strtod(field.c_str(), nullptr));
    ASSERT_EQ(values.size(), 3u) << line;
    const double t = k * 0.05;
    EXPECT_EQ(values[0], t) << line;  // full precision: the doubles come back bit for bit
    EXPECT_EQ(values[1], t) << line;
    EXPECT_EQ(values[2], std::cos(t)) << line;
    ++k;
  }
  EXPECT_EQ(k, 11);
  std::filesystem::remove(path);
}

TEST(VectorLoggerTest, CsvHeaderQuotesNamesWithCommasOrQuotes) {
  EXPECT_EQ(CsvField("q_1"), "q_1");
  EXPECT_EQ(CsvField("x,y"), "\"x,y\"");
  EXPECT_EQ(CsvField("z\"w"), "\"z\"\"w\"");
  EXPECT_EQ(CsvField("two\nlines"), "\"two\nlines\"");
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2, 0.1, std::vector<std::string>{"x,y", "z\"w"}));
  auto simulator = MakeSimulator(*logged.diagram, 1e-2);
  simulator->AdvanceTo(0.1);
  const std::string path = TempPath("quoted.csv");
  logged.logger->WriteCsv(logged.diagram->GetSubsystemContext(*logged.logger, simulator->get_context()), path);
  std::ifstream in(path);
  std::string header;
  ASSERT_TRUE(std::getline(in, header));
  EXPECT_EQ(header, "t,\"x,y\",\"z\"\"w\"");  // 3 fields, as many as each row has
  std::filesystem::remove(path);
}

TEST(VectorLoggerTest, WriteCsvOverwritesAnExistingFile) {
  VectorLogger logger(1);
  auto context = logger.CreateDefaultContext();
  const std::string path = TempPath("existing.csv");
  { std::ofstream(path) << "old contents that are longer than the new ones\n1,2,3\n"; }
  logger.WriteCsv(*context, path);
  std::ifstream in(path);
  std::stringstream all;
  all << in.rdbuf();
  EXPECT_EQ(all.str(), "t,u_1\n");
  std::filesystem::remove(path);
}

TEST(VectorLoggerTest, WriteCsvErrorsNameTheFile) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2));
  auto simulator = MakeSimulator(*logged.diagram, 1e-2);
  simulator->AdvanceTo(0.1);
  const auto& context = logged.diagram->GetSubsystemContext(*logged.logger, simulator->get_context());
  const std::string missing_dir = "/nonexistent_kappa_directory/log.csv";
  EXPECT_THAT([&] { logged.logger->WriteCsv(context, missing_dir); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'logger'"), HasSubstr(missing_dir))));

  // The target is a directory: refused, nothing written.
  const std::string directory = TempPath("a_directory");
  std::filesystem::create_directories(directory);
  EXPECT_THAT([&] { logged.logger->WriteCsv(context, directory); },
              ThrowsMessage<std::runtime_error>(HasSubstr(directory)));
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(directory).parent_path())) {
    EXPECT_EQ(entry.path().string().rfind(directory + ".tmp", 0), std::string::npos) << entry.path();
  }
  EXPECT_TRUE(std::filesystem::is_directory(directory));
  std::filesystem::remove_all(directory);
}

// A review found that WriteCsv replaced whatever was at the path: a FIFO, a symlink and (as root) /dev/full
// became regular files, and a file of the user's named "<path>.tmp" was overwritten, then removed. Now a
// symlink is followed, a FIFO or a device is written as a stream, and the temporary takes a fresh name.
TEST(VectorLoggerTest, WriteCsvFollowsLinksWritesPipesAndDevicesAndLeavesOtherFilesAlone) {
  namespace fs = std::filesystem;
  VectorLogger logger(1);
  auto context = logger.CreateDefaultContext();
  const fs::path dir = TempPath("targets");
  fs::remove_all(dir);
  fs::create_directories(dir);
  const auto contents = [](const fs::path& p) {
    std::ifstream in(p);
    std::stringstream all;
    all << in.rdbuf();
    return all.str();
  };
  // A file of the user's with the old temporary's name.
  { std::ofstream(dir / "log.csv.tmp") << "mine\n"; }
  logger.WriteCsv(*context, (dir / "log.csv").string());
  EXPECT_EQ(contents(dir / "log.csv"), "t,u_1\n");
  EXPECT_EQ(contents(dir / "log.csv.tmp"), "mine\n");
  // A symlink: the file it names is written, the link stays.
  { std::ofstream(dir / "target.csv") << "old\n"; }
  fs::create_symlink("target.csv", dir / "link.csv");
  logger.WriteCsv(*context, (dir / "link.csv").string());
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / "link.csv")));
  EXPECT_EQ(contents(dir / "target.csv"), "t,u_1\n");
  // A dangling one: the file it names is created (it was the link that got replaced).
  fs::create_symlink("later.csv", dir / "dangling.csv");
  logger.WriteCsv(*context, (dir / "dangling.csv").string());
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(dir / "dangling.csv")));
  EXPECT_EQ(contents(dir / "later.csv"), "t,u_1\n");
  // A private file stays private.
  fs::permissions(dir / "target.csv", fs::perms::owner_read | fs::perms::owner_write);
  logger.WriteCsv(*context, (dir / "target.csv").string());
  EXPECT_EQ(fs::status(dir / "target.csv").permissions() & fs::perms::all, fs::perms::owner_read | fs::perms::owner_write);
  // /dev/stdout is this process's own output (a pipe or a log under ctest): written into, not replaced.
  logger.WriteCsv(*context, "/dev/stdout");
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status("/dev/stdout")));
  // A FIFO: read by another thread, it stays a FIFO.
  const fs::path fifo = dir / "pipe";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::string piped;
  std::thread reader([&] { piped = contents(fifo); });
  logger.WriteCsv(*context, fifo.string());
  reader.join();
  EXPECT_EQ(piped, "t,u_1\n");
  EXPECT_EQ(fs::status(fifo).type(), fs::file_type::fifo);
  // A device that cannot take the bytes: an error naming it, and the device left as it is.
  EXPECT_THAT([&] { logger.WriteCsv(*context, "/dev/full"); },
              ThrowsMessage<std::runtime_error>(HasSubstr("writing '/dev/full' failed")));
  EXPECT_EQ(fs::status("/dev/full").type(), fs::file_type::character);
  // Only the files above: no temporary left behind.
  int files = 0;
  for ([[maybe_unused]] const auto& entry : fs::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 7);
  fs::remove_all(dir);
}

TEST(VectorLoggerTest, GetLogNeedsTheLoggersOwnContext) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2));
  auto root = logged.diagram->CreateDefaultContext();
  EXPECT_THAT([&] { logged.logger->GetLog(*root); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("GetLog was given the context of system")));
  EXPECT_THAT([&] { logged.logger->ClearLog(*root); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("ClearLog was given the context of system")));
}

// A second run in the same context: Initialize does not clear the log (the samples of both runs were kept,
// the restart time twice); ClearLog does, keeping the storage.
TEST(VectorLoggerTest, ClearLogStartsANewRunsLogInTheSameContext) {
  auto logged = LogSignal(ClockAndCosine(), std::make_unique<VectorLogger>(2, 0.25));
  auto simulator = MakeSimulator(*logged.diagram, 1e-3);
  simulator->AdvanceTo(1.0);
  auto& context = logged.diagram->GetMutableSubsystemContext(*logged.logger, simulator->get_mutable_context());
  ASSERT_EQ(logged.logger->GetLog(context).num_samples(), 5);
  const size_t capacity = logged.logger->GetLog(context).times.capacity();
  logged.logger->ClearLog(context);
  EXPECT_EQ(logged.logger->GetLog(context).num_samples(), 0);
  EXPECT_TRUE(logged.logger->GetLog(context).values.empty());
  EXPECT_EQ(logged.logger->GetLog(context).times.capacity(), capacity);
  simulator->get_mutable_context().SetTime(0.0);
  simulator->Initialize();
  simulator->AdvanceTo(0.5);
  const Eigen::VectorXd times = logged.logger->GetTimes(context);
  ASSERT_EQ(times.size(), 3);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(times[k], 0.25 * k) << k;
  EXPECT_EQ(logged.logger->GetSamples(context)(1, 2), std::cos(0.5));
}

TEST(VectorLoggerTest, ConstructorErrors) {
  EXPECT_THAT([] { VectorLogger l(0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("VectorLogger: the size must be >= 1, got 0")));
  EXPECT_THAT([] { VectorLogger l(2, -0.1); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the period must be >= 0 (0 = every step), got -0.1")));
  EXPECT_THAT([] { VectorLogger l(2, kNaN); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the period must be >= 0 (0 = every step), got nan")));
  EXPECT_THAT([] { VectorLogger l(2, 0.0, {"a", "b", "c"}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("3 column names given for an input of size 2")));
  EXPECT_THAT([] { VectorLogger l(2, 0.0, {}, -1.0); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("expected_horizon must be >= 0 and expected_step > 0, got -1 and 0.001")));
  EXPECT_THAT([] { VectorLogger l(2, 0.0, {}, 1.0, 0.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("got 1 and 0")));
}

// ---------------------------------------------------------------------------------------------------------
// NormMonitor

// A monitor of a 2-entry signal, in its diagram.
template <class M>
struct Monitored {
  std::unique_ptr<Diagram> diagram;
  const M* monitor;
};

template <class M>
Monitored<M> Watch(const char* name, TrajectorySource::Function f, std::unique_ptr<M> monitor) {
  auto [diagram, m] = SourceInto(name, std::move(f), std::move(monitor));
  return {std::move(diagram), m};
}

using MonitoredDiagram = Monitored<NormMonitor>;

MonitoredDiagram Monitor(TrajectorySource::Function f, std::unique_ptr<NormMonitor> monitor) {
  return Watch("monitor", std::move(f), std::move(monitor));
}

TEST(NormMonitorTest, Ports) {
  NormMonitor monitor(3, 2.0, true, false, "x");
  ASSERT_EQ(monitor.num_input_ports(), 1);
  EXPECT_EQ(monitor.num_output_ports(), 0);
  EXPECT_EQ(monitor.get_input_port().get_name(), "u");
  EXPECT_EQ(monitor.get_input_port().size(), 3);
  EXPECT_EQ(monitor.bound(), 2.0);
  EXPECT_TRUE(monitor.strict());
  EXPECT_EQ(monitor.per_step_publish_events().size(), 1u);
  auto context = monitor.CreateDefaultContext();
  const NormRecord& record = monitor.GetRecord(*context);
  EXPECT_EQ(record.samples, 0);
  EXPECT_FALSE(record.violated());
}

TEST(NormMonitorTest, MaxFirstViolationAndDurationOfASine) {
  // ‖[sin t, 0]‖ = |sin t| over [0, π] against 0.5: max 1 at π/2, above the bound on (π/6, 5π/6).
  const double h = 1e-3;
  auto monitored = Monitor(SineAndZero(), std::make_unique<NormMonitor>(2, 0.5, false, false, "x"));
  auto simulator = MakeSimulator(*monitored.diagram, h);
  const SimulatorStatus status = simulator->AdvanceTo(M_PI);
  EXPECT_FALSE(status.reached_termination());
  EXPECT_EQ(status.time, M_PI);
  const NormRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_EQ(record.samples, simulator->get_statistics().steps + 1);
  // Sampled every h: the largest sample is within (h/2)²/2 of 1, at a sample within h/2 of π/2.
  EXPECT_NEAR(record.max_norm, 1.0, 0.5 * 0.25 * h * h + 1e-15);
  EXPECT_LE(record.max_norm, 1.0);
  EXPECT_NEAR(record.time_of_max, M_PI / 2, 0.5 * h + 1e-12);
  ASSERT_TRUE(record.violated());
  // The first sample above the bound is the first step end after π/6.
  EXPECT_GT(record.first_violation, M_PI / 6);
  EXPECT_LE(record.first_violation, M_PI / 6 + h + 1e-12);
  EXPECT_NEAR(record.violation_duration, 2 * M_PI / 3, h + 1e-12);
  EXPECT_NEAR(record.last_time, M_PI, 1e-15);
}

// A monitor of a signal always in violation (‖[1, 0]‖ > 0.5), run to `first_end`, then, with the clock
// moved to `moved_to`, on to `second_end`, in steps of 10 ms.
NormRecord ViolatedAcrossAClockMove(double first_end, double moved_to, double second_end) {
  const auto always = [](double, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qdot,
                         Eigen::Ref<Eigen::VectorXd> qddot) {
    q << 1.0, 0.0;
    qdot.setZero();
    qddot.setZero();
  };
  auto monitored = Monitor(always, std::make_unique<NormMonitor>(2, 0.5, false, false, "x"));
  auto simulator = MakeSimulator(*monitored.diagram, 1e-2);
  simulator->AdvanceTo(first_end);
  simulator->get_mutable_context().SetTime(moved_to);
  simulator->AdvanceTo(second_end);
  return monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
}

// The README allows moving the clock back between AdvanceTo calls: the duration added t − last_time < 0
// and shrank (3 s in violation reported as 1 s).
TEST(NormMonitorTest, DurationOnlyCountsForwardTime) {
  const NormRecord record = ViolatedAcrossAClockMove(2.0, 1.0, 2.0);
  // [0, 2], then [1, 2]: the rewind starts a segment, sampled at t = 1 and counting no time. It was 1 s,
  // the 1 s going back subtracted.
  EXPECT_NEAR(record.violation_duration, 3.0, 1e-9);
  EXPECT_EQ(record.samples, 201 + 101);
}

// A jump forward of the clock counted the time skipped as time in violation (99 s here), and a per-step
// logger had no sample of the state the run went on from.
TEST(NormMonitorTest, AClockMovedForwardCountsNoTimeAcrossTheJump) {
  const NormRecord record = ViolatedAcrossAClockMove(1.0, 100.0, 101.0);
  EXPECT_NEAR(record.violation_duration, 2.0, 1e-9);  // [0, 1] and [100, 101]
  EXPECT_EQ(record.first_violation, 0.0);
  EXPECT_EQ(record.samples, 101 + 101);
  EXPECT_EQ(record.last_time, 101.0);
}

TEST(NormMonitorTest, RmsOverTimeOfASineIsOneOverRootTwo) {
  // ‖[sin t, 0]‖² = sin² t, of period π: over one period, in equal steps, the trapezoidal mean is exact
  // (up to rounding), 1/2.
  const double h = M_PI / 1000;
  auto monitored = Monitor(SineAndZero(), std::make_unique<NormMonitor>(2, 0.5, false, false, "x"));
  auto simulator = MakeSimulator(*monitored.diagram, h);
  simulator->AdvanceTo(M_PI);
  const NormRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_NEAR(record.observed_time, M_PI, 1e-14);
  EXPECT_NEAR(record.rms_norm(), std::sqrt(0.5), 1e-14);
}

TEST(NormMonitorTest, RmsIsTheTrapezoidalMeanAndCountsNoTimeAcrossAClockMove) {
  // ‖[t, cos t]‖² = t² + cos² t over [0, 2] in steps of 10 ms: the trapezoidal sum, worked out here.
  const double h = 1e-2;
  auto monitored = Monitor(ClockAndCosine(), std::make_unique<NormMonitor>(2, 10.0, true));
  auto simulator = MakeSimulator(*monitored.diagram, h);
  simulator->AdvanceTo(2.0);
  const auto f = [](double t) { return t * t + std::cos(t) * std::cos(t); };
  double trapezoids = 0;
  for (int k = 0; k < 200; ++k) trapezoids += 0.5 * (f(k * h) + f((k + 1) * h)) * h;
  const NormRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_NEAR(record.squared_norm_integral, trapezoids, 1e-12);
  EXPECT_NEAR(record.rms_norm(), std::sqrt(trapezoids / 2.0), 1e-12);
  // And against the closed form: the integral of f over [0, 2] is 8/3 + 1 + sin(4)/4, and the trapezoids
  // add h²/12 · (f'(2) − f'(0)) with f'(t) = 2t − sin 2t, that is h²/12 · (4 − sin 4) (the next term,
  // of order h⁴, is below 1e-9 here).
  const double exact = 8.0 / 3 + 1 + std::sin(4.0) / 4;
  EXPECT_NEAR(record.squared_norm_integral, exact + h * h / 12 * (4 - std::sin(4.0)), 1e-9);
  EXPECT_GT(std::abs(record.squared_norm_integral - exact), 1e-5);  // the rule's own error is there to see
  // ‖[1, 0]‖ = 1 before and after the clock moves back from 2 to 1: 3 s observed, the RMS 1.
  const NormRecord moved = ViolatedAcrossAClockMove(2.0, 1.0, 2.0);
  EXPECT_NEAR(moved.observed_time, 3.0, 1e-9);
  EXPECT_DOUBLE_EQ(moved.rms_norm(), 1.0);
}

TEST(NormMonitorTest, RmsOfNoSampleIsNanAndOfOneSampleItsNorm) {
  NormMonitor monitor(2, std::numeric_limits<double>::infinity(), true);  // +inf: records, never violated
  auto context = monitor.CreateDefaultContext();
  EXPECT_TRUE(std::isnan(monitor.GetRecord(*context).rms_norm()));
  auto monitored = Monitor(ClockAndCosine(), std::make_unique<NormMonitor>(2, std::numeric_limits<double>::infinity(),
                                                                           true));
  auto simulator = MakeSimulator(*monitored.diagram, 1e-2);
  simulator->Initialize();  // one sample, at t = 0: ‖[0, 1]‖ = 1
  const NormRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_EQ(record.samples, 1);
  EXPECT_EQ(record.observed_time, 0.0);
  EXPECT_EQ(record.rms_norm(), 1.0);
  simulator->AdvanceTo(1.0);
  EXPECT_FALSE(monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor,
                                                                                  simulator->get_context()))
                   .violated());
}

TEST(NormMonitorTest, NeverViolated) {
  auto monitored = Monitor(SineAndZero(), std::make_unique<NormMonitor>(2, 1.5, true));
  auto simulator = MakeSimulator(*monitored.diagram, 1e-2);
  simulator->AdvanceTo(2.0);
  const NormRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_FALSE(record.violated());
  EXPECT_TRUE(std::isnan(record.first_violation));
  EXPECT_EQ(record.violation_duration, 0.0);
  EXPECT_EQ(record.samples, 201);
}

TEST(NormMonitorTest, StrictAndNonStrictAtTheBoundItself) {
  // ‖[3, 4]‖ = 5 exactly: a strict monitor (‖u‖ < 5) is violated, a non-strict one (‖u‖ ≤ 5) is not.
  for (bool strict : {true, false}) {
    DiagramBuilder builder;
    auto* source = builder.AddNamedSystem("five", std::make_unique<ConstantSource>(Vec({3.0, 4.0})));
    auto* monitor = builder.AddNamedSystem("monitor", std::make_unique<NormMonitor>(2, 5.0, strict));
    builder.Connect(source->get_output_port(), monitor->get_input_port());
    auto diagram = builder.Build();
    auto simulator = MakeSimulator(*diagram, 0.01);
    simulator->AdvanceTo(1.0);
    const NormRecord& record = monitor->GetRecord(diagram->GetSubsystemContext(*monitor, simulator->get_context()));
    EXPECT_EQ(record.max_norm, 5.0);
    EXPECT_EQ(record.time_of_max, 0.0) << "the first sample of a constant is its maximum";
    EXPECT_EQ(record.violated(), strict);
    if (strict) {
      EXPECT_EQ(record.first_violation, 0.0);
      EXPECT_NEAR(record.violation_duration, 1.0, 1e-12);
    } else {
      EXPECT_EQ(record.violation_duration, 0.0);
    }
  }
}

// A review found the norm squared: [1e200, 1e200] (‖u‖ = 1.41e200) violated a bound of 1e250 with a maximum
// of inf, and [1e-170, 1e-170] (1.41e-170) passed a bound of 1e-200 with a maximum of 0.
TEST(NormMonitorTest, HugeAndTinyNormsAreMeasuredWithoutOverflowOrUnderflow) {
  for (const double scale : {1e200, 1e-170}) {
    const double bound = scale == 1e200 ? 1e250 : 1e-200;
    DiagramBuilder builder;
    auto* source = builder.AddNamedSystem("u", std::make_unique<ConstantSource>(Vec({scale, scale})));
    auto* monitor = builder.AddNamedSystem("monitor", std::make_unique<NormMonitor>(2, bound, false));
    builder.Connect(source->get_output_port(), monitor->get_input_port());
    auto diagram = builder.Build();
    auto simulator = MakeSimulator(*diagram, 0.01);
    simulator->AdvanceTo(1.0);
    const NormRecord& record = monitor->GetRecord(diagram->GetSubsystemContext(*monitor, simulator->get_context()));
    EXPECT_NEAR(record.max_norm / (std::sqrt(2.0) * scale), 1.0, 1e-15) << scale;
    EXPECT_EQ(record.violated(), scale < 1) << scale;
  }
}

TEST(NormMonitorTest, StopOnViolationEndsTheSimulation) {
  const double h = 1e-3;
  auto monitored = Monitor(SineAndZero(), std::make_unique<NormMonitor>(2, 0.5, false, true, "x"));
  auto simulator = MakeSimulator(*monitored.diagram, h);
  const SimulatorStatus status = simulator->AdvanceTo(3.0);
  ASSERT_TRUE(status.reached_termination());
  EXPECT_EQ(status.system, "monitor");
  EXPECT_THAT(status.message, AllOf(HasSubstr("||x|| = 0.50"), HasSubstr("> the bound 0.5"), HasSubstr("at t = 0.52")));
  EXPECT_GT(status.time, M_PI / 6);
  EXPECT_LE(status.time, M_PI / 6 + h + 1e-12);
  EXPECT_EQ(simulator->get_context().get_time(), status.time);
  const NormRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_EQ(record.first_violation, status.time);
  // Asking again does not advance.
  const SimulatorStatus again = simulator->AdvanceTo(3.0);
  EXPECT_TRUE(again.reached_termination());
  EXPECT_EQ(again.time, status.time);
  EXPECT_EQ(simulator->get_context().get_time(), status.time);
  // Going on after the stop: once per segment, so the run reaches 3 s through the rest of the violation
  // (it stopped again at the next step, 0.524), which lasts while |sin t| > 0.5, to 5π/6, to a step.
  simulator->ClearStop();
  EXPECT_FALSE(simulator->AdvanceTo(3.0).reached_termination());
  EXPECT_EQ(simulator->get_context().get_time(), 3.0);
  auto& context = monitored.diagram->GetMutableSubsystemContext(*monitored.monitor, simulator->get_mutable_context());
  EXPECT_NEAR(monitored.monitor->GetRecord(context).violation_duration, 5 * M_PI / 6 - M_PI / 6, 2 * h);
  // Not again in this segment: the next violation, from 7π/6 ≈ 3.67 s, runs through to 5 s.
  EXPECT_FALSE(simulator->AdvanceTo(5.0).reached_termination());
  EXPECT_EQ(simulator->get_context().get_time(), 5.0);
  // A cleared record arms the stop again: still in violation at 5 s, the run stops at the next step.
  monitored.monitor->ClearRecord(context);
  const SimulatorStatus next = simulator->AdvanceTo(6.0);
  ASSERT_TRUE(next.reached_termination());
  EXPECT_NEAR(next.time, 5.0 + h, 1e-12);
  // So does a new segment: the clock moved back to 0, the first violation (at π/6 again) stops the run.
  simulator->get_mutable_context().SetTime(0.0);
  simulator->ClearStop();
  const SimulatorStatus restarted = simulator->AdvanceTo(1.0);
  ASSERT_TRUE(restarted.reached_termination());
  EXPECT_GT(restarted.time, M_PI / 6);
  EXPECT_LE(restarted.time, M_PI / 6 + h + 1e-12);
}

// A StepSource's switch from 0 to 2 at 0.5 s (a discrete update) into a monitor of bound 1 that stops, a
// per-step logger and an integrator. The per-step events ran before the update: the monitor saw 0 at 0.5
// and the violation only at the next step's end, 0.501 with rk4 and 2.0 with dopri5, whose step after the
// switch is 1.5 s long: the violating input had been integrated all that while (a user review).
TEST(NormMonitorTest, ADiscreteJumpIsSeenAtItsOwnTime) {
  for (const std::string method : {"rk4", "dopri5"}) {
    SCOPED_TRACE(method);
    DiagramBuilder builder;
    auto* step = builder.AddNamedSystem("step", std::make_unique<StepSource>(0.5, 0.0, 2.0));
    auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<Integrator>(Eigen::VectorXd::Zero(1)));
    auto* monitor = builder.AddNamedSystem("monitor", std::make_unique<NormMonitor>(1, 1.0, false, true, "u"));
    auto* logger = builder.AddNamedSystem("logger", std::make_unique<VectorLogger>(1, 0.0));
    builder.Connect(step->get_output_port(), integrator->get_input_port());
    builder.Connect(step->get_output_port(), monitor->get_input_port());
    builder.Connect(step->get_output_port(), logger->get_input_port());
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.set_integrator(MakeIntegrator(method, IntegratorConfig{}));
    const SimulatorStatus status = simulator.AdvanceTo(2.0);
    ASSERT_TRUE(status.reached_termination());
    EXPECT_EQ(status.system, "monitor");
    EXPECT_EQ(status.time, 0.5);
    const Context& context = simulator.get_context();
    EXPECT_EQ(diagram->GetSubsystemContext(*integrator, context).get_continuous_state()[0], 0.0);
    const NormRecord& record = monitor->GetRecord(diagram->GetSubsystemContext(*monitor, context));
    EXPECT_EQ(record.first_violation, 0.5);
    EXPECT_EQ(record.max_norm, 2.0);
    EXPECT_EQ(record.time_of_max, 0.5);
    // The log's last sample is the switch, with the value the run goes on from; the one before, 0.
    const VectorLog& log = logger->GetLog(diagram->GetSubsystemContext(*logger, context));
    ASSERT_GE(log.num_samples(), 2);
    EXPECT_EQ(log.times.at(log.num_samples() - 1), 0.5);
    EXPECT_EQ(log.sample(log.num_samples() - 1)[0], 2.0);
    EXPECT_LT(log.times.at(log.num_samples() - 2), 0.5);
    EXPECT_EQ(log.sample(log.num_samples() - 2)[0], 0.0);
    // Going on: the violation lasts from the switch to the end, exactly (a step that ended in violation
    // counted the one before the switch too).
    simulator.ClearStop();
    EXPECT_FALSE(simulator.AdvanceTo(2.0).reached_termination());
    EXPECT_NEAR(monitor->GetRecord(diagram->GetSubsystemContext(*monitor, simulator.get_context())).violation_duration,
                1.5, 1e-12);
  }
}

// A ZeroOrderHold's output logged at every step: at each sample time the new sample, as at t = 0 (the
// per-step events of a step's end ran before the update, so the log showed the sample before, unlike at
// the start).
TEST(VectorLoggerTest, PerStepSamplesOfAHoldShowTheNewSampleAtItsTime) {
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("clock", std::make_unique<TrajectorySource>(2, ClockAndCosine()));
  auto* hold = builder.AddNamedSystem("hold", std::make_unique<ZeroOrderHold>(2, 0.0137));
  auto* logger = builder.AddNamedSystem("logger", std::make_unique<VectorLogger>(2, 0.0));
  builder.Connect(clock->get_q_d_output(), hold->get_input_port());
  builder.Connect(hold->get_output_port(), logger->get_input_port());
  auto diagram = builder.Build();
  auto simulator = MakeSimulator(*diagram, 1e-3);
  simulator->AdvanceTo(0.2);
  const VectorLog& log = logger->GetLog(diagram->GetSubsystemContext(*logger, simulator->get_context()));
  int sample_times = 0;
  for (int k = 0; k < log.num_samples(); ++k) {
    const double t = log.times.at(k);
    const double held = 0.0137 * std::floor(t / 0.0137 + 1e-9);  // the last sample time at or before t
    EXPECT_NEAR(log.sample(k)[0], held, 1e-12) << "t = " << t;
    if (std::abs(t - held) < 1e-12) ++sample_times;
  }
  EXPECT_EQ(sample_times, 15);  // 0, 0.0137, …, 14 · 0.0137 = 0.1918
}

TEST(NormMonitorTest, StrictStopMessageSaysGreaterOrEqual) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("five", std::make_unique<ConstantSource>(Vec({3.0, 4.0})));
  auto* monitor = builder.AddNamedSystem("tau_monitor", std::make_unique<NormMonitor>(2, 5.0, true, true, "tau"));
  builder.Connect(source->get_output_port(), monitor->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  const SimulatorStatus status = simulator.AdvanceTo(1.0);
  ASSERT_TRUE(status.reached_termination());
  EXPECT_EQ(status.system, "tau_monitor");
  EXPECT_EQ(status.time, 0.0) << "violated at the initial state";
  EXPECT_THAT(status.message, AllOf(HasSubstr("||tau|| = 5 >= the bound 5 at t = 0 s")));
}

TEST(NormMonitorTest, GetRecordNeedsTheMonitorsOwnContext) {
  auto monitored = Monitor(SineAndZero(), std::make_unique<NormMonitor>(2, 0.5, false));
  auto root = monitored.diagram->CreateDefaultContext();
  EXPECT_THAT([&] { monitored.monitor->GetRecord(*root); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("GetRecord was given the context of system")));
  EXPECT_THAT([&] { monitored.monitor->ClearRecord(*root); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("ClearRecord was given the context of system")));
}

// A second run in the same context: the first run's maximum (1 at π/2) and violation are forgotten, and the
// second run, over [0, π/6) where |sin t| < 0.5, records only its own.
TEST(NormMonitorTest, ClearRecordForgetsTheEarlierRun) {
  auto monitored = Monitor(SineAndZero(), std::make_unique<NormMonitor>(2, 0.5, false));
  auto simulator = MakeSimulator(*monitored.diagram, 1e-3);
  simulator->AdvanceTo(M_PI);
  auto& context = monitored.diagram->GetMutableSubsystemContext(*monitored.monitor, simulator->get_mutable_context());
  ASSERT_TRUE(monitored.monitor->GetRecord(context).violated());
  monitored.monitor->ClearRecord(context);
  EXPECT_EQ(monitored.monitor->GetRecord(context).samples, 0);
  EXPECT_FALSE(monitored.monitor->GetRecord(context).violated());
  simulator->get_mutable_context().SetTime(0.0);
  simulator->Initialize();
  simulator->AdvanceTo(0.5);
  const NormRecord& record = monitored.monitor->GetRecord(context);
  EXPECT_FALSE(record.violated());
  EXPECT_EQ(record.samples, 501);
  EXPECT_NEAR(record.max_norm, std::sin(0.5), 1e-15);
  EXPECT_NEAR(record.time_of_max, 0.5, 1e-15);
}

TEST(NormMonitorTest, ConstructorErrors) {
  EXPECT_THAT([] { NormMonitor m(0, 1.0, true); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("NormMonitor: the size must be >= 1, got 0")));
  EXPECT_THAT([] { NormMonitor m(2, 0.0, true, false, "r"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("NormMonitor: the bound on ||r|| must be > 0, got 0")));
  EXPECT_THAT([] { NormMonitor m(2, -1.0, false, false, "q"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the bound on ||q|| must be > 0, got -1")));
  EXPECT_THAT([] { NormMonitor m(2, kNaN, false, false, "tau"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the bound on ||tau|| must be > 0, got nan")));
}

// ---------------------------------------------------------------------------------------------------------
// RangeMonitor

Monitored<RangeMonitor> MonitorRange(TrajectorySource::Function f, std::unique_ptr<RangeMonitor> monitor) {
  return Watch("limits", std::move(f), std::move(monitor));
}

constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(RangeMonitorTest, PortsAndAnEmptyRecord) {
  RangeMonitor monitor(Vec({-1, -kInf, 0}), Vec({1, 2, 0}), false, "q", {"a", "b", "c"});
  ASSERT_EQ(monitor.num_input_ports(), 1);
  EXPECT_EQ(monitor.num_output_ports(), 0);
  EXPECT_EQ(monitor.get_input_port().size(), 3);
  EXPECT_EQ(monitor.DescribeEntry(1), "q[1] ('b')");
  auto context = monitor.CreateDefaultContext();
  const RangeRecord& record = monitor.GetRecord(*context);
  EXPECT_EQ(record.samples, 0);
  EXPECT_FALSE(record.violated());
  EXPECT_EQ(record.min, Eigen::VectorXd::Constant(3, kInf));
  EXPECT_EQ(record.max, Eigen::VectorXd::Constant(3, -kInf));
  EXPECT_EQ(RangeMonitor(Vec({0}), Vec({1})).DescribeEntry(0), "u[0]");
}

// u = [t, cos t] over [0, π] against t ≤ 2.5 and cos t ≥ −0.5: cos t leaves its range first, at 2π/3 ≈ 2.09,
// by 0.5 at π; t leaves it at 2.5, by π − 2.5 ≈ 0.64 at π, the larger excess.
TEST(RangeMonitorTest, ExtremesFirstViolationExcessAndDuration) {
  const double h = 1e-3;
  auto monitored = MonitorRange(ClockAndCosine(), std::make_unique<RangeMonitor>(Vec({-kInf, -0.5}), Vec({2.5, kInf})));
  auto simulator = MakeSimulator(*monitored.diagram, h);
  EXPECT_FALSE(simulator->AdvanceTo(M_PI).reached_termination());
  const RangeRecord& record =
      monitored.monitor->GetRecord(monitored.diagram->GetSubsystemContext(*monitored.monitor, simulator->get_context()));
  EXPECT_EQ(record.samples, simulator->get_statistics().steps + 1);
  EXPECT_EQ(record.min[0], 0.0);
  EXPECT_EQ(record.max[0], M_PI);
  EXPECT_EQ(record.min[1], std::cos(M_PI));
  EXPECT_EQ(record.max[1], 1.0);
  ASSERT_TRUE(record.violated());
  EXPECT_EQ(record.first_entry, 1);
  EXPECT_GT(record.first_violation, 2 * M_PI / 3);
  EXPECT_LE(record.first_violation, 2 * M_PI / 3 + h + 1e-12);
  EXPECT_LT(record.first_value, -0.5);
  EXPECT_EQ(record.max_excess_entry, 0);
  EXPECT_EQ(record.max_excess, M_PI - 2.5);
  EXPECT_EQ(record.time_of_max_excess, M_PI);
  // Out of range from 2π/3 (cos t) on, whichever entry: π/3 of the run, to a step.
  EXPECT_NEAR(record.violation_duration, M_PI / 3, h + 1e-12);
}

TEST(RangeMonitorTest, BoundsAreInclusiveAndInfiniteOnesAreNone) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("at_bounds", std::make_unique<ConstantSource>(Vec({-1.0, 1e300})));
  auto* monitor = builder.AddNamedSystem("limits", std::make_unique<RangeMonitor>(Vec({-1, 0}), Vec({1, kInf}), true));
  builder.Connect(source->get_output_port(), monitor->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  EXPECT_FALSE(simulator.AdvanceTo(1.0).reached_termination());
  EXPECT_FALSE(monitor->GetRecord(diagram->GetSubsystemContext(*monitor, simulator.get_context())).violated());
}

TEST(RangeMonitorTest, StopNamesTheEntryItsValueAndBoundOncePerSegment) {
  const double h = 1e-3;
  auto monitored = MonitorRange(ClockAndCosine(),
                                std::make_unique<RangeMonitor>(Vec({-kInf, -kInf}), Vec({0.5005, kInf}), true, "q",
                                                               std::vector<std::string>{"shoulder", "elbow"}));
  auto simulator = MakeSimulator(*monitored.diagram, h);
  const SimulatorStatus status = simulator->AdvanceTo(2.0);
  ASSERT_TRUE(status.reached_termination());
  EXPECT_EQ(status.system, "limits");
  EXPECT_EQ(status.time, 0.501);  // the step grid's 501st time (t += h had reached 0.5010000000000003)
  // Every digit of the value, the clock's state (rounded to 6 digits, a value just past its bound read as the
  // bound itself): its steps summed, the time that passed.
  EXPECT_THAT(status.message, HasSubstr("q[0] ('shoulder') = 0.501 is above its upper bound 0.5005 at t = 0.501 s"));
  // Going on: not again in this segment, though t stays above the bound; every step from 0.5 on counts.
  simulator->ClearStop();
  EXPECT_FALSE(simulator->AdvanceTo(2.0).reached_termination());
  auto& context = monitored.diagram->GetMutableSubsystemContext(*monitored.monitor, simulator->get_mutable_context());
  EXPECT_NEAR(monitored.monitor->GetRecord(context).violation_duration, 1.5, h + 1e-12);
  // A cleared record arms it again, and forgets the extremes.
  monitored.monitor->ClearRecord(context);
  EXPECT_EQ(monitored.monitor->GetRecord(context).samples, 0);
  EXPECT_EQ(monitored.monitor->GetRecord(context).max[0], -kInf);
  const SimulatorStatus again = simulator->AdvanceTo(3.0);
  ASSERT_TRUE(again.reached_termination());
  EXPECT_NEAR(again.time, 2.0 + h, 1e-12);
}

TEST(RangeMonitorTest, BelowTheLowerBoundIsSaidSo) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("low", std::make_unique<ConstantSource>(Vec({-3.5})));
  auto* monitor = builder.AddNamedSystem("limits", std::make_unique<RangeMonitor>(Vec({-3}), Vec({3}), true, "tau"));
  builder.Connect(source->get_output_port(), monitor->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  const SimulatorStatus status = simulator.AdvanceTo(1.0);
  ASSERT_TRUE(status.reached_termination());
  EXPECT_EQ(status.time, 0.0);
  EXPECT_THAT(status.message, HasSubstr("tau[0] = -3.5 is below its lower bound -3 at t = 0 s"));
}

TEST(RangeMonitorTest, ConstructorErrorsNameTheEntry) {
  EXPECT_THAT([] { RangeMonitor(Vec({}), Vec({})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("need lower and upper bounds of one size >= 1, got 0 and 0")));
  EXPECT_THAT([] { RangeMonitor(Vec({0, 0}), Vec({1}), false, "q"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("RangeMonitor on 'q': need lower and upper bounds of one size >= 1, got 2 and 1")));
  EXPECT_THAT([] { RangeMonitor(Vec({0, 2}), Vec({1, 1}), false, "q", {"a", "b"}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the range of q[1] ('b') is [2, 1]")));
  EXPECT_THAT([] { RangeMonitor(Vec({kNaN}), Vec({1})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the range of u[0] is [nan, 1]")));
  EXPECT_THAT([] { RangeMonitor(Vec({0}), Vec({1}), false, "q", {"a", "b"}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("RangeMonitor on 'q': 2 entry names for 1 entries")));
}

// From a mutation review: each test below fails on a mutant of the code that every other test passed.
// The largest excess is the first one reached, as NormMonitor's maximum is: a constant input out of range
// has its largest excess at t = 0, not at the last sample; and of two entries out by as much, the lower one
// (the entry `first_entry` would name).
TEST(RangeMonitorTest, TheLargestExcessIsTheFirstReachedAndTheLowestEntryOfATie) {
  for (const bool tie : {false, true}) {
    DiagramBuilder builder;
    auto* source = builder.AddNamedSystem("out", std::make_unique<ConstantSource>(Vec({2.0, tie ? -2.0 : -3.0})));
    auto* monitor = builder.AddNamedSystem("limits", std::make_unique<RangeMonitor>(Vec({-1, -1}), Vec({1, 1})));
    builder.Connect(source->get_output_port(), monitor->get_input_port());
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.AdvanceTo(1.0);
    const RangeRecord& record = monitor->GetRecord(diagram->GetSubsystemContext(*monitor, simulator.get_context()));
    ASSERT_GT(record.samples, 2);
    EXPECT_EQ(record.max_excess, tie ? 1.0 : 2.0) << tie;
    EXPECT_EQ(record.max_excess_entry, tie ? 0 : 1) << tie;
    EXPECT_EQ(record.time_of_max_excess, 0.0) << tie;
    EXPECT_EQ(record.first_entry, 0) << tie;
  }
}

}  // namespace
}  // namespace kappa::systems
