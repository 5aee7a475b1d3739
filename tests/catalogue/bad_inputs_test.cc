// The catalogue of bad inputs: every input the library and the paper_comparison example are known to refuse,
// one row each, with the exception type (or exit code) and the message text it must produce. Each row is a
// test of its own (ctest runs it in its own process, under the sanitizers in ./scripts/test), so that a row
// that crashes, leaks or trips a sanitizer fails by name. Rows print nothing when they pass.
//
// Four tables:
//   ThrowRows()   a library call that must throw exactly the listed type with a message naming the thing;
//   RunRows()     a paper-loop run that must end early, keep its logs up to the failure and say why;
//   ExampleRows() a paper_comparison command line that must exit 2 (bad input) or 1 (a run failed), leave
//                 no temporary or half-written file, and print the listed message;
//   the row count, checked in CatalogueTest.HasEveryRowOnce.
//
// A crash found by the fuzzers (fuzz/) becomes a row here.

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <typeinfo>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "kappa/diagrams/paper_loop.h"
#include "kappa/diagrams/scenario.h"
#include "kappa/framework/atomic_file.h"
#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/leaf_system.h"
#include "kappa/framework/simulator.h"
#include "kappa/framework/value.h"
#include "tests/framework/test_systems.h"
#include "tests/support/constant_inertia.h"
#include "tests/support/run_command.h"
#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/models/urdf_loader.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/classical_adaptive_controller.h"
#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/norm_monitor.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/range_monitor.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/simbody_plant.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"

namespace kappa {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;
using nlohmann::json;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
const std::string kUrdfDir = KAPPA_URDF_DIR;

// ---------------------------------------------------------------------------------------------------------
// Small blocks for framework misuse.

/// Output "y" (n) = 0; no inputs.
class Source final : public LeafSystem {
 public:
  explicit Source(int n = 1) {
    DeclareVectorOutputPort("y", n, [](const Context&, Eigen::VectorXd* y) { y->setZero(); }, std::vector<int>{});
  }
};

/// Input "u" (n), output "y" = u (direct feedthrough).
class PassThrough final : public LeafSystem {
 public:
  explicit PassThrough(int n = 1) {
    DeclareVectorInputPort("u", n);
    DeclareVectorOutputPort("y", n, [this](const Context& c, Eigen::VectorXd* y) { *y = EvalVectorInput(c, 0); });
  }
};

/// Input "u" (1), output "y" = u declared to depend on no input.
class ReadsUndeclared final : public LeafSystem {
 public:
  ReadsUndeclared() {
    DeclareVectorInputPort("u", 1);
    DeclareVectorOutputPort(
        "y", 1, [this](const Context& c, Eigen::VectorXd* y) { *y = EvalVectorInput(c, 0); }, std::vector<int>{});
  }
};

/// Output "x" declared independent of the continuous state, which it reads.
class StateReadingSource final : public LeafSystem {
 public:
  StateReadingSource() {
    DeclareContinuousState(Eigen::VectorXd::Ones(1));
    const auto& x = DeclareVectorOutputPort(
        "x", 1, [](const Context& c, Eigen::VectorXd* y) { *y = c.get_continuous_state(); }, std::vector<int>{});
    DeclareOutputIndependentOfContinuousState(x);
  }
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> xdot) const override { xdot.setZero(); }
};

/// Abstract output "label" carrying a std::string.
class Labeler final : public LeafSystem {
 public:
  Labeler() {
    DeclareAbstractOutputPort<std::string>(
        "label", std::string(), [](const Context&, std::string* s) { *s = "x"; }, std::vector<int>{});
  }
};

/// Abstract input "count" carrying an int.
class Counter final : public LeafSystem {
 public:
  Counter() { DeclareAbstractInputPort<int>("count"); }
  /// The input read as a T (the block's own read).
  template <class T>
  const T& Read(const Context& c) const {
    return EvalInputValue<T>(c, 0);
  }
};

/// Abstract state 0: a std::string.
class Labelled final : public LeafSystem {
 public:
  Labelled() {
    set_name("labelled");
    DeclareAbstractState(std::string("mode"));
  }
};

/// Declares two input ports called "u".
class TwoPortsOneName final : public LeafSystem {
 public:
  TwoPortsOneName() {
    DeclareVectorInputPort("u", 1);
    DeclareVectorInputPort("u", 1);
  }
};

/// Declares an output "y" and then an output group of `ports`, computed by `calc` (empty: no function).
class GroupedOutputs final : public LeafSystem {
 public:
  GroupedOutputs(std::vector<std::pair<std::string, int>> ports, VectorGroupCalc calc) {
    set_name("grouped");
    DeclareVectorOutputPort("y", 1, [](const Context&, Eigen::VectorXd* y) { y->setZero(); });
    DeclareVectorOutputGroup(std::move(ports), std::move(calc));
  }
};
const LeafSystem::VectorGroupCalc kNoOpGroup = [](const Context&, Eigen::VectorXd* const*) {};

/// A user block whose output "y" (1) is t until t = 0.5 and NaN afterwards.
class NanAfterHalfSecond final : public LeafSystem {
 public:
  NanAfterHalfSecond() {
    DeclareVectorOutputPort(
        "y", 1, [](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_time() > 0.5 ? kNaN : c.get_time(); },
        std::vector<int>{});
  }
};

/// Declares one function-taking item with an empty function (an empty std::function failed only when
/// called, as a bare std::bad_function_call).
class EmptyFunction final : public LeafSystem {
 public:
  enum class What { kOutput, kMemberOutput, kAbstractOutput, kPeriodicPublish, kDiscreteUpdate, kPerStep, kInitialization,
                    kSegmentStart, kWitness };
  explicit EmptyFunction(What what) {
    set_name("leaf");
    using Calc = void (EmptyFunction::*)(const Context&, Eigen::VectorXd*) const;
    switch (what) {
      case What::kOutput: DeclareVectorOutputPort("y", 1, VectorCalc{}); break;
      case What::kMemberOutput: DeclareVectorOutputPort("y", 1, Calc{nullptr}); break;
      case What::kAbstractOutput: DeclareAbstractOutputPort<int>("n", 0, {}); break;
      case What::kPeriodicPublish: DeclarePeriodicPublishEvent(0.1, 0.0, {}); break;
      case What::kDiscreteUpdate: DeclarePeriodicDiscreteUpdateEvent(0.25, 0.0, {}); break;
      case What::kPerStep: DeclarePerStepPublishEvent({}); break;
      case What::kInitialization: DeclareInitializationEvent({}); break;
      case What::kSegmentStart: DeclareSegmentStartEvent({}); break;
      case What::kWitness: DeclareWitnessFunction("w", WitnessDirection::kCrossesZero, {}); break;
    }
  }
};

/// ẋ = 1 until t = 0.5, NaN afterwards: a derivative that becomes NaN.
class NanDerivative final : public LeafSystem {
 public:
  NanDerivative() { DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"}); }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d[0] = c.get_time() > 0.5 ? kNaN : 1.0;
  }
};

/// ẋ = rate with no output: a state that only a check of the state itself can see.
class Drift final : public LeafSystem {
 public:
  explicit Drift(double rate) : rate_(rate) { DeclareContinuousState(Eigen::VectorXd::Zero(1), {"z"}); }

 private:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d[0] = rate_; }
  double rate_;
};

/// Output "y", declared with 2 entries, that its function resizes to 3 from t > 0.5 on.
class GrowsAfterHalfSecond final : public LeafSystem {
 public:
  GrowsAfterHalfSecond() {
    DeclareVectorOutputPort(
        "y", 2, [](const Context& c, Eigen::VectorXd* y) { *y = Eigen::VectorXd::Zero(c.get_time() > 0.5 ? 3 : 2); },
        std::vector<int>{});
  }
};

/// A discrete state of 2 entries that its update at t = 0.2 replaces by 4.
class DiscreteGrows final : public LeafSystem {
 public:
  DiscreteGrows() {
    DeclareDiscreteState(Eigen::VectorXd::Zero(2));
    DeclarePeriodicDiscreteUpdateEvent(0.2, 0.2, [](Context& c) {
      c.get_mutable_discrete_state(0) = Eigen::VectorXd::Zero(4);
      return EventStatus::Succeeded();
    });
  }
};

/// `block`, named `name`, with its output 0 (of size n) sampled by a VectorLogger "log" every 0.1 s.
struct Logged {
  std::unique_ptr<Diagram> diagram;
  const systems::VectorLogger* logger;
};
Logged LogBlock(const std::string& name, std::unique_ptr<LeafSystem> block, int n) {
  DiagramBuilder b;
  auto* source = b.AddNamedSystem(name, std::move(block));
  auto* logger = b.AddNamedSystem("log", std::make_unique<systems::VectorLogger>(n, 0.1));
  b.Connect(source->get_output_port(0), logger->get_input_port());
  return {b.Build(), logger};
}

/// ẋ = −λ x: stiff for large λ (the framework tests' block).
using test::Decay;

/// A periodic event handler that reports failure at t = 0.3.
class FailsAtPointThree final : public LeafSystem {
 public:
  FailsAtPointThree() {
    DeclarePeriodicPublishEvent(0.1, 0.0, [](Context& c) {
      return c.get_time() > 0.25 ? EventStatus::Failed("the valve is stuck") : EventStatus::Succeeded();
    });
  }
};

/// A block that declares a continuous state but no derivatives.
class StateWithoutDerivatives final : public LeafSystem {
 public:
  StateWithoutDerivatives() { DeclareContinuousState(Eigen::VectorXd::Zero(1)); }
};

/// A block with a zero-period event.
class ZeroPeriodEvent final : public LeafSystem {
 public:
  ZeroPeriodEvent() { DeclarePeriodicPublishEvent(0.0, 0.0, [](Context&) { return EventStatus::Succeeded(); }); }
};

// ---------------------------------------------------------------------------------------------------------
// Helpers.

std::shared_ptr<const models::TwoLinkArm> Arm() { return std::make_shared<const models::TwoLinkArm>(); }

/// A user's model in error: a constant M(q) that is not positive definite. NotPositiveDefinite(1, 1) has
/// M = [−1]; (2, 3) is the paper's size with M = [[1, 2], [2, 1]], invertible (the controllers' 2x2 path
/// inverted it by Cramer's rule silently).
std::shared_ptr<const models::ManipulatorModel> NotPositiveDefinite(int n, int m) {
  Eigen::MatrixXd M = Eigen::MatrixXd::Constant(1, 1, -1.0);
  if (n != 1) M = (Eigen::MatrixXd(2, 2) << 1, 2, 2, 1).finished();
  return std::make_shared<const test_support::ConstantInertia>(M, m, "not_positive_definite");
}


/// Removes the scratch folders of this process when it exits.
struct ScratchFolders {
  std::vector<fs::path> made;
  ~ScratchFolders() {
    std::error_code ec;
    for (const auto& dir : made) fs::remove_all(dir, ec);
  }
};

/// A path `name` in a fresh scratch folder unique to this process (ctest runs rows in parallel, one process
/// each).
fs::path Scratch(const std::string& name) {
  static ScratchFolders folders;
  const fs::path dir =
      fs::temp_directory_path() / fmt::format("kappa_catalogue_{}_{}", ::getpid(), folders.made.size());
  fs::remove_all(dir);
  fs::create_directories(dir);
  folders.made.push_back(dir);
  return dir / name;
}

std::string WriteScratch(const std::string& name, const std::string& text) {
  const fs::path path = Scratch(name);
  std::ofstream(path, std::ios::binary) << text;
  return path.string();
}

/// Every file left under `dir` whose name contains ".tmp".
std::vector<std::string> TemporariesIn(const fs::path& dir) {
  std::vector<std::string> found;
  std::error_code ec;
  if (!fs::exists(dir, ec)) return found;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.path().filename().string().find(".tmp") != std::string::npos) found.push_back(entry.path().string());
  }
  return found;
}

// The paper's one-joint probe robot with replaceable parts (as in tests/models/urdf_loader_test.cc).
struct Probe {
  std::string type = "revolute";
  std::string origin = R"(<origin xyz="0 0 0" rpy="0 0 0"/>)";
  std::string axis = R"(<axis xyz="0 0 1"/>)";
  std::string extra = R"(<limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="0.5"/>)";
  std::string inertial = Inertial("1.5", R"(ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02")");

  static std::string Inertial(const std::string& mass, const std::string& inertia,
                              const std::string& origin = R"(<origin xyz="0.1 0 0"/>)") {
    return fmt::format(R"(<inertial>{}<mass value="{}"/><inertia {}/></inertial>)", origin, mass, inertia);
  }
  std::string Xml() const {
    return fmt::format(R"(<?xml version="1.0"?>
<robot name="probe">
  <link name="world"/>
  <joint name="hinge" type="{}"><parent link="world"/><child link="arm"/>{}{}{}</joint>
  <link name="arm">{}</link>
</robot>)",
                       type, origin, axis, extra, inertial);
  }
};

const char* const kUnitInertia = R"(ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1")";

void LoadProbe(const Probe& p) { models::UrdfModel::FromString(p.Xml(), "probe.urdf"); }

/// A probe with one field changed.
template <class F>
std::function<void()> ProbeWith(F change) {
  return [change] {
    Probe p;
    change(p);
    LoadProbe(p);
  };
}

diagrams::Scenario ReadScenario(const std::string& text) { return diagrams::ReadScenarioJson(text, "bad.json"); }

std::function<void()> ScenarioText(std::string text) {
  return [text] { ReadScenario(text); };
}

// ---------------------------------------------------------------------------------------------------------
// Table 1: library calls that must throw.

struct ThrowRow {
  std::string name;
  const std::type_info* type;
  std::vector<std::string> message;  // substrings, all required
  std::function<void()> run;
};

template <class E>
ThrowRow Throws(std::string name, std::vector<std::string> message, std::function<void()> run) {
  return {std::move(name), &typeid(E), std::move(message), std::move(run)};
}
using IA = std::invalid_argument;
using RE = std::runtime_error;
using LE = std::logic_error;
using OOR = std::out_of_range;

// Integrator `name` initialized for ẋ = −x of size n (its stages written to `stage_storage` when given).
std::unique_ptr<RungeKuttaIntegrator> DecayIntegrator(const std::string& name, int n, double* stage_storage = nullptr) {
  auto integrator = MakeIntegrator(name);
  integrator->Initialize(
      n, [](double, const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::VectorXd* d) { *d = -x; }, stage_storage);
  return integrator;
}

// Constructs an integrator from the classical rk4 tableau, named "mine", after `edit` changed it.
void Tableaued(const std::function<void(RungeKuttaIntegrator::Tableau&)>& edit) {
  RungeKuttaIntegrator::Tableau t{"mine", 4, 0, Eigen::MatrixXd::Zero(4, 4), Eigen::VectorXd(4), {}, Eigen::VectorXd(4)};
  t.a(1, 0) = t.a(2, 1) = 0.5;
  t.a(3, 2) = 1;
  t.b << 1.0 / 6, 1.0 / 3, 1.0 / 3, 1.0 / 6;
  t.c << 0, 0.5, 0.5, 1;
  edit(t);
  IntegratorConfig config;
  config.fixed_step = 0.1;
  RungeKuttaIntegrator integrator(t, config);
}

std::vector<ThrowRow> FrameworkRows() {
  return {
      // DiagramBuilder::Connect.
      Throws<IA>("connect_kind_mismatch", {"type mismatch", "output port 'label' of system 'labeler'", "input port 'u' of system 'sink'"},
                 [] {
                   DiagramBuilder b;
                   auto* a = b.AddNamedSystem("labeler", std::make_unique<Labeler>());
                   auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
                   b.Connect(static_cast<const OutputPortBase&>(a->get_output_port(0)), s->get_input_port(0));
                 }),
      Throws<IA>("connect_value_type_mismatch", {"type mismatch", "'label'", "'count'", "int"}, [] {
        DiagramBuilder b;
        auto* a = b.AddNamedSystem("labeler", std::make_unique<Labeler>());
        auto* s = b.AddNamedSystem("counter", std::make_unique<Counter>());
        b.Connect(a->get_output_port(0), s->get_input_port(0));
      }),
      Throws<IA>("connect_size_mismatch", {"size mismatch", "output port 'y' of system 'three'", "size 3",
                                           "input port 'u' of system 'two'", "size 2"},
                 [] {
                   DiagramBuilder b;
                   auto* a = b.AddNamedSystem("three", std::make_unique<Source>(3));
                   auto* s = b.AddNamedSystem("two", std::make_unique<PassThrough>(2));
                   b.Connect(a->get_output_port(0), s->get_input_port(0));
                 }),
      Throws<IA>("connect_input_twice", {"input port 'u' of system 'sink' is already connected",
                                         "output port 'y' of system 'first'", "only one source"},
                 [] {
                   DiagramBuilder b;
                   auto* a = b.AddNamedSystem("first", std::make_unique<Source>());
                   auto* a2 = b.AddNamedSystem("second", std::make_unique<Source>());
                   auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
                   b.Connect(a->get_output_port(0), s->get_input_port(0));
                   b.Connect(a2->get_output_port(0), s->get_input_port(0));
                 }),
      Throws<IA>("connect_system_not_in_builder", {"Connect", "'outsider'", "not added to this builder"}, [] {
        DiagramBuilder b;
        Source outsider;
        outsider.set_name("outsider");
        auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
        b.Connect(outsider.get_output_port(0), s->get_input_port(0));
      }),
      Throws<IA>("connect_input_already_exported", {"already exported as diagram input 'in'"}, [] {
        DiagramBuilder b;
        auto* a = b.AddNamedSystem("source", std::make_unique<Source>());
        auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
        b.ExportInput(s->get_input_port(0), "in");
        b.Connect(a->get_output_port(0), s->get_input_port(0));
      }),
      Throws<IA>("add_null_system", {"the system is null"},
                 [] {
                   DiagramBuilder b;
                   b.AddSystem(std::unique_ptr<Source>());
                 }),
      // Exports.
      Throws<IA>("export_input_twice", {"ExportInput", "input port 'u' of system 'sink' is already exported as 'a'"}, [] {
        DiagramBuilder b;
        auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
        b.ExportInput(s->get_input_port(0), "a");
        b.ExportInput(s->get_input_port(0), "b");
      }),
      Throws<IA>("export_input_duplicate_name", {"already has an input named 'in'", "use ConnectInput(\"in\", port)"}, [] {
        DiagramBuilder b;
        auto* s = b.AddNamedSystem("s1", std::make_unique<PassThrough>());
        auto* s2 = b.AddNamedSystem("s2", std::make_unique<PassThrough>());
        b.ExportInput(s->get_input_port(0), "in");
        b.ExportInput(s2->get_input_port(0), "in");
      }),
      Throws<IA>("connect_input_size_mismatch",
                 {"ConnectInput", "the diagram's input 'in' feeds input port 'u' of system 's1', which takes vector(1)",
                  "input port 'u' of system 's2' takes vector(2)", "one input feeds ports of one type and size"},
                 [] {
                   DiagramBuilder b;
                   auto* s = b.AddNamedSystem("s1", std::make_unique<PassThrough>(1));
                   auto* s2 = b.AddNamedSystem("s2", std::make_unique<PassThrough>(2));
                   b.ExportInput(s->get_input_port(0), "in");
                   b.ConnectInput("in", s2->get_input_port(0));
                 }),
      Throws<IA>("connect_input_unknown_name", {"ConnectInput: the diagram has no input named 'out' (its inputs: 'in')"},
                 [] {
                   DiagramBuilder b;
                   auto* s = b.AddNamedSystem("s1", std::make_unique<PassThrough>());
                   auto* s2 = b.AddNamedSystem("s2", std::make_unique<PassThrough>());
                   b.ExportInput(s->get_input_port(0), "in");
                   b.ConnectInput("out", s2->get_input_port(0));
                 }),
      Throws<IA>("connect_input_bad_index", {"ConnectInput: the diagram has 1 inputs; there is no input 1"}, [] {
        DiagramBuilder b;
        auto* s = b.AddNamedSystem("s1", std::make_unique<PassThrough>());
        b.ExportInput(s->get_input_port(0), "in");
        b.ConnectInput(1, s->get_input_port(0));
      }),
      Throws<IA>("export_input_already_connected", {"ExportInput", "already connected to output port 'y' of system 'source'"},
                 [] {
                   DiagramBuilder b;
                   auto* a = b.AddNamedSystem("source", std::make_unique<Source>());
                   auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
                   b.Connect(a->get_output_port(0), s->get_input_port(0));
                   b.ExportInput(s->get_input_port(0));
                 }),
      Throws<IA>("export_output_duplicate_name", {"already has an output named 'y'"}, [] {
        DiagramBuilder b;
        auto* a = b.AddNamedSystem("a", std::make_unique<Source>());
        b.ExportOutput(a->get_output_port(0));
        b.ExportOutput(a->get_output_port(0));
      }),
      Throws<IA>("export_system_not_in_builder", {"ExportOutput", "'outsider'", "not added"}, [] {
        DiagramBuilder b;
        Source outsider;
        outsider.set_name("outsider");
        b.ExportOutput(outsider.get_output_port(0));
      }),
      // Build.
      Throws<IA>("build_empty", {"Build('empty')", "no systems were added"}, [] { DiagramBuilder().Build("empty"); }),
      Throws<IA>("build_duplicate_names", {"duplicate system name 'twin'", "systems 0 and 1"}, [] {
        DiagramBuilder b;
        b.AddNamedSystem("twin", std::make_unique<Source>());
        b.AddNamedSystem("twin", std::make_unique<Source>());
        b.Build();
      }),
      Throws<IA>("build_unconnected_input", {"input port 'u' of system 'sink' is not connected", "optional"}, [] {
        DiagramBuilder b;
        b.AddNamedSystem("sink", std::make_unique<PassThrough>());
        b.Build();
      }),
      Throws<IA>("build_algebraic_loop", {"algebraic loop", "'a' output 'y' -> 'b' input 'u' -> 'b' output 'y'",
                                          "'a' input 'u'"},
                 [] {
                   DiagramBuilder b;
                   auto* x = b.AddNamedSystem("a", std::make_unique<PassThrough>());
                   auto* y = b.AddNamedSystem("b", std::make_unique<PassThrough>());
                   b.Connect(x->get_output_port(0), y->get_input_port(0));
                   b.Connect(y->get_output_port(0), x->get_input_port(0));
                   b.Build();
                 }),
      Throws<IA>("build_self_loop", {"algebraic loop", "'self' output 'y' -> 'self' input 'u'"}, [] {
        DiagramBuilder b;
        auto* x = b.AddNamedSystem("self", std::make_unique<PassThrough>());
        b.Connect(x->get_output_port(0), x->get_input_port(0));
        b.Build();
      }),
      // A builder used after Build.
      Throws<LE>("builder_add_after_build", {"Build() was already called"}, [] {
        DiagramBuilder b;
        b.AddSystem(std::make_unique<Source>());
        b.Build();
        b.AddSystem(std::make_unique<Source>());
      }),
      Throws<LE>("builder_connect_after_build", {"Build() was already called"}, [] {
        DiagramBuilder b;
        auto* a = b.AddSystem(std::make_unique<Source>());
        auto* s = b.AddSystem(std::make_unique<PassThrough>());
        b.Connect(a->get_output_port(0), s->get_input_port(0));
        const auto diagram = b.Build();  // owns a and s now
        b.Connect(a->get_output_port(0), s->get_input_port(0));
      }),
      Throws<LE>("builder_export_after_build", {"Build() was already called"}, [] {
        DiagramBuilder b;
        auto* a = b.AddSystem(std::make_unique<Source>());
        const auto diagram = b.Build();  // owns a now
        b.ExportOutput(a->get_output_port(0));
      }),
      Throws<LE>("builder_build_twice", {"Build() was already called"}, [] {
        DiagramBuilder b;
        b.AddSystem(std::make_unique<Source>());
        b.Build();
        b.Build();
      }),
      // Ports and leaf declarations.
      Throws<IA>("port_name_twice", {"already has an input port named 'u'"}, [] { TwoPortsOneName(); }),
      Throws<IA>("output_group_empty", {"system 'grouped': an output group needs 1 to 16 ports, got 0"},
                 [] { GroupedOutputs({}, kNoOpGroup); }),
      Throws<IA>("output_group_function_empty", {"system 'grouped': the output group's function is empty"},
                 [] { GroupedOutputs({{"a", 1}}, {}); }),
      Throws<IA>("output_group_port_name_taken", {"system 'grouped' already has an output port named 'y'"},
                 [] { GroupedOutputs({{"a", 1}, {"y", 1}}, kNoOpGroup); }),
      Throws<IA>("port_by_unknown_name", {"has no input port 'v'", "'u'"}, [] {
        PassThrough p;
        p.set_name("p");
        p.GetInputPort("v");
      }),
      Throws<OOR>("port_index_out_of_range", {"has 1 output ports; there is no output port 3"}, [] {
        PassThrough p;
        p.set_name("p");
        p.get_output_port(3);
      }),
      Throws<IA>("event_period_zero", {"an event period must be positive and finite, got 0"}, [] { ZeroPeriodEvent(); }),
      Throws<IA>("numeric_parameter_unknown", {"has no numeric parameter 'beta'", "alpha"}, [] {
        systems::ClassicalAdaptiveController c(Arm());
        c.GetNumericParameterIndex("beta");
      }),
      Throws<IA>("numeric_parameter_invalid_value", {"parameter 'alpha' must be > 0, got -1"}, [] {
        systems::ClassicalAdaptiveController c(Arm());
        auto context = c.CreateDefaultContext();
        context->SetNumericParameter(c.GetNumericParameterIndex("alpha"), Eigen::VectorXd::Constant(1, -1.0));
      }),
      // Contexts.
      Throws<IA>("context_state_wrong_size", {"continuous state has size 1, got a vector of size 3"}, [] {
        Decay d(1.0);
        d.CreateDefaultContext()->SetContinuousState(Eigen::Vector3d::Zero());
      }),
      Throws<IA>("context_time_nan", {"time must be finite, got nan"}, [] {
        Decay d(1.0);
        d.CreateDefaultContext()->SetTime(kNaN);
      }),
      Throws<IA>("context_fix_input_wrong_size", {"cannot fix input port 'u'", "to a vector of size 2"}, [] {
        PassThrough p;
        p.CreateDefaultContext()->FixInputPortValue(0, Eigen::Vector2d::Zero());
      }),
      Throws<IA>("context_fix_abstract_input_to_vector", {"cannot fix input port 'count'", "to a vector"}, [] {
        Counter c;
        c.CreateDefaultContext()->FixInputPortValue(0, Eigen::VectorXd::Zero(1));
      }),
      // A type mismatch names the system and the state or port (a review: it named the two types alone).
      Throws<LE>("abstract_state_wrong_type",
                 {"system 'labelled': abstract state 0 holds a value of type 'std::", "not of the requested type 'int'"}, [] {
                   Labelled l;
                   l.CreateDefaultContext()->get_abstract_state<int>(0);
                 }),
      Throws<LE>("abstract_state_wrong_type_mutable", {"system 'labelled': abstract state 0 holds", "'double'"}, [] {
        Labelled l;
        l.CreateDefaultContext()->get_mutable_abstract_state<double>(0);
      }),
      Throws<LE>("eval_input_value_wrong_type",
                 {"input port 'count' of system 'counter' holds a value of type 'int', not of the requested type 'double'"}, [] {
                   Counter c;
                   c.set_name("counter");
                   auto context = c.CreateDefaultContext();
                   context->FixInputPortTypedValue(0, 3);
                   c.Read<double>(*context);
                 }),
      Throws<LE>("eval_output_value_wrong_type",
                 {"output port 'y' of system 'p' holds a value of type 'Eigen::Matrix<double, -1, 1, 0, -1, 1>', not of "
                  "the requested type 'int'"},
                 [] {
                   PassThrough p;
                   p.set_name("p");
                   auto context = p.CreateDefaultContext();
                   context->FixInputPortValue(0, Eigen::VectorXd::Zero(1));
                   p.EvalOutputValue<int>(*context, 0);
                 }),
      Throws<LE>("eval_unfixed_input", {"input port 'u' of system 'p' has no value"}, [] {
        PassThrough p;
        p.set_name("p");
        auto context = p.CreateDefaultContext();
        p.EvalOutput(*context, 0);
      }),
      Throws<LE>("eval_optional_input_without_value",
                 {"input port 'force' of system 'osc' has no value: it is optional and nothing connects or fixes it; a "
                  "block reads an optional input only when HasValue(context) is true"},
                 [] {
                   // A block that reads its optional input without asking HasValue first.
                   struct ForgetsHasValue final : LeafSystem {
                     ForgetsHasValue() {
                       DeclareVectorInputPort("force", 1, /*optional=*/true);
                       DeclareVectorOutputPort("y", 1, [this](const Context& c, Eigen::VectorXd* y) { *y = EvalVectorInput(c, 0); });
                     }
                   };
                   ForgetsHasValue osc;
                   osc.set_name("osc");
                   auto context = osc.CreateDefaultContext();
                   osc.EvalOutput(*context, 0);
                 }),
      Throws<LE>("state_without_derivatives", {"declares 1 continuous states but does not override"}, [] {
        StateWithoutDerivatives s;
        auto context = s.CreateDefaultContext();
        Eigen::VectorXd xdot(1);
        s.CalcTimeDerivatives(*context, xdot);
      }),
      // Simulator.
      Throws<IA>("simulator_input_without_value", {"Simulator", "has no value"}, [] {
        DiagramBuilder b;
        auto* s = b.AddNamedSystem("sink", std::make_unique<PassThrough>());
        b.ExportInput(s->get_input_port(0), "in");
        auto diagram = b.Build();
        Simulator(*diagram).Initialize();
      }),
      Throws<IA>("diagram_dot_subgraph_bad_id", {"ToDotSubgraph needs an id of letters, digits and '_'", "got 'a b'"}, [] {
        DiagramBuilder b;
        b.AddNamedSystem("decay", std::make_unique<Decay>(1.0));
        b.Build("loop")->ToDotSubgraph("a b", "label");
      }),
      Throws<IA>("simulator_foreign_context", {"was given a context of system 'other'"}, [] {
        Decay a(1.0), other(1.0);
        a.set_name("a");
        other.set_name("other");
        Simulator sim(a, other.CreateDefaultContext());
      }),
      Throws<LE>("simulator_output_reads_undeclared_input",
                 {"system 'reader': output 'y' reads input 'u', which it was declared not to depend on"}, [] {
                   DiagramBuilder b;
                   auto* source = b.AddNamedSystem("source", std::make_unique<Source>());
                   auto* reader = b.AddNamedSystem("reader", std::make_unique<ReadsUndeclared>());
                   b.Connect(source->get_output_port(0), reader->get_input_port(0));
                   auto diagram = b.Build();
                   Simulator(*diagram).Initialize();
                 }),
      Throws<LE>("simulator_independent_output_reads_state",
                 {"system 'source': output 'x' was declared independent of the continuous state",
                  "but it changes with the continuous state"},
                 [] {
                   DiagramBuilder b;
                   b.AddNamedSystem("source", std::make_unique<StateReadingSource>());
                   Simulator(*b.Build()).Initialize();
                 }),
      Throws<IA>("simulator_null_integrator", {"the integrator is null"}, [] {
        Decay a(1.0);
        Simulator(a).set_integrator(nullptr);
      }),
      Throws<IA>("simulator_witness_tolerance_zero", {"witness time tolerance must be > 0, got 0"}, [] {
        Decay a(1.0);
        Simulator(a).set_witness_time_tolerance(0.0);
      }),
      // Integrator configuration.
      Throws<IA>("integrator_unknown", {"unknown integrator 'rk45'", "euler, rk4, bs3, dopri5"}, [] { MakeIntegrator("rk45"); }),
      Throws<IA>("integrator_fixed_step_zero", {"integrator 'rk4': fixed_step must be > 0, got 0"}, [] {
        IntegratorConfig c;
        c.fixed_step = 0;
        MakeIntegrator("rk4", c);
      }),
      Throws<IA>("integrator_fixed_step_inf", {"integrator 'euler': fixed_step must be finite, got inf"}, [] {
        IntegratorConfig c;
        c.fixed_step = kInf;
        MakeIntegrator("euler", c);
      }),
      Throws<IA>("integrator_rtol_zero", {"integrator 'dopri5': rtol must be > 0, got 0"}, [] {
        IntegratorConfig c;
        c.rtol = 0;
        MakeIntegrator("dopri5", c);
      }),
      Throws<IA>("integrator_atol_negative", {"integrator 'bs3': atol must be > 0, got -1"}, [] {
        IntegratorConfig c;
        c.atol = -1;
        MakeIntegrator("bs3", c);
      }),
      Throws<IA>("integrator_max_step_nan", {"max_step must be > 0, got nan"}, [] {
        IntegratorConfig c;
        c.max_step = kNaN;
        MakeIntegrator("dopri5", c);
      }),
      Throws<IA>("integrator_min_step_above_max_step", {"min_step 0.1 exceeds max_step 0.01"}, [] {
        IntegratorConfig c;
        c.min_step = 0.1;
        c.max_step = 0.01;
        MakeIntegrator("dopri5", c);
      }),
      Throws<IA>("integrator_initial_step_negative", {"initial_step must be >= 0", "got -1"}, [] {
        IntegratorConfig c;
        c.initial_step = -1;
        MakeIntegrator("dopri5", c);
      }),
      Throws<IA>("integrator_raw_step_wrong_size",
                 {"integrator 'rk4': RawStep needs x of the size it was initialized for (2), got 3"}, [] {
                   auto rk4 = DecayIntegrator("rk4", 2);
                   Eigen::VectorXd x = Eigen::VectorXd::Ones(3), out = Eigen::VectorXd::Zero(2);
                   rk4->RawStep(0.0, x, 0.1, out);
                 }),
      Throws<IA>("integrator_raw_step_in_place", {"integrator 'bs3': RawStep needs x_out to be another vector than x"}, [] {
        auto bs3 = DecayIntegrator("bs3", 2);
        Eigen::VectorXd x = Eigen::VectorXd::Ones(2);
        bs3->RawStep(0.0, x, 0.1, x);
      }),
      Throws<IA>("integrator_raw_step_wrong_output_size",
                 {"integrator 'rk4': RawStep needs x_out of the size it was initialized for (2), got 1"}, [] {
                   auto rk4 = DecayIntegrator("rk4", 2);
                   Eigen::VectorXd x = Eigen::VectorXd::Ones(2), out = Eigen::VectorXd::Zero(1);
                   rk4->RawStep(0.0, x, 0.1, out);
                 }),
      // dopri5 carries the last stage's derivative into the next step: a later x of another size was read
      // past its end (an ASan heap-buffer-overflow in the stage sums).
      Throws<IA>("integrator_step_wrong_size", {"integrator 'dopri5': Step needs x of the size it was initialized for (4), got 1"}, [] {
        auto dopri5 = DecayIntegrator("dopri5", 4);
        Eigen::VectorXd x4 = Eigen::VectorXd::Ones(4), x1 = Eigen::VectorXd::Ones(1);
        double t = 0;
        dopri5->Step(t, x4, 1.0);
        dopri5->Step(t, x1, 2.0);
      }),
      Throws<IA>("integrator_step_on_stage_storage",
                 {"integrator 'rk4': Step was given the stage storage passed to Initialize as x"}, [] {
                   Eigen::VectorXd x = Eigen::VectorXd::Ones(2);
                   auto rk4 = DecayIntegrator("rk4", 2, x.data());
                   double t = 0;
                   rk4->Step(t, x, 1.0);
                 }),
      // A tableau of one's own is checked before it is used: one of mismatched sizes was read out of bounds
      // (rk4's weights taken for the missing ones, or a segmentation fault in the constructor).
      Throws<IA>("tableau_a_of_another_size", {"integrator 'mine': the tableau's a is 2x2; b has 4 stages, so a must be 4x4"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.a = Eigen::MatrixXd::Zero(2, 2); }); }),
      Throws<IA>("tableau_c_of_another_size", {"integrator 'mine': the tableau's c has 3 entries; b has 4 stages"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.c = Eigen::VectorXd::Zero(3); }); }),
      Throws<IA>("tableau_b_empty", {"integrator 'mine': the tableau's b is empty"}, [] {
        Tableaued([](RungeKuttaIntegrator::Tableau& t) {
          t.b.resize(0);
          t.a.resize(0, 0);
          t.c.resize(0);
        });
      }),
      Throws<IA>("tableau_b_hat_missing", {"integrator 'mine': the tableau's b_hat has 0 entries; with embedded_order 3 it needs one per stage (4)"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.embedded_order = 3; }); }),
      Throws<IA>("tableau_b_hat_without_order", {"integrator 'mine': the tableau's b_hat has 4 entries but embedded_order is 0"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.b_hat = Eigen::VectorXd::Zero(4); }); }),
      Throws<IA>("tableau_implicit", {"integrator 'mine': the tableau's a(1, 1) is 0.5: an explicit method's a is strictly lower triangular"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.a(1, 1) = 0.5; }); }),
      Throws<IA>("tableau_nan_weight", {"integrator 'mine': the tableau's b[2] is nan"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.b[2] = kNaN; }); }),
      Throws<IA>("tableau_first_stage_not_at_start", {"integrator 'mine': the tableau's c[0] is 0.25: the first stage is at the step's start"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.c[0] = 0.25; }); }),
      Throws<IA>("tableau_b_hat_equals_b", {"integrator 'mine': the tableau's b_hat equals b"}, [] {
        Tableaued([](RungeKuttaIntegrator::Tableau& t) {
          t.embedded_order = 3;
          t.b_hat = t.b;
        });
      }),
      Throws<IA>("tableau_infinite_a", {"integrator 'mine': the tableau's a(2, 1) is inf"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.a(2, 1) = kInf; }); }),
      Throws<IA>("tableau_negative_embedded_order", {"integrator 'mine': the tableau's embedded_order must be >= 0", "got -1"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.embedded_order = -1; }); }),
      Throws<IA>("tableau_order_zero", {"integrator 'mine': the tableau's order must be >= 1, got 0"},
                 [] { Tableaued([](RungeKuttaIntegrator::Tableau& t) { t.order = 0; }); }),
      // Outputs declared independent of the continuous state (reused at an unchanged time).
      Throws<IA>("leaf_independent_output_may_read_inputs",
                 {"output port 'y' may depend on input ports", "declare it with an empty dependency list"},
                 [] { test::BadIndependentOutput s(test::BadIndependentOutput::Way::kMayDependOnInput); }),
      Throws<IA>("leaf_independent_output_copies_state",
                 {"output port 'x' copies continuous state; it cannot be declared independent of it"},
                 [] { test::BadIndependentOutput s(test::BadIndependentOutput::Way::kCopiesState); }),
      Throws<IA>("leaf_independent_output_foreign_port", {"was given output port 'y', which is not one of its own"},
                 [] { test::BadIndependentOutput s(test::BadIndependentOutput::Way::kForeignPort); }),
      // Declarations given an empty function.
      Throws<IA>("leaf_empty_output_function", {"system 'leaf': the function of output port 'y' is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kOutput); }),
      Throws<IA>("leaf_null_member_output_function", {"system 'leaf': the function of output port 'y' is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kMemberOutput); }),
      Throws<IA>("leaf_empty_abstract_output_function", {"system 'leaf': the function of output port 'n' is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kAbstractOutput); }),
      Throws<IA>("leaf_empty_periodic_publish", {"system 'leaf': the function of a periodic publish event (period 0.1) is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kPeriodicPublish); }),
      Throws<IA>("leaf_empty_discrete_update", {"system 'leaf': the function of a periodic discrete update (period 0.25) is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kDiscreteUpdate); }),
      Throws<IA>("leaf_empty_per_step_publish", {"system 'leaf': the function of a per-step publish event is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kPerStep); }),
      Throws<IA>("leaf_empty_initialization_event", {"system 'leaf': the function of an initialization event is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kInitialization); }),
      Throws<IA>("leaf_empty_segment_start_event", {"system 'leaf': the function of a segment-start event is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kSegmentStart); }),
      Throws<IA>("leaf_empty_witness_function", {"system 'leaf': the function of witness 'w' is empty"},
                 [] { EmptyFunction s(EmptyFunction::What::kWitness); }),
      Throws<IA>("integrator_initialize_negative_size", {"integrator 'rk4': Initialize needs a state size >= 0, got -1"},
                 [] { DecayIntegrator("rk4", -1); }),
      Throws<IA>("integrator_initialize_empty_function", {"integrator 'dopri5': Initialize was given an empty derivative function"},
                 [] { MakeIntegrator("dopri5")->Initialize(1, {}); }),
      // Indices a system or context does not have (they read past the end).
      Throws<OOR>("leaf_validate_parameter_no_such_index", {"has 1 numeric parameters; there is no parameter 4"}, [] {
        systems::ConstantSource source(Eigen::Vector2d(1, 2));
        source.ValidateNumericParameter(4, Eigen::Vector2d(0, 0));
      }),
      Throws<OOR>("leaf_state_name_no_such_entry", {"system 'x' has 2 continuous-state entries; there is no entry 5"}, [] {
        systems::Integrator integrator(Eigen::Vector2d(0, 0));
        integrator.set_name("x");
        integrator.GetContinuousStateName(5);
      }),
      Throws<OOR>("context_cache_entry_no_such_index", {"system 'g' has 0 cache entries; there is no index 3"}, [] {
        systems::Gain gain(1, 2.0);
        gain.set_name("g");
        gain.CreateDefaultContext()->get_cache_entry<int>(3);
      }),
      Throws<OOR>("diagram_get_subsystem_no_such_index", {"diagram 'd' has 2 subsystems; there is no subsystem 99"}, [] {
        DiagramBuilder builder;
        auto* source = builder.AddNamedSystem("source", std::make_unique<Source>());
        auto* pass = builder.AddNamedSystem("pass", std::make_unique<PassThrough>());
        builder.Connect(source->get_output_port(0), pass->get_input_port(0));
        builder.Build("d")->get_subsystem(99);
      }),
  };
}

std::vector<ThrowRow> RunTimeRows() {
  return {
      // A user block whose output becomes NaN at t > 0.5: the simulator names the system, the port and the
      // time, and a logger in the same diagram keeps what it recorded until then.
      // The output is first read after t = 0.5 by the logger's sample at t = 0.6 (derivative evaluations
      // compute only the outputs that reach state).
      Throws<RE>("simulation_nan_output_mid_run", {"system 'nan_block' output port 'y' entry 0 is nan at t = 0.6"}, [] {
        const Logged logged = LogBlock("nan_block", std::make_unique<NanAfterHalfSecond>(), 1);
        Simulator sim(*logged.diagram);
        try {
          sim.AdvanceTo(1.0);
        } catch (const std::runtime_error&) {
          const Context& c = logged.diagram->GetSubsystemContext(*logged.logger, sim.get_context());
          const systems::VectorLog& log = logged.logger->GetLog(c);
          // Samples at t = 0, 0.1, ..., 0.5, each equal to its time.
          EXPECT_EQ(log.num_samples(), 6);
          for (int k = 0; k < log.num_samples(); ++k) {
            EXPECT_NEAR(log.times[k], 0.1 * k, 1e-12) << k;
            EXPECT_NEAR(log.sample(k)[0], 0.1 * k, 1e-12) << k;
          }
          EXPECT_GT(sim.get_context().get_time(), 0.5);
          EXPECT_LE(sim.get_context().get_time(), 0.6 + 1e-12);
          throw;
        }
      }),
      Throws<RE>("simulation_nan_derivative_mid_run", {"system 'nan_rate'", "derivative of continuous state", "is nan at t = 0.5"},
                 [] {
                   NanDerivative block;
                   block.set_name("nan_rate");
                   Simulator sim(block);
                   sim.AdvanceTo(1.0);
                 }),
      // Euler h = 0.5 on ż = 1e308 reaches inf at the 4th step; every derivative is finite.
      Throws<RE>("simulation_state_overflows_mid_run", {"system 'drift': continuous state z is inf at t = 2"}, [] {
        Drift block(1e308);
        block.set_name("drift");
        Simulator sim(block);
        IntegratorConfig c;
        c.fixed_step = 0.5;
        sim.set_integrator(MakeIntegrator("euler", c));
        sim.AdvanceTo(10.0);
      }),
      Throws<RE>("simulation_initial_state_nan", {"system 'drift': continuous state z is nan at t = 0"}, [] {
        Drift block(1.0);
        block.set_name("drift");
        Simulator sim(block);
        sim.get_mutable_context().get_mutable_continuous_state()[0] = kNaN;
        sim.AdvanceTo(1.0);
      }),
      // Read first by the logger's sample at t = 0.6.
      Throws<RE>("simulation_output_resized_mid_run",
                 {"system 'grows' output port 'y' has 3 entries at t = 0.6", "declared with 2", "not resize it"}, [] {
                   const Logged logged = LogBlock("grows", std::make_unique<GrowsAfterHalfSecond>(), 2);
                   Simulator sim(*logged.diagram);
                   sim.AdvanceTo(1.0);
                 }),
      Throws<RE>("simulation_discrete_state_resized",
                 {"system 'holder': discrete state group 0 has 4 entries at t = 0.2", "declared with 2"}, [] {
                   DiscreteGrows block;
                   block.set_name("holder");
                   Simulator sim(block);
                   sim.AdvanceTo(1.0);
                 }),
      Throws<RE>("simulation_event_handler_failed", {"system 'valve' failed at t = 0.3", "the valve is stuck"}, [] {
        FailsAtPointThree block;
        block.set_name("valve");
        Simulator sim(block);
        sim.AdvanceTo(1.0);
      }),
      Throws<RE>("integrator_cannot_meet_tolerance", {"integrator 'dopri5' cannot meet its tolerance", "below min_step 0.001"},
                 [] {
                   Decay stiff(1e5);
                   Simulator sim(stiff);
                   IntegratorConfig c;
                   c.rtol = 1e-10;
                   c.atol = 1e-12;
                   c.min_step = 1e-3;
                   c.max_step = 1e-2;
                   sim.set_integrator(MakeIntegrator("dopri5", c));
                   sim.AdvanceTo(1.0);
                 }),
      Throws<RE>("blf_initial_state_outside_barrier", {"system 'controller' failed at t = 0", "||r(0)|| = 1.8",
                                                       "not inside the barrier set"},
                 [] {
                   diagrams::Scenario s;
                   s.plant = diagrams::PlantKind::kAnalytic;
                   s.q0 = Eigen::Vector2d(0.5, 2.0);
                   s.qdot0 = Eigen::Vector2d(2.0, 0.0);
                   auto loop = diagrams::BuildPaperLoop(s, diagrams::ControllerKind::kBlf);
                   Simulator sim(*loop.diagram);
                   Eigen::VectorXd x0(4);
                   x0 << s.q0, s.qdot0;
                   loop.diagram->GetMutableSubsystemContext(*loop.plant, sim.get_mutable_context()).SetContinuousState(x0);
                   sim.Initialize();
                 }),
      // Files.
      Throws<RE>("logger_csv_unwritable_folder", {"VectorLogger 'log'", "cannot write '/proc/kappa_no/q.csv'"}, [] {
        systems::VectorLogger logger(1);
        logger.set_name("log");
        logger.WriteCsv(*logger.CreateDefaultContext(), "/proc/kappa_no/q.csv");
      }),
      Throws<RE>("run_csv_unwritable_folder", {"cannot write '/proc/kappa_no/blf.csv'"}, [] {
        diagrams::RunResult result;
        result.columns = {"t"};
        diagrams::WriteRunCsv(result, "/proc/kappa_no/blf.csv");
      }),
      Throws<RE>("atomic_write_fails_midway_leaves_nothing", {"disk full (simulated)"}, [] {
        const fs::path path = Scratch("report.json");
        try {
          WriteFileAtomically(path.string(), [](std::ostream& out) {
            out << "{\"half\": ";
            throw std::runtime_error("disk full (simulated)");
          });
        } catch (const std::runtime_error&) {
          EXPECT_FALSE(fs::exists(path));
          EXPECT_THAT(TemporariesIn(path.parent_path()), ::testing::IsEmpty());
          throw;
        }
      }),
      Throws<RE>("atomic_write_onto_a_folder", {"cannot write", "it is a folder"}, [] {
        const fs::path path = Scratch("occupied");
        fs::create_directories(path / "inside");
        try {
          WriteFileAtomically(path.string(), [](std::ostream& out) { out << "x"; });
        } catch (const std::runtime_error&) {
          EXPECT_THAT(TemporariesIn(path.parent_path()), ::testing::IsEmpty());
          throw;
        }
      }),
  };
}

std::vector<ThrowRow> BlockRows() {
  const auto gains = [](auto change) {
    systems::BlfGains g;
    change(g);
    return g;
  };
  const auto classical = [](auto change) {
    systems::ClassicalGains g;
    change(g);
    return g;
  };
  const auto arm = [](auto change) {
    models::TwoLinkArm::Parameters p;
    change(p);
    return p;
  };
  return {
      // Saturation.
      Throws<IA>("saturation_box_sizes_differ", {"lower limits have size 2 and upper limits size 3"},
                 [] { systems::Saturation::Box(Eigen::Vector2d(-1, -1), Eigen::Vector3d(1, 1, 1)); }),
      Throws<IA>("saturation_box_lower_above_upper", {"entry 1 has lower limit 2 and upper limit 1"},
                 [] { systems::Saturation::Box(Eigen::Vector2d(-1, 2), Eigen::Vector2d(1, 1)); }),
      Throws<IA>("saturation_box_nan_limit", {"entry 0", "nan"},
                 [] { systems::Saturation::Box(Eigen::Vector2d(kNaN, -1), Eigen::Vector2d(1, 1)); }),
      // Both limits at +inf: every output entry was +inf, refused only at the first evaluation.
      Throws<IA>("saturation_box_both_limits_inf", {"entry 0 has lower limit inf and upper limit inf", "would be infinite"},
                 [] { systems::Saturation::Box(Eigen::VectorXd::Constant(1, kInf), Eigen::VectorXd::Constant(1, kInf)); }),
      Throws<IA>("saturation_symmetric_size_zero", {"Saturation: the size must be >= 1, got 0"},
                 [] { systems::Saturation::Symmetric(0, 1.0); }),
      Throws<IA>("saturation_symmetric_limit_zero", {"Saturation: the limit must be > 0, got 0"},
                 [] { systems::Saturation::Symmetric(2, 0.0); }),
      Throws<IA>("saturation_paper_tau_max_negative", {"tau_max must be > 0 and finite, got -5"},
                 [] { systems::Saturation::PaperInput(2, -5.0); }),
      Throws<IA>("saturation_paper_tau_max_inf", {"tau_max must be > 0 and finite, got inf"},
                 [] { systems::Saturation::PaperInput(2, kInf); }),
      Throws<IA>("saturation_norm_ball_radius_nan", {"the radius must be > 0 and finite, got nan"},
                 [] { systems::Saturation::NormBall(2, kNaN); }),
      // Gain, Adder, Mux, Demux, Integrator, ZeroOrderHold, ConstantSource.
      Throws<IA>("gain_size_zero", {"Gain: the size must be >= 1, got 0"}, [] { systems::Gain(0, 1.0); }),
      Throws<IA>("gain_nan", {"Gain: the gain must be finite, got nan"}, [] { systems::Gain(2, kNaN); }),
      // It wrote past the vectors of a size-1 source.
      Throws<IA>("sinusoidal_reference_wrong_size", {"SinusoidalReference: the reference is for 2 joints; it was asked for 1"},
                 [] {
                   systems::TrajectorySource source(1, systems::SinusoidalReference{}.AsFunction());
                   Eigen::VectorXd q(1), qdot(1), qddot(1);
                   source.Evaluate(0.5, q, qdot, qddot);
                 }),
      Throws<IA>("gain_matrix_empty", {"Gain: the gain matrix is empty"}, [] { systems::Gain(Eigen::MatrixXd(0, 0)); }),
      Throws<IA>("gain_matrix_inf", {"Gain", "non-finite entry inf"},
                 [] { systems::Gain(Eigen::MatrixXd::Constant(2, 2, kInf)); }),
      Throws<IA>("adder_size_zero", {"Adder: the size must be >= 1, got 0"}, [] { systems::Adder(0, std::vector<double>{1.0}); }),
      Throws<IA>("adder_no_inputs", {"Adder: needs at least one input"}, [] { systems::Adder(2, std::vector<double>{}); }),
      Throws<IA>("adder_bad_sign", {"the sign of input u1 must be +1 or -1, got 2"},
                 [] { systems::Adder(2, std::vector<double>{1.0, 2.0}); }),
      Throws<IA>("mux_no_inputs", {"Multiplexer: needs at least one input"}, [] { systems::Multiplexer(std::vector<int>{}); }),
      Throws<IA>("mux_size_zero", {"Multiplexer: input u1 has size 0"}, [] { systems::Multiplexer(std::vector<int>{2, 0}); }),
      // The int sum overflowed and the refusal named a size of -2147483648 that nobody gave.
      Throws<IA>("mux_sizes_overflow", {"Multiplexer: the sizes of input u0... add up to 2147483648"},
                 [] { systems::Multiplexer(std::vector<int>{std::numeric_limits<int>::max(), 1}); }),
      Throws<IA>("demux_sizes_overflow", {"Demultiplexer: the sizes of output y0... add up to 2147483648"},
                 [] { systems::Demultiplexer(std::vector<int>{std::numeric_limits<int>::max(), 1}); }),
      // std::length_error from std::vector, naming nothing.
      Throws<IA>("adder_negative_input_count", {"Adder: the number of inputs must be >= 1, got -1"},
                 [] { systems::Adder(2, -1); }),
      // Eigen's own assertion (an abort in a build without NDEBUG) came first.
      Throws<IA>("integrator_block_negative_size", {"Integrator: the state size must be >= 1, got -1"},
                 [] { systems::Integrator(-1); }),
      Throws<IA>("demux_no_outputs", {"Demultiplexer: needs at least one output"},
                 [] { systems::Demultiplexer(std::vector<int>{}); }),
      Throws<IA>("demux_size_negative", {"Demultiplexer: output y0 has size -1"},
                 [] { systems::Demultiplexer(std::vector<int>{-1}); }),
      Throws<IA>("integrator_block_empty", {"Integrator: the state size must be >= 1"},
                 [] { systems::Integrator(Eigen::VectorXd(0)); }),
      Throws<IA>("integrator_block_nan_initial_state", {"Integrator: the initial state has a non-finite entry nan"},
                 [] { systems::Integrator(Eigen::VectorXd::Constant(2, kNaN)); }),
      Throws<IA>("zoh_size_zero", {"ZeroOrderHold: the size must be >= 1, got 0"}, [] { systems::ZeroOrderHold(0, 0.1); }),
      Throws<IA>("zoh_period_zero", {"an event period must be positive and finite, got 0"},
                 [] { systems::ZeroOrderHold(1, 0.0); }),
      Throws<IA>("zoh_period_inf", {"an event period must be positive and finite, got inf"},
                 [] { systems::ZeroOrderHold(1, kInf); }),
      Throws<IA>("zoh_offset_negative", {"an event offset must be >= 0 and finite, got -1"},
                 [] { systems::ZeroOrderHold(1, 0.1, -1.0); }),
      Throws<IA>("constant_source_nan", {"ConstantSource: entry 1 of the value is nan"},
                 [] { systems::ConstantSource(Eigen::Vector2d(0, kNaN)); }),
      Throws<IA>("constant_source_empty", {"ConstantSource: the value must have size >= 1, got an empty one"},
                 [] { systems::ConstantSource source{Eigen::VectorXd()}; }),
      // RangeMonitor: a range nothing is in ([inf, inf] read as "no bound" and flagged every value).
      Throws<IA>("range_monitor_lower_bound_inf", {"RangeMonitor: the range of q[1] is [inf, inf], which no value is in"},
                 [] { systems::RangeMonitor(Eigen::Vector2d(0, kInf), Eigen::Vector2d(1, kInf), false, "q"); }),
      Throws<IA>("range_monitor_upper_bound_minus_inf", {"the range of q[0] ('hip') is [-inf, -inf]", "for no bound, give -inf"},
                 [] { systems::RangeMonitor(Eigen::VectorXd::Constant(1, -kInf), Eigen::VectorXd::Constant(1, -kInf), false, "q", {"hip"}); }),
      Throws<OOR>("range_monitor_describe_no_such_entry", {"RangeMonitor on 'q' has 2 entries; there is no entry 5"}, [] {
        systems::RangeMonitor(Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 1), false, "q", {"a", "b"}).DescribeEntry(5);
      }),
      // VectorLogger, NormMonitor.
      Throws<IA>("logger_size_zero", {"VectorLogger: the size must be >= 1, got 0"}, [] { systems::VectorLogger(0); }),
      Throws<IA>("logger_period_negative", {"VectorLogger: the period must be >= 0", "got -1"},
                 [] { systems::VectorLogger(1, -1.0); }),
      Throws<IA>("logger_period_nan", {"VectorLogger: the period must be >= 0", "got nan"},
                 [] { systems::VectorLogger(1, kNaN); }),
      Throws<IA>("logger_column_names_count", {"VectorLogger: 1 column names given for an input of size 2"},
                 [] { systems::VectorLogger(2, 0.0, {"only"}); }),
      Throws<IA>("logger_expected_step_zero", {"expected_horizon must be >= 0 and expected_step > 0, got 10 and 0"},
                 [] { systems::VectorLogger(1, 0.0, {}, 10.0, 0.0); }),
      Throws<IA>("logger_expected_horizon_inf", {"expected_horizon must be >= 0", "got inf"},
                 [] { systems::VectorLogger(1, 0.0, {}, kInf); }),
      Throws<IA>("norm_monitor_size_zero", {"NormMonitor: the size must be >= 1, got 0"},
                 [] { systems::NormMonitor(0, 1.0, true); }),
      Throws<IA>("norm_monitor_bound_zero", {"NormMonitor: the bound on ||tau|| must be > 0, got 0"},
                 [] { systems::NormMonitor(2, 0.0, false, false, "tau"); }),
      Throws<IA>("norm_monitor_bound_nan", {"NormMonitor: the bound on ||u|| must be > 0, got nan"},
                 [] { systems::NormMonitor(2, kNaN, true); }),
      // Sources.
      Throws<IA>("trajectory_size_zero", {"TrajectorySource: the size must be >= 1, got 0"},
                 [] { systems::TrajectorySource(0, systems::SinusoidalReference{}.AsFunction()); }),
      Throws<IA>("trajectory_empty_function", {"TrajectorySource: the trajectory function is empty"},
                 [] { systems::TrajectorySource(2, systems::TrajectorySource::Function()); }),
      Throws<IA>("trajectory_evaluate_wrong_size", {"Evaluate needs vectors of size 2"}, [] {
        systems::TrajectorySource source(2, systems::SinusoidalReference{}.AsFunction());
        Eigen::VectorXd q(3), qd(3), qdd(3);
        source.Evaluate(0.0, q, qd, qdd);
      }),
      Throws<IA>("sinusoid_nan_field", {"SinusoidalReference: field 'w2' must be finite, got nan"}, [] {
        systems::SinusoidalReference r;
        r.w[1] = kNaN;
        r.AsFunction();
      }),
      // BLF controller gains.
      Throws<IA>("blf_null_model", {"the model is null"}, [] { systems::BlfAdaptiveController(nullptr); }),
      Throws<IA>("blf_alpha_zero", {"parameter 'alpha' must lie in (0, 0.618034)", "got 0"},
                 [=] { systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.alpha = 0; })); }),
      Throws<IA>("blf_alpha_above_limit", {"parameter 'alpha' must lie in (0, 0.618034)", "got 0.7"},
                 [=] { systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.alpha = 0.7; })); }),
      Throws<IA>("blf_alpha_nan", {"parameter 'alpha' is NaN"},
                 [=] { systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.alpha = kNaN; })); }),
      Throws<IA>("blf_kappa_negative", {"parameter 'kappa' must be finite and > 0, got -1"},
                 [=] { systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.kappa = -1; })); }),
      // kappa² = inf: accepted, then the first evaluation failed on an infinite barrier.
      Throws<IA>("blf_kappa_square_underflows", {"parameter 'kappa' = 1e-170 is too small: kappa^2 = 0 underflows"},
                 [=] { systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.kappa = 1e-170; })); }),
      // A model whose M(q) is not positive definite: Eigen's LLT solved with its half-finished factor, and the
      // plant and the controller went on with finite, wrong numbers (a blocks review).
      Throws<RE>("plant_mass_matrix_not_positive_definite",
                 {"system 'plant' failed computing its derivatives at t = 0",
                  "ManipulatorModel 'not_positive_definite': the mass matrix M(q) is not positive definite at q = [0.5]"},
                 [] {
                   systems::ManipulatorPlant plant(NotPositiveDefinite(1, 1));
                   plant.set_name("plant");
                   auto context = plant.CreateDefaultContext();
                   context->SetContinuousState(Eigen::Vector2d(0.5, 0.0));
                   context->FixInputPortValue(0, Eigen::VectorXd::Ones(1));
                   Simulator(plant, std::move(context)).AdvanceTo(0.1);
                 }),
      Throws<RE>("blf_two_joint_mass_matrix_not_positive_definite",
                 {"system 'blf' failed computing its derivatives", "M(q) is not positive definite"}, [] {
                   systems::BlfAdaptiveController controller(NotPositiveDefinite(2, 3));
                   controller.set_name("blf");
                   auto context = controller.CreateDefaultContext();
                   for (int i = 0; i < 6; ++i) context->FixInputPortValue(i, Eigen::Vector2d(0.01 * i, 0.0));
                   Simulator(controller, std::move(context)).AdvanceTo(0.1);
                 }),
      Throws<RE>("controller_mass_matrix_not_positive_definite",
                 {"system 'controller' failed computing its derivatives", "M(q) is not positive definite"}, [] {
                   systems::ClassicalGains g;
                   g.K1 = Eigen::MatrixXd::Identity(1, 1);
                   g.Gamma = Eigen::MatrixXd::Identity(1, 1);
                   systems::ClassicalAdaptiveController controller(NotPositiveDefinite(1, 1), g);
                   controller.set_name("controller");
                   auto context = controller.CreateDefaultContext();
                   for (int i = 0; i < 5; ++i) context->FixInputPortValue(i, Eigen::VectorXd::Constant(1, 0.25 * i));
                   Simulator(controller, std::move(context)).AdvanceTo(0.1);
                 }),
      Throws<IA>("blf_kappa_square_overflows", {"parameter 'kappa' = 1e+200 is too large: kappa^2 is not finite"},
                 [=] { systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.kappa = 1e200; })); }),
      Throws<IA>("blf_K1_wrong_size", {"parameter 'K1' must be 2x2, got 3x3"}, [=] {
        systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.K1 = Eigen::Matrix3d::Identity(); }));
      }),
      Throws<IA>("blf_Gamma_not_spd", {"parameter 'Gamma' must be positive definite"}, [=] {
        systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.Gamma = -Eigen::Matrix3d::Identity(); }));
      }),
      Throws<IA>("blf_Gamma_d_not_symmetric", {"parameter 'Gamma_d' must be symmetric"}, [=] {
        systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.Gamma_d = (Eigen::Matrix2d() << 1, 0.5, 0, 1).finished(); }));
      }),
      Throws<IA>("blf_Gamma_2_nan", {"parameter 'Gamma_2' has a non-finite entry nan"}, [=] {
        systems::BlfAdaptiveController(Arm(), gains([](auto& g) { g.Gamma_2 = Eigen::Matrix2d::Constant(kNaN); }));
      }),
      // Classical controller gains.
      Throws<IA>("classical_null_model", {"the model is null"}, [] { systems::ClassicalAdaptiveController(nullptr); }),
      Throws<IA>("classical_alpha_negative", {"parameter 'alpha' must be > 0, got -1"},
                 [=] { systems::ClassicalAdaptiveController(Arm(), classical([](auto& g) { g.alpha = -1; })); }),
      Throws<IA>("classical_alpha_nan", {"parameter 'alpha' is NaN"},
                 [=] { systems::ClassicalAdaptiveController(Arm(), classical([](auto& g) { g.alpha = kNaN; })); }),
      Throws<IA>("classical_K1_wrong_size", {"parameter 'K1' must be 2x2, got 1x1"}, [=] {
        systems::ClassicalAdaptiveController(Arm(), classical([](auto& g) { g.K1 = Eigen::MatrixXd::Identity(1, 1); }));
      }),
      Throws<IA>("classical_Gamma_singular", {"parameter 'Gamma' must be positive definite"}, [=] {
        systems::ClassicalAdaptiveController(Arm(), classical([](auto& g) { g.Gamma = Eigen::Matrix3d::Zero(); }));
      }),
      // TwoLinkArm parameters.
      Throws<IA>("arm_p1_nan", {"TwoLinkArm: parameter 'p1' must be finite, got nan"},
                 [=] { models::TwoLinkArm(arm([](auto& p) { p.p1 = kNaN; })); }),
      Throws<IA>("arm_p2_zero", {"TwoLinkArm: parameter 'p2' must be > 0, got 0"},
                 [=] { models::TwoLinkArm(arm([](auto& p) { p.p2 = 0; })); }),
      Throws<IA>("arm_p3_negative", {"TwoLinkArm: parameter 'p3' must be >= 0, got -1"},
                 [=] { models::TwoLinkArm(arm([](auto& p) { p.p3 = -1; })); }),
      Throws<IA>("arm_fd1_negative", {"TwoLinkArm: parameter 'fd1' must be >= 0, got -5.3"},
                 [=] { models::TwoLinkArm(arm([](auto& p) { p.fd1 = -5.3; })); }),
      Throws<IA>("arm_fd2_inf", {"TwoLinkArm: parameter 'fd2' must be finite, got inf"},
                 [=] { models::TwoLinkArm(arm([](auto& p) { p.fd2 = kInf; })); }),
      Throws<IA>("arm_mass_matrix_not_pd", {"TwoLinkArm", "p3"},
                 [=] { models::TwoLinkArm(arm([](auto& p) { p.p3 = 1.0; })); }),
      // Plants.
      Throws<IA>("manipulator_plant_null_model", {"ManipulatorPlant: the model is null"},
                 [] { systems::ManipulatorPlant(nullptr); }),
      Throws<IA>("manipulator_plant_q0_wrong_size", {"ManipulatorPlant (TwoLinkArm): q0 has 3 entries, the model has 2 joints"},
                 [] { systems::ManipulatorPlant(Arm(), Eigen::Vector3d::Zero(), Eigen::Vector2d::Zero()); }),
      Throws<IA>("manipulator_plant_qdot0_nan", {"ManipulatorPlant (TwoLinkArm): qdot0[1] is nan"},
                 [] { systems::ManipulatorPlant(Arm(), Eigen::Vector2d::Zero(), Eigen::Vector2d(0, kNaN)); }),
      Throws<RE>("simbody_plant_missing_urdf", {"URDF file '/nonexistent/arm.urdf': no such file"},
                 [] { systems::SimbodyPlant("/nonexistent/arm.urdf"); }),
      Throws<IA>("simbody_plant_q0_wrong_size", {"SimbodyPlant", "q0 has 1 entries, the URDF has 2 movable joints"}, [] {
        systems::SimbodyPlant(kUrdfDir + "/two_link_arm.urdf", models::UrdfModel::DefaultGravity(), Eigen::VectorXd::Zero(1));
      }),
      Throws<IA>("simbody_plant_nan_gravity", {"gravity", "not finite"},
                 [] { systems::SimbodyPlant(kUrdfDir + "/two_link_arm.urdf", Eigen::Vector3d(0, kNaN, 0)); }),
  };
}

std::vector<ThrowRow> UrdfRows() {
  return {
      // Files.
      Throws<RE>("urdf_missing_file", {"/nonexistent/robot.urdf", "no such file"},
                 [] { models::UrdfModel::FromFile("/nonexistent/robot.urdf"); }),
      Throws<RE>("urdf_directory", {"not a regular file"}, [] { models::UrdfModel::FromFile(kUrdfDir); }),
      Throws<IA>("urdf_empty_file", {"empty.urdf", "not a valid URDF", "urdfdom says"},
                 [] { models::UrdfModel::FromFile(WriteScratch("empty.urdf", "")); }),
      Throws<IA>("urdf_empty_string", {"URDF 'mem.urdf'", "not a valid URDF"},
                 [] { models::UrdfModel::FromString("", "mem.urdf"); }),
      Throws<IA>("urdf_binary_garbage", {"garbage.urdf", "byte 0xFF at line 1, column 1 (byte offset 0)", "not valid UTF-8"},
                 [] { models::UrdfModel::FromString(std::string("\xff\xfe<\x01robot\x00", 10), "garbage.urdf"); }),
      // Found by fuzz/urdf_fuzzer in CI: TinyXML skips a UTF-8 sequence by its lead byte's length, so a lead
      // byte at the end of a UTF-8 document made urdfdom's parser read past the text.
      Throws<IA>("urdf_truncated_utf8_sequence_at_end", {"byte 0xF0 at line 2, column 14", "not valid UTF-8"}, [] {
        models::UrdfModel::FromString("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<robot name=\"\xF0", "cut.urdf");
      }),
      Throws<IA>("urdf_truncated_utf8_sequence_before_a_quote", {"byte 0xE2 at line 1, column 15", "not valid UTF-8"},
                 [] { models::UrdfModel::FromString("<robot name=\"a\xE2\"/>", "cut.urdf"); }),
      Throws<IA>("urdf_stray_utf8_continuation_byte", {"byte 0x80 at line 1, column 14", "not valid UTF-8"},
                 [] { models::UrdfModel::FromString("<robot name=\"\x80\"/>", "stray.urdf"); }),
      Throws<IA>("urdf_latin1_text", {"latin1.urdf", "byte 0xE9 at line 3, column 18", "must be UTF-8 text"}, [] {
        models::UrdfModel::FromFile(WriteScratch("latin1.urdf", "<?xml version=\"1.0\"?>\n<robot name=\"r\">\n  <link name=\"caf\xE9\"/>\n</robot>\n"));
      }),
      Throws<IA>("urdf_overlong_utf8", {"byte 0xC0 at line 1, column 14", "not valid UTF-8"},
                 [] { models::UrdfModel::FromString("<robot name=\"\xC0\xAF\"/>", "overlong.urdf"); }),
      Throws<IA>("urdf_embedded_nul", {"nul.urdf", "NUL byte at line 1, column 17 (byte offset 16)", "must be text"},
                 [] { models::UrdfModel::FromString(std::string("<robot name=\"r\">\0</robot>", 25), "nul.urdf"); }),
      Throws<IA>("urdf_malformed_xml", {"not a valid URDF", "XML error"},
                 [] { models::UrdfModel::FromString("<robot name=\"x\"><link name=", "bad.urdf"); }),
      Throws<IA>("urdf_not_a_robot", {"not a valid URDF"},
                 [] { models::UrdfModel::FromString("<?xml version=\"1.0\"?><sdf version=\"1.6\"/>", "bad.urdf"); }),
      Throws<IA>("urdf_robot_without_links", {"not a valid URDF"},
                 [] { models::UrdfModel::FromString("<robot name=\"empty\"/>", "bad.urdf"); }),
      Throws<IA>("urdf_nan_gravity", {"gravity", "nan", "not finite"}, [] {
        models::UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf", Eigen::Vector3d(0, 0, kNaN));
      }),
      // Joints.
      Throws<IA>("urdf_revolute_without_limit", {"urdfdom says", "hinge", "limit"},
                 ProbeWith([](Probe& p) { p.extra = ""; })),
      Throws<IA>("urdf_zero_axis", {"joint 'hinge'", "<axis xyz>", "0 0 0", "zero vector"},
                 ProbeWith([](Probe& p) { p.axis = R"(<axis xyz="0 0 0"/>)"; })),
      Throws<IA>("urdf_nan_axis", {"joint 'hinge'", "<axis xyz>", "nan 0 1", "not finite"},
                 ProbeWith([](Probe& p) { p.axis = R"(<axis xyz="nan 0 1"/>)"; })),
      Throws<IA>("urdf_axis_two_numbers", {"joint 'hinge'", "<axis xyz>", "\"1 0\""},
                 ProbeWith([](Probe& p) { p.axis = R"(<axis xyz="1 0"/>)"; })),
      Throws<IA>("urdf_nan_joint_origin", {"not a valid URDF", "[nan]", "origin element for joint [hinge]"},
                 ProbeWith([](Probe& p) { p.origin = R"(<origin xyz="nan 0 0" rpy="0 0 0"/>)"; })),
      Throws<IA>("urdf_inf_joint_rpy", {"not a valid URDF", "[inf]", "origin element for joint [hinge]"},
                 ProbeWith([](Probe& p) { p.origin = R"(<origin xyz="0 0 0" rpy="0 inf 0"/>)"; })),
      Throws<IA>("urdf_unknown_joint_type", {"joint 'hinge'", "field type", "\"ball\"", "unknown joint type"},
                 ProbeWith([](Probe& p) { p.type = "ball"; })),
      Throws<IA>("urdf_floating_joint", {"joint 'hinge'", "\"floating\"", "not supported"},
                 ProbeWith([](Probe& p) { p.type = "floating"; })),
      Throws<IA>("urdf_planar_joint", {"joint 'hinge'", "\"planar\"", "not supported"},
                 ProbeWith([](Probe& p) { p.type = "planar"; })),
      Throws<IA>("urdf_mimic_joint", {"joint 'hinge'", "<mimic joint=\"other\">", "not supported"},
                 ProbeWith([](Probe& p) { p.extra += R"(<mimic joint="other" multiplier="2"/>)"; })),
      // Every inertia physical, yet the joint moves nothing: a point mass on its axis. M(q) is singular and
      // the dynamics were NaN from the first step, naming neither joint nor link.
      Throws<IA>("urdf_joint_moves_nothing", {"URDF 'probe.urdf': the mass matrix is singular at q = 0",
                                              "joint 'hinge' moves no mass or inertia"},
                 [] {
                   Probe p;
                   p.inertial = Probe::Inertial("2.42", R"(ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0")",
                                                R"(<origin xyz="0 0 0"/>)");
                   models::SimbodyManipulator model(models::UrdfModel::FromString(p.Xml(), "probe.urdf"));
                 }),
      // A mass centre 2.2e119 m out: Simbody's shift of the inertia to the link origin and back lost the
      // central moments, and its SimTK exception (no documented type, naming no link) aborted the urdf fuzzer.
      Throws<IA>("urdf_mass_centre_too_far", {"URDF 'probe.urdf': link 'arm'", "<inertial><origin xyz>",
                                              "2.2e+119", "too far from the link origin", "Simbody says"},
                 [] {
                   Probe p;
                   p.inertial = Probe::Inertial("1", R"(ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02")",
                                                R"(<origin xyz="0.2 2.2e119 0"/>)");
                   models::UrdfModel::FromString(p.Xml(), "probe.urdf");
                 }),
      // The paper arm's elbow 1e300 m out along link 1: M(0) is NaN, which the singularity check reported as
      // "moves no mass".
      Throws<IA>("urdf_joint_origin_too_far", {"URDF 'far_elbow.urdf': the mass matrix at q = 0 is not finite",
                                               "joints 'shoulder' and 'shoulder'", "too far out"},
                 [] {
                   std::ifstream in(kUrdfDir + "/two_link_arm.urdf");
                   std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
                   const std::string elbow = R"(<origin xyz="0.5 0 0" rpy="0 0 0"/>)";
                   xml.replace(xml.find(elbow), elbow.size(), R"(<origin xyz="1e300 0 0" rpy="0 0 0"/>)");
                   models::SimbodyManipulator model(models::UrdfModel::FromString(xml, "far_elbow.urdf"));
                 }),
      Throws<IA>("urdf_negative_damping", {"joint 'hinge'", "<dynamics damping>", "-0.5"}, ProbeWith([](Probe& p) {
                   p.extra = R"(<limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="-0.5"/>)";
                 })),
      Throws<IA>("urdf_inf_damping", {"joint 'hinge'", "<dynamics damping>", "not finite"}, ProbeWith([](Probe& p) {
                   p.extra = R"(<limit lower="-1" upper="1" effort="1" velocity="1"/><dynamics damping="inf"/>)";
                 })),
      Throws<IA>("urdf_joint_without_name", {"a <joint> has no name"}, [] {
        models::UrdfModel::FromString(R"(<robot name="r"><link name="a"/><link name="b"/>
            <joint type="fixed"><parent link="a"/><child link="b"/></joint></robot>)",
                                      "bad.urdf");
      }),
      Throws<IA>("urdf_joint_unknown_child", {"not a valid URDF"}, [] {
        models::UrdfModel::FromString(R"(<robot name="r"><link name="a"/>
            <joint name="j" type="fixed"><parent link="a"/><child link="ghost"/></joint></robot>)",
                                      "bad.urdf");
      }),
      Throws<IA>("urdf_joint_own_parent", {"closed kinematic loop", "joint 'j'", "both parent and child"}, [] {
        models::UrdfModel::FromString(R"(<robot name="r"><link name="a"/>
            <joint name="j" type="fixed"><parent link="a"/><child link="a"/></joint></robot>)",
                                      "bad.urdf");
      }),
      Throws<IA>("urdf_closed_loop", {"closed kinematic loop", "link 'c'", "joint 'j_bc'", "joint 'j_ac'"}, [] {
        const std::string inertial = Probe::Inertial("1", R"(ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1")");
        models::UrdfModel::FromString(fmt::format(R"(<robot name="loop">
            <link name="world"/><link name="b">{0}</link><link name="c">{0}</link>
            <joint name="j_ab" type="fixed"><parent link="world"/><child link="b"/></joint>
            <joint name="j_bc" type="fixed"><parent link="b"/><child link="c"/></joint>
            <joint name="j_ac" type="fixed"><parent link="world"/><child link="c"/></joint></robot>)",
                                                  inertial),
                                      "loop.urdf");
      }),
      // Found by fuzz/urdf_fuzzer: a cycle of parent links has no root, and urdfdom leaked its links.
      Throws<IA>("urdf_joint_cycle", {"closed kinematic loop", "is its own ancestor", "through joint"}, [] {
        const std::string inertial = Probe::Inertial("1", R"(ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1")");
        models::UrdfModel::FromString(fmt::format(R"(<robot name="cycle"><link name="a">{0}</link><link name="b">{0}</link>
            <joint name="ab" type="continuous"><parent link="a"/><child link="b"/></joint>
            <joint name="ba" type="continuous"><parent link="b"/><child link="a"/></joint></robot>)",
                                                  inertial),
                                      "cycle.urdf");
      }),
      Throws<IA>("urdf_joint_cycle_below_a_root", {"closed kinematic loop", "is its own ancestor"}, [] {
        const std::string inertial = Probe::Inertial("1", R"(ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1")");
        models::UrdfModel::FromString(fmt::format(R"(<robot name="cycle"><link name="world"/><link name="a">{0}</link>
            <link name="b">{0}</link><link name="c">{0}</link>
            <joint name="wa" type="fixed"><parent link="world"/><child link="a"/></joint>
            <joint name="bc" type="fixed"><parent link="b"/><child link="c"/></joint>
            <joint name="cb" type="fixed"><parent link="c"/><child link="b"/></joint></robot>)",
                                                  inertial),
                                      "cycle.urdf");
      }),
      // Links and inertia.
      Throws<IA>("urdf_missing_inertial_on_moving_link", {"link 'arm'", "<inertial>", "missing"},
                 ProbeWith([](Probe& p) { p.inertial = ""; })),
      Throws<IA>("urdf_inertial_twice", {"link 'arm': field <inertial> is given more than once"}, ProbeWith([](Probe& p) {
                   p.inertial = fmt::format("<inertial><mass value=\"1\"/><inertia {}/></inertial>"
                                            "<inertial><mass value=\"2\"/><inertia {}/></inertial>",
                                            kUnitInertia, kUnitInertia);
                 })),
      Throws<IA>("urdf_missing_mass", {"link 'arm'", "<inertial><mass>", "missing"}, ProbeWith([](Probe& p) {
                   p.inertial = fmt::format("<inertial><inertia {}/></inertial>", kUnitInertia);
                 })),
      Throws<IA>("urdf_negative_mass", {"link 'arm'", "<inertial><mass value>", "is -1.5,", "must be > 0"},
                 ProbeWith([](Probe& p) { p.inertial = Probe::Inertial("-1.5", kUnitInertia); })),
      Throws<IA>("urdf_zero_mass", {"link 'arm'", "<inertial><mass value>", "is 0,", "must be > 0"},
                 ProbeWith([](Probe& p) { p.inertial = Probe::Inertial("0", kUnitInertia); })),
      Throws<IA>("urdf_nan_mass", {"link 'arm'", "<inertial><mass value>", "nan", "not finite"},
                 ProbeWith([](Probe& p) { p.inertial = Probe::Inertial("nan", kUnitInertia); })),
      Throws<IA>("urdf_non_numeric_mass", {"link 'arm'", "<inertial><mass value>", "\"abc\"", "not a number"},
                 ProbeWith([](Probe& p) { p.inertial = Probe::Inertial("abc", kUnitInertia); })),
      // strtod read hexadecimal: "0x10" loaded as 16 kg, where urdfdom refuses hex in the fields it reads.
      Throws<IA>("urdf_hex_mass", {"link 'arm'", "<inertial><mass value>", "\"0x10\"", "not a number"},
                 ProbeWith([](Probe& p) { p.inertial = Probe::Inertial("0x10", kUnitInertia); })),
      Throws<IA>("urdf_subnormal_mass", {"link 'arm'", "<inertial><mass value>", "1e-320 kg", "subnormal"},
                 ProbeWith([](Probe& p) { p.inertial = Probe::Inertial("1e-320", kUnitInertia); })),
      // M(0) is finite, but m g overflows: q̈ at rest was NaN from the first step, naming no link.
      Throws<IA>("urdf_gravity_force_overflows", {"URDF 'probe.urdf'", "q̈ at rest", "is not finite",
                                                  "joint 'hinge'", "too large to compute with"},
                 [] {
                   Probe p;
                   p.inertial = Probe::Inertial("1.7e308", kUnitInertia, R"(<origin xyz="0 0 0"/>)");
                   models::SimbodyDynamics dynamics(models::UrdfModel::FromString(p.Xml(), "probe.urdf"));
                 }),
      // Simbody indexed coordinate 0 of an empty vector (SimTK::Exception::IndexOutOfRange) on the first step.
      Throws<IA>("urdf_no_movable_joint_dynamics", {"URDF 'fixed.urdf'", "robot 'f' has no movable joint"}, [] {
        models::SimbodyDynamics dynamics(models::UrdfModel::FromString(
            R"(<robot name="f"><link name="world"/><joint name="w" type="fixed"><parent link="world"/>
               <child link="l"/></joint><link name="l"/></robot>)",
            "fixed.urdf"));
      }),
      Throws<IA>("simbody_dynamics_nan_q", {"SimbodyDynamics(two_link_arm)::CalcMassMatrix",
                                            "'q' entry 1 (joint 'elbow') is nan, not finite"},
                 [] {
                   models::SimbodyDynamics dynamics(models::UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf"));
                   Eigen::MatrixXd M(2, 2);
                   dynamics.CalcMassMatrix(Eigen::Vector2d(0.1, kNaN), M);
                 }),
      Throws<IA>("urdf_missing_inertia", {"link 'arm'", "<inertial><inertia>", "missing"},
                 ProbeWith([](Probe& p) { p.inertial = R"(<inertial><mass value="1"/></inertial>)"; })),
      Throws<IA>("urdf_missing_inertia_component", {"link 'arm'", "<inertial><inertia izz>", "missing"},
                 ProbeWith([](Probe& p) {
                   p.inertial = Probe::Inertial("1", R"(ixx="1" ixy="0" ixz="0" iyy="1" iyz="0")");
                 })),
      Throws<IA>("urdf_negative_inertia", {"link 'arm'", "not positive semi-definite", "ixx=-1"}, ProbeWith([](Probe& p) {
                   p.inertial = Probe::Inertial("1", R"(ixx="-1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1")");
                 })),
      Throws<IA>("urdf_inertia_not_psd", {"link 'arm'", "not positive semi-definite", "ixy=2"}, ProbeWith([](Probe& p) {
                   p.inertial = Probe::Inertial("1", R"(ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1")");
                 })),
      Throws<IA>("urdf_inertia_triangle_inequality", {"link 'arm'", "triangle inequality", "izz=2.422"},
                 ProbeWith([](Probe& p) {
                   p.inertial = Probe::Inertial("4", R"(ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="2.422")");
                 })),
      Throws<IA>("urdf_nan_inertia", {"link 'arm'", "<inertial><inertia iyz>", "not finite"}, ProbeWith([](Probe& p) {
                   p.inertial = Probe::Inertial("1", R"(ixx="1" ixy="0" ixz="0" iyy="1" iyz="nan" izz="1")");
                 })),
      Throws<IA>("urdf_nan_inertial_origin", {"link 'arm'", "<inertial><origin xyz>", "not finite"},
                 ProbeWith([](Probe& p) {
                   p.inertial = Probe::Inertial("1", kUnitInertia, R"(<origin xyz="0 nan 0"/>)");
                 })),
      Throws<IA>("urdf_link_without_name", {"a <link> has no name"},
                 [] { models::UrdfModel::FromString(R"(<robot name="r"><link/></robot>)", "bad.urdf"); }),
  };
}

std::vector<ThrowRow> ScenarioRows() {
  return {
      Throws<IA>("scenario_malformed_json", {"scenario 'bad.json': malformed JSON"}, ScenarioText("{\"blf\": ")),
      Throws<IA>("scenario_nan_literal", {"malformed JSON"}, ScenarioText(R"({"constraints": {"alpha": NaN}})")),
      Throws<IA>("scenario_empty_text", {"malformed JSON"}, ScenarioText("")),
      Throws<IA>("scenario_top_level_array", {"(top level)", "must be an object"}, ScenarioText("[1, 2]")),
      Throws<IA>("scenario_unknown_top_key", {"scenario 'bad.json': controller: unknown key", "known here"},
                 ScenarioText(R"({"controller": {}})")),
      Throws<IA>("scenario_unknown_nested_key", {"simulation.dtt: unknown key", "dt"},
                 ScenarioText(R"({"simulation": {"dtt": 0.001}})")),
      Throws<IA>("scenario_section_not_object", {"blf: must be an object, got 5"}, ScenarioText(R"({"blf": 5})")),
      Throws<IA>("scenario_string_for_number", {"simulation.t_final: must be a number, got \"30\""},
                 ScenarioText(R"({"simulation": {"t_final": "30"}})")),
      Throws<IA>("scenario_bool_for_number", {"constraints.tau_max: must be a number, got true"},
                 ScenarioText(R"({"constraints": {"tau_max": true}})")),
      Throws<IA>("scenario_number_for_string", {"simulation.integrator: must be a string, got 4"},
                 ScenarioText(R"({"simulation": {"integrator": 4}})")),
      Throws<IA>("scenario_null_value", {"reference.a1: must be a number, got null"},
                 ScenarioText(R"({"reference": {"a1": null}})")),
      Throws<IA>("scenario_overflowing_number",
                 {"scenario 'bad.json': constraints.beta1: a number is too large for a double (malformed JSON:",
                  "number overflow", "1e999"},
                 ScenarioText(R"({"constraints": {"beta1": 1e999}})")),
      // Inside a matrix, after a section that closed: the innermost key read names it.
      Throws<IA>("scenario_overflowing_matrix_entry", {"scenario 'bad.json': blf.Gamma: a number is too large for a double"},
                 ScenarioText(R"({"reference": {"a1": 0.5}, "blf": {"K1": 10, "Gamma": [[1, 0, 0], [0, -1e999, 0], [0, 0, 1]]}})")),
      Throws<IA>("scenario_alpha_above_limit", {"'constraints.alpha' must lie in (0, 0.618034), got 0.7"},
                 ScenarioText(R"({"constraints": {"alpha": 0.7}})")),
      Throws<IA>("scenario_tau_max_zero", {"scenario: 'constraints.tau_max' must be > 0 and finite, got 0"},
                 ScenarioText(R"({"constraints": {"tau_max": 0}})")),
      // A tau_max whose saturated corner's norm overflowed hung Saturation::PaperInput (a user review).
      Throws<IA>("scenario_tau_max_huge",
                 {"scenario: 'constraints.tau_max' must be at most 1e+150 (the norm of a vector near it overflows), got 1e+160"},
                 ScenarioText(R"({"constraints": {"tau_max": 1e160}})")),
      Throws<IA>("scenario_beta2_huge", {"'constraints.beta2' must be at most 1e+150", "got 1e+308"},
                 ScenarioText(R"({"constraints": {"beta2": 1e308}})")),
      Throws<IA>("scenario_alpha1_above_beta1", {"need alpha1 < beta1", "alpha1 = 4"},
                 ScenarioText(R"({"constraints": {"alpha1": 4}})")),
      Throws<IA>("scenario_t_final_negative", {"'simulation.t_final' must be > 0 and finite, got -1"},
                 ScenarioText(R"({"simulation": {"t_final": -1}})")),
      Throws<IA>("scenario_dt_above_t_final", {"'simulation.dt' (2) exceeds 'simulation.t_final' (1)"},
                 ScenarioText(R"({"simulation": {"t_final": 1, "dt": 2}})")),
      Throws<IA>("scenario_rtol_zero", {"'simulation.rtol' must be > 0 and finite, got 0"},
                 ScenarioText(R"({"simulation": {"rtol": 0}})")),
      // Accepted before without a word (a user review): max_step alone then set the steps.
      Throws<IA>("scenario_rtol_one_or_more", {"'simulation.rtol' must be < 1", "got 100"},
                 ScenarioText(R"({"simulation": {"rtol": 100, "integrator": "dopri5"}})")),
      Throws<IA>("scenario_witness_localization_not_a_bool",
                 {"simulation.witness_localization: must be true or false, got 0"},
                 ScenarioText(R"({"simulation": {"witness_localization": 0}})")),
      Throws<IA>("scenario_log_period_negative", {"'simulation.log_period' must be >= 0", "got -0.01"},
                 ScenarioText(R"({"simulation": {"log_period": -0.01}})")),
      Throws<IA>("scenario_log_period_too_many_samples",
                 {"'simulation.log_period' = 1e-12 s over 'simulation.t_final' = 5 s would log 5e+12 samples", "at most 4e+06"},
                 ScenarioText(R"({"simulation": {"log_period": 1e-12, "t_final": 5, "integrator": "dopri5"}})")),
      // Error control takes at least t_final / max_step steps: 1e-11 was accepted, 1e11 steps, no end.
      Throws<IA>("scenario_max_step_too_many_steps",
                 {"'simulation.max_step' = 1e-11 s over 'simulation.t_final' = 1 s is at least 1e+11 steps; at most 1e+10"},
                 ScenarioText(R"({"simulation": {"integrator": "dopri5", "max_step": 1e-11, "t_final": 1}})")),
      Throws<IA>("scenario_per_step_log_error_controlled_too_many_samples",
                 {"'simulation.log_period' = 0 logs every step: 'simulation.max_step' = 1e-07 s",
                  "would log at least 1e+09 samples per logger; at most 4e+06"},
                 ScenarioText(R"({"simulation": {"integrator": "bs3", "log_period": 0, "max_step": 1e-7, "t_final": 100}})")),
      // Was reported as "'simulation.integrator': ... min_step 1e-12 exceeds max_step 1e-13".
      Throws<IA>("scenario_max_step_below_min_step",
                 {"'simulation.max_step' must be >= 1e-12 s (the smallest step error control may take), got 1e-13"},
                 ScenarioText(R"({"simulation": {"integrator": "dopri5", "max_step": 1e-13}})")),
      // Logging between fixed steps cut them short: the run did not take the dt its report gives.
      Throws<IA>("scenario_log_period_not_a_multiple_of_dt",
                 {"'simulation.log_period' (0.0015 s) must be a whole multiple of 'simulation.dt' (0.001 s) with the "
                  "fixed-step integrator 'rk4'"},
                 ScenarioText(R"({"simulation": {"log_period": 0.0015}})")),
      Throws<IA>("scenario_log_period_below_dt", {"'simulation.log_period' (0.0001 s) must be a whole multiple"},
                 ScenarioText(R"({"simulation": {"log_period": 1e-4}})")),
      // q̈_d = a·w² overflowed: refused later by the design check, naming no field.
      Throws<IA>("scenario_reference_overflows",
                 {"scenario 'bad.json': scenario: 'reference': SinusoidalReference: fields 'a1' = 1e+300 and 'w1' = "
                  "10000000000 make the reference's derivatives overflow"},
                 ScenarioText(R"({"reference": {"a1": 1e300, "w1": 1e10}})")),
      // ~1e301 steps: a run that never ends.
      Throws<IA>("scenario_dt_too_many_steps",
                 {"'simulation.dt' = 1e-300 s over 'simulation.t_final' = 10 s is 1e+301 steps; at most 1e+10"},
                 ScenarioText(R"({"simulation": {"dt": 1e-300, "t_final": 10}})")),
      // Per-step logging had no cap: 1e9 samples per logger, then a bare std::bad_alloc.
      Throws<IA>("scenario_per_step_log_too_many_samples",
                 {"'simulation.log_period' = 0 logs every step", "would log 1e+09 samples per logger; at most 4e+06"},
                 ScenarioText(R"({"simulation": {"log_period": 0, "t_final": 1e6, "dt": 0.001}})")),
      Throws<IA>("scenario_duplicate_key", {"scenario 'bad.json': simulation.t_final: duplicate key"},
                 ScenarioText(R"({"simulation": {"t_final": 5, "dt": 0.001, "t_final": 7}})")),
      Throws<IA>("scenario_unknown_integrator", {"'simulation.integrator'", "unknown integrator 'rk45'"},
                 ScenarioText(R"({"simulation": {"integrator": "rk45"}})")),
      Throws<IA>("scenario_unknown_plant", {"plant.model", "unknown plant 'mujoco'"},
                 ScenarioText(R"({"plant": {"model": "mujoco"}})")),
      Throws<IA>("scenario_empty_urdf", {"'plant.urdf' is empty"}, ScenarioText(R"({"plant": {"urdf": ""}})")),
      Throws<IA>("scenario_q0_wrong_size", {"initial.q: must be an array of 1 to 8 numbers (one per joint"},
                 ScenarioText(R"({"initial": {"q": [0, 1, 2, 3, 4, 5, 6, 7, 8]}})")),
      Throws<IA>("scenario_qdot0_other_size_than_q0", {"initial.qdot: must have 3 entries, got 2 (one per joint: the arm has 3"},
                 ScenarioText(R"({"reference": {"a1": 0.5, "w1": 1, "a2": 0.6, "w2": 0.5, "a3": 0.4, "w3": 1}, "initial": {"q": [0, 1, 2], "qdot": [0, 0]}})")),
      Throws<IA>("scenario_reference_joint_the_arm_lacks", {"reference.a3: the scenario has 2 joints (the paper's arm: initial.q is not given"},
                 ScenarioText(R"({"reference": {"a3": 0.5}})")),
      Throws<IA>("scenario_q0_string_entry", {"initial.q[1]: must be a number, got \"x\""},
                 ScenarioText(R"({"initial": {"q": [0, "x"]}})")),
      Throws<IA>("scenario_theta_hat_not_array", {"initial.theta_hat: must be an array of 3 numbers"},
                 ScenarioText(R"({"initial": {"theta_hat": 0}})")),
      Throws<IA>("scenario_matrix_wrong_size", {"blf.Gamma: must have 3 entries, got 2"},
                 ScenarioText(R"({"blf": {"Gamma": [1, 2]}})")),
      Throws<IA>("scenario_matrix_wrong_rows", {"blf.K1", "2 rows of 2"}, ScenarioText(R"({"blf": {"K1": [[1, 0]]}})")),
      Throws<IA>("scenario_matrix_ragged_row", {"classical.Gamma[1]: must have 3 entries, got 2"},
                 ScenarioText(R"({"classical": {"Gamma": [[1, 0, 0], [0, 1], [0, 0, 1]]}})")),
      Throws<IA>("scenario_matrix_empty", {"blf.Gamma_d", "got []"}, ScenarioText(R"({"blf": {"Gamma_d": []}})")),
      Throws<IA>("scenario_gain_not_spd", {"blf.K1", "positive definite"},
                 ScenarioText(R"({"blf": {"K1": [[1, 2], [2, 1]]}})")),
      Throws<IA>("scenario_gain_not_symmetric", {"classical.K1", "must be symmetric: entry (0, 1) is 0.5 but (1, 0) is 0"},
                 ScenarioText(R"({"classical": {"K1": [[1, 0.5], [0, 1]]}})")),
      Throws<IA>("scenario_gain_negative_scalar", {"blf.Gamma_2", "positive definite"},
                 ScenarioText(R"({"blf": {"Gamma_2": -5}})")),
      Throws<IA>("scenario_file_missing", {"scenario file '/nonexistent/s.json' cannot be read"},
                 [] { diagrams::ReadScenarioFile("/nonexistent/s.json"); }),
      Throws<IA>("scenario_file_is_a_directory", {"scenario file '", "' is a directory"},
                 [] { diagrams::ReadScenarioFile(fs::temp_directory_path().string()); }),
      Throws<IA>("scenario_plant_kind_unknown", {"unknown plant 'ode'"}, [] { diagrams::ParsePlantKind("ode"); }),
      Throws<IA>("scenario_validate_nan_field", {"'simulation.max_step' must be > 0 and finite, got nan"}, [] {
        diagrams::Scenario s;
        s.max_step = kNaN;
        s.Validate();
      }),
      Throws<IA>("paper_loop_invalid_scenario", {"'initial.qdot[0]' is inf"}, [] {
        diagrams::Scenario s;
        s.qdot0 = Eigen::Vector2d(kInf, 0);
        diagrams::BuildPaperLoop(s, diagrams::ControllerKind::kBlf);
      }),
      Throws<IA>("paper_loop_urdf_with_three_joints", {"has 3 movable joints, but the scenario has 2 (the size of initial.q; without it, the paper's 2): give initial.q 3 entries"}, [] {
        diagrams::Scenario s;
        s.urdf = kUrdfDir + "/planar_three_link.urdf";
        diagrams::BuildPaperLoop(s, diagrams::ControllerKind::kBlf);
      }),
      Throws<IA>("paper_loop_plant_without_ports", {"has no output port 'q'"}, [] {
        diagrams::Scenario s;
        diagrams::BuildPaperLoop(s, diagrams::ControllerKind::kBlf, std::make_unique<Source>(2));
      }),
  };
}

std::vector<ThrowRow> ThrowRows() {
  std::vector<ThrowRow> rows;
  for (auto table : {FrameworkRows, RunTimeRows, BlockRows, UrdfRows, ScenarioRows}) {
    for (auto& row : table()) rows.push_back(std::move(row));
  }
  return rows;
}

// ---------------------------------------------------------------------------------------------------------
// Table 2: paper-loop runs that must end early, say why and when, and keep their logs.

struct RunRow {
  std::string name;
  diagrams::ControllerKind controller;
  std::function<void(diagrams::Scenario&)> change;
  std::vector<std::string> failure;  // substrings of RunResult::failure
  bool fails_at_start;                // at t = 0 (no step taken)
};

std::vector<RunRow> RunRows() {
  using diagrams::ControllerKind;
  return {
      {"run_initial_state_outside_barrier", ControllerKind::kBlf,
       [](diagrams::Scenario& s) {
         s.q0 = Eigen::Vector2d(0.5, 2.0);
         s.qdot0 = Eigen::Vector2d(2.0, 0.0);
       },
       {"failed at t = 0", "||r(0)|| = 1.8", "barrier set"},
       true},
      {"run_barrier_breach", ControllerKind::kBlf, [](diagrams::Scenario& s) { s.design.tau_max = 1e-3; },
       {"the barrier is breached at t = ", "kappa = 0.5625"},
       false},
      {"run_integrator_cannot_meet_tolerance", ControllerKind::kClassical,
       [](diagrams::Scenario& s) {
         s.integrator = "dopri5";
         s.rtol = 1e-300;
         s.atol = 1e-300;
       },
       {"integrator 'dopri5' cannot meet its tolerance", "below min_step"},
       true},
  };
}

#ifdef KAPPA_EXAMPLE_BINARY
// ---------------------------------------------------------------------------------------------------------
// Table 3: the example program.

struct ExampleRow {
  std::string name;
  std::string args;  // "{out}": a fresh output folder; "{dir}": a folder holding `files`; "{source}": kappa's tree
  int exit_code;     // 2: bad input; 1: a run failed
  std::vector<std::string> message;  // substrings of stdout + stderr
  std::map<std::string, std::string> files = {};
  std::function<void(const fs::path& out)> check = {};
};

using kappa::test_support::Outcome;
using kappa::test_support::ReadFile;

// The example binary with `args`.
Outcome Execute(const std::string& args) {
  return kappa::test_support::RunCommand(std::string(KAPPA_EXAMPLE_BINARY) + " " + args);
}

std::string Replace(std::string text, const std::string& from, const std::string& to) {
  for (size_t at = text.find(from); at != std::string::npos; at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
  return text;
}

// A run that breaches the barrier midway keeps its CSV up to the failure and reports what failed and when.
// With euler every derivative is taken at an accepted step's state: the monitors saw the breach too.
void CheckBreachAtAcceptedStep(const fs::path& out) {
  const json report = json::parse(ReadFile(out / "report.json"));
  const json& blf = report["controllers"]["blf"];
  EXPECT_FALSE(blf["completed"].get<bool>());
  const json& breach = blf["barrier_breach"];
  ASSERT_TRUE(breach.is_object()) << blf.dump();
  EXPECT_EQ(breach["where"].get<std::string>(), "accepted step");
  EXPECT_EQ(breach["t"].get<double>(), blf["end_time"].get<double>());
  const double kappa = report["design"]["kappa"].get<double>();
  EXPECT_GE(breach["norm_r"].get<double>(), kappa);
  EXPECT_GE(blf["max_norm_r"].get<double>(), kappa);
  EXPECT_LE(blf["first_violation"]["r"].get<double>(), breach["t"].get<double>()) << blf.dump();
  EXPECT_THAT(ReadFile(out / "report.md"), HasSubstr(", an accepted step |"));
}

void CheckBreachReport(const fs::path& out) {
  const json report = json::parse(ReadFile(out / "report.json"));
  const json& blf = report["controllers"]["blf"];
  EXPECT_FALSE(blf["completed"].get<bool>());
  EXPECT_THAT(blf["failure"].get<std::string>(), HasSubstr("the barrier is breached at t = "));
  const double end = blf["end_time"].get<double>();
  EXPECT_GT(end, 0.1);
  EXPECT_LT(end, 5.0);
  EXPECT_FALSE(blf["satisfied"]["r"].get<bool>());
  // Found at a stage of the step after the last accepted one (end_time), outside the barrier set.
  const json& breach = blf["barrier_breach"];
  ASSERT_TRUE(breach.is_object()) << blf.dump();
  EXPECT_GE(breach["norm_r"].get<double>(), report["design"]["kappa"].get<double>());
  EXPECT_GT(breach["t"].get<double>(), end);
  EXPECT_LE(breach["t"].get<double>(), end + report["scenario"]["simulation"]["dt"].get<double>() * (1 + 1e-9));
  EXPECT_EQ(breach["where"].get<std::string>(), "integrator stage");
  EXPECT_GT(blf["stats"]["wall_s"].get<double>(), 0.0) << "a failed run's time was reported as 0";
  EXPECT_EQ(report["scenario"]["constraints"]["tau_max"].get<double>(), 0.001);
  const std::string md = ReadFile(out / "report.md");
  EXPECT_THAT(md, HasSubstr("**blf**: FAILED at t = "));
  EXPECT_THAT(md, HasSubstr("the barrier is breached"));
  EXPECT_THAT(md, HasSubstr("| **no**: ‖r‖ = 0."));
  EXPECT_THAT(md, HasSubstr(", an integrator stage |"));
  std::ifstream csv(out / "blf.csv");
  std::string header, line, last;
  std::getline(csv, header);
  EXPECT_EQ(header,
            "t,q_1,q_2,qdot_1,qdot_2,q_d_1,q_d_2,qdot_d_1,qdot_d_2,e_1,e_2,r_1,r_2,tau_1,tau_2,theta_hat_1,theta_hat_2,"
            "theta_hat_3,r1_1,r1_2,K_d_11,K_d_21,K_d_12,K_d_22,K_2_11,K_2_21,K_2_12,K_2_22");
  int rows = 0;
  while (std::getline(csv, line)) {
    ++rows;
    last = line;
  }
  // Logged every 10 ms from t = 0 until the breach.
  const double last_t = std::stod(last.substr(0, last.find(',')));
  EXPECT_LE(last_t, end);
  EXPECT_GT(last_t, end - 0.011);
  EXPECT_EQ(rows, static_cast<int>(std::floor(last_t / 0.01 + 0.5)) + 1);
}

void CheckRefusedAtStart(const fs::path& out) {
  const json report = json::parse(ReadFile(out / "report.json"));
  EXPECT_FALSE(report["controllers"]["blf"]["completed"].get<bool>());
  EXPECT_THAT(report["controllers"]["blf"]["failure"].get<std::string>(), HasSubstr("barrier set"));
  EXPECT_EQ(report["controllers"]["blf"]["end_time"].get<double>(), 0.0);
  EXPECT_TRUE(fs::exists(out / "blf.csv"));
  EXPECT_THAT(ReadFile(out / "report.md"), HasSubstr("FAILED"));
  // Nothing was checked: no bound is shown to hold, no norm is reported as 0.
  const json& blf = report["controllers"]["blf"];
  for (const char* key : {"max_norm_r", "max_norm_q", "max_norm_qdot", "max_norm_tau"}) EXPECT_TRUE(blf[key].is_null()) << key;
  for (const char* key : {"r", "q", "qdot", "tau"}) EXPECT_FALSE(blf["satisfied"][key].get<bool>()) << key;
  EXPECT_THAT(ReadFile(out / "report.md"), HasSubstr("| ‖q‖ (rad) | < β₁ = 3.6 | – | **no** |"));
}

std::vector<ExampleRow> ExampleRows() {
  const std::string tiny_tau = R"({"constraints": {"tau_max": 0.001}})";
  return {
      // Each option with a bad value.
      {"cli_out_under_proc", "--out /proc/kappa_no/out", 2, {"--out: cannot create folder '/proc/kappa_no/out'"}},
      {"cli_out_below_a_file", "--out {dir}/file/out", 2, {"--out: cannot create folder", "file/out"}, {{"file", "x"}}},
      {"cli_out_is_a_file", "--out {dir}/file", 2, {"--out: cannot create folder"}, {{"file", "x"}}},
      // CLI11 took the next option as the value: a folder named --no-plots, and plots drawn (a user review).
      {"cli_out_an_option_name", "--out --no-plots", 2, {"--out", "got '--no-plots', which reads as an option"}},
      {"cli_out_empty", "--out ''", 2, {"--out: empty value"}},
      {"cli_scenario_an_option_name", "--scenario --out {out}", 2, {"--scenario", "got '--out', which reads as an option"}},
      {"cli_scenario_missing", "--scenario /nonexistent.json --out {out}", 2, {"'/nonexistent.json' cannot be read"}},
      {"cli_scenario_malformed", "--scenario {dir}/s.json --out {out}", 2, {"s.json': malformed JSON"}, {{"s.json", "{"}}},
      {"cli_scenario_unknown_key", "--scenario {dir}/s.json --out {out}", 2, {"plant.mass: unknown key"},
       {{"s.json", R"({"plant": {"mass": 1}})"}}},
      {"cli_scenario_non_spd_gain", "--scenario {dir}/s.json --out {out}", 2, {"blf.Gamma", "positive definite"},
       {{"s.json", R"({"blf": {"Gamma": [1, -1, 1]}})"}}},
      {"cli_scenario_missing_urdf", "--scenario {dir}/s.json --no-plots --out {out}", 2,
       {"URDF file '/nonexistent/arm.urdf': no such file"}, {{"s.json", R"({"plant": {"urdf": "/nonexistent/arm.urdf"}})"}}},
      {"cli_scenario_bad_urdf", "--scenario {dir}/s.json --no-plots --out {out}", 2, {"not a valid URDF"},
       {{"s.json", R"({"plant": {"urdf": "{dir}/arm.urdf"}})"}, {"arm.urdf", "<robot name=\"x\">"}}},
      {"cli_t_final_text", "--t-final abc --out {out}", 2, {"--t-final"}},
      {"cli_t_final_negative", "--t-final -1 --out {out}", 2, {"--t-final: must be > 0, got -1"}},
      {"cli_t_final_zero", "--t-final 0 --out {out}", 2, {"--t-final: must be > 0, got 0"}},
      {"cli_t_final_nan", "--t-final nan --out {out}", 2, {"--t-final"}},
      {"cli_t_final_inf", "--t-final inf --out {out}", 2, {"--t-final: must be > 0 and finite, got inf"}},
      {"cli_log_period_inf", "--log-period 1e999 --out {out}", 2,
       {"--log-period: must be >= 0 and finite (0 = every step), got inf"}},
      {"cli_q0_one_number", "--q0 1 --out {out}", 2, {"--q0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm), got '1'"}},
      {"cli_q0_three_numbers", "--q0 1,2,3 --out {out}", 2, {"--q0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm)"}},
      {"cli_q0_text", "--q0 a,b --out {out}", 2, {"--q0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm), got 'a,b'"}},
      {"cli_q0_empty_entry", "--q0 1, --out {out}", 2, {"--q0: expected 2 comma-separated"}},
      {"cli_q0_trailing_junk", "--q0 1,2x --out {out}", 2, {"--q0: expected 2 comma-separated"}},
      {"cli_q0_trailing_comma", "--q0 0.1,1.9, --out {out}", 2, {"--q0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm), got '0.1,1.9,'"}},
      {"cli_q0_overflow", "--q0 1e999,0 --out {out}", 2, {"--q0: expected 2 comma-separated"}},
      {"cli_qdot0_nan", "--qdot0 1,nan --out {out}", 2, {"--qdot0: expected 2 comma-separated finite numbers (one per joint of the scenario's arm)"}},
      {"cli_plant_unknown", "--plant mujoco --out {out}", 2, {"--plant: unknown plant 'mujoco'"}},
      {"cli_integrator_unknown", "--integrator rk45 --out {out}", 2, {"--integrator: unknown integrator 'rk45'"}},
      {"cli_dt_negative", "--dt -1 --out {out}", 2, {"--dt: must be > 0, got -1"}},
      {"cli_dt_above_t_final", "--dt 2 --t-final 1 --out {out}", 2, {"'simulation.dt' (2) exceeds"}},
      {"cli_rtol_zero", "--rtol 0 --out {out}", 2, {"--rtol: must be > 0, got 0"}},
      {"cli_atol_negative", "--atol -1e-9 --out {out}", 2, {"--atol: must be > 0, got -1e-09"}},
      {"cli_controller_unknown", "--controller pid --out {out}", 2,
       {"--controller: expected blf, classical or both, got 'pid'"}},
      {"cli_unknown_option", "--no-such-option --out {out}", 2, {"no-such-option"}},
      {"cli_missing_value", "--out {out} --dt", 2, {"--dt"}},
      {"cli_flag_with_value", "--no-plots=maybe --out {out}", 2, {"no-plots"}},
      // Empty values were taken as not given ("--scenario $UNSET" ran the defaults).
      {"cli_scenario_empty", "--scenario '' --out {out}", 2, {"--scenario: empty value"}},
      {"cli_q0_empty", "--q0 '' --out {out}", 2, {"--q0: empty value"}},
      {"cli_qdot0_empty", "--qdot0 '' --out {out}", 2, {"--qdot0: empty value"}},
      {"cli_plant_empty", "--plant '' --out {out}", 2, {"--plant: empty value"}},
      {"cli_known_model_unknown", "--known-model exact --out {out}", 2,
       {"--known-model: unknown model 'exact' (known: analytic, the paper's two-joint arm; urdf, the plant URDF's own)"}},
      {"cli_known_model_empty", "--known-model '' --out {out}", 2, {"--known-model: empty value"}},
      {"cli_known_model_analytic_for_three_joints", "--scenario {source}/examples/paper_comparison/scenarios/planar_three_link.json --known-model analytic --out {out}", 2,
       {"'plant.known_model' 'analytic' is the paper's two-joint arm, but the scenario has 3 joints",
        "(from --known-model)"}},
      {"cli_integrator_empty", "--integrator '' --out {out}", 2, {"--integrator: empty value"}},
      // A step option the integrator does not use was accepted and ignored.
      {"cli_dt_with_error_control", "--integrator dopri5 --dt 0.5 --out {out}", 2,
       {"--dt: does not apply to the error-controlled integrator 'dopri5' (it takes --rtol and --atol)"}},
      {"cli_rtol_with_fixed_step", "--rtol 1e-6 --out {out}", 2,
       {"--rtol: does not apply to the fixed-step integrator 'rk4' (it takes --dt)"}},
      {"cli_atol_with_fixed_step_from_file", "--scenario {dir}/s.json --atol 1e-6 --out {out}", 2,
       {"--atol: does not apply to the fixed-step integrator 'euler'"}, {{"s.json", R"({"simulation": {"integrator": "euler"}})"}}},
      // A relative plant.urdf found nowhere fell back to '<source tree>/myarm.urdf', a path never written.
      {"cli_scenario_relative_urdf_not_found", "--scenario {dir}/s.json --no-plots --out {out}", 2,
       {"'plant.urdf' = 'no_such_arm.urdf' was not found: looked in the working directory", "kappa's source tree"},
       {{"s.json", R"({"plant": {"urdf": "no_such_arm.urdf"}})"}}},
      {"cli_log_period_negative", "--log-period -0.5 --out {out}", 2, {"--log-period: must be >= 0 (0 = every step), got -0.5"}},
      // --dt alone against the default log_period 0.01: the message says how to mend it.
      {"cli_dt_not_dividing_the_log_period", "--dt 0.003 --out {out}", 2,
       {"'simulation.log_period' (0.01 s) must be a whole multiple of 'simulation.dt' (0.003 s)",
        "use 0 to log every step (from --dt; also settable: --log-period)"}},
      // The library's message names the fields; the program adds the options that set them, entries too.
      {"cli_t_final_below_dt_names_the_options", "--t-final 0.0005 --out {out}", 2,
       {"'simulation.dt' (0.001) exceeds 'simulation.t_final' (0.0005) (from --t-final; also settable: --dt)"}},
      {"cli_scenario_field_names_its_options", "--scenario {dir}/s.json --out {out}", 2,
       {"s.json': scenario: 'simulation.log_period' (0.0015 s) must be a whole multiple of 'simulation.dt' (0.001 s)",
        "use 0 to log every step (settable: --dt, --log-period)"},
       {{"s.json", R"({"simulation": {"log_period": 0.0015}})"}}},
      // Gravity is the Simbody plant's: the analytic arm would have ignored it.
      {"cli_scenario_gravity_with_the_analytic_plant", "--scenario {dir}/s.json --out {out}", 2,
       {"'plant.gravity' = [0, -9.81, 0] has a component in the arm's plane",
        "use gravity along z only, or 'plant.model' 'simbody' (settable: --plant)"},
       {{"s.json", R"({"plant": {"model": "analytic", "gravity": [0, -9.81, 0]}})"}}},
      // The option that made the plant analytic is named as the one the value came from.
      {"cli_plant_analytic_against_a_files_gravity", "--scenario {dir}/s.json --plant analytic --out {out}", 2,
       {"has a component in the arm's plane", "(from --plant)"},
       {{"s.json", R"({"plant": {"gravity": [0, -9.81, 0]}})"}}},
      {"cli_scenario_gravity_overflowing", "--scenario {dir}/s.json --out {out}", 2,
       {"two_link_arm.urdf': q̈ at rest (q = q̇ = τ = 0) is not finite", "a gravity force is too large",
        "(with 'plant.gravity' = [0, -1e+308, 0])"},
       {{"s.json", R"({"plant": {"gravity": [0, -1e308, 0]}})"}}},
      // A file's own error, no option given: named with the file alone.
      {"cli_scenario_invalid_without_options", "--scenario {dir}/s.json --out {out}", 2,
       {"s.json': scenario: 'simulation.dt' (0.001) exceeds 'simulation.t_final' (0.0005)"},
       {{"s.json", R"({"simulation": {"t_final": 0.0005}})"}}},
      // A file's value with the options applied: named with the file, after the options.
      {"cli_scenario_invalid_with_options", "--scenario {dir}/s.json --dt 0.1 --out {out}", 2,
       {"scenario '", "s.json' with the command-line options: scenario: 'simulation.dt' (0.1) exceeds 'simulation.t_final' (0.05)"},
       {{"s.json", R"({"simulation": {"t_final": 0.05}})"}}},
      // Runs that fail: exit 1, with the report and the logs kept.
      {"cli_initial_state_outside_barrier", "--q0 0.5,2 --qdot0 2,0 --controller blf --no-plots --t-final 1 --out {out}", 1,
       {"blf run failed at t = 0", "||r(0)|| = 1.8"}, {}, CheckRefusedAtStart},
      {"cli_barrier_breach_mid_run", "--q0 0.2,1.8 --scenario {dir}/tiny_tau.json --controller blf --no-plots --t-final 5 --out {out}",
       1, {"blf run failed at t = ", "the barrier is breached"}, {{"tiny_tau.json", tiny_tau}}, CheckBreachReport},
      {"cli_barrier_breach_at_accepted_step",
       "--q0 0.2,1.8 --scenario {dir}/tiny_tau.json --controller blf --integrator euler --no-plots --t-final 5 --out {out}",
       1, {"blf run failed at t = ", "the barrier is breached"}, {{"tiny_tau.json", tiny_tau}}, CheckBreachAtAcceptedStep},
  };
}

#endif  // KAPPA_EXAMPLE_BINARY

// ---------------------------------------------------------------------------------------------------------
// The tests.

// gtest prints a failing row by its name.
void PrintTo(const ThrowRow& row, std::ostream* os) { *os << row.name; }
void PrintTo(const RunRow& row, std::ostream* os) { *os << row.name; }
#ifdef KAPPA_EXAMPLE_BINARY
void PrintTo(const ExampleRow& row, std::ostream* os) { *os << row.name; }
#endif

class ThrowsTest : public ::testing::TestWithParam<ThrowRow> {};

TEST_P(ThrowsTest, RefusesWithTheDocumentedTypeAndMessage) {
  const ThrowRow& row = GetParam();
  try {
    row.run();
  } catch (const std::exception& e) {
    EXPECT_EQ(std::string(typeid(e).name()), row.type->name())
        << "threw " << DemangledTypeName(typeid(e)) << " instead of " << DemangledTypeName(*row.type) << ": " << e.what();
    for (const auto& s : row.message) EXPECT_THAT(e.what(), HasSubstr(s));
    return;
  } catch (...) {
    FAIL() << "threw something that is not a std::exception";
  }
  FAIL() << "did not throw";
}

INSTANTIATE_TEST_SUITE_P(Catalogue, ThrowsTest, ::testing::ValuesIn(ThrowRows()),
                         [](const auto& info) { return info.param.name; });

class RunTest : public ::testing::TestWithParam<RunRow> {};

TEST_P(RunTest, EndsEarlySaysWhyAndKeepsItsLogs) {
  const RunRow& row = GetParam();
  diagrams::Scenario s;
  s.plant = diagrams::PlantKind::kAnalytic;
  s.t_final = 5.0;
  row.change(s);
  auto loop = diagrams::BuildPaperLoop(s, row.controller);
  const diagrams::RunResult result = diagrams::RunPaperLoop(s, loop);
  EXPECT_FALSE(result.completed);
  for (const auto& text : row.failure) EXPECT_THAT(result.failure, HasSubstr(text));
  if (row.fails_at_start) {
    // No step was accepted; end_time is where the last derivative was evaluated.
    EXPECT_EQ(result.stats.steps, 0);
    EXPECT_LT(result.end_time, s.dt);
  } else {
    EXPECT_GT(result.end_time, 0.0);
    EXPECT_LT(result.end_time, s.t_final);
    ASSERT_FALSE(result.rows.empty());
    // Logged from t = 0 every log_period until the failure, every value finite.
    EXPECT_EQ(result.rows.front()[0], 0.0);
    EXPECT_LE(result.rows.back()[0], result.end_time);
    EXPECT_GT(result.rows.back()[0], result.end_time - s.log_period - 1e-9);
    for (const auto& r : result.rows) {
      for (double v : r) ASSERT_TRUE(std::isfinite(v));
    }
  }
  // What was kept can be written.
  const fs::path csv = Scratch("run.csv");
  diagrams::WriteRunCsv(result, csv.string());
  EXPECT_TRUE(fs::exists(csv));
}

INSTANTIATE_TEST_SUITE_P(Catalogue, RunTest, ::testing::ValuesIn(RunRows()),
                         [](const auto& info) { return info.param.name; });

#ifdef KAPPA_EXAMPLE_BINARY
class ExampleTest : public ::testing::TestWithParam<ExampleRow> {};

TEST_P(ExampleTest, ExitsWithTheCodeAndMessageAndLeavesNoPartialFile) {
  const ExampleRow& row = GetParam();
  const fs::path root = Scratch("run");
  const fs::path dir = root / "in";
  const fs::path out = root / "out";
  fs::create_directories(dir);
  for (const auto& [name, text] : row.files) std::ofstream(dir / name) << Replace(text, "{dir}", dir.string());
  const std::string args =
      Replace(Replace(Replace(row.args, "{out}", out.string()), "{dir}", dir.string()), "{source}", KAPPA_SOURCE_DIR);
  const Outcome run = Execute(args);

  EXPECT_EQ(run.exit_code, row.exit_code) << args << "\n" << run.output;
  for (const auto& text : row.message) EXPECT_THAT(run.output, HasSubstr(text)) << args;
  EXPECT_THAT(run.output, Not(HasSubstr("Sanitizer"))) << args;
  EXPECT_THAT(run.output, Not(HasSubstr("runtime error:"))) << args;
  EXPECT_THAT(TemporariesIn(root), ::testing::IsEmpty()) << args;
  if (row.exit_code == 2) {
    // Bad input is refused before anything is written.
    for (const char* file : {"report.json", "report.md", "blf.csv", "classical.csv", "diagram.dot"}) {
      EXPECT_FALSE(fs::exists(out / file)) << file << " written for " << args;
    }
  } else {
    // Whatever was written is whole.
    EXPECT_NO_THROW({
      const json report = json::parse(ReadFile(out / "report.json"));
      EXPECT_TRUE(report.is_object()) << args;
    }) << args;
    if (row.check) row.check(out);
  }
  fs::remove_all(root);
}

INSTANTIATE_TEST_SUITE_P(Catalogue, ExampleTest, ::testing::ValuesIn(ExampleRows()),
                         [](const auto& info) { return info.param.name; });
#endif  // KAPPA_EXAMPLE_BINARY

TEST(CatalogueTest, HasEveryRowOnce) {
  std::set<std::string> names;
  size_t count = 0;
  for (const auto& r : ThrowRows()) names.insert(r.name), ++count;
  for (const auto& r : RunRows()) names.insert(r.name), ++count;
#ifdef KAPPA_EXAMPLE_BINARY
  for (const auto& r : ExampleRows()) names.insert(r.name), ++count;
#endif
  EXPECT_EQ(names.size(), count) << "two rows share a name";
  EXPECT_EQ(count, 362u) << "update the count when adding rows";
}

}  // namespace
}  // namespace kappa
