#include "kappa/framework/simulator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/integrators.h"
#include "tests/framework/test_systems.h"

namespace kappa {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

// ẋ = 1 (the first continuous state entry; the blocks below declare theirs): a clock in the state.
class UnitRate : public LeafSystem {
 protected:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d[0] = 1.0; }
};

// ẋ = 1 with one witness (x − c_k)^power per crossing time c_k; records, per crossing, the time and how far
// past it the step ended (x − c_k, in seconds too).
class MultiRamp final : public UnitRate {
 public:
  explicit MultiRamp(std::vector<double> crossings, int power = 1) {
    DeclareContinuousState(Eigen::VectorXd::Zero(1));
    for (double c : crossings) {
      DeclareWitnessFunction("(x - c)^power", WitnessDirection::kNegativeThenNonNegative,
                             [c, power](const Context& context) {
                               const double d = context.get_continuous_state()[0] - c;
                               return power == 1 ? d : std::pow(d, power);
                             },
                             [this, c](Context& context) {
                               hits.push_back(context.get_time());
                               past.push_back(context.get_continuous_state()[0] - c);
                               return EventStatus::Succeeded();
                             });
    }
  }
  mutable std::vector<double> hits, past;
};

std::unique_ptr<RungeKuttaIntegrator> FixedStep(double h);  // rk4 with step h (below)

TEST(SimulatorTest, WitnessLocatesACrossingAtAKnownTime) {
  for (const char* method : {"rk4", "dopri5"}) {
    const double crossing = 0.123456789012;
    MultiRamp ramp({crossing});
    Simulator simulator(ramp);
    IntegratorConfig config;
    config.fixed_step = 0.01;
    config.max_step = 0.05;
    simulator.set_integrator(MakeIntegrator(method, config));
    simulator.set_witness_time_tolerance(1e-12);
    simulator.AdvanceTo(0.5);
    ASSERT_EQ(ramp.hits.size(), 1u) << method;
    EXPECT_NEAR(ramp.hits[0], crossing, 1e-10) << method;
    EXPECT_GE(ramp.hits[0], crossing) << "the step ends just after the crossing";
    EXPECT_EQ(simulator.get_statistics().witness_triggers, 1);
  }
}

// The trials a crossing cost: evaluations beyond the steps' own, per rk4 step (4 stages).
long LocationTrials(const Simulator& simulator) {
  const auto& s = simulator.get_statistics();
  return (s.derivative_evaluations - 4 * s.steps) / 4;
}

// A smooth witness is located by secant trials, not by bisection: bisection from a 10 ms step to 1e-12 took
// 34 trials and ended anywhere up to the tolerance past the crossing; the secant through a linear witness
// is exact, and the step ends a thousandth of the tolerance past it.
TEST(SimulatorTest, ASmoothWitnessTakesAFewTrialsAndEndsJustPastTheCrossing) {
  MultiRamp ramp({0.123456789012});
  Simulator simulator(ramp);
  simulator.set_integrator(FixedStep(0.01));
  simulator.set_witness_time_tolerance(1e-12);
  simulator.AdvanceTo(0.5);
  ASSERT_EQ(ramp.hits.size(), 1u);
  EXPECT_GE(ramp.past[0], 0.0) << "the step ends at or after the crossing";
  EXPECT_LE(ramp.past[0], 2e-3 * 1e-12);
  EXPECT_LE(LocationTrials(simulator), 3);
}

// At t ~ 1e6 s the spacing of doubles (1.2e-10 s) exceeds the tolerance's thousandth: the trials keep a few
// rounding units inside the bracket instead (they rounded onto its ends, and every trial became a
// bisection: 22 for a linear witness).
TEST(SimulatorTest, ALinearWitnessAtALargeTimeStillTakesAFewTrials) {
  const double t0 = 1e6;
  MultiRamp ramp({0.123456789012});
  Simulator simulator(ramp);
  simulator.get_mutable_context().SetTime(t0);
  simulator.AdvanceTo(t0 + 0.3);
  ASSERT_EQ(ramp.hits.size(), 1u);
  EXPECT_GE(ramp.past[0], 0.0);
  EXPECT_LE(ramp.past[0], 1e-10 + 2 * std::numeric_limits<double>::epsilon() * t0);
  EXPECT_LE(LocationTrials(simulator), 4);
}

// Two crossings inside one step: the earlier is found first, each where it is, even though the later
// witness's secant points elsewhere.
TEST(SimulatorTest, TheEarlierOfTwoCrossingsInOneStepComesFirst) {
  MultiRamp ramp({0.1239, 0.1231});  // declared later-first; both inside the step (0.12, 0.13)
  Simulator simulator(ramp);
  simulator.set_integrator(FixedStep(0.01));
  simulator.AdvanceTo(0.5);
  ASSERT_EQ(ramp.hits.size(), 2u);
  EXPECT_NEAR(ramp.hits[0], 0.1231, 1e-10);
  EXPECT_NEAR(ramp.hits[1], 0.1239, 1e-10);
  for (double past : ramp.past) {
    EXPECT_GE(past, 0.0);
    EXPECT_LE(past, 1e-10);
  }
}

// A relay: ẋ = u, u ← −1 when x reaches 1 and ← +1 when it reaches 0 (switches at t = 1, 2, …). Each
// switch starts the next leg, so the steps' ends past the crossings add up: bisection left the 24th switch
// 1.9e-9 s late at the default tolerance, 0.8e-10 a switch; now each is about 1e-13 past.
class Relay final : public LeafSystem {
 public:
  Relay() {
    DeclareContinuousState(Eigen::Vector2d(0.0, 1.0), {"x", "u"});
    DeclareWitnessFunction("top", WitnessDirection::kNegativeThenNonNegative,
                           [](const Context& c) { return c.get_continuous_state()[0] - 1.0; }, Switch(-1.0, 1.0));
    DeclareWitnessFunction("bottom", WitnessDirection::kPositiveThenNonPositive,
                           [](const Context& c) { return c.get_continuous_state()[0]; }, Switch(1.0, 0.0));
  }
  mutable std::vector<double> hits, past;

 private:
  PublishHandler Switch(double u, double level) {
    return [this, u, level](Context& c) {
      hits.push_back(c.get_time());
      past.push_back(std::abs(c.get_continuous_state()[0] - level));
      c.get_mutable_continuous_state()[1] = u;
      return EventStatus::Succeeded();
    };
  }
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d[0] = c.get_continuous_state()[1];
    d[1] = 0.0;
  }
};

TEST(SimulatorTest, ARelaysSwitchesDoNotDriftLate) {
  Relay relay;
  Simulator simulator(relay);  // rk4, 1 ms; witness tolerance 1e-10
  simulator.AdvanceTo(24.5);
  ASSERT_EQ(relay.hits.size(), 24u);
  for (size_t k = 0; k < relay.hits.size(); ++k) {
    EXPECT_LE(relay.past[k], 1e-12) << "switch " << k + 1;  // |ẋ| = 1: seconds past the level
  }
  EXPECT_NEAR(relay.hits.back(), 24.0, 1e-11);
  EXPECT_LE(LocationTrials(simulator), 3 * 24);
}

// ẍ = −x from x = 1 at rest, a witness on x = 0.5 either way (x = cos t: crossings at ±π/3 + 2πk): a
// curved witness, where a secant creeping up on the crossing from one side, or Illinois's weights, left the
// step's end up to the tolerance past it; a last trial on the short bracket ends it about a thousandth of
// the tolerance past, every time.
class Oscillator final : public LeafSystem {
 public:
  Oscillator() {
    DeclareContinuousState(Eigen::Vector2d(1.0, 0.0), {"x", "v"});
    DeclareWitnessFunction("x = 0.5", WitnessDirection::kCrossesZero,
                           [](const Context& c) { return c.get_continuous_state()[0] - 0.5; },
                           [this](Context& c) {
                             // Seconds past the crossing: the witness's value over its rate of change.
                             past.push_back((c.get_continuous_state()[0] - 0.5) / c.get_continuous_state()[1]);
                             return EventStatus::Succeeded();
                           });
  }
  mutable std::vector<double> past;

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d[0] = c.get_continuous_state()[1];
    d[1] = -c.get_continuous_state()[0];
  }
};

TEST(SimulatorTest, ACurvedWitnessEndsItsStepsJustPastTheCrossings) {
  Oscillator oscillator;
  Simulator simulator(oscillator);  // rk4, 1 ms; witness tolerance 1e-10
  simulator.AdvanceTo(30.0);
  ASSERT_EQ(oscillator.past.size(), 9u);  // π/3, 5π/3, 7π/3, … < 30
  for (size_t k = 0; k < oscillator.past.size(); ++k) {
    EXPECT_GE(oscillator.past[k], 0.0) << "crossing " << k + 1;
    EXPECT_LE(oscillator.past[k], 1e-12) << "crossing " << k + 1;
  }
  EXPECT_LE(LocationTrials(simulator), 6 * 9);
}

// A witness flat at its crossing, (x − c)³: the secant creeps, and bisection takes over every other trial,
// so the crossing is still located to the tolerance in at most twice bisection's trials (and one more, the
// last trial just past the estimate).
TEST(SimulatorTest, AWitnessFlatAtItsCrossingIsStillLocatedToTheTolerance) {
  const double c = 0.123456789012;
  MultiRamp cubic({c}, 3);
  Simulator simulator(cubic);
  simulator.set_integrator(FixedStep(0.01));
  simulator.AdvanceTo(0.5);
  ASSERT_EQ(cubic.hits.size(), 1u);
  EXPECT_GE(cubic.past[0], 0.0);
  EXPECT_LE(cubic.past[0], 1e-10);
  EXPECT_NEAR(cubic.hits[0], c, 1e-10);
  EXPECT_LE(LocationTrials(simulator), 2 * 27 + 1);  // bisection: ⌈log₂(0.01 / 1e-10)⌉ = 27
}

// A ball dropped from h0 under gravity g, state [h, v]; at each impact (h falling through 0) its handler
// sets v to −e·v. `poison` makes the third impact write a NaN instead.
class BouncingBall final : public LeafSystem {
 public:
  BouncingBall(double h0, double e, bool poison = false) {
    DeclareContinuousState(Eigen::Vector2d(h0, 0.0), {"h", "v"});
    DeclareWitnessFunction("impact", WitnessDirection::kPositiveThenNonPositive,
                           [](const Context& c) { return c.get_continuous_state()[0]; },
                           [this, e, poison](Context& c) {
                             impacts.push_back(c.get_time());
                             auto x = c.get_mutable_continuous_state();
                             x[1] = poison && impacts.size() == 3 ? std::nan("") : -e * x[1];
                             return EventStatus::Succeeded();
                           });
  }
  static constexpr double kG = 9.81;
  mutable std::vector<double> impacts;

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d[0] = c.get_continuous_state()[1];
    d[1] = -kG;
  }
};

TEST(SimulatorTest, AWitnessHandlerThatResetsTheContinuousStateIsWhereTheRunGoesOn) {
  // From h0 = 1 at rest: impacts at t₁ = √(2 h0 / g), then t₁ + 2e t₁, + 2e² t₁, … (flight k lasts 2eᵏ t₁).
  // The handler's write used to be dropped: the ball fell through the floor after the first impact.
  const double e = 0.8, t1 = std::sqrt(2.0 / BouncingBall::kG);
  for (const char* method : {"rk4", "dopri5"}) {
    BouncingBall ball(1.0, e);
    Simulator simulator(ball);
    IntegratorConfig config;
    config.fixed_step = 0.01;
    config.rtol = config.atol = 1e-10;
    // dopri5 integrates the parabola exactly, so its error estimate lets the step grow past a whole flight:
    // a step from one impact to below the floor again shows the witness no sign change.
    config.max_step = 0.05;
    simulator.set_integrator(MakeIntegrator(method, config));
    simulator.AdvanceTo(2.0);
    std::vector<double> expected{t1};
    while (expected.size() < 4) expected.push_back(expected.back() + 2 * t1 * std::pow(e, expected.size()));
    ASSERT_EQ(ball.impacts.size(), 3u) << method;  // the fourth is at 2.29 s
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(ball.impacts[k], expected[k], 1e-9) << method << " impact " << k;
    // Rising again after the last impact: at 2 s, h = v₃ τ − g τ²/2 with τ = 2 − t₃, v₃ = e³ g t₁.
    const double tau = 2.0 - expected[2], v3 = std::pow(e, 3) * BouncingBall::kG * t1;
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], v3 * tau - 0.5 * BouncingBall::kG * tau * tau, 1e-8)
        << method;
    EXPECT_EQ(simulator.get_statistics().witness_triggers, 3);
  }
}

TEST(SimulatorTest, ANonFiniteStateWrittenByAHandlerNamesTheEntry) {
  BouncingBall ball(1.0, 0.8, /*poison=*/true);
  ball.set_name("ball");
  Simulator simulator(ball);
  EXPECT_THAT([&] { simulator.AdvanceTo(3.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("system 'ball'"), HasSubstr("continuous state v is nan"))));
  EXPECT_EQ(ball.impacts.size(), 3u);
}

// ẋ = 1, reset to 0 by a periodic discrete update every 0.5 s; a witness on x = 0.3 records its crossings
// and a per-step publish counts its calls.
class ResetRamp final : public UnitRate {
 public:
  ResetRamp() {
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclarePeriodicDiscreteUpdateEvent(0.5, 0.5, [](Context& c) {
      c.get_mutable_continuous_state()[0] = 0.0;
      return EventStatus::Succeeded();
    });
    DeclareWitnessFunction("x = 0.3", WitnessDirection::kNegativeThenNonNegative,
                           [](const Context& c) { return c.get_continuous_state()[0] - 0.3; },
                           [this](Context& c) {
                             crossings.push_back(c.get_time());
                             return EventStatus::Succeeded();
                           });
    DeclarePerStepPublishEvent([this](Context& c) {
      publishes.push_back(c.get_time());
      return EventStatus::Succeeded();
    });
  }
  mutable std::vector<double> crossings, publishes;
};

TEST(SimulatorTest, APeriodicUpdateThatResetsTheContinuousStateTakesEffect) {
  // x(t) = t mod 0.5: the witness crosses at 0.3, 0.8, 1.3, 1.8. The reset was dropped but seen by the
  // witness for an instant, which then "crossed" at 0.5, 1.0 and 1.5.
  ResetRamp ramp;
  Simulator simulator(ramp);
  IntegratorConfig config;
  config.fixed_step = 0.1;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(1.0);
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.0, 0.0) << "the reset at t = 1 itself";
  const std::size_t publishes_at_one = ramp.publishes.size();
  // The next call goes on from the reset state: no new segment, so no second publish at t = 1.
  simulator.AdvanceTo(1.95);
  ASSERT_EQ(ramp.crossings.size(), 4u);
  for (int k = 0; k < 4; ++k) EXPECT_NEAR(ramp.crossings[k], 0.3 + 0.5 * k, 1e-9) << k;
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.45, 1e-12);
  ASSERT_GT(ramp.publishes.size(), publishes_at_one);
  EXPECT_GT(ramp.publishes[publishes_at_one], 1.0);
}

TEST(SimulatorTest, WitnessOnAnOscillatorFindsTheZerosOfCosine) {
  // x = cos t crosses zero at π/2 + kπ.
  class ZeroWatcher final : public LeafSystem {
   public:
    ZeroWatcher() {
      DeclareVectorInputPort("x", 1);
      DeclareWitnessFunction("x = 0", WitnessDirection::kCrossesZero,
                             [this](const Context& c) { return EvalVectorInput(c, 0)[0]; },
                             [this](Context& c) {
                               hits.push_back(c.get_time());
                               return EventStatus::Succeeded();
                             });
    }
    mutable std::vector<double> hits;
  };
  DiagramBuilder builder;
  auto* osc = builder.AddNamedSystem("osc", std::make_unique<test::Oscillator>(1.0));
  auto* watcher = builder.AddNamedSystem("watcher", std::make_unique<ZeroWatcher>());
  builder.Connect(osc->get_output_port(0), watcher->get_input_port(0));
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.rtol = 1e-12;
  config.atol = 1e-14;
  simulator.set_integrator(MakeIntegrator("dopri5", config));
  simulator.AdvanceTo(10.0);
  ASSERT_EQ(watcher->hits.size(), 3u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(watcher->hits[k], M_PI / 2 + k * M_PI, 1e-9);
}

// Records the time of every periodic update and publish.
class Sampler final : public LeafSystem {
 public:
  Sampler(double period, double offset) {
    DeclarePeriodicDiscreteUpdateEvent(period, offset, [this](Context& c) {
      updates.push_back(c.get_time());
      return EventStatus::Succeeded();
    });
  }
  mutable std::vector<double> updates;
};

TEST(SimulatorTest, PeriodicEventsHappenAtExactlyKTimesThePeriod) {
  DiagramBuilder builder;
  auto* fast = builder.AddNamedSystem("fast", std::make_unique<Sampler>(0.1, 0.0));
  builder.AddNamedSystem("decay", std::make_unique<test::Decay>(1.0));
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;  // a step that does not divide the period
  config.fixed_step = 0.03;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(100.0);
  ASSERT_EQ(fast->updates.size(), 1001u);
  for (size_t k = 0; k < fast->updates.size(); ++k) EXPECT_EQ(fast->updates[k], static_cast<double>(k) * 0.1);
  EXPECT_EQ(simulator.get_statistics().discrete_updates, 1001);
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], std::exp(-100.0), 1e-12);
}

TEST(SimulatorTest, EventsOfDifferentPeriodsInterleaveAndCoincide) {
  DiagramBuilder builder;
  auto* fast = builder.AddNamedSystem("fast", std::make_unique<Sampler>(0.1, 0.0));
  auto* offset = builder.AddNamedSystem("offset", std::make_unique<Sampler>(0.25, 0.05));
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(100.0);
  // Times that agree to within rounding (0.05 + 0.25 and 3·0.1) are handled as one event time.
  ASSERT_EQ(fast->updates.size(), 1001u);
  for (size_t k = 0; k < fast->updates.size(); ++k) EXPECT_NEAR(fast->updates[k], static_cast<double>(k) * 0.1, 1e-12);
  ASSERT_EQ(offset->updates.size(), 400u);
  for (size_t k = 0; k < offset->updates.size(); ++k) EXPECT_EQ(offset->updates[k], 0.05 + static_cast<double>(k) * 0.25);
  EXPECT_EQ(simulator.get_statistics().discrete_updates, 1401);
}

TEST(SimulatorTest, AnEventCanStopTheSimulationWithAReason) {
  class Stopper final : public LeafSystem {
   public:
    Stopper() {
      DeclareVectorInputPort("clock", 1);
      DeclarePerStepPublishEvent([this](Context& c) {
        return EvalVectorInput(c, 0)[0] >= 0.5 ? EventStatus::ReachedTermination("half a second is enough")
                                               : EventStatus::Succeeded();
      });
    }
  };
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  auto* stopper = builder.AddNamedSystem("stopper", std::make_unique<Stopper>());
  builder.Connect(clock->get_output_port(0), stopper->get_input_port(0));
  builder.AddNamedSystem("decay", std::make_unique<test::Decay>(1.0));
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  const SimulatorStatus status = simulator.AdvanceTo(2.0);
  EXPECT_TRUE(status.reached_termination());
  EXPECT_EQ(status.system, "stopper");
  EXPECT_EQ(status.message, "half a second is enough");
  EXPECT_NEAR(status.time, 0.5, 1e-9);
  EXPECT_NEAR(simulator.get_context().get_time(), 0.5, 1e-9);
}

TEST(SimulatorTest, FailedEventThrowsWithSystemAndTime) {
  class Failer final : public LeafSystem {
   public:
    Failer() {
      DeclarePeriodicDiscreteUpdateEvent(0.25, 0.0, [](Context& c) {
        return c.get_time() > 0.6 ? EventStatus::Failed("sensor lost") : EventStatus::Succeeded();
      });
    }
  };
  Failer failer;
  failer.set_name("failer");
  Simulator simulator(failer);
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'failer' failed at t = 0.75"), HasSubstr("sensor lost"))));
}

TEST(SimulatorTest, NanDerivativeMidRunNamesSystemStateAndTime) {
  class Blowup final : public LeafSystem {
   public:
    Blowup() { DeclareContinuousState(Eigen::VectorXd::Zero(1), {"z"}); }

   private:
    void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
      d[0] = c.get_time() < 0.3 ? 1.0 : std::numeric_limits<double>::quiet_NaN();
    }
  };
  Blowup blowup;
  blowup.set_name("blowup");
  Simulator simulator(blowup);
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'blowup'"), HasSubstr("continuous state z"), HasSubstr("nan"),
                                                      HasSubstr("at t = 0."))));
  // What was integrated before the failure is kept: the context is at the last accepted step (t = 0.299,
  // z = 0.299), not at the stage (t = 0.3) whose derivative was NaN.
  EXPECT_NEAR(simulator.get_context().get_time(), 0.299, 1e-12);
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.299, 1e-12);
}

// ż = rate, a state with no output port (so no output check sees it).
class Drift final : public LeafSystem {
 public:
  Drift(const std::string& name, double rate) : rate_(rate) {
    set_name(name);
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"z"});
  }

 private:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d[0] = rate_; }
  double rate_;
};

TEST(SimulatorTest, StateThatOverflowsIsReportedAtTheStepThatReachedIt) {
  // Euler, h = 0.5, ż = 1e308: z = 0.5e308, 1e308, 1.5e308, then 2e308 = inf at t = 2 (the largest double is
  // 1.797e308). Every derivative is finite, so only a check of the state itself can see it.
  Drift drift("drift", 1e308);
  Simulator simulator(drift);
  IntegratorConfig config;
  config.fixed_step = 0.5;
  simulator.set_integrator(MakeIntegrator("euler", config));
  EXPECT_THAT([&] { simulator.AdvanceTo(10.0); },
              ThrowsMessage<std::runtime_error>(HasSubstr("system 'drift': continuous state z is inf at t = 2")));
  EXPECT_EQ(simulator.get_statistics().steps, 4);
  EXPECT_EQ(simulator.get_context().get_time(), 2.0);
}

TEST(SimulatorTest, NonFiniteStateSetByTheCallerIsRefusedNamingTheLeaf) {
  DiagramBuilder builder;
  builder.AddSystem(std::make_unique<Drift>("first", 1.0));
  auto* second = builder.AddSystem(std::make_unique<Drift>("second", 1.0));
  auto diagram = builder.Build("pair");
  {
    Simulator simulator(*diagram);
    diagram->GetMutableSubsystemContext(*second, simulator.get_mutable_context()).get_mutable_continuous_state()[0] =
        std::numeric_limits<double>::quiet_NaN();
    EXPECT_THAT([&] { simulator.Initialize(); },
                ThrowsMessage<std::runtime_error>(HasSubstr("system 'second': continuous state z is nan at t = 0")));
  }
  // Between two AdvanceTo calls too.
  Simulator simulator(*diagram);
  simulator.AdvanceTo(0.25);
  simulator.get_mutable_context().get_mutable_continuous_state()[0] = -std::numeric_limits<double>::infinity();
  EXPECT_THAT([&] { simulator.AdvanceTo(0.5); },
              ThrowsMessage<std::runtime_error>(HasSubstr("system 'first': continuous state z is -inf at t = 0.25")));
}

// A discrete state [k, k] that its update at t = 0.1, 0.2, … replaces by `grown_to` entries from the
// update at `grow_at` on.
class Grower final : public LeafSystem {
 public:
  Grower(int grow_at, int grown_to) {
    set_name("grower");
    DeclareDiscreteState(Eigen::VectorXd::Zero(2));
    DeclarePeriodicDiscreteUpdateEvent(0.1, 0.1, [this, grow_at, grown_to](Context& c) {
      ++updates;
      c.get_mutable_discrete_state(0) = Eigen::VectorXd::Constant(updates >= grow_at ? grown_to : 2, updates);
      return EventStatus::Succeeded();
    });
  }
  mutable int updates = 0;
};

TEST(SimulatorTest, DiscreteStateOfAnotherSizeThanDeclaredIsRefused) {
  Grower grower(3, 3);
  Simulator simulator(grower);
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(
                  AllOf(HasSubstr("system 'grower': discrete state group 0 has 3 entries at t = 0.3"),
                        HasSubstr("but was declared with 2"))));
  EXPECT_EQ(grower.updates, 3);
  // Resized by the caller before the run.
  Grower unchanged(100, 2);
  Simulator second(unchanged);
  second.get_mutable_context().get_mutable_discrete_state(0) = Eigen::VectorXd::Zero(1);
  EXPECT_THAT([&] { second.Initialize(); },
              ThrowsMessage<std::runtime_error>(
                  HasSubstr("system 'grower': discrete state group 0 has 1 entries at t = 0, but was declared with 2")));
  // Of the declared size, updates run on.
  Grower fine(100, 2);
  Simulator third(fine);
  third.AdvanceTo(1.0);
  EXPECT_EQ(fine.updates, 10);
  EXPECT_EQ(third.get_context().get_discrete_state(0), Eigen::Vector2d(10.0, 10.0));
}

// ẋ = 1 from x = 0, with a periodic publish every `period` s that records (t, x).
class Recorder final : public UnitRate {
 public:
  explicit Recorder(double period) {
    set_name("sampler");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclarePeriodicPublishEvent(period, 0.0, [this](Context& c) {
      times.push_back(c.get_time());
      values.push_back(c.get_continuous_state()[0]);
      return EventStatus::Succeeded();
    });
  }
  mutable std::vector<double> times, values;
};

TEST(SimulatorTest, EventDueAtTheFinalTimeRunsThoughItsTimeRoundsAboveIt) {
  // 3 · 0.1 = 0.30000000000000004 > 0.3 and 7 · 0.1 = 0.7000000000000001 > 0.7: the samples at 0.3 and 0.7
  // were left out when the run ended there.
  ASSERT_GT(3 * 0.1, 0.3);
  Recorder sampler(0.1);
  Simulator simulator(sampler);
  simulator.AdvanceTo(0.3);
  ASSERT_EQ(sampler.times.size(), 4u);
  EXPECT_NEAR(sampler.times.back(), 0.3, 1e-15);
  simulator.AdvanceTo(0.35);
  EXPECT_EQ(sampler.times.size(), 4u);  // once each
  simulator.AdvanceTo(0.7);
  ASSERT_EQ(sampler.times.size(), 8u);
  for (size_t k = 0; k < sampler.times.size(); ++k) EXPECT_NEAR(sampler.times[k], 0.1 * k, 1e-15) << k;
}

// A clock moved past an event time leaves that event behind, however long the period: a margin of 1e-9
// periods (86 µs for a daily event) ran the event of 86400 s at 86400.00004. An event time within the
// rounding window before the new time (one spacing of doubles) is due there, as one within it after is.
TEST(SimulatorTest, AClockMovedJustPastAnEventTimeDoesNotRunIt) {
  const double day = 86400.0;
  for (const double after : {4e-5, 1e-6, 1e-9}) {
    Recorder daily(day);
    Simulator simulator(daily);
    simulator.get_mutable_context().SetTime(day + after);
    simulator.AdvanceTo(day + 1.0);
    EXPECT_TRUE(daily.times.empty()) << after << ": ran at " << (daily.times.empty() ? 0.0 : daily.times[0]);
  }
  Recorder daily(day);
  Simulator simulator(daily);
  const double next_double = std::nextafter(day, INFINITY);
  simulator.get_mutable_context().SetTime(next_double);
  simulator.AdvanceTo(day + 1.0);
  EXPECT_EQ(daily.times, std::vector<double>{next_double});
  // The same when the clock moves between AdvanceTo calls: from 2 days + 1 s back to just past the second
  // day's event, which ran already, then on; the third day's runs once. (Hour steps: days of 1 ms steps
  // would take minutes.)
  IntegratorConfig hours;
  hours.fixed_step = 3600;
  simulator.set_integrator(MakeIntegrator("rk4", hours));
  simulator.AdvanceTo(2 * day + 1.0);
  ASSERT_EQ(daily.times.size(), 2u);
  EXPECT_EQ(daily.times[1], 2 * day);
  simulator.get_mutable_context().SetTime(2 * day + 4e-5);
  simulator.AdvanceTo(3 * day + 1.0);
  ASSERT_EQ(daily.times.size(), 3u);
  EXPECT_EQ(daily.times[2], 3 * day);
  // The window is one spacing of doubles scaled, finite at the largest double too (the spacing above it is
  // infinite), and 1e-12 s near 0.
  const double largest = std::numeric_limits<double>::max();
  EXPECT_EQ(PeriodicEventWindow(largest), 16 * (largest - std::nextafter(largest, 0.0)));
  EXPECT_EQ(PeriodicEventWindow(day), 16 * (std::nextafter(day, INFINITY) - day));
  EXPECT_EQ(PeriodicEventWindow(0.0), 1e-12);
}

TEST(SimulatorTest, AnIntegratorSetMidRunTakesOverWithoutRepeatingEvents) {
  Recorder sampler(0.25);
  Simulator simulator(sampler);
  simulator.AdvanceTo(1.0);
  IntegratorConfig config;
  config.fixed_step = 0.01;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(1.5);
  // Samples at 0, 0.25, …, 1.5, each once (t = 1 was recorded twice: the switch re-ran Initialize's events).
  ASSERT_EQ(sampler.times.size(), 7u);
  for (size_t k = 0; k < sampler.times.size(); ++k) {
    EXPECT_EQ(sampler.times[k], 0.25 * k) << k;
    EXPECT_NEAR(sampler.values[k], 0.25 * k, 1e-12) << k;
  }
  // Statistics carry on across the switch: 1000 steps of 1 ms, then 50 of 10 ms, four evaluations each.
  EXPECT_EQ(simulator.get_statistics().steps, 1050);
  EXPECT_EQ(simulator.get_statistics().derivative_evaluations, 4 * 1050);
  EXPECT_EQ(simulator.get_statistics().publishes, 7);
}

TEST(SimulatorTest, MovingTheTimeBetweenCallsRestartsThePeriodicEvents) {
  Recorder sampler(0.25);
  Simulator simulator(sampler);
  simulator.AdvanceTo(1.0);
  // Forward: it integrated backwards from 5 to the old event time 1.25 before.
  simulator.get_mutable_context().SetTime(5.0);
  const SimulatorStatus status = simulator.AdvanceTo(6.0);
  EXPECT_EQ(status.time, 6.0);
  const std::vector<double> expected_times = {0, 0.25, 0.5, 0.75, 1.0, 5.0, 5.25, 5.5, 5.75, 6.0};
  const std::vector<double> expected_values = {0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.25, 1.5, 1.75, 2.0};
  ASSERT_EQ(sampler.times.size(), expected_times.size());
  for (size_t k = 0; k < expected_times.size(); ++k) {
    EXPECT_EQ(sampler.times[k], expected_times[k]) << k;
    EXPECT_NEAR(sampler.values[k], expected_values[k], 1e-12) << k;
  }
  // Back to the start with the state reset: a second trial records its samples again.
  simulator.get_mutable_context().SetTime(0.0);
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Zero(1));
  sampler.times.clear();
  sampler.values.clear();
  simulator.AdvanceTo(0.5);
  EXPECT_EQ(sampler.times, (std::vector<double>{0.0, 0.25, 0.5}));
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.5, 1e-12);
}

// ẋ = −1 from x = 1, with a witness x − 0.5 (positive, then non-positive) that counts its crossings, or
// NaN while x <= 0.5 if `nan_below`.
class Falling final : public LeafSystem {
 public:
  explicit Falling(bool nan_below = false) {
    set_name("falling");
    DeclareContinuousState(Eigen::VectorXd::Ones(1), {"x"});
    DeclareWitnessFunction(
        "x - 0.5", WitnessDirection::kPositiveThenNonPositive,
        [nan_below](const Context& c) {
          const double x = c.get_continuous_state()[0];
          return nan_below && x <= 0.5 ? std::numeric_limits<double>::quiet_NaN() : x - 0.5;
        },
        [this](Context&) {
          ++crossings;
          return EventStatus::Succeeded();
        });
  }
  mutable int crossings = 0;

 private:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d[0] = -1.0; }
};

TEST(SimulatorTest, WitnessesStartFromAStateChangedBetweenCalls) {
  Falling falling;
  Simulator simulator(falling);
  simulator.AdvanceTo(0.2);  // x = 0.8
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Constant(1, 0.2));
  simulator.AdvanceTo(0.4);  // x from 0.2 down: below 0.5 all along, no crossing
  EXPECT_EQ(falling.crossings, 0);
  // Back above: the crossing of x = 0.5 is found where it is, at 0.4 + 0.3.
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Constant(1, 0.8));
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(falling.crossings, 1);
  EXPECT_EQ(simulator.get_statistics().witness_triggers, 1);
}

std::unique_ptr<RungeKuttaIntegrator> FixedStep(double h) {
  IntegratorConfig config;
  config.fixed_step = h;
  return MakeIntegrator("rk4", config);
}

// ẋ = 1 from 0; records (t, x, is_segment_start) at every per-step publish, and, if `fail_at_crossing`,
// has a witness at x = 0.35 whose handler throws the first time.
class SegmentWatcher final : public UnitRate {
 public:
  explicit SegmentWatcher(bool fail_at_crossing = false) {
    set_name("watcher");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclarePerStepPublishEvent([this](Context& c) {
      times.push_back(c.get_time());
      values.push_back(c.get_continuous_state()[0]);
      starts.push_back(c.is_segment_start());
      return stop_at_start && c.is_segment_start() && times.size() > 1 ? EventStatus::ReachedTermination("restart refused")
                                                                        : EventStatus::Succeeded();
    });
    if (fail_at_crossing) {
      DeclareWitnessFunction("x = 0.35", WitnessDirection::kNegativeThenNonNegative,
                             [](const Context& c) { return c.get_continuous_state()[0] - 0.35; },
                             [this](Context&) {
                               if (failed) return EventStatus::Succeeded();
                               failed = true;
                               return EventStatus::Failed("a transient fault");
                             });
    }
  }
  /// Indices of the samples taken at a segment's start.
  std::vector<size_t> Starts() const {
    std::vector<size_t> k;
    for (size_t i = 0; i < starts.size(); ++i) {
      if (starts[i]) k.push_back(i);
    }
    return k;
  }
  mutable std::vector<double> times, values;
  mutable std::vector<bool> starts;
  mutable bool failed = false;
  bool stop_at_start = false;
};

// A jump of the clock from 1 to 100 used to run no event at 100: a per-step logger had no sample of the
// state the new stretch started from, and a monitor summing time in violation counted the 99 s skipped.
TEST(SimulatorTest, AMovedClockOrAChangedStateStartsASegmentThatPerStepEventsSee) {
  SegmentWatcher watcher;
  Simulator simulator(watcher);
  simulator.set_integrator(FixedStep(0.25));
  simulator.AdvanceTo(0.5);  // samples 0 (Initialize), 0.25, 0.5
  simulator.AdvanceTo(1.0);  // nothing changed: no new segment, 0.75 and 1.0
  ASSERT_EQ(watcher.times, (std::vector<double>{0, 0.25, 0.5, 0.75, 1.0}));
  EXPECT_EQ(watcher.Starts(), (std::vector<size_t>{0}));

  simulator.get_mutable_context().SetTime(100.0);
  simulator.AdvanceTo(100.5);
  // The segment's start is sampled at 100 with the state it starts from (x carried over: 1).
  ASSERT_EQ(watcher.times, (std::vector<double>{0, 0.25, 0.5, 0.75, 1.0, 100.0, 100.25, 100.5}));
  EXPECT_EQ(watcher.Starts(), (std::vector<size_t>{0, 5}));
  EXPECT_EQ(watcher.values[5], 1.0);

  // The state changed, the time did not: the new state is sampled at the same time, then integrated.
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Constant(1, -3.0));
  simulator.AdvanceTo(100.75);
  ASSERT_EQ(watcher.times.size(), 10u);
  EXPECT_EQ(watcher.times[8], 100.5);
  EXPECT_EQ(watcher.values[8], -3.0);
  EXPECT_EQ(watcher.times[9], 100.75);
  EXPECT_EQ(watcher.values[9], -2.75);
  EXPECT_EQ(watcher.Starts(), (std::vector<size_t>{0, 5, 8}));
  // Setting the same state again is no change.
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Constant(1, -2.75));
  simulator.AdvanceTo(101.0);
  EXPECT_EQ(watcher.Starts(), (std::vector<size_t>{0, 5, 8}));
  EXPECT_EQ(simulator.get_statistics().publishes, 11);  // 8 step ends, 3 segment starts (Initialize one)
  EXPECT_FALSE(simulator.get_context().is_segment_start());

  // A handler may stop the run at a segment's start: AdvanceTo returns there without a step.
  watcher.stop_at_start = true;
  simulator.get_mutable_context().SetTime(200.0);
  const SimulatorStatus status = simulator.AdvanceTo(201.0);
  EXPECT_TRUE(status.reached_termination());
  EXPECT_EQ(status.message, "restart refused");
  EXPECT_EQ(status.time, 200.0);
  EXPECT_EQ(simulator.get_context().get_time(), 200.0);
  EXPECT_FALSE(simulator.get_context().is_segment_start());
}

// A witness handler that threw left the simulator thinking the clock had been moved (it stood at the
// crossing, not at the step's end): the resumed run started a new segment that nobody asked for.
TEST(SimulatorTest, AResumedRunAfterAWitnessHandlerThrewStartsNoSegment) {
  SegmentWatcher watcher(/*fail_at_crossing=*/true);
  Simulator simulator(watcher);
  simulator.set_integrator(FixedStep(0.1));
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(HasSubstr("a transient fault")));
  EXPECT_NEAR(simulator.get_context().get_time(), 0.35, 1e-9);
  std::vector<double> monitored;
  simulator.set_monitor([&](const Context& c) {
    monitored.push_back(c.get_time());
    return EventStatus::Succeeded();
  });
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(watcher.Starts(), (std::vector<size_t>{0}));
  EXPECT_EQ(simulator.get_context().get_time(), 1.0);
  // The crossing's step end is finished by the resumed call: its per-step sample and the monitor's call
  // (they were skipped), once each. Steps of 0.1 then go on from the crossing.
  const std::vector<double> expected{0, 0.1, 0.2, 0.3, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95, 1.0};
  ASSERT_EQ(watcher.times.size(), expected.size());
  for (size_t k = 0; k < expected.size(); ++k) EXPECT_NEAR(watcher.times[k], expected[k], 1e-9) << k;
  ASSERT_EQ(monitored.size(), 8u);  // 0.35, then the 7 steps after it
  EXPECT_NEAR(monitored[0], 0.35, 1e-9);
}

// A per-step handler that throws once: at a segment's start (`at_segment_start`) or at the first step end
// at or after `at_time`. Counts its calls.
class FailsOnce final : public LeafSystem {
 public:
  FailsOnce(bool at_segment_start, double at_time) {
    set_name("fails_once");
    DeclarePerStepPublishEvent([this, at_segment_start, at_time](Context& c) {
      ++calls;
      const bool now = at_segment_start ? c.is_segment_start() && c.get_time() > 0 : c.get_time() >= at_time - 1e-12;
      if (now && !failed) {
        failed = true;
        return EventStatus::Failed("a transient fault");
      }
      return EventStatus::Succeeded();
    });
  }
  mutable int calls = 0;
  mutable bool failed = false;
};

// ẋ = 1 with three witnesses of x − 0.35, crossed together: the first handler throws (a C++ exception) or
// fails (a failed status) once, the others count their calls and the step end's per-step sample follows.
class ThreeHandlersOneCrossing final : public UnitRate {
 public:
  explicit ThreeHandlersOneCrossing(bool throws) {
    set_name("three");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    const auto x_minus = [](const Context& c) { return c.get_continuous_state()[0] - 0.35; };
    DeclareWitnessFunction("first", WitnessDirection::kCrossesZero, x_minus, [this, throws](Context&) {
      ++calls[0];
      if (calls[0] == 1) {
        if (throws) throw std::runtime_error("a transient fault");
        return EventStatus::Failed("a transient fault");
      }
      return EventStatus::Succeeded();
    });
    DeclareWitnessFunction("second", WitnessDirection::kCrossesZero, x_minus, [this](Context&) {
      ++calls[1];
      return EventStatus::Succeeded();
    });
    DeclareWitnessFunction("no handler", WitnessDirection::kCrossesZero, x_minus);
    DeclareWitnessFunction("third", WitnessDirection::kCrossesZero, x_minus, [this](Context&) {
      ++calls[2];
      return EventStatus::Succeeded();
    });
    DeclarePerStepPublishEvent([this](Context& c) {
      samples.push_back(c.get_time());
      return EventStatus::Succeeded();
    });
  }
  mutable int calls[3] = {0, 0, 0};
  mutable std::vector<double> samples;
};

// The handlers after one that threw at a crossing were skipped by the resumed call. Now the crossing's
// handlers are the first phase of the step's end: the one that threw runs again from its start, one that
// returned a failed status does not, and the others run once, before the step end's per-step events.
TEST(SimulatorTest, AResumedRunRunsTheOtherHandlersOfACrossingOnce) {
  for (const bool throws : {true, false}) {
    SCOPED_TRACE(throws);
    ThreeHandlersOneCrossing block(throws);
    Simulator simulator(block);
    simulator.set_integrator(FixedStep(0.1));
    EXPECT_THAT([&] { simulator.AdvanceTo(0.5); }, ThrowsMessage<std::runtime_error>(HasSubstr("a transient fault")));
    EXPECT_NEAR(simulator.get_context().get_time(), 0.35, 1e-9);
    EXPECT_EQ(block.calls[1], 0);
    EXPECT_EQ(block.samples.size(), 4u);  // 0, 0.1, 0.2, 0.3: the crossing's is left to the resumed call
    simulator.AdvanceTo(0.5);
    EXPECT_EQ(block.calls[0], throws ? 2 : 1);
    EXPECT_EQ(block.calls[1], 1);
    EXPECT_EQ(block.calls[2], 1);
    EXPECT_EQ(simulator.get_statistics().witness_triggers, 4);  // counted when the crossing was located
    ASSERT_EQ(block.samples.size(), 7u) << ::testing::PrintToString(block.samples);
    EXPECT_NEAR(block.samples[4], 0.35, 1e-9);
    EXPECT_NEAR(block.samples[5], 0.45, 1e-9);
    EXPECT_EQ(block.samples[6], 0.5);
  }
}

// ẋ = 1 with a witness x − 0.35 whose function throws the first time it is asked inside (0.3, 0.4), that is
// at a trial of the crossing's location, never at a step's end. Counts its handler's calls and samples.
class WitnessThrowsOnceInsideTheStep final : public UnitRate {
 public:
  WitnessThrowsOnceInsideTheStep() {
    set_name("transient");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclareWitnessFunction(
        "x - 0.35", WitnessDirection::kCrossesZero,
        [this](const Context& c) {
          const double t = c.get_time();
          if (t > 0.3 + 1e-9 && t < 0.4 - 1e-9 && !thrown) {
            thrown = true;
            throw std::runtime_error("a transient fault");
          }
          return c.get_continuous_state()[0] - 0.35;
        },
        [this](Context&) {
          ++crossings;
          return EventStatus::Succeeded();
        });
    DeclarePerStepPublishEvent([this](Context& c) {
      samples.push_back(c.get_time());
      return EventStatus::Succeeded();
    });
  }
  mutable bool thrown = false;
  mutable int crossings = 0;
  mutable std::vector<double> samples;
};

// A throw while the crossing was located left the context at the step's end (0.4), and the resumed call
// went on from there: the crossing's handler never ran and 0.4 was sampled as a step's end. It locates the
// crossing again from the step's start now.
TEST(SimulatorTest, AResumedRunLocatesACrossingWhoseLocationThrew) {
  WitnessThrowsOnceInsideTheStep block;
  Simulator simulator(block);
  simulator.set_integrator(FixedStep(0.1));
  EXPECT_THAT([&] { simulator.AdvanceTo(0.5); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'transient'"), HasSubstr("a transient fault"))));
  EXPECT_NEAR(simulator.get_context().get_time(), 0.4, 1e-12);
  EXPECT_EQ(block.crossings, 0);
  simulator.AdvanceTo(0.5);
  EXPECT_EQ(block.crossings, 1);
  EXPECT_EQ(simulator.get_statistics().witness_triggers, 1);
  const std::vector<double> expected{0, 0.1, 0.2, 0.3, 0.35, 0.45, 0.5};
  ASSERT_EQ(block.samples.size(), expected.size()) << ::testing::PrintToString(block.samples);
  for (size_t k = 0; k < expected.size(); ++k) EXPECT_NEAR(block.samples[k], expected[k], 1e-9) << k;
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.5, 1e-12);
}

// Setting witness localization to the value it has recollected the witnesses and cleared the record of the
// crossing left pending: its other handlers were lost. Turned off (a change of the witnesses), the pending
// handlers do not run, and the rest of the step's end does.
TEST(SimulatorTest, APendingCrossingKeepsItsHandlersUnlessLocalizationIsTurnedOff) {
  for (const bool turn_off : {false, true}) {
    SCOPED_TRACE(turn_off);
    ThreeHandlersOneCrossing block(/*throws=*/true);
    Simulator simulator(block);
    simulator.set_integrator(FixedStep(0.1));
    EXPECT_THAT([&] { simulator.AdvanceTo(0.5); }, ThrowsMessage<std::runtime_error>(HasSubstr("a transient fault")));
    simulator.set_witness_localization(!turn_off);
    simulator.AdvanceTo(0.5);
    EXPECT_EQ(block.calls[0], turn_off ? 1 : 2);
    EXPECT_EQ(block.calls[1], turn_off ? 0 : 1);
    EXPECT_EQ(block.calls[2], turn_off ? 0 : 1);
    ASSERT_GE(block.samples.size(), 5u);
    EXPECT_NEAR(block.samples[4], 0.35, 1e-9);  // the step end's per-step sample, either way
  }
}

// A handler that threw during a segment's start lost the start: t_reached_ was already the new time, so the
// resumed call ran no start events (no logged sample at the jump; a monitor counted the gap again).
TEST(SimulatorTest, AResumedRunFinishesASegmentsStartWithoutRunningAHandlerTwice) {
  for (const bool watcher_first : {true, false}) {
    SCOPED_TRACE(watcher_first);
    DiagramBuilder builder;
    SegmentWatcher* watcher = nullptr;
    FailsOnce* fails = nullptr;
    if (watcher_first) watcher = builder.AddNamedSystem("watcher", std::make_unique<SegmentWatcher>());
    fails = builder.AddNamedSystem("fails", std::make_unique<FailsOnce>(true, 0.0));
    if (!watcher_first) watcher = builder.AddNamedSystem("watcher", std::make_unique<SegmentWatcher>());
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.set_integrator(FixedStep(0.25));
    simulator.AdvanceTo(0.5);
    simulator.get_mutable_context().SetTime(100.0);
    EXPECT_THAT([&] { simulator.AdvanceTo(100.5); }, ThrowsMessage<std::runtime_error>(HasSubstr("a transient fault")));
    const int calls_before = fails->calls;
    simulator.AdvanceTo(100.5);
    EXPECT_EQ(fails->calls, calls_before + 2) << "the failed handler is not run again at the start";
    // One sample at 100, flagged as a segment's start, whichever handler ran first.
    EXPECT_EQ(watcher->times, (std::vector<double>{0, 0.25, 0.5, 100.0, 100.25, 100.5}));
    EXPECT_EQ(watcher->Starts(), (std::vector<size_t>{0, 3}));
  }
}

// A periodic discrete update (period 0.1) that fails the first time it runs at or after `at_time`.
class PeriodicFailsOnce final : public LeafSystem {
 public:
  explicit PeriodicFailsOnce(double at_time) {
    DeclarePeriodicDiscreteUpdateEvent(0.1, 0.0, [this, at_time](Context& c) {
      if (c.get_time() >= at_time - 1e-12 && !failed) {
        failed = true;
        return EventStatus::Failed("a transient fault");
      }
      return EventStatus::Succeeded();
    });
  }
  mutable bool failed = false;
};

// ẋ = 1 (a SegmentWatcher), then a periodic update failing at 0.2 and a Sampler of period 0.1 after it,
// at steps of 0.05, run until the failure threw.
struct FailedAtAStepsEnd {
  FailedAtAStepsEnd() {
    DiagramBuilder builder;
    watcher = builder.AddNamedSystem("ramp", std::make_unique<SegmentWatcher>());
    builder.AddNamedSystem("fails", std::make_unique<PeriodicFailsOnce>(0.2));
    sampler = builder.AddNamedSystem("sampler", std::make_unique<Sampler>(0.1, 0.0));
    diagram = builder.Build();
    simulator = std::make_unique<Simulator>(*diagram);
    simulator->set_integrator(FixedStep(0.05));
    EXPECT_THAT([&] { simulator->AdvanceTo(0.5); }, ThrowsMessage<std::runtime_error>(HasSubstr("a transient fault")));
  }
  SegmentWatcher* watcher;
  Sampler* sampler;
  std::unique_ptr<Diagram> diagram;
  std::unique_ptr<Simulator> simulator;
};

// A periodic event left due by a handler that threw before it (here an earlier periodic one) was skipped
// when the caller then changed the state: the loop stepped from t to t and threw a logic_error. The new
// segment's start runs it, then the per-step events once.
TEST(SimulatorTest, AStateChangeAfterAThrowStillRunsTheEventsLeftDue) {
  FailedAtAStepsEnd run;
  Simulator& simulator = *run.simulator;
  SegmentWatcher* watcher = run.watcher;
  Sampler* sampler = run.sampler;
  ASSERT_EQ(sampler->updates.size(), 2u);  // 0 and 0.1; 0.2 left due
  EXPECT_EQ(watcher->times.size(), 4u);    // 0 to 0.15: the per-step events of 0.2 were left too
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Constant(1, 7.0));
  simulator.AdvanceTo(0.5);
  ASSERT_EQ(sampler->updates.size(), 6u);
  EXPECT_NEAR(sampler->updates[2], 0.2, 1e-12);
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 7.3, 1e-12);
  ASSERT_EQ(watcher->times.size(), 11u);  // 0.2 once, as the new segment's start
  EXPECT_NEAR(watcher->times[4], 0.2, 1e-12);
  EXPECT_EQ(watcher->values[4], 7.0);
  EXPECT_EQ(watcher->Starts(), (std::vector<size_t>{0, 4}));
}

// Without a change between the calls, the resumed run finishes the step's end where the throw left it: the
// periodic events left due, then the per-step ones, each once, in their order.
TEST(SimulatorTest, AResumedRunFinishesTheEventsOfAStepsEndInTheirOrder) {
  FailedAtAStepsEnd run;
  Simulator& simulator = *run.simulator;
  SegmentWatcher* watcher = run.watcher;
  Sampler* sampler = run.sampler;
  EXPECT_EQ(simulator.get_context().get_time(), 0.2);
  simulator.AdvanceTo(0.5);
  EXPECT_EQ(sampler->updates, (std::vector<double>{0, 0.1, 0.2, 3 * 0.1, 0.4, 0.5}));
  ASSERT_EQ(watcher->times.size(), 11u);
  for (size_t k = 0; k < watcher->times.size(); ++k) EXPECT_NEAR(watcher->times[k], 0.05 * k, 1e-12) << k;
  EXPECT_EQ(watcher->Starts(), (std::vector<size_t>{0}));
}

// ẋ = 1 with a witness 0.44 − t that is NaN on (0.43, 0.47): finite at the steps' ends, NaN at the
// location's first trial (the secant's, at the crossing t = 0.44).
class NanInsideTheStep final : public UnitRate {
 public:
  NanInsideTheStep() {
    set_name("nan_inside");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclareWitnessFunction("0.44 - t", WitnessDirection::kCrossesZero, [](const Context& c) {
      const double t = c.get_time();
      return t > 0.43 && t < 0.47 ? std::numeric_limits<double>::quiet_NaN() : 0.44 - t;
    });
  }
};

// A throw inside the witness location left the context at the trial (t = 0.44 here, its state), while the
// simulator stood at the step's end: the next call took it for a move of the clock.
TEST(SimulatorTest, AThrowInsideWitnessLocationLeavesTheContextAtTheStepsEnd) {
  NanInsideTheStep block;
  Simulator simulator(block);
  simulator.set_integrator(FixedStep(0.1));
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(HasSubstr("witness function '0.44 - t' is nan at t = 0.44")));
  const Context& c = simulator.get_context();
  EXPECT_NEAR(c.get_time(), 0.5, 1e-12);
  EXPECT_NEAR(c.get_continuous_state()[0], 0.5, 1e-12);  // not the trial's 0.44
}

TEST(SimulatorTest, NonFiniteWitnessIsAnErrorNamingItAndTheTime) {
  Falling falling(/*nan_below=*/true);
  Simulator simulator(falling);
  EXPECT_THAT([&] { simulator.AdvanceTo(2.0); },
              ThrowsMessage<std::runtime_error>(
                  AllOf(HasSubstr("system 'falling': witness function 'x - 0.5' is nan at t = 0.5"))));
  EXPECT_EQ(falling.crossings, 0);
}

TEST(SimulatorTest, ALargeStartTimeDoesNotStretchTheFixedStep) {
  // A step ending within 1e-10·|t| of the limit was stretched onto it: 0.17 s at an epoch time of 1.7e9 s.
  for (double t0 : {0.0, 1e6, 1.7e9}) {
    Recorder sampler(1e9);
    Simulator simulator(sampler);
    simulator.get_mutable_context().SetTime(t0);
    simulator.AdvanceTo(t0 + 1.0);
    const long steps = simulator.get_statistics().steps;
    EXPECT_GE(steps, 1000) << t0;
    EXPECT_LE(steps, 1001) << t0;  // at 1.7e9 s, time is resolved to 2.4e-7 s
    // x sums the steps taken, each rounded to the resolution of the time (2.4e-7 s at 1.7e9 s).
    const double resolution = std::nextafter(t0 + 1.0, 2 * t0 + 2.0) - (t0 + 1.0);
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 1.0, 1e-12 + 1001 * resolution) << t0;
  }
}

TEST(SimulatorTest, AMonitorSeesEveryStepAndCanStopOrFailTheRun) {
  Recorder recorder(1e9);
  Simulator simulator(recorder);
  std::vector<double> seen;
  simulator.set_monitor([&](const Context& c) {
    seen.push_back(c.get_time());
    return c.get_time() >= 0.25 - 1e-12 ? EventStatus::ReachedTermination("enough") : EventStatus::Succeeded();
  });
  const SimulatorStatus status = simulator.AdvanceTo(1.0);
  EXPECT_TRUE(status.reached_termination());
  EXPECT_EQ(status.system, Simulator::kMonitorName);
  EXPECT_EQ(status.message, "enough");
  ASSERT_EQ(seen.size(), 250u);  // after each of the 1 ms steps, up to the stop
  EXPECT_NEAR(seen.front(), 1e-3, 1e-15);
  EXPECT_NEAR(status.time, 0.25, 1e-12);
  Recorder failing(1e9);
  Simulator second(failing);
  second.set_monitor([](const Context& c) {
    return c.get_time() > 0.5 ? EventStatus::Failed("the arm left the workspace") : EventStatus::Succeeded();
  });
  EXPECT_THAT([&] { second.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("the simulator's monitor failed at t = 0.50"),
                                                      HasSubstr("the arm left the workspace"))));
}

// A monitor's stop is a pause: AdvanceTo holds it until ClearStop, and the run then goes on from the
// stop without running the events of its time again (Initialize would record t = 0.5 a second time).
TEST(SimulatorTest, ClearStopGoesOnFromTheStopWithoutRepeatingItsEvents) {
  Recorder recorder(0.25);
  Simulator simulator(recorder);
  simulator.set_monitor([](const Context& c) {
    return c.get_time() >= 0.5 - 1e-12 ? EventStatus::ReachedTermination("pause") : EventStatus::Succeeded();
  });
  const SimulatorStatus status = simulator.AdvanceTo(1.0);
  ASSERT_TRUE(status.reached_termination());
  EXPECT_NEAR(status.time, 0.5, 1e-12);
  // Held: the same status, no step, no event.
  const SimulatorStatus again = simulator.AdvanceTo(1.0);
  EXPECT_TRUE(again.reached_termination());
  EXPECT_EQ(again.message, "pause");
  EXPECT_EQ(simulator.get_context().get_time(), status.time);
  EXPECT_EQ(recorder.times.size(), 3u);
  simulator.ClearStop();
  simulator.ClearStop();  // nothing pending: no effect
  simulator.set_monitor({});
  const SimulatorStatus resumed = simulator.AdvanceTo(1.0);
  EXPECT_FALSE(resumed.reached_termination());
  EXPECT_EQ(resumed.time, 1.0);
  // ẋ = 1 from 0: x = t at every sample, each time once.
  ASSERT_EQ(recorder.times.size(), 5u);
  for (size_t k = 0; k < recorder.times.size(); ++k) {
    EXPECT_NEAR(recorder.times[k], 0.25 * static_cast<double>(k), 1e-12) << k;
    EXPECT_NEAR(recorder.values[k], recorder.times[k], 1e-12) << k;
  }
  EXPECT_EQ(simulator.get_statistics().steps, 1000);
}

// A block's own exception named neither the block nor the time. A standard type is rethrown as the same
// type with the system, what it computed and the time before its message; other types pass as they are.
struct TableError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Output "y" = t until t ≥ 0.5, then throws `Error`; state x integrates y with a derivative that throws
// std::runtime_error from t ≥ `derivative_fails`.
template <class Error>
class Throwing final : public LeafSystem {
 public:
  explicit Throwing(double derivative_fails = 1e9) : derivative_fails_(derivative_fails) {
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclareVectorOutputPort(
        "y", 1,
        [](const Context& c, Eigen::VectorXd* y) {
          if (c.get_time() >= 0.5) throw Error("table index 7 of 5");
          (*y)[0] = c.get_time();
        },
        std::vector<int>{});
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    if (c.get_time() >= derivative_fails_) throw std::runtime_error("solver diverged");
    d[0] = 1.0;
  }
  double derivative_fails_;
};

template <class Block>
std::unique_ptr<Diagram> WithLogger(std::unique_ptr<Block> block, std::vector<double>* seen) {
  class Sink final : public LeafSystem {
   public:
    explicit Sink(std::vector<double>* seen) {
      DeclareVectorInputPort("u", 1);
      DeclarePerStepPublishEvent([this, seen](Context& c) {
        seen->push_back(EvalVectorInput(c, 0)[0]);
        return EventStatus::Succeeded();
      });
    }
  };
  DiagramBuilder builder;
  auto* b = builder.AddNamedSystem("table", std::move(block));
  auto* sink = builder.AddNamedSystem("sink", std::make_unique<Sink>(seen));
  builder.Connect(b->GetOutputPort("y"), sink->get_input_port(0));
  return builder.Build();
}

TEST(SimulatorTest, ABlocksOwnExceptionIsNamedAndKeepsItsType) {
  std::vector<double> seen;
  {
    auto diagram = WithLogger(std::make_unique<Throwing<std::out_of_range>>(), &seen);
    Simulator simulator(*diagram);
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
                ThrowsMessage<std::out_of_range>(AllOf(HasSubstr("system 'table' failed computing output 'y' at t = 0.5"),
                                                       HasSubstr(": table index 7 of 5"))));
  }
  {
    // A type of the user's own, even one derived from a standard one, passes as it is.
    auto diagram = WithLogger(std::make_unique<Throwing<TableError>>(), &seen);
    Simulator simulator(*diagram);
    try {
      simulator.AdvanceTo(1.0);
      ADD_FAILURE() << "no exception";
    } catch (const TableError& e) {
      EXPECT_STREQ(e.what(), "table index 7 of 5");
    }
  }
  {
    auto diagram = WithLogger(std::make_unique<Throwing<std::out_of_range>>(0.25), &seen);
    Simulator simulator(*diagram);
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
                ThrowsMessage<std::runtime_error>(AllOf(
                    HasSubstr("system 'table' failed computing its derivatives at t = 0.25"), HasSubstr(": solver diverged"))));
    // Left at the last accepted step, with what the sink saw up to it.
    EXPECT_NEAR(simulator.get_context().get_time(), 0.249, 1e-12);
    EXPECT_NEAR(seen.back(), 0.249, 1e-12);
  }
  {
    // In an event handler, and a message of kappa's own (which names its system) is not named twice.
    class Handler final : public LeafSystem {
     public:
      Handler() {
        DeclarePeriodicPublishEvent(0.1, 0.0, [](Context& c) -> EventStatus {
          if (c.get_time() > 0.15) throw std::invalid_argument("bad sample");
          return EventStatus::Succeeded();
        });
      }
    };
    Handler handler;
    handler.set_name("sampler");
    Simulator simulator(handler);
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
                ThrowsMessage<std::invalid_argument>(
                    AllOf(HasSubstr("system 'sampler' failed in an event handler at t = 0.2"), HasSubstr(": bad sample"))));
    class NanOutput final : public LeafSystem {
     public:
      NanOutput() {
        DeclareVectorOutputPort(
            "y", 1, [](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_time() > 0.1 ? NAN : 0.0; },
            std::vector<int>{});
      }
    };
    auto diagram = WithLogger(std::make_unique<NanOutput>(), &seen);
    Simulator nan_simulator(*diagram);
    try {
      nan_simulator.AdvanceTo(1.0);
      ADD_FAILURE() << "no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_THAT(e.what(), ::testing::StartsWith("system 'table' output port 'y' entry 0 is nan at t = 0.1"));
    }
  }
  {
    // A leaf simulated on its own is named too (its derivatives do not need its output).
    Throwing<std::out_of_range> alone(0.25);
    alone.set_name("alone");
    Simulator simulator(alone);
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
                ThrowsMessage<std::runtime_error>(AllOf(
                    HasSubstr("system 'alone' failed computing its derivatives at t = 0.25"), HasSubstr(": solver diverged"))));
  }
  {
    // The block is found by computing again at the failing context: one that throws once only is not found
    // again, and its exception passes as it is.
    class Flaky final : public LeafSystem {
     public:
      Flaky() {
        DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
      }
      mutable int calls = 0;

     private:
      void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override {
        if (++calls == 10) throw std::runtime_error("glitch");
        d[0] = 1.0;
      }
    };
    Flaky flaky;
    flaky.set_name("flaky");
    Simulator simulator(flaky);
    try {
      simulator.AdvanceTo(1.0);
      ADD_FAILURE() << "no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "glitch");
    }
    EXPECT_EQ(flaky.calls, 11);  // the failing one and one search
  }
}

// Only an evaluation's failure is looked for again: a context a block refused (here before any output was
// computed) must not be evaluated by the search, and the refusal passes as it is.
TEST(SimulatorTest, ARefusedContextIsNotEvaluatedToNameTheRefusal) {
  class Refuses final : public LeafSystem {
   public:
    Refuses() {
      DeclareVectorOutputPort(
          "y", 1, [this](const Context&, Eigen::VectorXd* y) { ++calls, (*y)[0] = 0; }, std::vector<int>{});
    }
    mutable int calls = 0;

   private:
    void DoValidateContext(const Context&) const override { throw std::invalid_argument("gain table is empty"); }
  };
  Refuses refuses;
  refuses.set_name("refuses");
  Simulator simulator(refuses);
  try {
    simulator.Initialize();
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "gain table is empty");
  }
  EXPECT_EQ(refuses.calls, 0);
}

// A failure at a trial of witness localization is named at the trial's stage: rk4 steps of 0.1 s have
// their stages on the 0.05 s grid, the bisection's first trial (to 0.55) one at 0.525, where the
// derivative throws.
TEST(SimulatorTest, AFailureWhileLocatingAWitnessIsNamedAtTheTrial) {
  class OffGrid final : public LeafSystem {
   public:
    OffGrid() {
      DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
      DeclareWitnessFunction("t = 0.55", WitnessDirection::kPositiveThenNonPositive,
                             [](const Context& c) { return 0.55 - c.get_time(); });
    }

   private:
    void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
      const double on_grid = std::round(c.get_time() / 0.05) * 0.05;
      if (std::abs(c.get_time() - on_grid) > 1e-9) throw std::runtime_error("off the grid");
      d[0] = 1.0;
    }
  };
  OffGrid block;
  block.set_name("off_grid");
  Simulator simulator(block);
  IntegratorConfig config;
  config.fixed_step = 0.1;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(
                  HasSubstr("system 'off_grid' failed computing its derivatives at t = 0.525"), HasSubstr(": off the grid"))));
  // The context is back at the step's end, as before.
  EXPECT_NEAR(simulator.get_context().get_time(), 0.6, 1e-12);
}

// Segment-start events run at Initialize and when the caller moves the clock or the state, first of the
// events of that time (a periodic update due then sees what they wrote), and never after a step.
TEST(SimulatorTest, SegmentStartEventsRunAtEachSegmentsStartOnly) {
  class Segments final : public UnitRate {
   public:
    Segments() {
      DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
      DeclareDiscreteState(Eigen::VectorXd::Zero(1));
      DeclareSegmentStartEvent([this](Context& c) {
        EXPECT_TRUE(c.is_segment_start());
        starts.push_back(c.get_time());
        c.get_mutable_discrete_state(0)[0] = 1.0;
        return EventStatus::Succeeded();
      });
      DeclarePeriodicDiscreteUpdateEvent(0.5, 0.0, [this](Context& c) {
        seen_by_update.push_back(c.get_discrete_state(0)[0]);
        c.get_mutable_discrete_state(0)[0] = 0.0;
        return EventStatus::Succeeded();
      });
    }
    mutable std::vector<double> starts, seen_by_update;
  };
  Segments block;
  Simulator simulator(block);
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(block.starts, std::vector<double>{0.0});
  simulator.get_mutable_context().SetTime(0.5);  // back: a new segment, and the update at 0.5 is due again
  simulator.AdvanceTo(1.0);
  simulator.get_mutable_context().SetContinuousState(Eigen::VectorXd::Constant(1, 7.0));  // the state: another
  simulator.AdvanceTo(1.5);
  ASSERT_EQ(block.starts.size(), 3u);
  EXPECT_EQ(block.starts[1], 0.5);
  EXPECT_EQ(block.starts[2], 1.0);
  // Updates at 0, 0.5 and 1.0 (first run), 0.5 again and 1.0 (second), 1.5 (third): the one at a segment's
  // start sees its event's 1, and so does the first after the state's change at 1.0 (whose update had run);
  // the others see the 0 the previous update left.
  EXPECT_EQ(block.seen_by_update, (std::vector<double>{1.0, 0.0, 0.0, 1.0, 0.0, 1.0}));
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 7.5, 1e-12);
}

TEST(SimulatorTest, ALongFixedStepRunTakesExactlyItsSteps) {
  // The last of 600000 steps lands on t_final, with no sliver step after it.
  test::Decay decay(1.0);
  Simulator simulator(decay);
  simulator.AdvanceTo(600.0);
  EXPECT_EQ(simulator.get_statistics().steps, 600000);
  EXPECT_EQ(simulator.get_context().get_time(), 600.0);
}

// A run advanced in pieces that end on the step grid (a viewer's loop of AdvanceTo(t + 10 ms)) takes the
// steps one call takes, to the last bit; with t += h, each piece's last step was h plus the rounding that t
// had gathered, and after 10 s the states were 3e-15 apart.
TEST(SimulatorTest, AFixedStepRunAdvancedInPiecesOnTheGridIsTheRunOfOneCall) {
  const auto final_state = [](double piece) {
    test::Oscillator oscillator(1.0);
    Simulator simulator(oscillator);
    const long pieces = piece > 0 ? std::lround(10.0 / piece) : 1;
    for (long k = 1; k <= pieces; ++k) simulator.AdvanceTo(piece > 0 ? k * piece : 10.0);
    EXPECT_EQ(simulator.get_context().get_time(), 10.0);
    EXPECT_EQ(simulator.get_statistics().steps, 10000) << piece;
    return Eigen::Vector2d(simulator.get_context().get_continuous_state());
  };
  const Eigen::Vector2d whole = final_state(0);
  EXPECT_NEAR(whole[0], std::cos(10.0), 1e-12);
  for (const double piece : {1e-3, 1e-2, 0.5}) {
    const Eigen::Vector2d pieces = final_state(piece);
    EXPECT_EQ(pieces[0], whole[0]) << piece;
    EXPECT_EQ(pieces[1], whole[1]) << piece;
  }
}

TEST(SimulatorTest, AResumedRunDoesNotRepeatTheEventsOfTheTimeItThrewAt) {
  Sampler sampler(0.1, 0.0);
  Simulator simulator(sampler);
  bool failed_once = false;
  simulator.set_monitor([&](const Context& c) {
    if (c.get_time() >= 0.2 - 1e-12 && !failed_once) {
      failed_once = true;
      return EventStatus::Failed("a transient fault");
    }
    return EventStatus::Succeeded();
  });
  EXPECT_THROW(simulator.AdvanceTo(0.35), std::runtime_error);
  EXPECT_EQ(sampler.updates.size(), 3u);  // 0, 0.1, 0.2
  simulator.AdvanceTo(0.35);
  ASSERT_EQ(sampler.updates.size(), 4u);  // then 0.3, and 0.2 not again
  EXPECT_NEAR(sampler.updates.back(), 0.3, 1e-12);
}

// ẋ = g, g abstract state that a handler raises from 1 to 2 at t = 0.5: x(1) = 1.5. As a publish (periodic or
// per step), bs3 and dopri5 started the next step from the derivative carried from the end of the last one,
// computed with g = 1: x(1) = 1.4999984 and 1.4999665. A recorder with neither continuous state nor outputs
// (a logger's shape) still leaves that derivative in use.
class RateSwitch final : public LeafSystem {
 public:
  enum class How { kPeriodicPublish, kPerStepPublish, kDiscreteUpdate };
  explicit RateSwitch(How how) {
    DeclareContinuousState(Eigen::VectorXd::Zero(1));
    g_ = DeclareAbstractState<double>(1.0);
    auto raise = [this](Context& c) {
      if (c.get_time() >= 0.5 - 1e-12 && c.get_abstract_state<double>(g_) != 2.0) {
        c.get_mutable_abstract_state<double>(g_) = 2.0;
      }
      return EventStatus::Succeeded();
    };
    if (how == How::kPeriodicPublish) DeclarePeriodicPublishEvent(0.5, 0.0, raise);
    if (how == How::kPerStepPublish) DeclarePerStepPublishEvent(raise);
    if (how == How::kDiscreteUpdate) DeclarePeriodicDiscreteUpdateEvent(0.5, 0.0, raise);
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d[0] = c.get_abstract_state<double>(g_);
  }
  int g_;
};

class LogOnly final : public LeafSystem {
 public:
  explicit LogOnly(int size) {
    DeclareVectorInputPort("u", size);
    log_ = DeclareAbstractState<std::vector<double>>({});
    DeclarePerStepPublishEvent([this](Context& c) {
      c.get_mutable_abstract_state<std::vector<double>>(log_).push_back(EvalVectorInput(c, 0)[0]);
      return EventStatus::Succeeded();
    });
  }
  int log_;
};

TEST(SimulatorTest, AHandlerChangingWhatTheDerivativesReadRestartsTheCarriedDerivative) {
  using How = RateSwitch::How;
  IntegratorConfig config;
  config.fixed_step = config.max_step = config.initial_step = 0.1;
  for (const How how : {How::kPeriodicPublish, How::kPerStepPublish, How::kDiscreteUpdate}) {
    for (const std::string method : {"rk4", "bs3", "dopri5"}) {
      RateSwitch system(how);
      Simulator simulator(system);
      simulator.set_integrator(MakeIntegrator(method, config));
      simulator.AdvanceTo(1.0);
      EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 1.5, 1e-14)
          << method << " how " << static_cast<int>(how);
    }
  }
  // A recorder's publishes change only its own log: dopri5 keeps its first-same-as-last stage, 1 + 6 per
  // step for 10 steps, with the recorder as without it.
  for (const bool record : {false, true}) {
    DiagramBuilder builder;
    auto* decay = builder.AddNamedSystem("decay", std::make_unique<test::Decay>(1.0));
    if (record) {
      auto* recorder = builder.AddNamedSystem("recorder", std::make_unique<LogOnly>(1));
      builder.Connect(decay->GetOutputPort("x"), recorder->GetInputPort("u"));
    }
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.set_integrator(MakeIntegrator("dopri5", config));
    simulator.AdvanceTo(1.0);
    EXPECT_EQ(simulator.get_statistics().steps, 10) << record;
    EXPECT_EQ(simulator.get_statistics().derivative_evaluations, 1 + 10 * 6) << record;
  }
}

TEST(SimulatorTest, DiscreteStateResizedByAPublishHandlerIsRefused) {
  class Shrinker final : public LeafSystem {
   public:
    Shrinker() {
      set_name("shrinker");
      DeclareDiscreteState(Eigen::VectorXd::Zero(3));
      DeclarePerStepPublishEvent([](Context& c) {
        if (c.get_time() > 0.01) c.get_mutable_discrete_state(0) = Eigen::VectorXd::Zero(1);
        return EventStatus::Succeeded();
      });
    }
  };
  Shrinker shrinker;
  Simulator simulator(shrinker);
  EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
              ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("system 'shrinker': discrete state group 0 has 1 entries"),
                                                      HasSubstr("declared with 3"))));
}

TEST(SimulatorTest, UnfixedDiagramInputIsRefusedAtInitialize) {
  DiagramBuilder builder;
  auto* gain = builder.AddNamedSystem("gain", std::make_unique<test::Scale>(1, 1.0));
  builder.ExportInput(gain->get_input_port(0), "command");
  auto diagram = builder.Build("plant");
  Simulator simulator(*diagram);
  EXPECT_THAT([&] { simulator.Initialize(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("input port 'command' of system 'plant' has no value")));
}

// y = u, its dependencies declared as given (none makes the output read its input undeclared), read as
// `how` says: through EvalVectorInput, behind HasValue, through Context::input_value, or through a cache
// entry stamped with the context's version, or rethrowing what the read throws as another type.
class Echo final : public LeafSystem {
 public:
  enum class Read { kEval, kBehindHasValue, kRawPointer, kCached, kRethrown };
  Echo(std::vector<int> depends_on, Read how) {
    const auto& u = DeclareVectorInputPort("u", 1);
    const int cache = DeclareCacheEntry(std::pair<unsigned long, double>{~0ul, 0.0});
    DeclareVectorOutputPort(
        "y", 1,
        [this, how, &u, cache](const Context& c, Eigen::VectorXd* y) {
          switch (how) {
            case Read::kEval: *y = EvalVectorInput(c, 0); return;
            case Read::kBehindHasValue: (*y)[0] = u.HasValue(c) ? EvalVectorInput(c, 0)[0] : 0.0; return;
            case Read::kRawPointer: *y = c.input_value(0)->get_value<Eigen::VectorXd>(); return;
            case Read::kCached: {
              auto& [version, value] = c.get_cache_entry<std::pair<unsigned long, double>>(cache);
              if (version != c.version()) {
                value = EvalVectorInput(c, 0)[0];
                version = c.version();
              }
              (*y)[0] = value;
              return;
            }
            case Read::kRethrown:
              try {
                *y = EvalVectorInput(c, 0);
              } catch (const std::logic_error& e) {
                throw std::runtime_error(e.what());
              }
              return;
          }
        },
        std::move(depends_on));
  }
};

// An output declared not to depend on an input it reads ran without a word, reading stale values: the
// sweep that feeds the integrator left the clock out (nothing declared needed it), and ∫ t dt came out
// 0 instead of 0.5 (a user review, with a cosine: 0.5000 against 0.5403). Refused at Initialize, naming
// the output and the input, however the block reads it (a first check, withholding the input, missed the
// reads behind HasValue, through a cache or rethrown, and crashed the one through input_value).
TEST(SimulatorTest, AnOutputReadingAnInputItDidNotDeclareIsRefused) {
  using Read = Echo::Read;
  for (const Read how : {Read::kEval, Read::kBehindHasValue, Read::kRawPointer, Read::kCached, Read::kRethrown}) {
    for (const bool declared : {true, false}) {
      SCOPED_TRACE(::testing::Message() << "read " << static_cast<int>(how) << ", declared " << declared);
      DiagramBuilder builder;
      auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
      auto* echo = builder.AddNamedSystem(
          "echo", std::make_unique<Echo>(declared ? std::vector<int>{0} : std::vector<int>{}, how));
      auto* integral = builder.AddNamedSystem("integral", std::make_unique<test::Accumulate>(1));
      builder.Connect(clock->get_output_port(0), echo->get_input_port(0));
      builder.Connect(echo->get_output_port(0), integral->get_input_port(0));
      auto diagram = builder.Build();
      Simulator simulator(*diagram);
      if (declared) {
        simulator.AdvanceTo(1.0);
        EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.5, 1e-12);
        continue;
      }
      EXPECT_THAT([&] { simulator.Initialize(); },
                  ThrowsMessage<std::logic_error>(AllOf(
                      HasSubstr("system 'echo': output 'y' reads input 'u', which it was declared not to depend on "
                                "(its dependencies: none)"),
                      HasSubstr("Declare it among the output's dependencies"))));
    }
  }
}

// The check sees the initial state only: a block that reads its undeclared input only past t = 0.5 runs
// silently wrong (∫ t dt over [0.5, 1] came out 0, not 0.375: a new user's review). With the check after
// every step, the first step past 0.5 is refused, naming the block, the input and the time.
class LateReader final : public LeafSystem {
 public:
  LateReader() {
    u_ = &DeclareVectorInputPort("u", 1);
    DeclareVectorOutputPort<&LateReader::CalcY>("y", 1, std::vector<int>{});
  }

 private:
  void CalcY(const Context& c, Eigen::VectorXd* y) const { (*y)[0] = c.get_time() > 0.5 ? EvalInput(c, *u_)[0] : 0.0; }
  const InputPort<Eigen::VectorXd>* u_ = nullptr;
};

TEST(SimulatorTest, TheDependencyCheckAfterEveryStepFindsAReadMadeOnlyLater) {
  for (const bool every_step : {false, true}) {
    SCOPED_TRACE(every_step);
    DiagramBuilder builder;
    auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
    auto* late = builder.AddNamedSystem("late", std::make_unique<LateReader>());
    auto* integral = builder.AddNamedSystem("integral", std::make_unique<test::Accumulate>(1));
    builder.Connect(clock->get_output_port(0), late->get_input_port(0));
    builder.Connect(late->get_output_port(0), integral->get_input_port(0));
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.set_dependency_check_every_step(every_step);
    if (!every_step) {
      simulator.AdvanceTo(1.0);  // not seen: the documented limit of the check at Initialize
      EXPECT_GT(std::abs(simulator.get_context().get_continuous_state()[0] - 0.375), 0.1);
      continue;
    }
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); },
                ThrowsMessage<std::logic_error>(
                    AllOf(HasSubstr("at t = 0.501: system 'late': output 'y' reads input 'u', which it was declared "
                                    "not to depend on"))));
    EXPECT_EQ(simulator.get_context().get_time(), 0.501);
  }
}

// `Simulator sim(*MakeDiagram())` left the simulator a destroyed diagram (a user review; ASan's
// use-after-free at Initialize). Handed the diagram, the simulator keeps it.
TEST(SimulatorTest, ASimulatorHandedItsSystemKeepsIt) {
  const auto make = [] {
    DiagramBuilder builder;
    builder.AddNamedSystem("decay", std::make_unique<test::Decay>(1.0));
    return builder.Build("owned");
  };
  Simulator simulator(make());
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(simulator.get_system().get_name(), "owned");
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], std::exp(-1.0), 1e-12);
  EXPECT_THAT([] { Simulator none(std::unique_ptr<const System>{}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Simulator: the system is null")));
}

TEST(SimulatorTest, StatisticsCountStepsAndEvaluations) {
  test::Decay decay(1.0);
  Simulator simulator(decay);
  IntegratorConfig config;
  config.fixed_step = 0.01;
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(simulator.get_statistics().steps, 100);
  EXPECT_EQ(simulator.get_statistics().derivative_evaluations, 400);
  EXPECT_NEAR(simulator.get_context().get_time(), 1.0, 0.0);
  simulator.AdvanceTo(1.5);
  EXPECT_EQ(simulator.get_statistics().steps, 150);
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], std::exp(-1.5), 1e-10);
}

// ẋ = 1 whose initialization event refuses x(0) > 1, as the BLF controller refuses an r(0) outside its set.
class Admissible final : public UnitRate {
 public:
  Admissible() {
    set_name("admissible");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclareInitializationEvent([](Context& c) {
      const double x = c.get_continuous_state()[0];
      return x > 1 ? EventStatus::Failed(fmt::format("x(0) = {} is outside x <= 1", x)) : EventStatus::Succeeded();
    });
  }
};

// A review found that an Initialize refusing the state after a good run left the simulator initialized:
// the next AdvanceTo went on from the refused state, as a sweep of starts reusing one simulator would.
TEST(SimulatorTest, AFailedInitializeLeavesTheSimulatorUninitializedEvenAfterAGoodRun) {
  Admissible block;
  Simulator simulator(block);
  const auto refused = ThrowsMessage<std::runtime_error>(HasSubstr("x(0) = 5 is outside x <= 1"));
  for (int run = 0; run < 2; ++run) {
    Context& context = simulator.get_mutable_context();
    context.SetTime(0.0);
    context.SetContinuousState(Eigen::VectorXd::Constant(1, 5.0));
    EXPECT_THAT([&] { simulator.Initialize(); }, refused) << "run " << run;
    EXPECT_THAT([&] { simulator.AdvanceTo(1.0); }, refused) << "run " << run;  // initializes again
    EXPECT_EQ(simulator.get_context().get_continuous_state()[0], 5.0);
    EXPECT_EQ(simulator.get_statistics().steps, 0);
    // An admissible start runs.
    context.SetContinuousState(Eigen::VectorXd::Zero(1));
    simulator.Initialize();
    simulator.AdvanceTo(1.0);
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 1.0, 1e-12);
    EXPECT_EQ(simulator.get_statistics().steps, 1000);
  }
}

// ẋ = 1 from 0 with output "x" = x; a handler of `kind` applies the reset map x := 100 when it sees
// 0.5 <= x < 1 (a per-step publish, a publish every 0.25 s, or the crossing of x = 0.5).
enum class HandlerKind { kPerStep, kPeriodic, kWitness };
class ResetAtHalf final : public UnitRate {
 public:
  explicit ResetAtHalf(HandlerKind kind) {
    set_name("reset");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclareStateOutputPort("x", 0, 1);
    const auto reset = [](Context& c) {
      const double x = c.get_continuous_state()[0];
      if (x >= 0.5 && x < 1) c.get_mutable_continuous_state()[0] = 100;
      return EventStatus::Succeeded();
    };
    switch (kind) {
      case HandlerKind::kPerStep: DeclarePerStepPublishEvent(reset); break;
      case HandlerKind::kPeriodic: DeclarePeriodicPublishEvent(0.25, 0.0, reset); break;
      case HandlerKind::kWitness:
        DeclareWitnessFunction("x - 0.5", WitnessDirection::kNegativeThenNonNegative,
                               [](const Context& c) { return c.get_continuous_state()[0] - 0.5; }, reset);
        break;
    }
  }
};

// Records (t, u) in a handler of the same kind as ResetAtHalf's, so that both run at one time, after it.
class ReadAtHalf final : public LeafSystem {
 public:
  explicit ReadAtHalf(HandlerKind kind) {
    set_name("read");
    DeclareVectorInputPort("u", 1);
    const auto read = [this](Context& c) {
      seen.emplace_back(c.get_time(), EvalVectorInput(c, 0)[0]);
      return EventStatus::Succeeded();
    };
    switch (kind) {
      case HandlerKind::kPerStep: DeclarePerStepPublishEvent(read); break;
      case HandlerKind::kPeriodic: DeclarePeriodicPublishEvent(0.25, 0.0, read); break;
      case HandlerKind::kWitness:
        DeclareWitnessFunction("u - 0.5", WitnessDirection::kNegativeThenNonNegative,
                               [this](const Context& c) { return EvalVectorInput(c, 0)[0] - 0.5; }, read);
        break;
    }
  }
  mutable std::vector<std::pair<double, double>> seen;
};

// A review found that the handlers of one phase all read the outputs computed before the first of them:
// a block's reset map at t = 0.5 went unseen by the handlers after it (a logger logged 0.5 where the run
// went on from 100, a monitor caught the bound one step late). Each handler now sees the outputs as those
// before it left them.
TEST(SimulatorTest, AHandlerSeesTheOutputsAsTheHandlersBeforeItOfTheSameTimeLeftThem) {
  for (const HandlerKind kind : {HandlerKind::kPerStep, HandlerKind::kPeriodic, HandlerKind::kWitness}) {
    DiagramBuilder builder;
    auto* reset = builder.AddSystem(std::make_unique<ResetAtHalf>(kind));
    auto* read = builder.AddSystem(std::make_unique<ReadAtHalf>(kind));
    builder.Connect(reset->get_output_port(0), read->get_input_port(0));
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.set_integrator(FixedStep(0.125));
    simulator.AdvanceTo(0.75);
    const int k = static_cast<int>(kind);
    ASSERT_FALSE(read->seen.empty()) << k;
    // The reader's handler at t = 0.5 (the only one for a witness) ran after the reset.
    const auto at_half = std::find_if(read->seen.begin(), read->seen.end(), [](const auto& s) { return s.first == 0.5; });
    ASSERT_NE(at_half, read->seen.end()) << k;
    EXPECT_EQ(at_half->second, 100.0) << k;
    if (kind != HandlerKind::kWitness) {
      EXPECT_EQ(read->seen.back(), std::make_pair(0.75, 100.25)) << k;
    }
  }
}

// ẋ = 1 with a per-step publish and a discrete update every 0.25 s, each throwing once at t = 0.5 when
// `flaky`.
class FlakyAtHalf final : public UnitRate {
 public:
  explicit FlakyAtHalf(bool flaky) : update_throws_(flaky), publish_throws_(flaky) {
    set_name("flaky");
    DeclareContinuousState(Eigen::VectorXd::Zero(1), {"x"});
    DeclareDiscreteState(Eigen::VectorXd::Zero(1));
    DeclarePeriodicDiscreteUpdateEvent(0.25, 0.0, [this](Context& c) {
      ThrowOnceAtHalf(c, &update_throws_);
      ++c.get_mutable_discrete_state(0)[0];
      return EventStatus::Succeeded();
    });
    DeclarePerStepPublishEvent([this](Context& c) {
      ThrowOnceAtHalf(c, &publish_throws_);
      return EventStatus::Succeeded();
    });
  }

 private:
  static void ThrowOnceAtHalf(const Context& c, bool* armed) {
    if (c.get_time() == 0.5 && *armed) {
      *armed = false;
      throw std::runtime_error("flaky");
    }
  }
  bool update_throws_, publish_throws_;
};

// The statistics count events handled: a handler that threw and ran again when the call resumed counts
// once (a review found each counted twice), as in a run where nothing threw.
TEST(SimulatorTest, StatisticsCountAHandlerThatThrewAndRanAgainOnce) {
  SimulatorStatistics stats[2];
  for (int flaky = 0; flaky < 2; ++flaky) {
    FlakyAtHalf block(flaky == 1);
    Simulator simulator(block);
    simulator.set_integrator(FixedStep(0.125));
    int throws = 0;
    for (;;) {
      try {
        simulator.AdvanceTo(1.0);
        break;
      } catch (const std::runtime_error& e) {
        EXPECT_THAT(e.what(), HasSubstr("flaky"));
        ASSERT_LT(++throws, 3);
      }
    }
    EXPECT_EQ(throws, 2 * flaky);
    EXPECT_EQ(simulator.get_context().get_discrete_state(0)[0], 5.0);  // t = 0, 0.25, …, 1
    stats[flaky] = simulator.get_statistics();
  }
  EXPECT_EQ(stats[0].discrete_updates, 5);
  EXPECT_EQ(stats[0].publishes, 9);  // Initialize's and 8 steps'
  EXPECT_EQ(stats[1].discrete_updates, stats[0].discrete_updates);
  EXPECT_EQ(stats[1].publishes, stats[0].publishes);
  EXPECT_EQ(stats[1].steps, stats[0].steps);
}

// dopri5 carries the last stage's derivative into the next step. A review found every AdvanceTo dropped it,
// so that a run advanced once per control period paid one evaluation per call. It holds while nothing
// changed between the calls (as many evaluations per step in 100 calls as in one); setting the state, even
// to the value it had, drops it, and the run is the same to the bit.
TEST(SimulatorTest, AdvancingInManyCallsKeepsTheCarriedDerivative) {
  struct Run {
    SimulatorStatistics stats;
    double x;
  };
  const auto run = [](int calls, bool set_state) {
    test::Decay decay(1.0);
    Simulator simulator(decay);
    simulator.set_integrator(MakeIntegrator("dopri5"));
    for (int k = 1; k <= calls; ++k) {
      if (set_state && k > 1) {
        const Eigen::VectorXd x = simulator.get_context().get_continuous_state();
        simulator.get_mutable_context().SetContinuousState(x);
      }
      simulator.AdvanceTo(1.0 * k / calls);
    }
    return Run{simulator.get_statistics(), simulator.get_context().get_continuous_state()[0]};
  };
  const Run one = run(1, false), many = run(100, false), set = run(100, true);
  for (const Run& r : {one, many}) {
    // Six new stages a step (the seventh is the next step's first), and the first step's first.
    EXPECT_EQ(r.stats.derivative_evaluations, 1 + 6 * (r.stats.steps + r.stats.rejected_steps));
  }
  EXPECT_NEAR(many.x, std::exp(-1.0), 1e-8);
  EXPECT_EQ(set.stats.steps, many.stats.steps);
  EXPECT_EQ(set.stats.derivative_evaluations, many.stats.derivative_evaluations + 99);
  EXPECT_EQ(set.x, many.x);
}

// A sample-and-hold written as Drake's are, reading its input with the public InputPort::Eval in its
// update: d := u every 0.25 s, output y = d.
class EvalHold final : public LeafSystem {
 public:
  EvalHold() {
    u_ = &DeclareVectorInputPort("u", 1);
    DeclareDiscreteState(Eigen::VectorXd::Zero(1));
    DeclareVectorOutputPort(
        "y", 1, [](const Context& c, Eigen::VectorXd* y) { *y = c.get_discrete_state(0); }, std::vector<int>{});
    DeclarePeriodicDiscreteUpdateEvent(0.25, 0.0, [this](Context& c) {
      c.get_mutable_discrete_state(0) = u_->Eval(c);
      return EventStatus::Succeeded();
    });
  }

 private:
  const InputPort<Eigen::VectorXd>* u_;
};

// The discrete updates of one time all read the outputs from before any of them, InputPort::Eval included
// (a review: it brought the outputs up to date from the first hold's new sample, so that a chain of two
// holds lost its delay).
TEST(SimulatorTest, DiscreteUpdatesReadingInputPortEvalSeeTheOutputsFromBeforeAnyOfThem) {
  DiagramBuilder builder;
  auto* clock = builder.AddNamedSystem("clock", std::make_unique<test::Clock>());
  auto* first = builder.AddNamedSystem("first", std::make_unique<EvalHold>());
  auto* second = builder.AddNamedSystem("second", std::make_unique<EvalHold>());
  builder.Connect(clock->get_output_port(0), first->get_input_port(0));
  builder.Connect(first->get_output_port(0), second->get_input_port(0));
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(0.6);
  const Context& root = simulator.get_context();
  EXPECT_EQ(diagram->GetSubsystemContext(*first, root).get_discrete_state(0)[0], 0.5);
  EXPECT_EQ(diagram->GetSubsystemContext(*second, root).get_discrete_state(0)[0], 0.25);  // a sample late
}

// From a mutation review: each test below fails on a mutant of the code that every other test passed.
// Output "g" = abstract state g, which a publish handler raises from 1 to 2 at t = 0.5: a block with outputs
// but no continuous state (a mode switch, a scheduled gain). Fed to an integrator, x(1) = 1.5.
class RateSource final : public LeafSystem {
 public:
  explicit RateSource(bool periodic) {
    g_ = DeclareAbstractState<double>(1.0);
    DeclareVectorOutputPort(
        "g", 1, [this](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_abstract_state<double>(g_); },
        std::vector<int>{});
    auto raise = [this](Context& c) {
      if (c.get_time() >= 0.5 - 1e-12 && c.get_abstract_state<double>(g_) != 2.0) {
        c.get_mutable_abstract_state<double>(g_) = 2.0;
      }
      return EventStatus::Succeeded();
    };
    if (periodic) {
      DeclarePeriodicPublishEvent(0.5, 0.0, raise);
    } else {
      DeclarePerStepPublishEvent(raise);
    }
  }

 private:
  int g_;
};

// RateSwitch's case, with the switch in another block than the state it drives: a handler of a leaf that
// has outputs but no continuous state changes what the derivatives read, and bs3's and dopri5's derivative
// carried from the step's end is dropped. (Only leaves with continuous state dropped it: x(1) = 1.4999984
// with bs3 and 1.4999665 with dopri5, as the same switch inside the integrating block once gave.)
TEST(SimulatorTest, AHandlerOfAStatelessBlockChangingItsOutputRestartsTheCarriedDerivative) {
  IntegratorConfig config;
  config.fixed_step = config.max_step = config.initial_step = 0.1;
  for (const bool periodic : {true, false}) {
    for (const std::string method : {"rk4", "bs3", "dopri5"}) {
      DiagramBuilder builder;
      auto* source = builder.AddNamedSystem("source", std::make_unique<RateSource>(periodic));
      auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<test::Accumulate>(1));
      builder.Connect(source->get_output_port(0), integrator->get_input_port(0));
      auto diagram = builder.Build();
      Simulator simulator(*diagram);
      simulator.set_integrator(MakeIntegrator(method, config));
      simulator.AdvanceTo(1.0);
      EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 1.5, 1e-14)
          << method << (periodic ? " periodic" : " per step");
    }
  }
}


// ẋ = −σ x, declaring σ as its fastest decay rate (the rate function reads `*rate`, so a test can make it
// NaN, infinite or throwing), or with `oscillation` an oscillator at ω = σ declaring that.
class DeclaredRate final : public LeafSystem {
 public:
  DeclaredRate(double rate, bool oscillation = false) : rate_(rate), oscillation_(oscillation) {
    DeclareContinuousState(Eigen::Vector2d(1, 0));
    DeclareFastestRate(oscillation ? "its spring" : "its damper",
                       oscillation ? RateKind::kOscillation : RateKind::kDecay, [this](const Context&) {
                         if (std::isnan(rate_) && throws_) throw std::runtime_error("no rate today");
                         return rate_;
                       });
  }
  void set_rate(double rate, bool throws = false) {
    rate_ = rate;
    throws_ = throws;
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    const auto x = c.get_continuous_state();
    if (oscillation_) {
      d << rate_ * x[1], -rate_ * x[0];
    } else {
      d = -rate_ * x;
    }
  }
  double rate_;
  bool oscillation_;
  bool throws_ = false;
};

std::unique_ptr<RungeKuttaIntegrator> FixedStep(const std::string& method, double h) {
  IntegratorConfig config;
  config.fixed_step = h;
  return MakeIntegrator(method, config);
}

// A fixed step longer than 90% of the method's stability bound over a block's declared rate is refused at
// Initialize, naming the block (by its path), the rate and a step that passes; the step it names does.
TEST(SimulatorTest, AFixedStepTooLongForADeclaredRateIsRefusedWithAStepThatPasses) {
  const double h = 1e-3, bound = MakeIntegrator("rk4")->real_stability_bound();  // 2.785
  DiagramBuilder inner;
  inner.AddNamedSystem("stiff", std::make_unique<DeclaredRate>(0.95 * bound / h));
  DiagramBuilder outer;
  outer.AddNamedSystem("arm", inner.Build());
  auto diagram = outer.Build();
  Simulator refused(*diagram);
  refused.set_integrator(FixedStep("rk4", h));
  EXPECT_THAT([&] { refused.Initialize(); },
              ThrowsMessage<std::invalid_argument>(AllOf(
                  HasSubstr("Simulator: system 'arm/stiff' declares a decay rate 'its damper' of 2646 1/s"),
                  HasSubstr("'rk4' at its fixed step of 0.001 s follows at most 2507 1/s (90% of its stability "
                            "bound 2.785 / h)"),
                  HasSubstr("take a fixed step of at most 0.000947 s"), HasSubstr("dopri5"),
                  HasSubstr("Simulator::set_fixed_step_check"))));
  Simulator suggested(*diagram);
  suggested.set_integrator(FixedStep("rk4", 0.000947));
  EXPECT_NO_THROW(suggested.AdvanceTo(0.1));
  Simulator inside(*diagram);
  inside.set_integrator(FixedStep("rk4", 0.00095));  // just past the suggestion: 90.05%
  EXPECT_THROW(inside.Initialize(), std::invalid_argument);
  // Error control follows the rate with its own steps; the check can be turned off.
  Simulator adaptive(*diagram);
  adaptive.set_integrator(MakeIntegrator("dopri5"));
  EXPECT_NO_THROW(adaptive.AdvanceTo(0.01));
  Simulator unchecked(*diagram);
  unchecked.set_integrator(FixedStep("rk4", h));
  unchecked.set_fixed_step_check(false);
  unchecked.AdvanceTo(0.1);  // within the bound itself: stable still, with little margin
  EXPECT_LT(std::abs(unchecked.get_context().get_continuous_state()[0]), 1.0);
}

// An oscillation against the imaginary bound (rk4's 2√2); Euler, stable nowhere on that axis, follows none.
TEST(SimulatorTest, ADeclaredOscillationIsCheckedAgainstTheImaginaryBound) {
  const double h = 1e-3;
  DeclaredRate spring(2000, /*oscillation=*/true);  // h ω = 2 < 0.9 · 2√2 = 2.55
  Simulator rk4(spring);
  rk4.set_integrator(FixedStep("rk4", h));
  EXPECT_NO_THROW(rk4.Initialize());
  spring.set_rate(2600);
  EXPECT_THAT([&] { rk4.Initialize(); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("declares an oscillation 'its spring' of 2600 rad/s"),
                                                         HasSubstr("follows at most 2546 rad/s"),
                                                         HasSubstr("bound 2.828 / h"),
                                                         HasSubstr("at most 0.000979 s"))));
  spring.set_rate(1);
  Simulator euler(spring);
  euler.set_integrator(FixedStep("euler", h));
  EXPECT_THAT([&] { euler.Initialize(); },
              ThrowsMessage<std::invalid_argument>(AllOf(
                  HasSubstr("declares an oscillation 'its spring' of 1 rad/s, and 'euler' follows none at any fixed "
                            "step (its stability region leaves out the imaginary axis next to 0)"),
                  HasSubstr("rk4"))));
}

// A mid-run set_integrator is checked before it replaces anything: refused, the run goes on as it was.
TEST(SimulatorTest, AMidRunIntegratorTooCoarseForADeclaredRateLeavesTheRunAsItWas) {
  DeclaredRate damper(100);
  Simulator simulator(damper);
  simulator.set_integrator(FixedStep("rk4", 1e-3));
  simulator.AdvanceTo(0.01);
  const Eigen::VectorXd x = simulator.get_context().get_continuous_state();
  const long steps = simulator.get_statistics().steps;
  EXPECT_THAT([&] { simulator.set_integrator(FixedStep("rk4", 0.03)); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("at most 0.025 s")));
  EXPECT_EQ(simulator.get_integrator().config().fixed_step, 1e-3);
  EXPECT_EQ(simulator.get_context().get_continuous_state(), x);
  simulator.AdvanceTo(0.02);
  EXPECT_EQ(simulator.get_statistics().steps, steps + 10);
  // Twenty rk4 steps of z = h λ = −0.1 each: R(z)^20, R(z) = 1 + z + z²/2 + z³/6 + z⁴/24.
  const double z = -0.1, R = 1 + z + z * z / 2 + z * z * z / 6 + z * z * z * z / 24;
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], std::pow(R, 20), 1e-14);
  // With the check off, the same integrator is taken.
  simulator.set_fixed_step_check(false);
  simulator.set_integrator(FixedStep("rk4", 0.03));
  EXPECT_EQ(simulator.get_integrator().config().fixed_step, 0.03);
}

// A rate just past what is allowed is printed with the digits that tell the two apart.
TEST(SimulatorTest, ARefusedRateAndTheAllowedOnePrintApart) {
  const double bound = MakeIntegrator("rk4")->real_stability_bound();
  DeclaredRate damper(0.9 * bound / 1e-3 * (1 + 1e-7));
  Simulator simulator(damper);
  try {
    simulator.Initialize();
    ADD_FAILURE() << "taken";
  } catch (const std::invalid_argument& e) {
    const std::string message = e.what();
    const auto number_after = [&](const std::string& what) {
      const auto at = message.find(what);
      EXPECT_NE(at, std::string::npos) << message;
      return message.substr(at + what.size(), message.find(' ', at + what.size()) - at - what.size());
    };
    EXPECT_NE(number_after("'its damper' of "), number_after("follows at most ")) << message;
    const double step = std::stod(number_after("take a fixed step of at most "));
    EXPECT_LE(0.9 * bound / 1e-3 * (1 + 1e-7), 0.9 * bound / step);
  }
}

// A rate that is NaN, negative or thrown is named; an infinite one is too fast for any fixed step.
TEST(SimulatorTest, ABadDeclaredRateIsNamed) {
  DeclaredRate damper(1);
  damper.set_name("damper");
  Simulator simulator(damper);
  damper.set_rate(std::nan(""));
  EXPECT_THAT([&] { simulator.Initialize(); },
              ThrowsMessage<std::logic_error>(HasSubstr("its fastest rate 'its damper' (a decay) is nan at t = 0; "
                                                        "it must be >= 0")));
  damper.set_rate(-1);
  EXPECT_THROW(simulator.Initialize(), std::logic_error);
  damper.set_rate(std::nan(""), /*throws=*/true);
  EXPECT_THAT([&] { simulator.Initialize(); },
              ThrowsMessage<std::runtime_error>(HasSubstr(
                  "Simulator: system 'damper' failed computing its fastest rate 'its damper' at t = 0: no rate today")));
  damper.set_rate(std::numeric_limits<double>::infinity());
  EXPECT_THAT([&] { simulator.Initialize(); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("declares a decay rate 'its damper' beyond the double range, which no explicit "
                            "integrator follows at any step")));
  damper.set_rate(0);
  EXPECT_NO_THROW(simulator.Initialize());
}

}  // namespace
}  // namespace kappa
