// Outputs declared independent of the continuous state (LeafSystem::DeclareOutputIndependentOfContinuousState)
// are computed once per distinct time, and again whenever anything they may read changes.

#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "tests/framework/test_systems.h"

namespace kappa {
namespace {

using test::Accumulate;
using test::CountingClock;

struct ClockLoop {
  std::unique_ptr<Diagram> diagram;
  int calls = 0;
};

// clock → accumulator: x(t) = g·[1 − cos t, t²/2].
std::unique_ptr<ClockLoop> MakeClockLoop(bool independent) {
  auto loop = std::make_unique<ClockLoop>();
  DiagramBuilder b;
  auto* clock = b.AddNamedSystem("clock", std::make_unique<CountingClock>(independent, &loop->calls));
  auto* sum = b.AddNamedSystem("sum", std::make_unique<Accumulate>(2));
  b.Connect(clock->get_output_port(0), sum->get_input_port(0));
  loop->diagram = b.Build();
  return loop;
}

// A simulator of `diagram` run with rk4 at step h to t_final.
std::unique_ptr<Simulator> RunRk4(const Diagram& diagram, double h, double t_final) {
  auto sim = std::make_unique<Simulator>(diagram);
  IntegratorConfig config;
  config.fixed_step = h;
  sim->set_integrator(MakeIntegrator("rk4", config));
  sim->AdvanceTo(t_final);
  return sim;
}

TEST(OutputReuseTest, Rk4ComputesASourceOncePerDistinctTime) {
  auto reused = MakeClockLoop(true);
  auto plain = MakeClockLoop(false);
  const Eigen::VectorXd x = RunRk4(*reused->diagram, 0.01, 1.0)->get_context().get_continuous_state();
  const Eigen::VectorXd x_plain = RunRk4(*plain->diagram, 0.01, 1.0)->get_context().get_continuous_state();
  // 100 steps of rk4 evaluate at t, t + h/2 (twice) and t + h; t + h starts the next step. With the start
  // at t = 0, that is 1 + 2·100 distinct times, against 4 evaluations per step for the plain output.
  EXPECT_EQ(reused->calls, 201);
  EXPECT_GE(plain->calls, 400);
  // The same numbers, to the last bit, and the known solution to rk4's accuracy.
  EXPECT_EQ(x, x_plain);
  EXPECT_NEAR(x[0], 1.0 - std::cos(1.0), 1e-10);
  EXPECT_NEAR(x[1], 0.5, 1e-14);
}

// A per-step handler that appends to its own abstract state (a logger, a monitor) changes nothing a source
// reads: the step's end and the next step's start still share one computation.
// CountingClock's output declared as DeclareVectorOutputPort<&S::Calc>, independent of the state only
// after the port: its reuse runner wraps the runner of the named member.
class NamedMemberClock final : public LeafSystem {
 public:
  explicit NamedMemberClock(int* calls) : calls_(calls) {
    const auto& y = DeclareVectorOutputPort<&NamedMemberClock::Calc>("y", 2, std::vector<int>{});
    DeclareOutputIndependentOfContinuousState(y);
  }

 private:
  void Calc(const Context& c, Eigen::VectorXd* out) const {
    ++*calls_;
    (*out)[0] = std::sin(c.get_time());
    (*out)[1] = c.get_time();
  }
  int* calls_;
};

TEST(OutputReuseTest, ANamedMemberOutputIsReusedToo) {
  int calls = 0;
  DiagramBuilder b;
  auto* clock = b.AddNamedSystem("clock", std::make_unique<NamedMemberClock>(&calls));
  auto* sum = b.AddNamedSystem("sum", std::make_unique<Accumulate>(2));
  b.Connect(clock->get_output_port(0), sum->get_input_port(0));
  auto diagram = b.Build();
  auto plain = MakeClockLoop(false);
  const Eigen::VectorXd x = RunRk4(*diagram, 0.01, 1.0)->get_context().get_continuous_state();
  EXPECT_EQ(calls, 201);  // as CountingClock's: once per distinct time
  EXPECT_EQ(x, RunRk4(*plain->diagram, 0.01, 1.0)->get_context().get_continuous_state());
}

TEST(OutputReuseTest, AnotherLeafsHandlerLeavesTheSourceReusable) {
  int calls = 0;
  DiagramBuilder b;
  auto* clock = b.AddNamedSystem("clock", std::make_unique<CountingClock>(true, &calls));
  auto* sum = b.AddNamedSystem("sum", std::make_unique<Accumulate>(2));
  auto* counter = b.AddNamedSystem("counter", std::make_unique<test::StepCounter>());
  b.Connect(clock->get_output_port(0), sum->get_input_port(0));
  auto diagram = b.Build();
  const auto sim = RunRk4(*diagram, 0.01, 1.0);
  EXPECT_EQ(diagram->GetSubsystemContext(*counter, sim->get_context()).get_abstract_state<int>(0), 101);
  EXPECT_EQ(calls, 201);
}

// A handler may take a mutable reference, evaluate an output, then write through the reference: the
// simulator invalidates the leaf's context after it, so the next stage at the same time does not reuse the
// value computed before the write. y = 0 until t = 0.5, then 1: x(1) = 0.5 (it was 0.4833 when the next
// step's first stage reused y = 0).
TEST(OutputReuseTest, AWriteAfterAnEvaluationInAHandlerIsSeen) {
  DiagramBuilder b;
  auto* held = b.AddNamedSystem("held", std::make_unique<test::HeldValue>(0.5));
  auto* sum = b.AddNamedSystem("sum", std::make_unique<Accumulate>(1));
  b.Connect(held->get_output_port(0), sum->get_input_port(0));
  auto diagram = b.Build();
  const auto sim = RunRk4(*diagram, 0.1, 1.0);
  EXPECT_NEAR(diagram->GetSubsystemContext(*sum, sim->get_context()).get_continuous_state()[0], 0.5, 1e-12);
}

TEST(OutputReuseTest, ParameterChangeAtTheSameTimeRecomputes) {
  int calls = 0;
  CountingClock clock(true, &calls);
  auto context = clock.CreateDefaultContext();
  context->SetTime(2.0);
  EXPECT_DOUBLE_EQ(clock.EvalVectorOutput(*context, 0)[1], 2.0);
  EXPECT_DOUBLE_EQ(clock.EvalVectorOutput(*context, 0)[1], 2.0);
  EXPECT_EQ(calls, 1);
  // Setting the time or the continuous state to what they were changes nothing the output reads.
  context->SetTime(2.0);
  clock.EvalVectorOutput(*context, 0);
  EXPECT_EQ(calls, 1);
  context->SetNumericParameter(0, Eigen::VectorXd::Constant(1, 3.0));
  EXPECT_DOUBLE_EQ(clock.EvalVectorOutput(*context, 0)[1], 6.0);
  EXPECT_EQ(calls, 2);
  context->SetTime(2.5);
  EXPECT_DOUBLE_EQ(clock.EvalVectorOutput(*context, 0)[1], 7.5);
  EXPECT_EQ(calls, 3);
  // −0 and +0 compare equal but are different inputs to a function of t.
  context->SetTime(0.0);
  clock.EvalVectorOutput(*context, 0);
  context->SetTime(-0.0);
  EXPECT_TRUE(std::signbit(clock.EvalVectorOutput(*context, 0)[1]));
  EXPECT_EQ(calls, 5);
}

TEST(OutputReuseTest, AComputationThatThrewIsNotReused) {
  int calls = 0;
  bool fail = true;
  CountingClock clock(true, &calls, &fail);
  auto context = clock.CreateDefaultContext();
  context->SetTime(1.0);
  EXPECT_THROW(clock.EvalVectorOutput(*context, 0), std::runtime_error);
  fail = false;
  EXPECT_DOUBLE_EQ(clock.EvalVectorOutput(*context, 0)[0], std::sin(1.0));
  EXPECT_EQ(calls, 2);
}

// Each handler sees the outputs as the handlers before it left them, so the simulator brings them up to date
// before each; a handler of a leaf without outputs (a logger, a monitor: StepCounter here) changes none, and
// the outputs are not computed again after it: as many computations with three such leaves as with one
// (four stages a step and the step's end, where the first handler needs them).
TEST(OutputReuseTest, HandlersOfLeavesWithoutOutputsLeaveTheOutputsCurrent) {
  int calls[2] = {0, 0};
  for (int run = 0; run < 2; ++run) {
    DiagramBuilder b;
    auto* clock = b.AddNamedSystem("clock", std::make_unique<CountingClock>(false, &calls[run]));
    auto* sum = b.AddNamedSystem("sum", std::make_unique<Accumulate>(2));
    b.Connect(clock->get_output_port(0), sum->get_input_port(0));
    for (int k = 0; k < 1 + 2 * run; ++k) b.AddNamedSystem(fmt::format("counter{}", k), std::make_unique<test::StepCounter>());
    auto diagram = b.Build();
    RunRk4(*diagram, 0.01, 1.0);
  }
  EXPECT_EQ(calls[0], 502);
  EXPECT_EQ(calls[1], calls[0]);
}

}  // namespace
}  // namespace kappa

namespace kappa {
namespace {

// ẋ = −y with y = x, y declared independent of the continuous state although it reads it: reused across
// rk4's stages at one time, it integrated e^{−t} 5.6e-4 off (a user's review), and is now refused at
// Initialize, naming the block and the port. The same block without the declaration runs.
class Decay final : public LeafSystem {
 public:
  explicit Decay(bool declared_independent) {
    DeclareContinuousState(Eigen::VectorXd::Ones(1));
    const auto& y = DeclareVectorOutputPort<&Decay::CalcY>("y", 1, std::vector<int>{});
    if (declared_independent) DeclareOutputIndependentOfContinuousState(y);
  }

 private:
  void CalcY(const Context& c, Eigen::VectorXd* y) const { *y = c.get_continuous_state(); }
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> xdot) const override {
    xdot = -c.get_continuous_state();
  }
};

// What Initialize of `system` alone in a diagram threw as std::logic_error ("" if nothing); the diagram and
// its simulator are left in *diagram and *sim for the caller to inspect.
std::string InitializeRefusal(std::unique_ptr<LeafSystem> system, std::unique_ptr<Diagram>* diagram,
                              std::unique_ptr<Simulator>* sim) {
  DiagramBuilder b;
  b.AddSystem(std::move(system));
  *diagram = b.Build();
  *sim = std::make_unique<Simulator>(**diagram);
  try {
    (*sim)->Initialize();
  } catch (const std::logic_error& e) {
    return e.what();
  }
  return "";
}

TEST(OutputReuseTest, AnOutputDeclaredIndependentOfTheStateThatReadsItIsRefused) {
  std::unique_ptr<Diagram> diagram;
  std::unique_ptr<Simulator> simulator;
  auto decay = std::make_unique<Decay>(true);
  decay->set_name("decay");
  const std::string refusal = InitializeRefusal(std::move(decay), &diagram, &simulator);
  EXPECT_NE(refusal.find("system 'decay': output 'y' was declared independent of the continuous state"),
            std::string::npos)
      << refusal;
  EXPECT_NE(refusal.find("but it changes with the continuous state"), std::string::npos) << refusal;
  const Simulator& sim = *simulator;
  // The state the trial changed is restored: x(0) = 1 as declared.
  EXPECT_EQ(diagram->GetSubsystemContext(diagram->GetSubsystemByName("decay"), sim.get_context()).get_continuous_state()[0],
            1.0);

  DiagramBuilder plain;
  plain.AddNamedSystem("decay", std::make_unique<Decay>(false));
  const auto ok = plain.Build();
  auto run = RunRk4(*ok, 0.1, 1.0);
  EXPECT_NEAR(run->get_context().get_continuous_state()[0], std::exp(-1.0), 1e-6);
}

// The trial's other verdicts: a group whose second member reads the state is refused naming that member;
// an output that throws at the changed state is refused with what it threw; one that differs between two
// computations at one context (a counter) is refused as such, not blamed on the state.
class IndependentVariants final : public LeafSystem {
 public:
  enum class Kind { kGroupMemberReadsState, kThrowsAtOtherStates, kCounter };
  explicit IndependentVariants(Kind kind) : kind_(kind) {
    DeclareContinuousState(Eigen::VectorXd::Ones(1));
    if (kind == Kind::kGroupMemberReadsState) {
      const auto ports = DeclareVectorOutputGroup<&IndependentVariants::CalcGroup>({{"a", 1}, {"b", 1}},
                                                                                   std::vector<int>{});
      DeclareOutputIndependentOfContinuousState(*ports[0]);
    } else {
      const auto& y = DeclareVectorOutputPort<&IndependentVariants::CalcY>("y", 1, std::vector<int>{});
      DeclareOutputIndependentOfContinuousState(y);
    }
  }

 private:
  void CalcGroup(const Context& c, Eigen::VectorXd* const* out) const {
    (*out[0])[0] = c.get_time();
    (*out[1])[0] = c.get_continuous_state()[0];
  }
  void CalcY(const Context& c, Eigen::VectorXd* y) const {
    if (kind_ == Kind::kThrowsAtOtherStates && c.get_continuous_state()[0] != 1.0) {
      throw std::domain_error("IndependentVariants: x left 1");
    }
    (*y)[0] = kind_ == Kind::kCounter ? static_cast<double>(++calls_) : c.get_time();
  }
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> xdot) const override { xdot.setZero(); }
  Kind kind_;
  mutable int calls_ = 0;
};

TEST(OutputReuseTest, TheStateTrialNamesTheMemberTheExceptionOrTheCounter) {
  using Kind = IndependentVariants::Kind;
  const std::vector<std::pair<Kind, std::vector<std::string>>> cases{
      {Kind::kGroupMemberReadsState, {"output 'a' was declared independent", "but output 'b' of its group changes"}},
      {Kind::kThrowsAtOtherStates, {"output 'y' was declared independent",
                                    "but it throws when its system's continuous state changes (", "x left 1"}},
      {Kind::kCounter, {"output 'y' was declared independent", "but two computations at one context differ"}}};
  for (const auto& [kind, expected] : cases) {
    SCOPED_TRACE(static_cast<int>(kind));
    std::unique_ptr<Diagram> diagram;
    std::unique_ptr<Simulator> sim;
    auto block = std::make_unique<IndependentVariants>(kind);
    block->set_name("block");
    const std::string refusal = InitializeRefusal(std::move(block), &diagram, &sim);
    for (const auto& part : expected) EXPECT_NE(refusal.find(part), std::string::npos) << refusal;
    EXPECT_NE(refusal.find("system 'block'"), std::string::npos) << refusal;
  }
}

// A block with continuous state of its own whose declared output reads only time passes the trial: the
// state it integrates is its own business.
class TimedIntegrator final : public LeafSystem {
 public:
  TimedIntegrator() {
    DeclareContinuousState(Eigen::VectorXd::Zero(1));
    y_ = &DeclareVectorOutputPort<&TimedIntegrator::CalcY>("y", 1, std::vector<int>{});
    DeclareOutputIndependentOfContinuousState(*y_);
  }
  const OutputPort<Eigen::VectorXd>& y() const { return *y_; }

 private:
  void CalcY(const Context& c, Eigen::VectorXd* y) const { (*y)[0] = std::sin(c.get_time()); }
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> xdot) const override {
    xdot[0] = std::cos(c.get_time());
  }
  const OutputPort<Eigen::VectorXd>* y_ = nullptr;
};

TEST(OutputReuseTest, AStatefulBlocksOutputOfTimeAlonePassesTheTrial) {
  DiagramBuilder b;
  const auto* block = b.AddNamedSystem("timed", std::make_unique<TimedIntegrator>());
  const auto diagram = b.Build();
  auto sim = RunRk4(*diagram, 0.1, 1.0);
  const Context& c = diagram->GetSubsystemContext(*block, sim->get_context());
  EXPECT_NEAR(c.get_continuous_state()[0], std::sin(1.0), 1e-6);  // ∫ cos = sin
  EXPECT_EQ(block->y().Eval(c)[0], std::sin(1.0));
}

}  // namespace
}  // namespace kappa
