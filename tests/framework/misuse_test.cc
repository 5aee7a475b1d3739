// Regressions of an adversarial review of the framework's API (each case was reproduced before its fix):
// call sequences and values a user can plausibly write, which crashed, hung or gave silently wrong results.

#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/simulator.h"
#include "tests/framework/test_systems.h"

namespace kappa {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

// The integrator calls back into its simulator: a moved simulator (a std::vector growing) left it
// calling the old address and crashed. Simulators are neither copyable nor movable.
static_assert(!std::is_move_constructible_v<Simulator> && !std::is_copy_constructible_v<Simulator>);
static_assert(!std::is_move_assignable_v<Simulator> && !std::is_copy_assignable_v<Simulator>);

// A Build() that failed (here on an unconnected input) had already moved the systems into the dying
// Diagram: the pointers AddSystem returned dangled, and the builder refused any retry.
TEST(MisuseTest, FailedBuildLeavesTheBuilderUsable) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("decay", std::make_unique<test::Decay>(2.0));
  auto* scale = builder.AddNamedSystem("scale", std::make_unique<test::Scale>(1, 3.0));
  EXPECT_THAT([&] { builder.Build("loop"); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("scale"), HasSubstr("'u'"))));
  EXPECT_EQ(scale->get_name(), "scale");  // still alive, still owned by the builder
  builder.Connect(source->get_output_port(0), scale->get_input_port(0));
  const auto diagram = builder.Build("loop");
  auto context = diagram->CreateDefaultContext();
  EXPECT_DOUBLE_EQ(scale->EvalVectorOutput(diagram->GetSubsystemContext(*scale, *context), 0)[0], 3.0);
  EXPECT_THAT([&] { builder.Build("again"); }, ThrowsMessage<std::logic_error>(HasSubstr("already called")));
}

// input_value, output_storage and subcontext read past their vectors for an index the system lacks.
TEST(MisuseTest, ContextAccessorsCheckTheirIndex) {
  test::Scale scale(1, 2.0);
  auto context = scale.CreateDefaultContext();
  EXPECT_THAT([&] { context->input_value(3); },
              ThrowsMessage<std::out_of_range>(AllOf(HasSubstr("1 input ports"), HasSubstr("no index 3"))));
  EXPECT_THAT([&] { context->output_storage(-1); }, ThrowsMessage<std::out_of_range>(HasSubstr("1 output ports")));
  EXPECT_THAT([&] { context->subcontext(0); }, ThrowsMessage<std::out_of_range>(HasSubstr("0 subcontexts")));
}

// A mode kept as abstract state and switched by a witness handler: the downstream output kept the old mode.
class Switch final : public LeafSystem {
 public:
  Switch() {
    DeclareContinuousState(Eigen::VectorXd::Zero(1));
    DeclareAbstractState(0);
    DeclareVectorOutputPort(
        "mode", 1, [](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_abstract_state<int>(0); },
        std::vector<int>{});
    DeclareWitnessFunction(
        "x = 0.5", WitnessDirection::kCrossesZero, [](const Context& c) { return c.get_continuous_state()[0] - 0.5; },
        [](Context& c) {
          c.get_mutable_abstract_state<int>(0) = 1;
          return EventStatus::ReachedTermination("switched");
        });
  }

 private:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d[0] = 1; }
};

TEST(MisuseTest, WritingAbstractStateInvalidatesOutputs) {
  DiagramBuilder builder;
  auto* mode = builder.AddNamedSystem("switch", std::make_unique<Switch>());
  auto* scale = builder.AddNamedSystem("scale", std::make_unique<test::Scale>(1, 1.0));
  builder.Connect(mode->get_output_port(0), scale->get_input_port(0));
  const auto diagram = builder.Build();
  Simulator simulator(*diagram);
  const SimulatorStatus status = simulator.AdvanceTo(1.0);
  ASSERT_TRUE(status.reached_termination());
  EXPECT_NEAR(status.time, 0.5, 1e-9);
  const Context& root = simulator.get_context();
  EXPECT_EQ(scale->EvalVectorOutput(diagram->GetSubsystemContext(*scale, root), 0)[0], 1.0);
}

// Bisection on a witness crossing looped for ever once the time tolerance was below the spacing of
// doubles at t (past ~6e5 s with the default 1e-10 s, or at t = 1 with 1e-17 s).
TEST(MisuseTest, WitnessLocationEndsWhenTimesRunOutOfDigits) {
  for (const auto& [t0, tolerance] : std::vector<std::pair<double, double>>{{1e6, 1e-10}, {0.0, 1e-17}}) {
    SCOPED_TRACE(t0);
    Switch block;
    Simulator simulator(block);
    simulator.set_witness_time_tolerance(tolerance);
    simulator.get_mutable_context().SetTime(t0);
    const SimulatorStatus status = simulator.AdvanceTo(t0 + 1.0);
    ASSERT_TRUE(status.reached_termination());
    // The crossing is where x = t − t0 reaches 0.5, to the spacing of doubles near t0 + 0.5.
    const double spacing = std::nextafter(t0 + 0.5, INFINITY) - (t0 + 0.5);
    EXPECT_NEAR(status.time, t0 + 0.5, std::max(tolerance, 4 * spacing) + 1e-12);
  }
}

// At t = 1.7e9 s (an epoch timestamp) t + h rounds: stages taken with h while time moved by another
// amount drifted x' = 1 silently (7e-5 per second at h = 1 ms); a step below the spacing of doubles never
// advanced t and AdvanceTo hung.
class Ramp final : public LeafSystem {
 public:
  Ramp() { DeclareContinuousState(Eigen::VectorXd::Zero(1)); }

 private:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d[0] = 1; }
};

TEST(MisuseTest, FixedStepsAtLargeTimesStayExactOrAreRefused) {
  for (const double t0 : {1.7e9, 1e13}) {
    SCOPED_TRACE(t0);
    Ramp ramp;
    Simulator simulator(ramp);
    simulator.get_mutable_context().SetTime(t0);
    simulator.AdvanceTo(t0 + 1.0);
    // x' = 1 integrates exactly: x is the time that actually passed (at 1e13 s, x was 0.512).
    const Context& c = simulator.get_context();
    EXPECT_EQ(c.get_continuous_state()[0], c.get_time() - t0);
    EXPECT_NEAR(c.get_continuous_state()[0], 1.0, 1e-2);
  }
  IntegratorConfig tiny;
  tiny.fixed_step = 1e-7;
  Ramp ramp;
  Simulator simulator(ramp);
  simulator.set_integrator(MakeIntegrator("rk4", tiny));
  simulator.get_mutable_context().SetTime(1.7e9);
  EXPECT_THAT([&] { simulator.AdvanceTo(1.7e9 + 1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("integrator 'rk4'"), HasSubstr("a step of 1e-07 s"),
                                                      HasSubstr("does not advance time"))));
}

// Events due within 1e-12·|t| ran together: at t = 1.7e9 s that is 1.7 ms, and an event 0.5 ms after
// another ran with it, early.
TEST(MisuseTest, PeriodicEventsAtLargeTimesRunAtTheirOwnTimes) {
  class TwoTicks final : public LeafSystem {
   public:
    explicit TwoTicks(std::vector<double>* late_times) {
      DeclarePeriodicPublishEvent(1.0, 0.0, [](Context&) { return EventStatus::Succeeded(); });
      DeclarePeriodicPublishEvent(1.0, 5e-4, [late_times](Context& c) {
        late_times->push_back(c.get_time());
        return EventStatus::Succeeded();
      });
    }
  };
  std::vector<double> late;
  TwoTicks block(&late);
  Simulator simulator(block);
  const double t0 = 1.7e9;
  simulator.get_mutable_context().SetTime(t0);
  simulator.AdvanceTo(t0 + 2.5);
  ASSERT_EQ(late.size(), 3u);
  for (size_t k = 0; k < late.size(); ++k) EXPECT_NEAR(late[k] - t0, k + 5e-4, 1e-6) << k;
}

// A period below the spacing of doubles at t cannot advance: it was a std::logic_error from the
// integrator that named no system.
TEST(MisuseTest, PeriodTooSmallForTheTimeIsRefusedNamingTheSystem) {
  class Fast final : public LeafSystem {
   public:
    Fast() { DeclarePeriodicPublishEvent(5e-8, 0.0, [](Context&) { return EventStatus::Succeeded(); }); }
  };
  Fast block;
  block.set_name("fast");
  Simulator simulator(block);
  simulator.get_mutable_context().SetTime(1e9);
  EXPECT_THAT([&] { simulator.AdvanceTo(1e9 + 1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("system 'fast'"), HasSubstr("period 5e-08 s"),
                                                      HasSubstr("cannot move past"))));
}

// A publish that threw after a discrete update at the same time had run: the update stayed due, and the
// resumed run applied it a second time.
TEST(MisuseTest, ResumingAfterAFailedPublishDoesNotRepeatUpdates) {
  class Counter final : public LeafSystem {
   public:
    Counter() {
      DeclareDiscreteState(Eigen::VectorXd::Zero(1));
      DeclarePeriodicPublishEvent(1.0, 0.0, [this](Context& c) {
        if (c.get_time() == 2.0 && !thrown_) {
          thrown_ = true;
          throw std::runtime_error("transient I/O error");
        }
        return EventStatus::Succeeded();
      });
      DeclarePeriodicDiscreteUpdateEvent(1.0, 0.0, [](Context& c) {
        c.get_mutable_discrete_state(0)[0] += 1;
        return EventStatus::Succeeded();
      });
    }

   private:
    bool thrown_ = false;
  };
  Counter block;
  Simulator simulator(block);
  EXPECT_THROW(simulator.AdvanceTo(3.0), std::runtime_error);
  EXPECT_EQ(simulator.get_context().get_time(), 2.0);
  simulator.AdvanceTo(3.0);
  EXPECT_EQ(simulator.get_context().get_discrete_state(0)[0], 4.0);  // ticks at t = 0, 1, 2, 3
}

// rtol or atol = inf made every error estimate zero: dopri5 accepted any step (x' = 1 − 50x gave −1e25).
TEST(MisuseTest, InfiniteTolerancesAreRefused) {
  for (const char* field : {"rtol", "atol", "min_step"}) {
    SCOPED_TRACE(field);
    IntegratorConfig config;
    if (std::string(field) == "rtol") config.rtol = INFINITY;
    if (std::string(field) == "atol") config.atol = INFINITY;
    if (std::string(field) == "min_step") config.min_step = INFINITY;
    EXPECT_THAT([&] { MakeIntegrator("dopri5", config); },
                ThrowsMessage<std::invalid_argument>(
                    AllOf(HasSubstr("integrator 'dopri5'"), HasSubstr(std::string(field) + " must be finite"))));
  }
}

// A name with a double quote made the whole Graphviz file a syntax error.
TEST(MisuseTest, ToDotEscapesNames) {
  DiagramBuilder builder;
  auto* decay = builder.AddNamedSystem("decay", std::make_unique<test::Decay>(1.0));
  builder.ExportOutput(decay->get_output_port(0), "x \"out\"");
  const auto diagram = builder.Build("my \"plant\"\nv2");
  const std::string dot = diagram->ToDot();
  EXPECT_THAT(dot, HasSubstr("digraph \"my \\\"plant\\\"\\nv2\" {"));
  EXPECT_THAT(dot, HasSubstr("label=\"x \\\"out\\\"\""));
}

}  // namespace
}  // namespace kappa
