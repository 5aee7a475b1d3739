#include "kappa/framework/diagram.h"

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "tests/framework/test_systems.h"
#include "tests/support/run_command.h"

namespace kappa {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;
namespace fs = std::filesystem;

// Whether builder.Connect(out, in) compiles for these port types.
template <class Out, class In, class = void>
struct CanConnect : std::false_type {};
template <class Out, class In>
struct CanConnect<Out, In,
                  std::void_t<decltype(std::declval<DiagramBuilder&>().Connect(std::declval<const Out&>(),
                                                                               std::declval<const In&>()))>>
    : std::true_type {};

static_assert(CanConnect<OutputPort<std::string>, InputPort<std::string>>::value);
static_assert(CanConnect<OutputPort<Eigen::VectorXd>, InputPort<Eigen::VectorXd>>::value);
static_assert(!CanConnect<OutputPort<std::string>, InputPort<int>>::value,
              "typed ports of different value types must not connect");
static_assert(!CanConnect<OutputPort<Eigen::VectorXd>, InputPort<std::string>>::value);
static_assert(CanConnect<OutputPortBase, InputPortBase>::value, "untyped ports are checked at connect time");

// Three states whose derivative entry `bad` turns NaN once t >= t_bad (entries named "a", "b", "c").
class GoesNan final : public LeafSystem {
 public:
  GoesNan(int bad, double t_bad) : bad_(bad), t_bad_(t_bad) {
    DeclareContinuousState(Eigen::Vector3d(1, 2, 3), {"a", "b", "c"});
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d = -c.get_continuous_state();
    if (c.get_time() >= t_bad_) d[bad_] = std::nan("");
  }
  int bad_;
  double t_bad_;
};

TEST(DiagramTest, NonFiniteDerivativeOfALaterLeafNamesThatLeafAndEntry) {
  // The diagram checks all leaves' derivatives in one pass; the message must still come from the leaf at
  // fault, with its own entry name, not from the first leaf or from a diagram-wide index.
  DiagramBuilder builder;
  builder.AddNamedSystem("first", std::make_unique<test::Decay>(1.0));
  builder.AddNamedSystem("fine", std::make_unique<GoesNan>(1, 1e9));
  builder.AddNamedSystem("culprit", std::make_unique<GoesNan>(1, 0.25));
  auto diagram = builder.Build("three");
  Simulator simulator(*diagram);
  try {
    simulator.AdvanceTo(1.0);
    ADD_FAILURE() << "integrated through a NaN derivative";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("system 'culprit'"), HasSubstr("continuous state b is nan"),
                                HasSubstr("t = 0.25")));
  }
}

// x(1 ms) of a diagram whose one state entry obeys x' = -x, from x(0) = 1: e^-0.001 to rk4's error.
double DecayOverOneMillisecond(const Diagram& diagram) {
  Simulator simulator(diagram);
  simulator.get_mutable_context().get_mutable_continuous_state()[0] = 1.0;
  simulator.AdvanceTo(1e-3);
  return simulator.get_context().get_continuous_state()[0];
}

// A chain of 100000 blocks added in the order opposite to their dataflow: the evaluation order's recursive
// walk went 100000 calls deep and overflowed the stack (a segfault), and the builder's scans of its systems
// and connections made such a diagram quadratic to build (37 s for this one). The chain x' = -x
// (one Scale of -1, the rest of +1) gives x(h) = e^-h to rk4's error.
TEST(DiagramBuilderTest, ALongChainAddedAgainstItsDataflowBuilds) {
  constexpr int kBlocks = 100000;
  DiagramBuilder builder;
  auto* x = builder.AddNamedSystem("x", std::make_unique<test::Accumulate>(1));
  std::vector<test::Scale*> chain;
  for (int i = 0; i < kBlocks; ++i) {
    chain.push_back(builder.AddNamedSystem(fmt::format("s{}", i), std::make_unique<test::Scale>(1, i == 0 ? -1.0 : 1.0)));
  }
  const OutputPortBase* previous = &x->get_output_port(0);
  for (int i = kBlocks - 1; i >= 0; --i) {  // x -> s99999 -> ... -> s0 -> x: s0, leaf 1, is the deepest
    builder.Connect(*previous, chain[i]->get_input_port(0));
    previous = &chain[i]->get_output_port(0);
  }
  builder.Connect(*previous, x->get_input_port(0));
  const auto diagram = builder.Build("chain");
  EXPECT_NEAR(DecayOverOneMillisecond(*diagram), std::exp(-1e-3), 1e-13);
}

// 50000 exported outputs: ExportOutput, and then the diagram adding its ports, scanned the names taken
// before each for a duplicate, quadratic in their number (5 s to build this one; 0.1 s now). A duplicate is
// still refused, and each name keeps its index.
TEST(DiagramBuilderTest, ManyExportedOutputsBuildAndADuplicateIsStillRefused) {
  constexpr int kOutputs = 50000;
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  for (int i = 0; i < kOutputs; ++i) {
    auto* scale = builder.AddNamedSystem(fmt::format("s{}", i), std::make_unique<test::Scale>(1, i));
    builder.Connect(clock->get_output_port(0), scale->get_input_port(0));
    EXPECT_EQ(builder.ExportOutput(scale->get_output_port(0), fmt::format("y{}", i)), i);
  }
  EXPECT_THAT([&] { builder.ExportOutput(clock->get_output_port(0), "y123"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("already has an output named 'y123'")));
  const auto diagram = builder.Build("wide");
  ASSERT_EQ(diagram->num_output_ports(), kOutputs);
  auto context = diagram->CreateDefaultContext();
  context->SetTime(2.0);
  EXPECT_EQ(diagram->EvalVectorOutput(*context, 12345)[0], 2.0 * 12345);
  EXPECT_EQ(diagram->get_output_port(kOutputs - 1).get_name(), fmt::format("y{}", kOutputs - 1));
}

// The same chain open, exported at both ends: HasDirectFeedthrough walks it to its input (recursively, it
// overflowed the stack too).
TEST(DiagramBuilderTest, FeedthroughThroughALongChainIsFound) {
  constexpr int kBlocks = 100000;
  DiagramBuilder builder;
  std::vector<test::Scale*> chain;
  for (int i = 0; i < kBlocks; ++i) chain.push_back(builder.AddNamedSystem(fmt::format("s{}", i), std::make_unique<test::Scale>(1, 2.0)));
  for (int i = kBlocks - 1; i > 0; --i) builder.Connect(chain[i]->get_output_port(0), chain[i - 1]->get_input_port(0));
  builder.ExportInput(chain[kBlocks - 1]->get_input_port(0), "u");
  builder.ExportOutput(chain[0]->get_output_port(0), "y");
  // And an input that reaches no output of the chain: a walk that answered yes for any input would pass
  // the first check alone.
  auto* aside = builder.AddNamedSystem("aside", std::make_unique<test::Scale>(1, 1.0));
  builder.ExportInput(aside->get_input_port(0), "v");
  builder.ExportOutput(aside->get_output_port(0), "w");
  const auto diagram = builder.Build("open_chain");
  EXPECT_TRUE(diagram->HasDirectFeedthrough(0, 0));
  EXPECT_FALSE(diagram->HasDirectFeedthrough(1, 0));
  EXPECT_TRUE(diagram->HasDirectFeedthrough(1, 1));
  EXPECT_FALSE(diagram->HasDirectFeedthrough(0, 1));
}

// A Build that fails inside the diagram (an input left unconnected) gives the systems back; the builder's
// lookups stay right: the input can be connected then, a second connection to it is refused, and the
// mended diagram builds and runs.
TEST(DiagramBuilderTest, ABuilderMendedAfterAFailedBuildKeepsItsLookups) {
  DiagramBuilder builder;
  auto* x = builder.AddNamedSystem("x", std::make_unique<test::Accumulate>(1));
  auto* gain = builder.AddNamedSystem("gain", std::make_unique<test::Scale>(1, -1.0));
  builder.Connect(x->get_output_port(0), gain->get_input_port(0));
  EXPECT_THROW(builder.Build("loop"), std::invalid_argument);  // x's input "u" is not connected
  builder.Connect(gain->get_output_port(0), x->get_input_port(0));
  EXPECT_THAT([&] { builder.Connect(x->get_output_port(0), gain->get_input_port(0)); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("is already connected to output port 'y' of system 'x'")));
  const auto diagram = builder.Build("loop");
  EXPECT_NEAR(DecayOverOneMillisecond(*diagram), std::exp(-1e-3), 1e-13);
}

TEST(DiagramBuilderTest, TypeMismatchOfUntypedPortsFailsAtConnect) {
  DiagramBuilder builder;
  auto* namer = builder.AddNamedSystem("namer", std::make_unique<test::Namer>());
  auto* sink = builder.AddNamedSystem("sink", std::make_unique<test::IntSink>());
  const OutputPortBase& out = namer->get_output_port(0);
  const InputPortBase& in = sink->get_input_port(0);
  EXPECT_THAT([&] { builder.Connect(out, in); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("type mismatch"), HasSubstr("output port 'label' of system 'namer'"),
                                                         HasSubstr("input port 'count' of system 'sink'"), HasSubstr("int"))));
}

TEST(DiagramBuilderTest, SizeMismatchNamesBothPortsAndSizes) {
  DiagramBuilder builder;
  auto* a = builder.AddNamedSystem("a", std::make_unique<test::Scale>(2, 1.0));
  auto* b = builder.AddNamedSystem("b", std::make_unique<test::Scale>(3, 1.0));
  EXPECT_THAT([&] { builder.Connect(a->get_output_port(0), b->get_input_port(0)); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("size mismatch"), HasSubstr("'y' of system 'a' has size 2"),
                                                         HasSubstr("'u' of system 'b' has size 3"))));
}

TEST(DiagramBuilderTest, InputConnectedTwice) {
  DiagramBuilder builder;
  auto* a = builder.AddNamedSystem("a", std::make_unique<test::Clock>());
  auto* b = builder.AddNamedSystem("b", std::make_unique<test::Clock>());
  auto* s = builder.AddNamedSystem("s", std::make_unique<test::Scale>(1, 1.0));
  builder.Connect(a->get_output_port(0), s->get_input_port(0));
  EXPECT_THAT([&] { builder.Connect(b->get_output_port(0), s->get_input_port(0)); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("input port 'u' of system 's' is already connected"),
                                                         HasSubstr("output port 'clock' of system 'a'"))));
}

TEST(DiagramBuilderTest, SystemNotAddedToThisBuilder) {
  DiagramBuilder builder;
  test::Clock stranger;
  stranger.set_name("stranger");
  auto* s = builder.AddNamedSystem("s", std::make_unique<test::Scale>(1, 1.0));
  EXPECT_THAT([&] { builder.Connect(stranger.get_output_port(0), s->get_input_port(0)); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("'stranger'"), HasSubstr("not added to this builder"))));
}

TEST(DiagramBuilderTest, DuplicateNames) {
  DiagramBuilder builder;
  builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  EXPECT_THAT([&] { builder.Build("d"); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("duplicate system name 'clock'"), HasSubstr("'d'"))));
}

// '/' separates the names of a path in messages (axis_x/sensor): a name with one would read as two. The
// builder keeps its systems, to rename and build again.
TEST(DiagramBuilderTest, ANameWithASlashIsRefused) {
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("axis_x/clock", std::make_unique<test::Clock>());
  EXPECT_THAT([&] { builder.Build("d"); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("DiagramBuilder::Build('d'): system name 'axis_x/clock' contains '/'")));
  clock->set_name("axis_x_clock");
  EXPECT_EQ(builder.Build("d")->leaves()[0].path, "axis_x_clock");
}

TEST(DiagramBuilderTest, UnnamedSystemsGetUniqueNames) {
  DiagramBuilder builder;
  auto* a = builder.AddSystem<test::Clock>();
  auto* b = builder.AddSystem<test::Clock>();
  EXPECT_EQ(a->get_name(), "clock_0");
  EXPECT_EQ(b->get_name(), "clock_1");
  EXPECT_NO_THROW(builder.Build());
}

TEST(DiagramBuilderTest, UnconnectedInputIsRejectedUnlessOptional) {
  DiagramBuilder builder;
  builder.AddNamedSystem("scale", std::make_unique<test::Scale>(1, 1.0));
  builder.AddNamedSystem("osc", std::make_unique<test::Oscillator>(1.0));  // its "force" input is optional
  EXPECT_THAT([&] { builder.Build("d"); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("input port 'u' of system 'scale' is not connected"),
                                                         ::testing::Not(HasSubstr("force")))));
}

TEST(DiagramBuilderTest, AlgebraicLoopIsPrintedPortByPort) {
  DiagramBuilder builder;
  auto* a = builder.AddNamedSystem("a", std::make_unique<test::Scale>(1, 2.0));
  auto* b = builder.AddNamedSystem("b", std::make_unique<test::Scale>(1, 3.0));
  builder.Connect(a->get_output_port(0), b->get_input_port(0));
  builder.Connect(b->get_output_port(0), a->get_input_port(0));
  EXPECT_THAT([&] { builder.Build("loop"); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("algebraic loop: 'a' output 'y' -> 'b' input 'u' -> 'b' output 'y' -> 'a' input 'u' -> 'a' output 'y'")));
}

TEST(DiagramBuilderTest, FeedbackThroughStateIsNoLoop) {
  DiagramBuilder builder;
  auto* gain = builder.AddNamedSystem("gain", std::make_unique<test::Scale>(1, -1.0));
  auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<test::Accumulate>(1));
  builder.Connect(gain->get_output_port(0), integrator->get_input_port(0));
  builder.Connect(integrator->get_output_port(0), gain->get_input_port(0));
  auto diagram = builder.Build();
  EXPECT_EQ(diagram->num_continuous_states(), 1);
  // The integrator's output comes first: the gain waits for it.
  ASSERT_EQ(diagram->evaluation_order().size(), 2u);
  EXPECT_EQ(diagram->evaluation_order()[0], std::make_pair(1, 0));
}

TEST(DiagramBuilderTest, DerivativesComputeOnlyWhatReachesState) {
  // clock -> scale_a -> integrator (has state); clock -> scale_b -> (nothing with state).
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  auto* a = builder.AddNamedSystem("a", std::make_unique<test::Scale>(1, 2.0));
  auto* b = builder.AddNamedSystem("b", std::make_unique<test::Scale>(1, 3.0));
  auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<test::Accumulate>(1));
  builder.Connect(clock->get_output_port(0), a->get_input_port(0));
  builder.Connect(clock->get_output_port(0), b->get_input_port(0));
  builder.Connect(a->get_output_port(0), integrator->get_input_port(0));
  builder.ExportOutput(b->get_output_port(0), "b");
  auto diagram = builder.Build();
  EXPECT_EQ(diagram->evaluation_order().size(), 4u);
  const auto& needed = diagram->derivative_evaluation_order();
  ASSERT_EQ(needed.size(), 2u);  // clock and a; neither b nor the integrator's own output
  EXPECT_EQ(needed[0], std::make_pair(0, 0));
  EXPECT_EQ(needed[1], std::make_pair(1, 0));
  auto context = diagram->CreateDefaultContext();
  context->SetTime(1.5);
  Eigen::VectorXd xdot(1);
  diagram->CalcTimeDerivatives(*context, xdot);
  EXPECT_DOUBLE_EQ(xdot[0], 3.0);
  EXPECT_DOUBLE_EQ(diagram->EvalVectorOutput(*context, 0)[0], 4.5);
}

TEST(DiagramTest, OutputGroupIsComputedOncePerEvaluationWhereItsFirstNeededPortIsDue) {
  // clock -> powers; only the group's second port feeds state, and also an exported output.
  for (const bool member : {false, true}) {
    SCOPED_TRACE(member ? "member" : "function");
    int calls = 0;
    DiagramBuilder builder;
    auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
    auto* powers = builder.AddNamedSystem("powers", std::make_unique<test::Powers>(&calls, member));
    auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<test::Accumulate>(2));
    builder.Connect(clock->get_output_port(0), powers->get_input_port(0));
    builder.Connect(powers->get_output_port(1), integrator->get_input_port(0));
    builder.ExportOutput(powers->get_output_port(0), "sum");
    auto diagram = builder.Build();
    // The order lists every port; the derivative order the ones that reach state.
    EXPECT_EQ(diagram->evaluation_order().size(), 4u);
    ASSERT_EQ(diagram->derivative_evaluation_order().size(), 2u);
    EXPECT_EQ(diagram->derivative_evaluation_order()[1], std::make_pair(1, 1));
    auto context = diagram->CreateDefaultContext();
    context->SetTime(2.0);
    Eigen::VectorXd xdot(2);
    diagram->CalcTimeDerivatives(*context, xdot);
    EXPECT_EQ(xdot, Eigen::Vector2d(4.0, 8.0));
    EXPECT_EQ(calls, 1);
    context->SetTime(3.0);
    diagram->EvalAllOutputs(*context);  // both ports: still one call
    EXPECT_EQ(calls, 2);
    EXPECT_EQ(diagram->EvalVectorOutput(*context, 0)[0], 6.0);
    EXPECT_EQ(calls, 2);
  }
}

TEST(DiagramBuilderTest, ExportedPortsAndFeedthrough) {
  DiagramBuilder builder;
  auto* gain = builder.AddNamedSystem("gain", std::make_unique<test::Scale>(1, 4.0));
  auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<test::Accumulate>(1));
  builder.Connect(gain->get_output_port(0), integrator->get_input_port(0));
  builder.ExportInput(gain->get_input_port(0), "in");
  builder.ExportOutput(gain->get_output_port(0), "scaled");
  builder.ExportOutput(integrator->get_output_port(0), "integral");
  auto diagram = builder.Build("d");
  EXPECT_TRUE(diagram->HasDirectFeedthrough(0, 0));
  EXPECT_FALSE(diagram->HasDirectFeedthrough(0, 1));
  auto context = diagram->CreateDefaultContext();
  context->FixInputPortValue(0, Eigen::VectorXd::Constant(1, 0.5));
  EXPECT_DOUBLE_EQ(diagram->EvalVectorOutput(*context, 0)[0], 2.0);
  // The diagram's state is the integrator's, seen without copying.
  diagram->GetMutableSubsystemContext(*integrator, *context).get_mutable_continuous_state()[0] = 3.0;
  EXPECT_DOUBLE_EQ(context->get_continuous_state()[0], 3.0);
  EXPECT_DOUBLE_EQ(diagram->EvalVectorOutput(*context, 1)[0], 3.0);
  Eigen::VectorXd xdot(1);
  diagram->CalcTimeDerivatives(*context, xdot);
  EXPECT_DOUBLE_EQ(xdot[0], 2.0);
}

// One diagram input feeding two blocks (a controller and a monitor reading one signal) needed a pass-through
// block: an exported input fed one port (a user review). ConnectInput feeds another from it: the same
// input, feeding both, flat and nested, and its feedthrough is to both outputs. (A second ExportInput under
// the name stays refused: two ports' default names collide easily, and would merge silently.)
TEST(DiagramBuilderTest, ConnectInputFeedsASecondPortFromAnExportedInput) {
  const auto make_inner = [] {
    DiagramBuilder inner;
    auto* twice = inner.AddNamedSystem("twice", std::make_unique<test::Scale>(1, 2.0));
    auto* thrice = inner.AddNamedSystem("thrice", std::make_unique<test::Scale>(1, 3.0));
    EXPECT_EQ(inner.ExportInput(twice->get_input_port(0), "x"), 0);
    EXPECT_THAT([&] { inner.ExportInput(thrice->get_input_port(0), "x"); },
                ThrowsMessage<std::invalid_argument>(HasSubstr("use ConnectInput(\"x\", port)")));
    inner.ConnectInput("x", thrice->get_input_port(0));
    inner.ExportOutput(twice->get_output_port(0), "2x");
    inner.ExportOutput(thrice->get_output_port(0), "3x");
    return inner.Build("inner");
  };
  auto inner = make_inner();
  ASSERT_EQ(inner->num_input_ports(), 1);
  EXPECT_TRUE(inner->HasDirectFeedthrough(0, 0));
  EXPECT_TRUE(inner->HasDirectFeedthrough(0, 1));
  auto context = inner->CreateDefaultContext();
  context->FixInputPortValue(0, Eigen::VectorXd::Constant(1, 0.5));
  EXPECT_EQ(inner->EvalVectorOutput(*context, 0)[0], 1.0);
  EXPECT_EQ(inner->EvalVectorOutput(*context, 1)[0], 1.5);
  EXPECT_THAT(inner->ToDot(), AllOf(HasSubstr("in0 -> L0:i0;"), HasSubstr("in0 -> L1:i0;")));

  DiagramBuilder outer;
  auto* source = outer.AddNamedSystem("clock", std::make_unique<test::Clock>());
  auto* sub = outer.AddSystem(make_inner());
  outer.Connect(source->get_output_port(0), sub->get_input_port(0));
  outer.ExportOutput(sub->get_output_port(0), "2t");
  outer.ExportOutput(sub->get_output_port(1), "3t");
  auto diagram = outer.Build("outer");
  auto outer_context = diagram->CreateDefaultContext();
  outer_context->SetTime(2.0);
  EXPECT_EQ(diagram->EvalVectorOutput(*outer_context, 0)[0], 4.0);
  EXPECT_EQ(diagram->EvalVectorOutput(*outer_context, 1)[0], 6.0);
  // Left unconnected it is refused, like any required input.
  DiagramBuilder open;
  open.AddSystem(make_inner());
  EXPECT_THAT([&] { open.Build("open"); }, ThrowsMessage<std::invalid_argument>(HasSubstr("is not connected")));
  // Optional only if every port it feeds is: two oscillators' optional forces, then one with a gain's input.
  for (const bool with_required : {false, true}) {
    DiagramBuilder both;
    auto* first = both.AddNamedSystem("first", std::make_unique<test::Oscillator>(1.0));
    auto* second = both.AddNamedSystem("second", std::make_unique<test::Oscillator>(2.0));
    EXPECT_EQ(both.ExportInput(first->get_input_port(0), "force"), 0);
    both.ConnectInput("force", second->get_input_port(0));
    if (with_required) {
      auto* gain = both.AddNamedSystem("gain", std::make_unique<test::Scale>(1, 1.0));
      both.ConnectInput(0, gain->get_input_port(0));  // by index
    }
    EXPECT_EQ(both.Build("forces")->get_input_port(0).is_optional(), !with_required);
  }
}

// ẍ = −ω² x from two integrators and a gain, either flat or with {gain, velocity integrator} nested.
std::unique_ptr<Diagram> OscillatorDiagram(bool nested, double omega) {
  DiagramBuilder builder;
  const System* position = nullptr;
  if (nested) {
    DiagramBuilder inner;
    auto* gain = inner.AddNamedSystem("gain", std::make_unique<test::Scale>(1, -omega * omega));
    auto* velocity = inner.AddNamedSystem("velocity", std::make_unique<test::Accumulate>(1));
    inner.Connect(gain->get_output_port(0), velocity->get_input_port(0));
    inner.ExportInput(gain->get_input_port(0), "x");
    inner.ExportOutput(velocity->get_output_port(0), "v");
    auto* sub = builder.AddSystem(inner.Build("acceleration"));
    auto* pos = builder.AddNamedSystem("position", std::make_unique<test::Accumulate>(1));
    builder.Connect(sub->get_output_port(0), pos->get_input_port(0));
    builder.Connect(pos->get_output_port(0), sub->get_input_port(0));
    position = pos;
  } else {
    auto* gain = builder.AddNamedSystem("gain", std::make_unique<test::Scale>(1, -omega * omega));
    auto* velocity = builder.AddNamedSystem("velocity", std::make_unique<test::Accumulate>(1));
    auto* pos = builder.AddNamedSystem("position", std::make_unique<test::Accumulate>(1));
    builder.Connect(gain->get_output_port(0), velocity->get_input_port(0));
    builder.Connect(velocity->get_output_port(0), pos->get_input_port(0));
    builder.Connect(pos->get_output_port(0), gain->get_input_port(0));
    position = pos;
  }
  builder.ExportOutput(position->get_output_port(0), "x");
  return builder.Build(nested ? "nested" : "flat");
}

TEST(DiagramTest, NestedDiagramGivesTheSameResultAsTheFlatOne) {
  const double omega = 2.0;
  Eigen::Vector2d final_state[2];
  for (int nested = 0; nested < 2; ++nested) {
    auto diagram = OscillatorDiagram(nested == 1, omega);
    Simulator simulator(*diagram);
    // State order is [velocity, position] in both.
    simulator.get_mutable_context().SetContinuousState(Eigen::Vector2d(0.0, 1.0));
    simulator.AdvanceTo(3.0);
    final_state[nested] = simulator.get_context().get_continuous_state();
  }
  EXPECT_EQ(final_state[0], final_state[1]);
  EXPECT_NEAR(final_state[0][1], std::cos(omega * 3.0), 1e-9);
  EXPECT_NEAR(final_state[0][0], -omega * std::sin(omega * 3.0), 1e-9);
}

TEST(DiagramTest, NestedDiagramOutputsEvaluateThroughTheirSubcontext) {
  // inner: a clock whose output is exported as "t"; outer: inner -> scale by 2, exported as "twice".
  DiagramBuilder inner_builder;
  auto* clock = inner_builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  inner_builder.ExportOutput(clock->get_output_port(0), "t");
  auto inner_owned = inner_builder.Build("inner");
  const Diagram* inner = inner_owned.get();
  DiagramBuilder outer_builder;
  outer_builder.AddSystem(std::move(inner_owned));
  auto* scale = outer_builder.AddNamedSystem("scale", std::make_unique<test::Scale>(1, 2.0));
  outer_builder.Connect(inner->get_output_port(0), scale->get_input_port(0));
  outer_builder.ExportOutput(scale->get_output_port(0), "twice");
  auto outer = outer_builder.Build("outer");
  auto context = outer->CreateDefaultContext();
  context->SetTime(0.75);
  // Asked first through the nested diagram's own subcontext (this dereferenced a null output before).
  const Context& inner_context = outer->GetSubsystemContext(*inner, *context);
  EXPECT_EQ(inner->EvalVectorOutput(inner_context, 0)[0], 0.75);
  EXPECT_EQ(outer->EvalVectorOutput(*context, 0)[0], 1.5);
  context->SetTime(2.0);
  EXPECT_EQ(inner->EvalVectorOutput(inner_context, 0)[0], 2.0);
}

// y = 3 u, reading u through the public InputPort::Eval in its own function, as Drake's blocks are written.
class EvalTriple final : public LeafSystem {
 public:
  EvalTriple() {
    u_ = &DeclareVectorInputPort("u", 1);
    DeclareVectorOutputPort("y", 1, [this](const Context& c, Eigen::VectorXd* y) { *y = 3.0 * u_->Eval(c); });
  }
  const InputPort<Eigen::VectorXd>& u() const { return *u_; }

 private:
  const InputPort<Eigen::VectorXd>* u_;
};

// A review found that InputPort::Eval on a subsystem's context read its source's stored value: the one from
// before a change of the state, or a never-evaluated context's zeros. It brings the diagram up to date
// first, as EvalOutput does; inside a block's own function (the sweep, the derivatives) it reads the value as
// the evaluation left it, without running the evaluation inside itself.
TEST(DiagramTest, InputPortEvalOnASubsystemContextSeesTheCurrentState) {
  DiagramBuilder builder;
  auto* decay = builder.AddNamedSystem("decay", std::make_unique<test::Decay>(1.0));
  auto* triple = builder.AddNamedSystem("triple", std::make_unique<EvalTriple>());
  auto* sum = builder.AddNamedSystem("sum", std::make_unique<test::Accumulate>(1));
  builder.Connect(decay->get_output_port(0), triple->get_input_port(0));
  builder.Connect(triple->get_output_port(0), sum->get_input_port(0));
  auto diagram = builder.Build();
  auto context = diagram->CreateDefaultContext();
  Context& decay_context = diagram->GetMutableSubsystemContext(*decay, *context);
  const Context& triple_context = diagram->GetSubsystemContext(*triple, *context);
  decay_context.SetContinuousState(Eigen::VectorXd::Constant(1, 5.0));
  EXPECT_EQ(triple->u().Eval(triple_context)[0], 5.0);  // never evaluated before: it read 0
  decay_context.SetContinuousState(Eigen::VectorXd::Constant(1, 7.0));
  EXPECT_EQ(triple->u().Eval(triple_context)[0], 7.0);  // it read 5
  EXPECT_EQ(triple->EvalVectorOutput(triple_context, 0)[0], 21.0);
  // Simulated: ẋ_sum = 3 e^{-t}, so x_sum(1) = 3 (1 − e^{-1}); the output's own Eval ran inside each sweep.
  Simulator simulator(*diagram);
  simulator.AdvanceTo(1.0);
  const double x = diagram->GetSubsystemContext(*sum, simulator.get_context()).get_continuous_state()[0];
  EXPECT_NEAR(x, 3.0 * (1.0 - std::exp(-1.0)), 1e-12);
}

TEST(DiagramTest, FixingAnInputTheDiagramFeedsIsRefusedInTheSubcontext) {
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  auto* fed = builder.AddNamedSystem("fed", std::make_unique<test::Scale>(1, 1.0));
  auto* exported = builder.AddNamedSystem("exported", std::make_unique<test::Scale>(1, 1.0));
  auto* oscillator = builder.AddNamedSystem("oscillator", std::make_unique<test::Oscillator>(1.0));
  builder.Connect(clock->get_output_port(0), fed->get_input_port(0));
  builder.ExportInput(exported->get_input_port(0), "command");
  auto diagram = builder.Build("plant");
  auto context = diagram->CreateDefaultContext();
  const Eigen::VectorXd one = Eigen::VectorXd::Ones(1);
  // A connected input: the fixed value would silently replace the connection.
  EXPECT_THAT([&] { diagram->GetMutableSubsystemContext(*fed, *context).FixInputPortValue(0, one); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("cannot fix input port 'u' of system 'fed'"),
                                                         HasSubstr("diagram 'plant' connects it to 'clock' output 'clock'"))));
  // An exported input is fixed on the diagram's context.
  EXPECT_THAT([&] { diagram->GetMutableSubsystemContext(*exported, *context).FixInputPortValue(0, one); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("it is fed by input 'command' of diagram 'plant'")));
  // The connection still holds: fed's y is the clock's time.
  context->FixInputPortValue(0, one);
  context->SetTime(0.5);
  EXPECT_EQ(fed->EvalVectorOutput(diagram->GetSubsystemContext(*fed, *context), 0)[0], 0.5);
  // An optional input left unconnected is fixed in the subcontext: that is how it gets a value. The
  // oscillator's force enters its acceleration: ẍ = −x + force = −1 + 3 at x = 1.
  diagram->GetMutableSubsystemContext(*oscillator, *context).FixInputPortValue(0, Eigen::VectorXd::Constant(1, 3.0));
  Eigen::VectorXd xdot(diagram->num_continuous_states());
  diagram->CalcTimeDerivatives(*context, xdot);
  EXPECT_EQ(xdot[1], 2.0);
}

TEST(DiagramTest, NestedLeavesAreNamedByPath) {
  auto diagram = OscillatorDiagram(true, 1.0);
  ASSERT_EQ(diagram->leaves().size(), 3u);
  EXPECT_EQ(diagram->leaves()[0].path, "acceleration/gain");
  EXPECT_EQ(diagram->leaves()[2].path, "position");
}

// Two instances of one sub-diagram: a failure and a stop name the leaf by its path, as leaves() does (they
// named 'sensor' and 'stopper', which both instances have).
class Sensor final : public LeafSystem {
 public:
  Sensor(double t_bad, double t_stop) {
    DeclareVectorOutputPort(
        "y", 1, [t_bad](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_time() >= t_bad ? NAN : 1.0; },
        std::vector<int>{});
    DeclarePerStepPublishEvent([t_stop](Context& c) {
      return c.get_time() >= t_stop ? EventStatus::ReachedTermination("enough") : EventStatus::Succeeded();
    });
  }
};

std::unique_ptr<Diagram> Axis(const std::string& name, double t_bad, double t_stop) {
  DiagramBuilder builder;
  auto* sensor = builder.AddNamedSystem("sensor", std::make_unique<Sensor>(t_bad, t_stop));
  auto* integral = builder.AddNamedSystem("integral", std::make_unique<test::Accumulate>(1));
  builder.Connect(sensor->get_output_port(0), integral->get_input_port(0));
  return builder.Build(name);
}

TEST(DiagramTest, MessagesNameANestedLeafByItsPath) {
  {
    DiagramBuilder builder;
    builder.AddSystem(Axis("axis_x", 10.0, 10.0));
    const Diagram* y = builder.AddSystem(Axis("axis_y", 0.5, 10.0));
    auto robot = builder.Build("robot");
    EXPECT_EQ(y->leaves()[0].system->GetDescription(), "axis_y/sensor");
    EXPECT_EQ(robot->leaves()[2].path, "axis_y/sensor");
    Simulator simulator(*robot);
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
                ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("system 'axis_y/sensor' output port 'y' entry 0 is nan"),
                                                        HasSubstr("t = 0.5"))));
  }
  {
    DiagramBuilder builder;
    builder.AddSystem(Axis("axis_x", 10.0, 0.25));
    builder.AddSystem(Axis("axis_y", 10.0, 0.5));
    auto robot = builder.Build("robot");
    Simulator simulator(*robot);
    const SimulatorStatus status = simulator.AdvanceTo(1.0);
    EXPECT_TRUE(status.reached_termination());
    EXPECT_EQ(status.system, "axis_x/sensor");
    EXPECT_NEAR(status.time, 0.25, 1e-12);
  }
  // Nested once more, the path grows by the outer name; on its own a leaf is its name, or its type.
  DiagramBuilder outer;
  DiagramBuilder inner;
  inner.AddSystem(Axis("axis_x", 10.0, 10.0));
  const Diagram* robot = outer.AddSystem(inner.Build("robot"));
  auto world = outer.Build("world");
  EXPECT_EQ(robot->leaves()[0].system->GetDescription(), "robot/axis_x/sensor");
  EXPECT_EQ(world->leaves()[0].path, "robot/axis_x/sensor");
  // A nested diagram's own messages name it by its path too.
  EXPECT_THAT([&] { robot->GetSubsystemByName("axis_z"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("diagram 'robot' has no subsystem named 'axis_z'")));
  const auto& axis = static_cast<const Diagram&>(robot->GetSubsystemByName("axis_x"));
  EXPECT_THAT([&] { axis.GetSubsystemByName("sensr"); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("diagram 'robot/axis_x' has no subsystem named 'sensr'")));
  Sensor alone(10.0, 0.0);
  EXPECT_EQ(alone.GetDescription(), "<unnamed kappa::(anonymous namespace)::Sensor>");
  Simulator simulator(alone);
  EXPECT_EQ(simulator.AdvanceTo(1.0).system, "<unnamed kappa::(anonymous namespace)::Sensor>");
  // A class declared in a function (a test, a lambda) is named by its own name, not the function's scope.
  struct LocalBlock : LeafSystem {
    struct Inner : LeafSystem {};
  };
  const auto in_lambda = [] {
    struct InLambda : LeafSystem {};
    return InLambda().GetDescription();
  };
  EXPECT_EQ(LocalBlock().GetDescription(), "<unnamed LocalBlock>");
  EXPECT_EQ(LocalBlock::Inner().GetDescription(), "<unnamed LocalBlock::Inner>");
  EXPECT_EQ(in_lambda(), "<unnamed InLambda>");
  // Names as the demangler prints them (a class local to main has no parameter list; operators are no brackets).
  const std::pair<const char*, const char*> names[] = {
      {"main::{lambda()#13}::operator()() const::Relay", "Relay"},
      {"main::Local", "Local"},
      {"main::Local::Inner", "Local::Inner"},
      {"S::cref() const &::InCRef", "InCRef"},
      {"S::run(int) const volatile &&::Local", "Local"},
      {"Foo<int>::operator<(Foo<int> const&) const::Cmp", "Cmp"},
      {"Bar::operator->() const::Arrow", "Arrow"},
      {"kappa::(anonymous namespace)::Sensor", "kappa::(anonymous namespace)::Sensor"},
      {"kappa::systems::Gain", "kappa::systems::Gain"},
      {"Holder<std::function<void (int)>>", "Holder<std::function<void (int)>>"},
      {"Holder<f()::Local>", "Holder<f()::Local>"},
      {"", ""},
      {"operator", "operator"},
      {"x::", "x::"},
  };
  for (const auto& [demangled, shown] : names) EXPECT_EQ(WithoutFunctionScopes(demangled), shown) << demangled;
}

TEST(DiagramTest, AlgebraicLoopThroughANestedDiagramIsFound) {
  DiagramBuilder inner;
  auto* g = inner.AddNamedSystem("g", std::make_unique<test::Scale>(1, 2.0));
  inner.ExportInput(g->get_input_port(0), "in");
  inner.ExportOutput(g->get_output_port(0), "out");
  DiagramBuilder outer;
  auto* sub = outer.AddSystem(inner.Build("sub"));
  auto* h = outer.AddNamedSystem("h", std::make_unique<test::Scale>(1, 3.0));
  outer.Connect(sub->get_output_port(0), h->get_input_port(0));
  outer.Connect(h->get_output_port(0), sub->get_input_port(0));
  EXPECT_THAT([&] { outer.Build("outer"); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("algebraic loop"), HasSubstr("'sub/g' output 'y'"),
                                                         HasSubstr("'h' input 'u'"))));
}

TEST(DiagramTest, ToDotListsPortsAndConnections) {
  auto diagram = OscillatorDiagram(true, 1.0);
  const std::string dot = diagram->ToDot();
  EXPECT_THAT(dot, HasSubstr("digraph \"nested\""));
  EXPECT_THAT(dot, HasSubstr("subgraph cluster_0"));
  EXPECT_THAT(dot, HasSubstr("L0 [shape=plaintext, label=<<TABLE BORDER=\"1\" CELLBORDER=\"0\" CELLSPACING=\"0\" "
                             "CELLPADDING=\"0\"><TR><TD><TABLE BORDER=\"0\" CELLBORDER=\"1\" CELLSPACING=\"0\"><TR>"
                             "<TD PORT=\"i0\">u</TD></TR></TABLE></TD><TD CELLPADDING=\"4\">gain</TD><TD><TABLE "
                             "BORDER=\"0\" CELLBORDER=\"1\" CELLSPACING=\"0\"><TR><TD PORT=\"o0\">y</TD></TR></TABLE>"
                             "</TD></TR></TABLE>>];"));
  EXPECT_THAT(dot, HasSubstr("L0:o0 -> L1:i0;"));  // gain -> velocity
  EXPECT_THAT(dot, HasSubstr("L1:o0 -> L2:i0;"));  // velocity -> position
  EXPECT_THAT(dot, HasSubstr("L2:o0 -> L0:i0;"));  // position -> gain
  EXPECT_THAT(dot, HasSubstr("L2:o0 -> out0;"));
}

// Graphviz drew neither of these: a diagram nested two deep shared its cluster's name with its parent,
// and record-shaped nodes on one rank inside a cluster lost an edge ("lost L1 L3 edge").
TEST(DiagramTest, ToDotOfADiagramNestedTwoDeepIsDrawnByGraphviz) {
  DiagramBuilder plant;
  auto* velocity = plant.AddNamedSystem("vel_int", std::make_unique<test::Accumulate>(1));
  auto* position = plant.AddNamedSystem("pos_int", std::make_unique<test::Accumulate>(1));
  plant.Connect(velocity->get_output_port(0), position->get_input_port(0));
  plant.ExportInput(velocity->get_input_port(0), "u");
  plant.ExportOutput(position->get_output_port(0), "x");
  plant.ExportOutput(velocity->get_output_port(0), "v");
  DiagramBuilder loop;
  auto* arm = loop.AddSystem(plant.Build("plant"));
  auto* gain = loop.AddNamedSystem("pd <&> \"gain\"", std::make_unique<test::Scale>(1, -1.0));
  auto* sum = loop.AddNamedSystem("sum", std::make_unique<test::Scale>(1, 1.0));
  loop.Connect(arm->get_output_port(0), gain->get_input_port(0));
  loop.Connect(gain->get_output_port(0), sum->get_input_port(0));
  loop.Connect(sum->get_output_port(0), arm->get_input_port(0));
  loop.ExportOutput(arm->get_output_port(1), "v");
  DiagramBuilder top;
  auto* inner = top.AddSystem(loop.Build("loop"));
  auto* log = top.AddNamedSystem("log", std::make_unique<test::Scale>(1, 1.0));
  top.Connect(inner->get_output_port(0), log->get_input_port(0));
  const std::string dot = top.Build("top")->ToDot();
  EXPECT_THAT(dot, HasSubstr("subgraph cluster_0 {"));
  EXPECT_THAT(dot, HasSubstr("subgraph cluster_0_0 {"));  // the plant inside the loop
  EXPECT_THAT(dot, HasSubstr(">pd &lt;&amp;&gt; &quot;gain&quot;</TD>"));
  const fs::path file = fs::temp_directory_path() / fmt::format("kappa_nested_{}.dot", ::getpid());
  std::ofstream(file) << dot;
  const test_support::Outcome drawn = test_support::RunCommand("dot -Tsvg -o /dev/null '" + file.string() + "'");
  fs::remove(file);
  EXPECT_EQ(drawn.exit_code, 0) << drawn.output << dot;
  EXPECT_THAT(drawn.output, ::testing::Not(HasSubstr("lost"))) << drawn.output;
}

TEST(DiagramTest, ToDotSubgraphPrefixesEveryNodeSoThatTwoDiagramsShareAGraph) {
  auto diagram = OscillatorDiagram(true, 1.0);
  const std::string a = diagram->ToDotSubgraph("a", "first \"loop\"");
  const std::string b = diagram->ToDotSubgraph("b_2", "second");
  EXPECT_THAT(a, HasSubstr("subgraph cluster_a {"));
  EXPECT_THAT(a, HasSubstr("label=\"first \\\"loop\\\"\";"));
  EXPECT_THAT(a, HasSubstr("subgraph cluster_a_0 {"));  // the nested diagram
  EXPECT_THAT(a, HasSubstr("a_L0 [shape=plaintext, label=<<TABLE"));
  EXPECT_THAT(a, HasSubstr("a_L0:o0 -> a_L1:i0;"));
  EXPECT_THAT(a, HasSubstr("a_L2:o0 -> a_out0;"));
  EXPECT_THAT(b, HasSubstr("b_2_L2:o0 -> b_2_L0:i0;"));
  // No node of one is named like a node of the other: every name in an edge or node line carries its prefix.
  for (const auto& [text, prefix] : {std::pair{a, std::string("a_")}, std::pair{b, std::string("b_2_")}}) {
    std::istringstream lines(text);
    std::string line;
    while (std::getline(lines, line)) {
      if (line.find("->") == std::string::npos && line.find("[") == std::string::npos) continue;
      const auto first = line.find_first_not_of(' ');
      EXPECT_EQ(line.compare(first, prefix.size(), prefix), 0) << line;
      const auto arrow = line.find("-> ");
      if (arrow != std::string::npos) {
        EXPECT_EQ(line.compare(arrow + 3, prefix.size(), prefix), 0) << line;
      }
    }
  }
}

TEST(DiagramTest, AbstractValuesFlowThroughConnections) {
  DiagramBuilder builder;
  auto* namer = builder.AddNamedSystem("namer", std::make_unique<test::Namer>());
  auto* measurer = builder.AddNamedSystem("measurer", std::make_unique<test::Measurer>());
  builder.Connect(namer->label(), measurer->label());
  builder.ExportOutput(measurer->get_output_port(0), "length");
  auto diagram = builder.Build();
  auto context = diagram->CreateDefaultContext();
  EXPECT_DOUBLE_EQ(diagram->EvalVectorOutput(*context, 0)[0], 5.0);
}

}  // namespace
}  // namespace kappa
