#include "kappa/systems/primitives.h"

#include <cmath>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/integrators.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"
#include "tests/support/vectors.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

using test_support::Vec;

// ---------------------------------------------------------------------------------------------------------
// ConstantSource

// A block's get_input_port() / get_output_port() hid System's indexed ones: gain.get_input_port(0) did not
// compile. Both are there, and name the same port.
TEST(BlockPortsTest, TheIndexedAccessorsAreNotHidden) {
  Gain gain(2, 3.0);
  EXPECT_EQ(&gain.get_input_port(0), &gain.get_input_port());
  EXPECT_EQ(&gain.get_output_port(0), &gain.get_output_port());
  const ConstantSource source(Eigen::Vector2d(1, 2));
  EXPECT_EQ(&source.get_output_port(0), &source.get_output_port());
  EXPECT_THROW(gain.get_input_port(1), std::out_of_range);
}

TEST(ConstantSourceTest, PortsAndValue) {
  ConstantSource source(Vec({1.5, -2.0, 0.25}));
  EXPECT_EQ(source.num_input_ports(), 0);
  ASSERT_EQ(source.num_output_ports(), 1);
  EXPECT_EQ(source.get_output_port().get_name(), "y");
  EXPECT_EQ(source.get_output_port().size(), 3);
  EXPECT_EQ(source.num_continuous_states(), 0);
  auto context = source.CreateDefaultContext();
  const Eigen::VectorXd& y = source.get_output_port().Eval(*context);
  EXPECT_EQ(y, Vec({1.5, -2.0, 0.25}));
  // The value does not change with time.
  context->SetTime(12.0);
  EXPECT_EQ(source.get_output_port().Eval(*context), Vec({1.5, -2.0, 0.25}));
}

TEST(ConstantSourceTest, ValueIsANumericParameter) {
  ConstantSource source(Vec({1.0, 2.0}));
  auto context = source.CreateDefaultContext();
  const int index = source.GetNumericParameterIndex("value");
  context->SetNumericParameter(index, Vec({-3.0, 4.0}));
  EXPECT_EQ(source.get_output_port().Eval(*context), Vec({-3.0, 4.0}));
  EXPECT_THAT([&] { context->SetNumericParameter(index, Vec({1.0, kNaN})); },
              ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("'value'"), HasSubstr("entry 1"), HasSubstr("nan"))));
}

TEST(ConstantSourceTest, RejectsNonFiniteValues) {
  EXPECT_THAT([] { ConstantSource source(Vec({1.0, kNaN})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("ConstantSource: entry 1 of the value is nan")));
  EXPECT_THAT([] { ConstantSource source(Vec({kInf})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("ConstantSource: entry 0 of the value is inf")));
}

// ---------------------------------------------------------------------------------------------------------
// SineSource and FunctionSource

TEST(SineSourceTest, EachEntryIsItsOwnSine) {
  SineSource source(Vec({2.0, 0.5}), Vec({3.0, 1.0}), Vec({0.25, 0.0}), Vec({1.0, -1.0}));
  EXPECT_EQ(source.num_input_ports(), 0);
  EXPECT_EQ(source.get_output_port().size(), 2);
  auto context = source.CreateDefaultContext();
  context->SetTime(0.5);
  const Eigen::VectorXd& y = source.get_output_port().Eval(*context);
  EXPECT_DOUBLE_EQ(y[0], 2.0 * std::sin(1.75) + 1.0);
  EXPECT_DOUBLE_EQ(y[1], 0.5 * std::sin(0.5) - 1.0);
  // The amplitude is a parameter: a context's own value is used from then on.
  context->SetNumericParameter(source.GetNumericParameterIndex("amplitude"), Vec({0.0, 1.0}));
  EXPECT_DOUBLE_EQ(source.get_output_port().Eval(*context)[0], 1.0);
  EXPECT_DOUBLE_EQ(source.get_output_port().Eval(*context)[1], std::sin(0.5) - 1.0);
  // The scalar form.
  SineSource scalar(3.0, 2.0);
  auto scalar_context = scalar.CreateDefaultContext();
  scalar_context->SetTime(0.125);
  EXPECT_DOUBLE_EQ(scalar.get_output_port().Eval(*scalar_context)[0], 3.0 * std::sin(0.25));
}

TEST(SineSourceTest, RefusesMismatchedOrNonFiniteFields) {
  EXPECT_THAT([] { SineSource s(Vec({1.0, 2.0}), Vec({1.0}), Vec({0.0, 0.0}), Vec({0.0, 0.0})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("SineSource: 'frequency' has 1 entries, 'amplitude' has 2")));
  EXPECT_THAT([] { const Eigen::VectorXd none; SineSource s(none, none, none, none); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("SineSource: 'amplitude' is empty")));
  EXPECT_THAT([] { SineSource s(1.0, kInf); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("parameter 'frequency' entry 0 must be finite, got inf")));
}

// A function that assigns a vector of the wrong size resizes it (the functions take Eigen::VectorXd&), and the
// output's check refuses it, naming the block and the port: through an Eigen::Ref, as they once took, a
// 3-vector written into a 2-vector went past its end, silently in Release. Evaluate checks the same.
TEST(FunctionSourceTest, AFunctionThatWritesAnotherSizeIsRefusedNamingTheOutput) {
  FunctionSource source(2, [](double t, Eigen::VectorXd& y) {
    if (t == 0) {
      y = Eigen::Vector3d(t, t, t);
    } else {
      y[0] = t;
      y[1] = 2 * t;
    }
  });
  source.set_name("three_for_two");
  auto context = source.CreateDefaultContext();
  EXPECT_THAT([&] { source.get_output_port().Eval(*context); },
              ThrowsMessage<std::runtime_error>(
                  HasSubstr("system 'three_for_two' output port 'y' has 3 entries at t = 0, but was declared with 2")));
  // The refusal gave the output its size back: going on, the function fills 2 entries again (it wrote
  // into the 3 it had been refused with, past a 1-entry one in the same way).
  context->SetTime(1.0);
  EXPECT_EQ(source.get_output_port().Eval(*context), Vec({1.0, 2.0}));
  TrajectorySource trajectory(2, [](double, Eigen::VectorXd& q, Eigen::VectorXd& qd, Eigen::VectorXd& qdd) {
    q = Eigen::Vector3d::Zero();
    qd.setZero();
    qdd.setZero();
  });
  trajectory.set_name("reference");
  auto trajectory_context = trajectory.CreateDefaultContext();
  EXPECT_THAT([&] { trajectory.get_q_d_output().Eval(*trajectory_context); },
              ThrowsMessage<std::runtime_error>(HasSubstr("system 'reference' output port 'q_d' has 3 entries")));
  Eigen::VectorXd q(2), qd(2), qdd(2);
  // The function's fault either way: the same type as the output's refusal above.
  EXPECT_THAT([&] { trajectory.Evaluate(0.0, q, qd, qdd); },
              ThrowsMessage<std::runtime_error>(HasSubstr(
                  "TrajectorySource 'reference': the trajectory function resized its vectors to 3, 2 and 2 (size 2 expected)")));
}

TEST(FunctionSourceTest, DrivesAnIntegratorToTheIntegralOfItsFunction) {
  // y = t² into an integrator: x(2) = 8/3, which rk4 integrates exactly.
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem(
      "t_squared", std::make_unique<FunctionSource>(1, [](double t, Eigen::Ref<Eigen::VectorXd> y) { y[0] = t * t; }));
  auto* integrator = builder.AddNamedSystem("x", std::make_unique<Integrator>(1));
  builder.Connect(source->get_output_port(), integrator->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(2.0);
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 8.0 / 3.0, 1e-13);
  EXPECT_THAT([] { FunctionSource f(0, [](double, Eigen::Ref<Eigen::VectorXd>) {}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("FunctionSource: the size must be >= 1, got 0")));
  EXPECT_THAT([] { FunctionSource f(1, nullptr); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("FunctionSource: the function is empty")));
}

TEST(StepSourceTest, AStepBetweenGridPointsIsIntegratedExactly) {
  // 1 until 0.25 s, then 3, into an integrator stepped at 0.1 s: x(1) = 0.25 + 3·0.75 = 2.5 exactly, the
  // step ending at 0.25 all at 1 and the next all at 3 (a function of time would smear the jump over a step).
  for (const char* method : {"rk4", "dopri5"}) {
    DiagramBuilder builder;
    auto* step = builder.AddNamedSystem("step", std::make_unique<StepSource>(0.25, 1.0, 3.0));
    auto* integrator = builder.AddNamedSystem("x", std::make_unique<Integrator>(1));
    builder.Connect(step->get_output_port(), integrator->get_input_port());
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    IntegratorConfig config;
    config.fixed_step = 0.1;
    simulator.set_integrator(MakeIntegrator(method, config));
    simulator.AdvanceTo(0.25);
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 0.25, 1e-15) << method;
    simulator.AdvanceTo(1.0);
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 2.5, 1e-14) << method;
    EXPECT_EQ(simulator.get_statistics().discrete_updates, 1) << method;
    // The clock moved back before the step, the state reset: the step ending at 0.25 s integrates 1
    // throughout again (the held 3 made rk4's last stage there read 3: x(1) = 2.5 + 0.1·2/6).
    simulator.get_mutable_context().SetTime(0.05);
    simulator.get_mutable_context().SetContinuousState(Vec({0.05}));
    simulator.AdvanceTo(1.0);
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 2.5, 1e-14) << method;
    EXPECT_EQ(simulator.get_statistics().discrete_updates, 2) << method;
  }
  {
    // A step within the periodic events' rounding window of the start (1e-12 s) switches at Initialize;
    // the segment's reset runs before that switch, not after it (which left y at 0 for good). From then on
    // the output is the switched value: x(1) = 1 − 1e-12, to the window. (It read 0 at t = 0 until the
    // time passed 1e-12, so rk4's first stage integrated 0: x(1) = 1 − h/6.)
    DiagramBuilder builder;
    auto* step = builder.AddNamedSystem("step", std::make_unique<StepSource>(1e-12, 0.0, 1.0));
    auto* integrator = builder.AddNamedSystem("x", std::make_unique<Integrator>(1));
    builder.Connect(step->get_output_port(), integrator->get_input_port());
    auto diagram = builder.Build();
    Simulator simulator(*diagram);
    simulator.AdvanceTo(1.0);
    EXPECT_EQ(step->get_output_port().Eval(diagram->GetSubsystemContext(*step, simulator.get_context())), Vec({1.0}));
    EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], 1.0 - 1e-12, 2e-12);
    EXPECT_EQ(simulator.get_statistics().discrete_updates, 1);
  }
  // Evaluated on its own: a function of time away from the step whatever is held (a context never
  // simulated read `initial` after the step), the held value at it and within the window before it.
  StepSource step(1.0, Vec({0.0, 1.0}), Vec({2.0, -1.0}));
  auto context = step.CreateDefaultContext();
  context->SetTime(0.5);
  EXPECT_EQ(step.get_output_port().Eval(*context), Vec({0.0, 1.0}));
  context->SetTime(1.0);
  EXPECT_EQ(step.get_output_port().Eval(*context), Vec({0.0, 1.0}));
  context->SetTime(2.0);
  EXPECT_EQ(step.get_output_port().Eval(*context), Vec({2.0, -1.0}));
  context->get_mutable_discrete_state(0) = Vec({2.0, -1.0});
  for (const double t : {0.5, 1.0 - 2e-12}) {
    context->SetTime(t);
    EXPECT_EQ(step.get_output_port().Eval(*context), Vec({0.0, 1.0})) << t;
  }
  for (const double t : {1.0 - 5e-13, 1.0, 2.0}) {
    context->SetTime(t);
    EXPECT_EQ(step.get_output_port().Eval(*context), Vec({2.0, -1.0})) << t;
  }
}

TEST(StepSourceTest, RefusesBadTimesAndValues) {
  EXPECT_THAT([] { StepSource s(-1.0, 0.0, 1.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("StepSource: the step time must be >= 0 and finite, got -1")));
  EXPECT_THAT([] { StepSource s(1.0, Vec({0.0}), Vec({1.0, 2.0})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("same size >= 1, got 1 and 2 entries")));
  EXPECT_THAT([] { StepSource s(1.0, 0.0, kNaN); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("StepSource: entry 0 of the final value is nan")));
}

// ---------------------------------------------------------------------------------------------------------
// TrajectorySource and SinusoidalReference

TEST(TrajectorySourceTest, PortsAndValuesFromTheFunction) {
  // q = [t², 3], q̇ = [2t, 0], q̈ = [2, 0].
  TrajectorySource source(2, [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd,
                                Eigen::Ref<Eigen::VectorXd> qdd) {
    q << t * t, 3.0;
    qd << 2 * t, 0.0;
    qdd << 2.0, 0.0;
  });
  EXPECT_EQ(source.size(), 2);
  EXPECT_EQ(source.num_input_ports(), 0);
  ASSERT_EQ(source.num_output_ports(), 3);
  EXPECT_EQ(source.get_output_port(0).get_name(), "q_d");
  EXPECT_EQ(source.get_output_port(1).get_name(), "qdot_d");
  EXPECT_EQ(source.get_output_port(2).get_name(), "qddot_d");
  for (int i = 0; i < 3; ++i) EXPECT_EQ(source.get_output_port(i).size(), 2);

  auto context = source.CreateDefaultContext();
  context->SetTime(1.5);
  EXPECT_EQ(source.get_q_d_output().Eval(*context), Vec({2.25, 3.0}));
  EXPECT_EQ(source.get_qdot_d_output().Eval(*context), Vec({3.0, 0.0}));
  EXPECT_EQ(source.get_qddot_d_output().Eval(*context), Vec({2.0, 0.0}));

  Eigen::VectorXd q(2), qd(2), qdd(2);
  source.Evaluate(-2.0, q, qd, qdd);
  EXPECT_EQ(q, Vec({4.0, 3.0}));
  EXPECT_EQ(qd, Vec({-4.0, 0.0}));
  EXPECT_EQ(qdd, Vec({2.0, 0.0}));
}

TEST(TrajectorySourceTest, ConstructorAndEvaluateErrors) {
  const auto f = SinusoidalReference{}.AsFunction();
  EXPECT_THAT([&] { TrajectorySource s(0, f); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("TrajectorySource: the size must be >= 1, got 0")));
  EXPECT_THAT([] { TrajectorySource s(2, TrajectorySource::Function{}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the trajectory function is empty")));
  TrajectorySource source(2, f);
  Eigen::VectorXd q(3), qd(2), qdd(2);
  EXPECT_THAT([&] { source.Evaluate(0.0, q, qd, qdd); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Evaluate needs vectors of size 2")));
}

TEST(SinusoidalReferenceTest, MatchesThePapersFormulas) {
  // q_d = [0.5 sin t, 2 cos(t/4)], q̇_d = [0.5 cos t, −0.5 sin(t/4)], q̈_d = [−0.5 sin t, −0.125 cos(t/4)].
  TrajectorySource source(2, SinusoidalReference{}.AsFunction());
  Eigen::VectorXd q(2), qd(2), qdd(2);
  for (double t : {0.0, 0.3, 1.0, 2.5, 7.0, 29.9}) {
    source.Evaluate(t, q, qd, qdd);
    EXPECT_NEAR(q[0], 0.5 * std::sin(t), 1e-15) << t;
    EXPECT_NEAR(q[1], 2.0 * std::cos(t / 4), 1e-15) << t;
    EXPECT_NEAR(qd[0], 0.5 * std::cos(t), 1e-15) << t;
    EXPECT_NEAR(qd[1], -0.5 * std::sin(t / 4), 1e-15) << t;
    EXPECT_NEAR(qdd[0], -0.5 * std::sin(t), 1e-15) << t;
    EXPECT_NEAR(qdd[1], -0.125 * std::cos(t / 4), 1e-15) << t;
  }
  // Exact values at t = 0 and t = 2π.
  source.Evaluate(0.0, q, qd, qdd);
  EXPECT_EQ(q, Vec({0.0, 2.0}));
  EXPECT_EQ(qd, Vec({0.5, 0.0}));
  EXPECT_EQ(qdd, Vec({0.0, -0.125}));
  source.Evaluate(2 * M_PI, q, qd, qdd);
  EXPECT_NEAR(q[1], 0.0, 1e-15);
  EXPECT_NEAR(qd[0], 0.5, 1e-15);
  EXPECT_NEAR(qd[1], -0.5, 1e-15);
}

TEST(SinusoidalReferenceTest, OtherAmplitudesAndFrequencies) {
  SinusoidalReference reference;
  reference.a[0] = 1.5;
  reference.w[0] = 3.0;
  reference.a[1] = -0.7;
  reference.w[1] = 2.0;
  TrajectorySource source(2, reference.AsFunction());
  Eigen::VectorXd q(2), qd(2), qdd(2);
  const double t = 0.8;
  source.Evaluate(t, q, qd, qdd);
  EXPECT_NEAR(q[0], 1.5 * std::sin(3 * t), 1e-15);
  EXPECT_NEAR(q[1], -0.7 * std::cos(2 * t), 1e-15);
  EXPECT_NEAR(qd[0], 4.5 * std::cos(3 * t), 1e-14);
  EXPECT_NEAR(qd[1], 1.4 * std::sin(2 * t), 1e-14);
  EXPECT_NEAR(qdd[0], -13.5 * std::sin(3 * t), 1e-14);
  EXPECT_NEAR(qdd[1], 2.8 * std::cos(2 * t), 1e-14);
}

TEST(SinusoidalReferenceTest, DerivativesAgreeWithCentralDifferences) {
  SinusoidalReference reference;
  reference.w[1] = 0.7;  // the paper's values and a faster second joint
  for (const SinusoidalReference& ref : {SinusoidalReference{}, reference}) {
    TrajectorySource source(2, ref.AsFunction());
    Eigen::VectorXd q(2), qd(2), qdd(2), qp(2), qdp(2), qddp(2), qm(2), qdm(2), qddm(2);
    const double h = 1e-5;
    for (double t = 0.0; t < 30.0; t += 0.73) {
      source.Evaluate(t, q, qd, qdd);
      source.Evaluate(t + h, qp, qdp, qddp);
      source.Evaluate(t - h, qm, qdm, qddm);
      // Central differences: truncation O(h²) ≈ 1e-10, rounding ≈ 1e-16 / h ≈ 1e-11.
      EXPECT_LT(((qp - qm) / (2 * h) - qd).cwiseAbs().maxCoeff(), 1e-9) << t;
      EXPECT_LT(((qdp - qdm) / (2 * h) - qdd).cwiseAbs().maxCoeff(), 1e-9) << t;
    }
  }
}

TEST(SinusoidalReferenceTest, RejectsNonFiniteFields) {
  SinusoidalReference reference;
  reference.w[1] = kInf;
  EXPECT_THAT([&] { reference.AsFunction(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("SinusoidalReference: field 'w2' must be finite, got inf")));
  reference = {};
  reference.a[0] = kNaN;
  EXPECT_THAT([&] { reference.AsFunction(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("field 'a1'")));
}

TEST(SinusoidalReferenceTest, MoreJointsAlternateSineAndCosine) {
  SinusoidalReference reference;
  reference.a = Vec({0.5, 2.0, 0.3, -0.4});
  reference.w = Vec({1.0, 0.25, 0.7, 1.3});
  TrajectorySource source(4, reference.AsFunction());
  Eigen::VectorXd q(4), qd(4), qdd(4);
  const double t = 1.9;
  source.Evaluate(t, q, qd, qdd);
  // Joints 1 and 3 a sin(w t), joints 2 and 4 a cos(w t); the first two as the paper's.
  EXPECT_NEAR(q[0], 0.5 * std::sin(t), 1e-15);
  EXPECT_NEAR(q[1], 2.0 * std::cos(0.25 * t), 1e-15);
  EXPECT_NEAR(q[2], 0.3 * std::sin(0.7 * t), 1e-15);
  EXPECT_NEAR(q[3], -0.4 * std::cos(1.3 * t), 1e-15);
  EXPECT_NEAR(qd[2], 0.21 * std::cos(0.7 * t), 1e-15);
  EXPECT_NEAR(qd[3], 0.52 * std::sin(1.3 * t), 1e-15);
  EXPECT_NEAR(qdd[2], -0.147 * std::sin(0.7 * t), 1e-15);
  EXPECT_NEAR(qdd[3], 0.676 * std::cos(1.3 * t), 1e-15);
  // The first two joints give the bits the paper's two-joint reference (its own unrolled path) gives.
  TrajectorySource paper(2, SinusoidalReference{}.AsFunction());
  Eigen::VectorXd p(2), pd(2), pdd(2);
  for (double time = -3.0; time < 40.0; time += 0.37) {
    source.Evaluate(time, q, qd, qdd);
    paper.Evaluate(time, p, pd, pdd);
    ASSERT_EQ(q.head(2), p) << time;
    ASSERT_EQ(qd.head(2), pd) << time;
    ASSERT_EQ(qdd.head(2), pdd) << time;
  }
}

// Fixed-size vectors and segments of a larger one take the same values as dynamic ones.
TEST(SinusoidalReferenceTest, EvaluatesIntoVectorsOfAnyStorage) {
  TrajectorySource source(2, SinusoidalReference{}.AsFunction());
  Eigen::VectorXd q(2), qd(2), qdd(2);
  source.Evaluate(1.3, q, qd, qdd);
  Eigen::Vector2d q2, qd2, qdd2;
  source.Evaluate(1.3, q2, qd2, qdd2);
  EXPECT_EQ(Eigen::VectorXd(q2), q);
  EXPECT_EQ(Eigen::VectorXd(qd2), qd);
  EXPECT_EQ(Eigen::VectorXd(qdd2), qdd);
  Eigen::VectorXd packed = Eigen::VectorXd::Zero(7);
  source.Evaluate(1.3, packed.segment(1, 2), packed.segment(3, 2), packed.segment(5, 2));
  EXPECT_EQ(packed[0], 0.0);
  EXPECT_EQ(Eigen::VectorXd(packed.segment(1, 2)), q);
  EXPECT_EQ(Eigen::VectorXd(packed.segment(5, 2)), qdd);
  Eigen::Vector3d wrong;
  EXPECT_THAT([&] { source.Evaluate(1.3, wrong, qd2, qdd2); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Evaluate needs vectors of size 2")));
}

TEST(SinusoidalReferenceTest, ResizeKeepsJointsAndHoldsNewOnesAtZero) {
  SinusoidalReference reference;
  reference.Resize(3);
  EXPECT_EQ(reference.a, Vec({0.5, 2.0, 0.0}));
  EXPECT_EQ(reference.w, Vec({1.0, 0.25, 1.0}));
  TrajectorySource source(3, reference.AsFunction());
  Eigen::VectorXd q(3), qd(3), qdd(3);
  source.Evaluate(2.5, q, qd, qdd);
  EXPECT_EQ(q[2], 0.0);
  EXPECT_EQ(qd[2], 0.0);
  EXPECT_EQ(qdd[2], 0.0);
  reference.Resize(1);
  EXPECT_EQ(reference.a, Vec({0.5}));
  EXPECT_EQ(reference.num_joints(), 1);
}

TEST(SinusoidalReferenceTest, RejectsMismatchedSizesAndTheWrongSource) {
  SinusoidalReference reference;
  reference.w = Vec({1.0, 0.25, 0.5});
  EXPECT_THAT([&] { reference.AsFunction(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("2 amplitudes 'a' but 3 frequencies 'w'")));
  reference.a.resize(0);
  reference.w.resize(0);
  EXPECT_THAT([&] { reference.AsFunction(); }, ThrowsMessage<std::invalid_argument>(HasSubstr("no joint")));
  reference.Resize(3);
  reference.a[2] = 1e300;
  reference.w[2] = 1e10;
  EXPECT_THAT([&] { reference.AsFunction(); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("fields 'a3' = 1e+300 and 'w3' = 10000000000")));
  reference.a[2] = 0.1;
  TrajectorySource wrong(2, reference.AsFunction());
  Eigen::VectorXd q(2), qd(2), qdd(2);
  EXPECT_THAT([&] { wrong.Evaluate(0.0, q, qd, qdd); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the reference is for 3 joints; it was asked for 2")));
}

// ---------------------------------------------------------------------------------------------------------
// Gain

TEST(GainTest, ScalarGain) {
  Gain gain(3, -2.5);
  ASSERT_EQ(gain.num_input_ports(), 1);
  ASSERT_EQ(gain.num_output_ports(), 1);
  EXPECT_EQ(gain.get_input_port().get_name(), "u");
  EXPECT_EQ(gain.get_output_port().get_name(), "y");
  EXPECT_EQ(gain.get_input_port().size(), 3);
  EXPECT_EQ(gain.get_output_port().size(), 3);
  EXPECT_TRUE(gain.HasDirectFeedthrough(0, 0));
  auto context = gain.CreateDefaultContext();
  context->FixInputPortValue(0, Vec({1.0, -2.0, 0.5}));
  EXPECT_EQ(gain.get_output_port().Eval(*context), Vec({-2.5, 5.0, -1.25}));
}

TEST(GainTest, MatrixGain) {
  Eigen::MatrixXd K(2, 3);
  K << 1, 2, 3, -1, 0, 4;
  Gain gain(K);
  EXPECT_EQ(gain.get_input_port().size(), 3);
  EXPECT_EQ(gain.get_output_port().size(), 2);
  EXPECT_TRUE(gain.HasDirectFeedthrough(0, 0));
  auto context = gain.CreateDefaultContext();
  context->FixInputPortValue(0, Vec({1.0, 1.0, 2.0}));
  // [1 + 2 + 6, −1 + 0 + 8]
  EXPECT_EQ(gain.get_output_port().Eval(*context), Vec({9.0, 7.0}));
}

TEST(GainTest, ConstructorErrors) {
  EXPECT_THAT([] { Gain g(0, 1.0); }, ThrowsMessage<std::invalid_argument>(HasSubstr("Gain: the size must be >= 1, got 0")));
  EXPECT_THAT([] { Gain g(2, kNaN); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Gain: the gain must be finite, got nan")));
  EXPECT_THAT([] { Gain g(Eigen::MatrixXd(0, 0)); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Gain: the gain matrix is empty")));
  Eigen::MatrixXd K = Eigen::MatrixXd::Identity(2, 2);
  K(1, 0) = kInf;
  EXPECT_THAT([&] { Gain g(K); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Gain: the gain matrix has a non-finite entry inf")));
}

// ---------------------------------------------------------------------------------------------------------
// Adder

TEST(AdderTest, SignedSum) {
  Adder adder(2, {1.0, -1.0, 1.0});
  ASSERT_EQ(adder.num_input_ports(), 3);
  ASSERT_EQ(adder.num_output_ports(), 1);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(adder.get_input_port(i).get_name(), "u" + std::to_string(i));
    EXPECT_EQ(adder.get_input_port(i).size(), 2);
    EXPECT_TRUE(adder.HasDirectFeedthrough(i, 0));
  }
  EXPECT_EQ(adder.get_output_port().get_name(), "y");
  EXPECT_EQ(adder.get_output_port().size(), 2);
  auto context = adder.CreateDefaultContext();
  context->FixInputPortValue(0, Vec({1.0, 2.0}));
  context->FixInputPortValue(1, Vec({10.0, -20.0}));
  context->FixInputPortValue(2, Vec({0.5, 0.25}));
  // [1 − 10 + 0.5, 2 + 20 + 0.25]
  EXPECT_EQ(adder.get_output_port().Eval(*context), Vec({-8.5, 22.25}));
}

TEST(AdderTest, AllPlus) {
  Adder adder(3, 2);  // size 3, two inputs
  ASSERT_EQ(adder.num_input_ports(), 2);
  EXPECT_EQ(adder.get_output_port().size(), 3);
  auto context = adder.CreateDefaultContext();
  context->FixInputPortValue(0, Vec({1.0, 2.0, 3.0}));
  context->FixInputPortValue(1, Vec({-1.0, 0.5, 4.0}));
  EXPECT_EQ(adder.get_output_port().Eval(*context), Vec({0.0, 2.5, 7.0}));
}

TEST(AdderTest, ConstructorErrors) {
  EXPECT_THAT([] { Adder a(0, std::vector<double>{1.0}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Adder: the size must be >= 1, got 0")));
  EXPECT_THAT([] { Adder a(2, std::vector<double>{}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Adder: needs at least one input")));
  EXPECT_THAT([] { Adder a(2, std::vector<double>{1.0, 0.5}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("the sign of input u1 must be +1 or -1, got 0.5")));
}

// ---------------------------------------------------------------------------------------------------------
// Multiplexer and Demultiplexer

TEST(MultiplexerTest, Concatenates) {
  Multiplexer mux({2, 1, 3});
  ASSERT_EQ(mux.num_input_ports(), 3);
  EXPECT_EQ(mux.get_input_port(0).size(), 2);
  EXPECT_EQ(mux.get_input_port(1).size(), 1);
  EXPECT_EQ(mux.get_input_port(2).size(), 3);
  EXPECT_EQ(mux.get_input_port(2).get_name(), "u2");
  EXPECT_EQ(mux.get_output_port().size(), 6);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(mux.HasDirectFeedthrough(i, 0));
  auto context = mux.CreateDefaultContext();
  context->FixInputPortValue(0, Vec({1.0, 2.0}));
  context->FixInputPortValue(1, Vec({3.0}));
  context->FixInputPortValue(2, Vec({4.0, 5.0, 6.0}));
  EXPECT_EQ(mux.get_output_port().Eval(*context), Vec({1.0, 2.0, 3.0, 4.0, 5.0, 6.0}));
}

TEST(MultiplexerTest, ConstructorErrors) {
  EXPECT_THAT([] { Multiplexer m(std::vector<int>{}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Multiplexer: needs at least one input")));
  EXPECT_THAT([] { Multiplexer m({2, 0}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Multiplexer: input u1 has size 0; need >= 1")));
}

TEST(DemultiplexerTest, Splits) {
  Demultiplexer demux({1, 2, 1});
  ASSERT_EQ(demux.num_input_ports(), 1);
  ASSERT_EQ(demux.num_output_ports(), 3);
  EXPECT_EQ(demux.get_input_port().get_name(), "u");
  EXPECT_EQ(demux.get_input_port().size(), 4);
  EXPECT_EQ(demux.get_output_port(0).get_name(), "y0");
  EXPECT_EQ(demux.get_output_port(1).get_name(), "y1");
  EXPECT_EQ(demux.get_output_port(0).size(), 1);
  EXPECT_EQ(demux.get_output_port(1).size(), 2);
  EXPECT_EQ(demux.get_output_port(2).size(), 1);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(demux.HasDirectFeedthrough(0, i));
  auto context = demux.CreateDefaultContext();
  context->FixInputPortValue(0, Vec({7.0, 8.0, 9.0, 10.0}));
  EXPECT_EQ(demux.EvalVectorOutput(*context, 0), Vec({7.0}));
  EXPECT_EQ(demux.EvalVectorOutput(*context, 1), Vec({8.0, 9.0}));
  EXPECT_EQ(demux.EvalVectorOutput(*context, 2), Vec({10.0}));
}

TEST(DemultiplexerTest, ConstructorErrors) {
  EXPECT_THAT([] { Demultiplexer d(std::vector<int>{}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Demultiplexer: needs at least one output")));
  EXPECT_THAT([] { Demultiplexer d({3, -1}); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Demultiplexer: output y1 has size -1; need >= 1")));
}

// ---------------------------------------------------------------------------------------------------------
// Integrator

TEST(IntegratorTest, PortsStateAndDerivatives) {
  Integrator integrator(Vec({1.0, -2.0}));
  ASSERT_EQ(integrator.num_input_ports(), 1);
  ASSERT_EQ(integrator.num_output_ports(), 1);
  EXPECT_EQ(integrator.get_input_port().size(), 2);
  EXPECT_EQ(integrator.get_output_port().size(), 2);
  EXPECT_EQ(integrator.num_continuous_states(), 2);
  EXPECT_FALSE(integrator.HasDirectFeedthrough(0, 0));
  auto context = integrator.CreateDefaultContext();
  // No input value is needed for the output: it is the state.
  EXPECT_EQ(integrator.get_output_port().Eval(*context), Vec({1.0, -2.0}));
  context->FixInputPortValue(0, Vec({0.5, 3.0}));
  Eigen::VectorXd xdot(2);
  integrator.CalcTimeDerivatives(*context, xdot);
  EXPECT_EQ(xdot, Vec({0.5, 3.0}));
  context->SetContinuousState(Vec({4.0, 5.0}));
  EXPECT_EQ(integrator.get_output_port().Eval(*context), Vec({4.0, 5.0}));

  Integrator zero(3);
  auto zero_context = zero.CreateDefaultContext();
  EXPECT_EQ(zero.get_output_port().Eval(*zero_context), Eigen::VectorXd::Zero(3));
}

TEST(IntegratorTest, IntegratesAConstantToARamp) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("one", std::make_unique<ConstantSource>(Vec({2.0, -1.0})));
  auto* integrator = builder.AddNamedSystem("int", std::make_unique<Integrator>(Vec({1.0, 0.0})));
  builder.Connect(source->get_output_port(), integrator->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(1.5);
  const auto& c = diagram->GetSubsystemContext(*integrator, simulator.get_context());
  // x(t) = x0 + u t: [1 + 3, −1.5]
  EXPECT_NEAR(c.get_continuous_state()[0], 4.0, 1e-12);
  EXPECT_NEAR(c.get_continuous_state()[1], -1.5, 1e-12);
}

TEST(IntegratorTest, ConstructorErrors) {
  EXPECT_THAT([] { Integrator i(Eigen::VectorXd(0)); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Integrator: the state size must be >= 1")));
  EXPECT_THAT([] { Integrator i(Vec({0.0, kNaN})); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("Integrator: the initial state has a non-finite entry nan")));
}

// ---------------------------------------------------------------------------------------------------------
// ZeroOrderHold

TEST(ZeroOrderHoldTest, PortsAndFeedthrough) {
  ZeroOrderHold hold(2, 0.1);
  ASSERT_EQ(hold.num_input_ports(), 1);
  ASSERT_EQ(hold.num_output_ports(), 1);
  EXPECT_EQ(hold.get_input_port().size(), 2);
  EXPECT_EQ(hold.get_output_port().size(), 2);
  EXPECT_FALSE(hold.HasDirectFeedthrough(0, 0));
  EXPECT_EQ(hold.period(), 0.1);
  EXPECT_EQ(hold.num_continuous_states(), 0);
  ASSERT_EQ(hold.periodic_events().size(), 1u);
  EXPECT_EQ(hold.periodic_events()[0].period, 0.1);
  EXPECT_EQ(hold.periodic_events()[0].offset, 0.0);
  auto context = hold.CreateDefaultContext();
  EXPECT_EQ(hold.get_output_port().Eval(*context), Eigen::VectorXd::Zero(2));
}

// u(t) = [t, t²]: the hold must show u(k·period) for t in [k·period, (k+1)·period).
class TimeSquared {
 public:
  static TrajectorySource::Function Function() {
    return [](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qd, Eigen::Ref<Eigen::VectorXd> qdd) {
      q << t, t * t;
      qd << 1.0, 2 * t;
      qdd << 0.0, 2.0;
    };
  }
};

TEST(ZeroOrderHoldTest, HoldsItsInitialValueUntilTheFirstSample) {
  ZeroOrderHold hold(2, 0.1, 0.05, Eigen::Vector2d(3.0, -4.0));
  auto context = hold.CreateDefaultContext();
  context->FixInputPortValue(0, Eigen::Vector2d(1.0, 1.0));
  EXPECT_EQ(hold.EvalVectorOutput(*context, 0), Eigen::Vector2d(3.0, -4.0));
  EXPECT_THAT([] { ZeroOrderHold(2, 0.1, 0.0, Eigen::Vector3d::Zero()); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  ::testing::HasSubstr("ZeroOrderHold: the initial value has 3 entries for an input of size 2")));
  EXPECT_THAT([] { ZeroOrderHold(1, 0.1, 0.0, Eigen::VectorXd::Constant(1, std::nan(""))); },
              ::testing::ThrowsMessage<std::invalid_argument>(::testing::HasSubstr("non-finite entry nan")));
}

TEST(ZeroOrderHoldTest, HoldsTheSampleTakenAtMultiplesOfThePeriod) {
  const double period = 0.1;
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("u", std::make_unique<TrajectorySource>(2, TimeSquared::Function()));
  auto* hold = builder.AddNamedSystem("zoh", std::make_unique<ZeroOrderHold>(2, period));
  // Periodic publishes run after the discrete updates due at the same time; the per-step logger sees the
  // held value between samples.
  auto* on_grid = builder.AddNamedSystem("on_grid", std::make_unique<VectorLogger>(2, period));
  auto* per_step = builder.AddNamedSystem("per_step", std::make_unique<VectorLogger>(2));
  builder.Connect(source->get_q_d_output(), hold->get_input_port());
  builder.Connect(hold->get_output_port(), on_grid->get_input_port());
  builder.Connect(hold->get_output_port(), per_step->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = 0.03;  // not a divisor of the period: steps end on the sample times
  simulator.set_integrator(MakeIntegrator("rk4", config));
  simulator.AdvanceTo(1.0);
  EXPECT_EQ(simulator.get_statistics().discrete_updates, 11);

  const auto& grid = on_grid->GetLog(diagram->GetSubsystemContext(*on_grid, simulator.get_context()));
  ASSERT_EQ(grid.num_samples(), 11);
  for (int k = 0; k < grid.num_samples(); ++k) {
    const double tk = k * period;
    EXPECT_EQ(grid.times[k], tk);
    EXPECT_EQ(grid.sample(k)[0], tk) << k;
    EXPECT_EQ(grid.sample(k)[1], tk * tk) << k;
  }

  const auto& steps = per_step->GetLog(diagram->GetSubsystemContext(*per_step, simulator.get_context()));
  int checked = 0;
  for (int k = 0; k < steps.num_samples(); ++k) {
    const double t = steps.times[k];
    const double j = std::floor(t / period + 1e-9);
    if (std::abs(t - j * period) < 1e-9) continue;  // on a sample time the per-step publish precedes the update
    const double tj = j * period;
    EXPECT_NEAR(steps.sample(k)[0], tj, 1e-15) << "t = " << t;
    EXPECT_NEAR(steps.sample(k)[1], tj * tj, 1e-15) << "t = " << t;
    ++checked;
  }
  EXPECT_GT(checked, 20);
}

TEST(ZeroOrderHoldTest, OffsetDelaysTheFirstSample) {
  DiagramBuilder builder;
  auto* source = builder.AddNamedSystem("u", std::make_unique<TrajectorySource>(2, TimeSquared::Function()));
  auto* hold = builder.AddNamedSystem("zoh", std::make_unique<ZeroOrderHold>(2, 0.2, 0.05));
  builder.Connect(source->get_q_d_output(), hold->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  simulator.AdvanceTo(0.04);
  const auto& c = diagram->GetSubsystemContext(*hold, simulator.get_context());
  EXPECT_EQ(hold->get_output_port().Eval(c), Eigen::VectorXd::Zero(2)) << "initial value before the first sample";
  simulator.AdvanceTo(0.3);  // samples at 0.05 and 0.25
  EXPECT_NEAR(hold->get_output_port().Eval(c)[0], 0.25, 1e-15);
  EXPECT_NEAR(hold->get_output_port().Eval(c)[1], 0.0625, 1e-15);
}

TEST(ZeroOrderHoldTest, ConstructorErrors) {
  EXPECT_THAT([] { ZeroOrderHold z(0, 0.1); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("ZeroOrderHold: the size must be >= 1, got 0")));
  EXPECT_THAT([] { ZeroOrderHold z(2, 0.0); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("an event period must be positive and finite, got 0")));
  EXPECT_THAT([] { ZeroOrderHold z(2, kInf); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("an event period must be positive and finite, got inf")));
  EXPECT_THAT([] { ZeroOrderHold z(2, 0.1, -0.5); },
              ThrowsMessage<std::invalid_argument>(HasSubstr("an event offset must be >= 0 and finite, got -0.5")));
}

// ramp (x = t) → zero-order hold (period 0.1) → accumulator: the hold's output is computed at t = 0.2 by
// the step's last stage, before the update at 0.2 changes it; the update must not leave the old value.
TEST(PrimitivesTest, ZeroOrderHoldUpdateRefreshesItsReusedOutput) {
  DiagramBuilder b;
  auto* one = b.AddNamedSystem("one", std::make_unique<systems::ConstantSource>(Eigen::VectorXd::Ones(1)));
  auto* ramp = b.AddNamedSystem("ramp", std::make_unique<systems::Integrator>(Eigen::VectorXd::Zero(1)));
  auto* hold = b.AddNamedSystem("hold", std::make_unique<systems::ZeroOrderHold>(1, 0.1));
  auto* area = b.AddNamedSystem("area", std::make_unique<systems::Integrator>(Eigen::VectorXd::Zero(1)));
  b.Connect(one->get_output_port(), ramp->get_input_port());
  b.Connect(ramp->get_output_port(), hold->get_input_port());
  b.Connect(hold->get_output_port(), area->get_input_port());
  auto diagram = b.Build();
  ASSERT_TRUE(hold->IsOutputIndependentOfContinuousState(0));
  Simulator sim(*diagram);
  IntegratorConfig config;
  config.fixed_step = 0.01;
  sim.set_integrator(MakeIntegrator("rk4", config));
  sim.AdvanceTo(0.2);
  const Context& hold_context = diagram->GetSubsystemContext(*hold, sim.get_context());
  EXPECT_NEAR(hold->EvalVectorOutput(hold_context, 0)[0], 0.2, 1e-12);
  sim.AdvanceTo(0.3);
  // The hold held 0 on [0, 0.1), 0.1 on [0.1, 0.2), 0.2 on [0.2, 0.3).
  const Context& area_context = diagram->GetSubsystemContext(*area, sim.get_context());
  EXPECT_NEAR(area_context.get_continuous_state()[0], 0.03, 1e-12);
}

TEST(PrimitivesTest, SourcesDeclareTheirOutputsIndependent) {
  systems::TrajectorySource reference(2, systems::SinusoidalReference{}.AsFunction());
  for (int i = 0; i < reference.num_output_ports(); ++i) EXPECT_TRUE(reference.IsOutputIndependentOfContinuousState(i));
  systems::ConstantSource constant(Eigen::VectorXd::Ones(2));
  EXPECT_TRUE(constant.IsOutputIndependentOfContinuousState(0));
  systems::Integrator integrator(Eigen::VectorXd::Zero(1));
  EXPECT_FALSE(integrator.IsOutputIndependentOfContinuousState(0));
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// A short initial value is refused as a long one is: held as it is, a 1-entry state fed a 3-entry output.
TEST(ZeroOrderHoldTest, AnInitialValueShorterThanTheInputIsRefused) {
  EXPECT_THAT([] { ZeroOrderHold(3, 0.1, 0.0, Vec({1.0, 2.0})); },
              ThrowsMessage<std::invalid_argument>(
                  HasSubstr("ZeroOrderHold: the initial value has 2 entries for an input of size 3")));
}

}  // namespace
}  // namespace kappa::systems

// A user's file with both using-directives: `Integrator` is the block, and the integration method has a
// name of its own (it was kappa::Integrator, and `std::make_unique<Integrator>` failed to parse).
namespace {
TEST(IntegratorTest, BlockNameIsUnambiguousUnderBothUsingDirectives) {
  using namespace kappa;
  using namespace kappa::systems;
  DiagramBuilder builder;
  auto* x = builder.AddNamedSystem("x", std::make_unique<Integrator>(Eigen::VectorXd::Ones(1)));
  auto* minus = builder.AddNamedSystem("minus", std::make_unique<Gain>(1, -1.0));
  builder.Connect(x->get_output_port(), minus->get_input_port());
  builder.Connect(minus->get_output_port(), x->get_input_port());
  auto diagram = builder.Build();
  Simulator simulator(*diagram);
  IntegratorConfig config;
  config.fixed_step = 1e-3;
  std::unique_ptr<RungeKuttaIntegrator> method = MakeIntegrator("rk4", config);
  simulator.set_integrator(std::move(method));
  simulator.AdvanceTo(1.0);
  // ẋ = −x from 1: e⁻¹, RK4's global error at h = 1e-3 is ~1e-14.
  EXPECT_NEAR(simulator.get_context().get_continuous_state()[0], std::exp(-1.0), 1e-13);
}
}  // namespace
