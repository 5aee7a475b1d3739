#include "kappa/framework/context.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/framework/leaf_system.h"
#include "kappa/framework/simulator.h"
#include "tests/framework/test_systems.h"

namespace kappa {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

class Parametrized final : public LeafSystem {
 public:
  Parametrized() {
    DeclareVectorInputPort("u", 2);
    gain_ = DeclareNumericParameter("gain", Eigen::VectorXd::Constant(1, 2.0), [](const Eigen::VectorXd& v) {
      if (v[0] <= 0) throw std::invalid_argument("Parametrized: parameter 'gain' must be > 0");
    });
    DeclareDiscreteState(Eigen::VectorXd::Constant(3, 7.0));
    DeclareAbstractState(std::string("start"));
    DeclareVectorOutputPort("y", 2, [this](const Context& c, Eigen::VectorXd* y) {
      *y = c.get_numeric_parameter(gain_)[0] * EvalVectorInput(c, 0);
    });
  }
  int gain_;
};

TEST(ContextTest, LeafEvaluatedAloneWithFixedInputs) {
  Parametrized system;
  system.set_name("p");
  auto context = system.CreateDefaultContext();
  context->FixInputPortValue(0, Eigen::Vector2d(1.5, -2.0));
  const Eigen::VectorXd& y = system.EvalVectorOutput(*context, 0);
  EXPECT_DOUBLE_EQ(y[0], 3.0);
  EXPECT_DOUBLE_EQ(y[1], -4.0);
  context->SetNumericParameter(0, Eigen::VectorXd::Constant(1, 0.5));
  EXPECT_DOUBLE_EQ(system.EvalVectorOutput(*context, 0)[0], 0.75);
  EXPECT_EQ(context->get_discrete_state(0), Eigen::VectorXd::Constant(3, 7.0));
  EXPECT_EQ(context->get_abstract_state<std::string>(0), "start");
  context->get_mutable_abstract_state<std::string>(0) = "changed";
  EXPECT_EQ(context->get_abstract_state<std::string>(0), "changed");
}

// Outputs declared with a member function, as an argument (called through the member pointer's bytes) or
// as a template argument (called by name): a virtual member dispatches to the override, and a block whose
// LeafSystem base is not its first base gets `this` adjusted, as a direct call would.
struct Tagged {
  virtual ~Tagged() = default;
  double tag = 100.0;
};
class MemberOutputs : public Tagged, public LeafSystem {
 public:
  MemberOutputs() {
    DeclareVectorInputPort("u", 1);
    DeclareVectorOutputPort("plain", 1, &MemberOutputs::Plain);
    DeclareVectorOutputPort("virtual", 1, &MemberOutputs::Virtual);
    DeclareVectorOutputPort<&MemberOutputs::Plain>("plain_named", 1);
    DeclareVectorOutputPort<&MemberOutputs::Virtual>("virtual_named", 1);
    DeclareVectorOutputPort<&MemberOutputs::Negated>("noexcept_named", 1);
  }
  void Negated(const Context&, Eigen::VectorXd* y) const noexcept { (*y)[0] = -tag; }
  virtual void Virtual(const Context& c, Eigen::VectorXd* y) const { (*y)[0] = -EvalVectorInput(c, 0)[0]; }

 private:
  void Plain(const Context& c, Eigen::VectorXd* y) const { (*y)[0] = tag + EvalVectorInput(c, 0)[0]; }
};
class MemberOutputsOverridden final : public MemberOutputs {
 public:
  void Virtual(const Context& c, Eigen::VectorXd* y) const override { (*y)[0] = 2 * EvalVectorInput(c, 0)[0]; }
};

TEST(ContextTest, MemberFunctionOutputsAreCalledOnTheRightObjectAndOverride) {
  MemberOutputsOverridden system;
  auto context = system.CreateDefaultContext();
  context->FixInputPortValue(0, Eigen::VectorXd::Constant(1, 3.0));
  EXPECT_EQ(system.EvalVectorOutput(*context, 0)[0], 103.0);  // tag, a member of the first base
  EXPECT_EQ(system.EvalVectorOutput(*context, 1)[0], 6.0);    // the override
  EXPECT_EQ(system.EvalVectorOutput(*context, 2)[0], 103.0);
  EXPECT_EQ(system.EvalVectorOutput(*context, 3)[0], 6.0);
  EXPECT_EQ(system.EvalVectorOutput(*context, 4)[0], -100.0);  // a noexcept member
}

TEST(ContextTest, ErrorsNameThePortOrParameter) {
  Parametrized system;
  system.set_name("p");
  auto context = system.CreateDefaultContext();
  EXPECT_THAT([&] { system.EvalVectorOutput(*context, 0); },
              ::testing::ThrowsMessage<std::logic_error>(AllOf(HasSubstr("input port 'u'"), HasSubstr("'p'"), HasSubstr("no value"))));
  EXPECT_THAT([&] { context->FixInputPortValue(0, Eigen::Vector3d::Zero()); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("input port 'u'"), HasSubstr("vector(2)"), HasSubstr("size 3"))));
  EXPECT_THAT([&] { context->SetNumericParameter(0, Eigen::VectorXd::Constant(1, -1.0)); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("'gain' must be > 0")));
  EXPECT_THAT([&] { context->SetNumericParameter(0, Eigen::VectorXd::Constant(1, std::nan(""))); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("'gain'"), HasSubstr("finite"))));
  EXPECT_THAT([&] { context->get_abstract_state<int>(0); },
              ::testing::ThrowsMessage<std::logic_error>(AllOf(HasSubstr("std::__cxx11::basic_string"), HasSubstr("int"))));
  EXPECT_THAT([&] { system.GetNumericParameterIndex("gian"); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("'gian'"), HasSubstr("'gain'"))));
  EXPECT_THAT([&] { system.GetInputPort("v"); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("no input port 'v'"), HasSubstr("'u'"))));
}

TEST(ContextTest, NonFiniteOutputIsAnErrorNamingThePort) {
  test::Scale scale(2, 10.0);  // 10 × 1e308 overflows
  scale.set_name("scale");
  auto context = scale.CreateDefaultContext();
  context->FixInputPortValue(0, Eigen::Vector2d(0.0, 1e308));
  context->SetTime(1.25);
  EXPECT_THAT([&] { scale.EvalVectorOutput(*context, 0); },
              ::testing::ThrowsMessage<std::runtime_error>(
                  AllOf(HasSubstr("'scale'"), HasSubstr("output port 'y' entry 1"), HasSubstr("inf"), HasSubstr("t = 1.25"))));
}

// A mass whose validator says only what is wrong: the framework names the system and the parameter.
class Mass final : public LeafSystem {
 public:
  explicit Mass(double m) {
    index = DeclareNumericParameter("mass", Eigen::VectorXd::Constant(1, m), [](const Eigen::VectorXd& v) {
      if (!(v[0] > 0)) throw std::invalid_argument(fmt::format("must be > 0, got {}", v[0]));
    });
  }
  int index;
};

TEST(ContextTest, AParameterValidatorsMessageIsGivenTheSystemAndParameterNames) {
  EXPECT_THAT([] { Mass(0.0); }, ::testing::ThrowsMessage<std::invalid_argument>(
                                     HasSubstr("parameter 'mass': must be > 0, got 0")));  // the default, at once
  Mass mass(2.0);
  mass.set_name("cart");
  auto context = mass.CreateDefaultContext();
  EXPECT_THAT([&] { context->SetNumericParameter(mass.index, Eigen::VectorXd::Constant(1, -1.0)); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  ::testing::StrEq("system 'cart', parameter 'mass': must be > 0, got -1")));
  EXPECT_EQ(context->get_numeric_parameter(mass.index)[0], 2.0);
}

// A NaN fixed on an input was reported later as whatever it reached (a NaN derivative), not as the input.
TEST(ContextTest, ANonFiniteFixedInputIsRefusedNamingThePortAndEntry) {
  test::Scale scale(2, 1.0);
  scale.set_name("scale");
  auto context = scale.CreateDefaultContext();
  EXPECT_THAT([&] { context->FixInputPortValue(0, Eigen::Vector2d(0.0, std::nan(""))); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("'scale'"), HasSubstr("input port 'u'"), HasSubstr("entry 1 is nan"))));
  EXPECT_THAT([&] {
    context->FixInputPortTypedValue<Eigen::VectorXd>(0, Eigen::Vector2d(-std::numeric_limits<double>::infinity(), 0));
  }, ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("entry 0 is -inf")));
  EXPECT_FALSE(scale.get_input_port(0).HasValue(*context)) << "nothing was fixed";
}

// Outputs whose functions resize the vector they are given: "y" (declared 2) to `y_size`, and the second
// port of the group ("a", "b", both declared 1) to `b_size`.
class Resizer final : public LeafSystem {
 public:
  Resizer(int y_size, int b_size) {
    set_name("resizer");
    DeclareVectorOutputPort("y", 2, [y_size](const Context&, Eigen::VectorXd* y) { *y = Eigen::VectorXd::Ones(y_size); });
    DeclareVectorOutputGroup({{"a", 1}, {"b", 1}}, [b_size](const Context&, Eigen::VectorXd* const* out) {
      (*out[0])[0] = 1.0;
      *out[1] = Eigen::VectorXd::Ones(b_size);
    });
  }
};

TEST(ContextTest, OutputResizedByItsFunctionIsAnErrorNamingThePortAndBothSizes) {
  // Growing and shrinking are both refused: a consumer sized by the declaration would read past a shrunk
  // vector, or silently ignore the extra entries of a grown one.
  for (int size : {5, 1, 0}) {
    Resizer resizer(size, 1);
    auto context = resizer.CreateDefaultContext();
    context->SetTime(0.5);
    EXPECT_THAT([&] { resizer.EvalVectorOutput(*context, 0); },
                ::testing::ThrowsMessage<std::runtime_error>(AllOf(
                    HasSubstr(fmt::format("system 'resizer' output port 'y' has {} entries at t = 0.5, but was declared with 2", size)),
                    HasSubstr("not resize it"))));
  }
  Resizer group(2, 3);
  auto context = group.CreateDefaultContext();
  EXPECT_THAT([&] { group.EvalVectorOutput(*context, 1); },
              ::testing::ThrowsMessage<std::runtime_error>(
                  HasSubstr("system 'resizer' output port 'b' has 3 entries at t = 0, but was declared with 1")));
  // Sizes as declared: no error.
  Resizer good(2, 1);
  auto good_context = good.CreateDefaultContext();
  EXPECT_EQ(good.EvalVectorOutput(*good_context, 0), Eigen::Vector2d(1.0, 1.0));
  EXPECT_EQ(good.EvalVectorOutput(*good_context, 2)[0], 1.0);
}

TEST(ContextTest, PortGivenAContextOfAnotherSystemThrowsNamingBoth) {
  test::Scale scale(2, 1.0);
  scale.set_name("scale");
  test::Clock clock;
  clock.set_name("clock");
  auto clock_context = clock.CreateDefaultContext();
  const auto& u = static_cast<const InputPort<Eigen::VectorXd>&>(scale.get_input_port(0));
  const auto message = HasSubstr("input port 'u' of system 'scale' was given a context of system 'clock'");
  EXPECT_THAT([&] { u.HasValue(*clock_context); }, ::testing::ThrowsMessage<std::invalid_argument>(message));
  EXPECT_THAT([&] { u.Eval(*clock_context); }, ::testing::ThrowsMessage<std::invalid_argument>(message));
  auto context = scale.CreateDefaultContext();
  EXPECT_FALSE(u.HasValue(*context));
  context->FixInputPortValue(0, Eigen::Vector2d(1.0, 2.0));
  EXPECT_EQ(u.Eval(*context), Eigen::Vector2d(1.0, 2.0));
}

// Two instances of one block (or of one diagram) go by one name: "system 'pd' was given a context of system
// 'pd'" read as a contradiction (a user review). The message says the context is another object's.
TEST(ContextTest, AContextOfAnotherInstanceOfTheSameNameIsSaidToBeSo) {
  test::Scale first(2, 1.0), second(2, 1.0);
  first.set_name("pd");
  second.set_name("pd");
  auto context = second.CreateDefaultContext();
  const auto another = HasSubstr("a context of another system named 'pd' (a context belongs to the system object "
                                 "that created it)");
  const auto& u = static_cast<const InputPort<Eigen::VectorXd>&>(first.get_input_port(0));
  EXPECT_THAT([&] { u.Eval(*context); }, ::testing::ThrowsMessage<std::invalid_argument>(another));
  EXPECT_THAT([&] { first.EvalOutput(*context, 0); }, ::testing::ThrowsMessage<std::invalid_argument>(another));
  EXPECT_THAT([&] { Simulator simulator(first, second.CreateDefaultContext()); },
              ::testing::ThrowsMessage<std::invalid_argument>(another));
}

TEST(ContextTest, ParameterNameOutOfRangeNamesTheSystem) {
  Parametrized p;
  p.set_name("p");
  EXPECT_EQ(p.GetNumericParameterName(0), "gain");
  EXPECT_THAT([&] { p.GetNumericParameterName(1); },
              ::testing::ThrowsMessage<std::out_of_range>(HasSubstr("system 'p' has 1 numeric parameters; there is no parameter 1")));
  EXPECT_THAT([&] { p.GetDiscreteStateSize(-1); },
              ::testing::ThrowsMessage<std::out_of_range>(HasSubstr("system 'p' has 1 discrete-state groups; there is no group -1")));
  EXPECT_EQ(p.GetDiscreteStateSize(0), 3);
}

// A leaf whose outputs are slices of its state [a, b, c, d, e]: "head" = [a, b], "tail" = [c, d, e].
class Sliced final : public LeafSystem {
 public:
  explicit Sliced(int head_size = 2, int tail_first = 2, int tail_size = 3) {
    DeclareContinuousState(Eigen::VectorXd::LinSpaced(5, 1.0, 5.0));
    DeclareStateOutputPort("head", 0, head_size);
    DeclareStateOutputPort("tail", tail_first, tail_size);
  }
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> xdot) const override { xdot.setZero(); }
};

TEST(ContextTest, StateOutputsCopyTheirSliceAndAreCheckedFinite) {
  Sliced sliced;
  auto context = sliced.CreateDefaultContext();
  EXPECT_EQ(sliced.EvalVectorOutput(*context, 0), Eigen::Vector2d(1, 2));
  EXPECT_EQ(sliced.EvalVectorOutput(*context, 1), Eigen::Vector3d(3, 4, 5));
  context->get_mutable_continuous_state()[4] = std::numeric_limits<double>::infinity();
  EXPECT_THAT([&] { sliced.EvalVectorOutput(*context, 1); },
              ::testing::ThrowsMessage<std::runtime_error>(::testing::AllOf(
                  ::testing::HasSubstr("output port 'tail' entry 2 is inf"), ::testing::HasSubstr("t = 0"))));
}

// Declares a state output over [0, 3), then tries to shrink the state to 2 entries.
class ShrinksItsState final : public LeafSystem {
 public:
  ShrinksItsState() {
    DeclareContinuousState(Eigen::Vector3d::Zero());
    DeclareStateOutputPort("y", 0, 3);
    DeclareContinuousState(Eigen::Vector2d::Zero());
  }
};

TEST(ContextTest, StateCannotShrinkUnderAStateOutput) {
  EXPECT_THAT([] { ShrinksItsState(); },
              ::testing::ThrowsMessage<std::invalid_argument>(::testing::AllOf(
                  ::testing::HasSubstr("a continuous state of size 2 would not hold the entries [0, 3)"),
                  ::testing::HasSubstr("state output port 'y'"))));
}

TEST(ContextTest, SetTimeAndContinuousStateRefusesAWrongSize) {
  Sliced sliced;
  auto context = sliced.CreateDefaultContext();
  EXPECT_THAT([&] { context->SetTimeAndContinuousState(1.0, Eigen::VectorXd::Zero(4)); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  ::testing::HasSubstr("continuous state has size 5, got a vector of size 4")));
  EXPECT_EQ(context->get_time(), 0.0);  // nothing changed
}

TEST(ContextTest, StateOutputOutsideTheStateIsRefusedByName) {
  EXPECT_THAT([] { Sliced(6); }, ::testing::ThrowsMessage<std::invalid_argument>(::testing::AllOf(
                                     ::testing::HasSubstr("state output port 'head'"),
                                     ::testing::HasSubstr("entries [0, 6)"), ::testing::HasSubstr("has 5"))));
  EXPECT_THAT([] { Sliced(2, 4, 2); }, ::testing::ThrowsMessage<std::invalid_argument>(
                                           ::testing::HasSubstr("state output port 'tail' copies continuous-state "
                                                                "entries [4, 6)")));
  EXPECT_THAT([] { Sliced(2, -1, 1); }, ::testing::ThrowsMessage<std::invalid_argument>(
                                            ::testing::HasSubstr("entries [-1, 0)")));
}

// Declared with a std::function or with the member as a template argument (DeclareVectorOutputGroup<&S::Calc>).
TEST(ContextTest, OutputGroupComputesAllItsPortsInOneCall) {
  for (const bool member : {false, true}) {
    SCOPED_TRACE(member ? "member" : "function");
    int calls = 0;
    test::Powers powers(&calls, member);
    powers.set_name("powers");
    ASSERT_EQ(powers.num_output_ports(), 2);
    EXPECT_EQ(powers.get_output_port(1).get_name(), "powers");
    EXPECT_EQ(powers.get_output_port(1).size(), 2);
    EXPECT_EQ(powers.GetOutputGroupLeader(0), 0);
    EXPECT_EQ(powers.GetOutputGroupLeader(1), 0);
    auto context = powers.CreateDefaultContext();
    context->FixInputPortValue(0, Eigen::VectorXd::Constant(1, 3.0));
    context->SetTime(0.5);
    // Evaluating either port alone computes the group (a leaf's EvalOutput always recomputes); all the
    // outputs at once take one call.
    EXPECT_EQ(powers.EvalVectorOutput(*context, 1), Eigen::Vector2d(9.0, 27.0));
    EXPECT_EQ(calls, 1);
    EXPECT_EQ(powers.EvalVectorOutput(*context, 0)[0], 3.5);
    EXPECT_EQ(calls, 2);
    context->SetTime(1.0);
    powers.EvalAllOutputs(*context);
    EXPECT_EQ(calls, 3);
    EXPECT_EQ(context->output_storage(0).get_value<Eigen::VectorXd>()[0], 4.0);
    EXPECT_EQ(context->output_storage(1).get_value<Eigen::VectorXd>(), Eigen::Vector2d(9.0, 27.0));
    // A non-finite entry is named by its own port, whichever port was asked for.
    context->FixInputPortValue(0, Eigen::VectorXd::Constant(1, 1e200));
    EXPECT_THAT([&] { powers.EvalVectorOutput(*context, 0); },
                ::testing::ThrowsMessage<std::runtime_error>(
                    AllOf(HasSubstr("system 'powers' output port 'powers' entry 0 is inf"), HasSubstr("t = 1"))));
  }
}

class BadGroup final : public LeafSystem {
 public:
  explicit BadGroup(std::vector<std::pair<std::string, int>> ports, std::vector<int> depends_on = {},
                    bool with_function = true) {
    set_name("bad");
    DeclareVectorInputPort("u", 1);
    VectorGroupCalc calc;
    if (with_function) calc = [](const Context&, Eigen::VectorXd* const*) {};
    DeclareVectorOutputGroup(std::move(ports), std::move(calc), std::move(depends_on));
  }
};

// An output "y", then a group that would reuse the name.
class GroupAfterPort final : public LeafSystem {
 public:
  GroupAfterPort() {
    set_name("late");
    DeclareVectorOutputPort("y", 1, [](const Context&, Eigen::VectorXd*) {});
    DeclareVectorOutputGroup({{"z", 1}, {"y", 1}}, [](const Context&, Eigen::VectorXd* const*) {});
  }
};

TEST(ContextTest, OutputGroupDeclarationErrorsNameTheSystemAndPort) {
  EXPECT_THAT([] { GroupAfterPort(); }, ::testing::ThrowsMessage<std::invalid_argument>(
                                            HasSubstr("system 'late' already has an output port named 'y'")));
  EXPECT_THAT([] { BadGroup({}); }, ::testing::ThrowsMessage<std::invalid_argument>(
                                        HasSubstr("system 'bad': an output group needs 1 to 16 ports, got 0")));
  std::vector<std::pair<std::string, int>> many;
  for (int i = 0; i < 17; ++i) many.push_back({"y" + std::to_string(i), 1});
  EXPECT_THAT([&] { BadGroup{many}; }, ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("got 17")));
  EXPECT_THAT([] { BadGroup({{"a", 1}, {"b", -2}}); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("port 'b' needs a size >= 0, got -2")));
  EXPECT_THAT([] { BadGroup({{"a", 1}}, {3}); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("'a' is declared to depend on input port 3")));
  EXPECT_THAT([] { BadGroup({{"a", 1}, {"a", 2}}); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("system 'bad': output group names port 'a' twice")));
  EXPECT_THAT([] { BadGroup({{"a", 1}}, {}, /*with_function=*/false); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("system 'bad': the output group's function is empty")));
}

TEST(ContextTest, FiniteCheckAgreesWithIsfiniteOnEveryKindOfDouble) {
  // LeafSystem::AllFinite reads exponent bits; std::isfinite is the reference, on every class of double,
  // at every position of arrays of every length up to 13 (one to three turns of four, and every tail).
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const double specials[] = {0.0,
                             -0.0,
                             1.0,
                             -2.5,
                             std::numeric_limits<double>::min(),
                             std::numeric_limits<double>::denorm_min(),
                             -std::numeric_limits<double>::denorm_min(),
                             std::numeric_limits<double>::max(),
                             std::numeric_limits<double>::lowest(),
                             std::nextafter(std::numeric_limits<double>::max(), kInf),
                             kInf,
                             -kInf,
                             std::numeric_limits<double>::quiet_NaN(),
                             -std::numeric_limits<double>::quiet_NaN(),
                             std::numeric_limits<double>::signaling_NaN()};
  for (int n = 1; n <= 13; ++n) {
    for (int at = 0; at < n; ++at) {
      for (double special : specials) {
        std::vector<double> x(n, 0.5);
        x[at] = special;
        EXPECT_EQ(LeafSystem::AllFinite(x.data(), n), static_cast<bool>(std::isfinite(special)))
            << "n = " << n << ", entry " << at << " = " << special;
        EXPECT_EQ(LeafSystem::AllFiniteScalar(x.data(), n), static_cast<bool>(std::isfinite(special)))
            << "n = " << n << ", entry " << at << " = " << special;
        // The copying variant (state outputs) gives the same answer and copies every bit.
        std::vector<double> copy(n + 1, 7.0);
        EXPECT_EQ(LeafSystem::CopyFinite(x.data(), n, copy.data()), static_cast<bool>(std::isfinite(special)));
        EXPECT_EQ(std::memcmp(copy.data(), x.data(), sizeof(double) * n), 0) << "n = " << n;
        EXPECT_EQ(copy[n], 7.0) << "wrote past the end, n = " << n;
      }
    }
  }
  EXPECT_TRUE(LeafSystem::AllFinite(nullptr, 0));
  EXPECT_TRUE(LeafSystem::AllFiniteScalar(nullptr, 0));
}

TEST(ContextTest, NonFiniteDerivativeNamesTheStateEntry) {
  test::Oscillator osc(1.0, std::numeric_limits<double>::quiet_NaN());
  osc.set_name("osc");
  auto context = osc.CreateDefaultContext();
  Eigen::VectorXd d(2);
  EXPECT_THAT([&] { osc.CalcTimeDerivatives(*context, d); },
              ::testing::ThrowsMessage<std::runtime_error>(AllOf(HasSubstr("'osc'"), HasSubstr("continuous state v"))));
}

TEST(ContextTest, AbstractPortsCarryAnyType) {
  test::Measurer measurer;
  auto context = measurer.CreateDefaultContext();
  context->FixInputPortTypedValue<std::string>(0, "four");
  EXPECT_DOUBLE_EQ(measurer.EvalVectorOutput(*context, 0)[0], 4.0);
  EXPECT_THAT([&] { context->FixInputPortTypedValue<int>(0, 4); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("input port 'label'")));
}

// EvalOutputValue<T> reads an output as its type and, for another type, names the port (EvalOutput's
// AbstractValue alone could name only the two types).
TEST(ContextTest, EvalOutputValueReadsTheTypeAndNamesThePortOfAMismatch) {
  test::Namer namer;
  namer.set_name("namer");
  auto context = namer.CreateDefaultContext();
  EXPECT_EQ(namer.EvalOutputValue<std::string>(*context, 0), "hello");
  EXPECT_EQ(&namer.EvalOutputValue<std::string>(*context, 0), &namer.label().Eval(*context));
  EXPECT_THAT([&] { namer.EvalOutputValue<double>(*context, 0); },
              ::testing::ThrowsMessage<std::logic_error>(HasSubstr("output port 'label' of system 'namer' holds a value of type 'std::")));
  test::Measurer measurer;
  auto measured = measurer.CreateDefaultContext();
  measured->FixInputPortTypedValue<std::string>(0, "four");
  EXPECT_EQ(measurer.EvalOutputValue<Eigen::VectorXd>(*measured, 0), measurer.EvalVectorOutput(*measured, 0));
  EXPECT_EQ(measurer.EvalOutputValue<Eigen::VectorXd>(*measured, 0)[0], 4.0);  // "four" has 4 characters
}

// From a mutation review: each test below fails on a mutant of the code that every other test passed.
// An output declared to depend on input `dependency` of a leaf with `inputs` vector inputs.
class DependsOn final : public LeafSystem {
 public:
  DependsOn(int inputs, int dependency) {
    set_name("deps");
    for (int i = 0; i < inputs; ++i) DeclareVectorInputPort("u" + std::to_string(i), 1);
    DeclareVectorOutputPort(
        "y", 1, [](const Context&, Eigen::VectorXd* y) { y->setZero(); }, std::vector<int>{dependency});
  }
};

// The dependency list names existing inputs: index num_input_ports() is one past the last (the diagram's
// evaluation order then read that input's source past the end of the leaf's list).
TEST(ContextTest, ADependencyOnTheInputJustPastTheLastIsRefused) {
  EXPECT_NO_THROW(DependsOn(2, 1));
  EXPECT_THAT([] { DependsOn(2, 2); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("system 'deps': output port 'y' is declared to depend on input port 2"),
                        HasSubstr("which does not exist"))));
  EXPECT_THAT([] { DependsOn(0, 0); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("depend on input port 0")));
}

// An output declared to depend on an input, explicitly, cannot be declared independent of the continuous
// state: the input may follow the state (an integrator's output fed back), and a reused output would be
// stale. The catalogue covers the default dependencies (all inputs); a list naming one is refused alike.
class IndependentButReadsItsInput final : public LeafSystem {
 public:
  IndependentButReadsItsInput() {
    set_name("reader");
    DeclareVectorInputPort("u", 1);
    const auto& y = DeclareVectorOutputPort(
        "y", 1, [this](const Context& c, Eigen::VectorXd* out) { *out = EvalVectorInput(c, 0); }, std::vector<int>{0});
    DeclareOutputIndependentOfContinuousState(y);
  }
};

TEST(ContextTest, AnOutputDeclaredToReadAnInputCannotBeDeclaredIndependentOfTheState) {
  EXPECT_THAT([] { IndependentButReadsItsInput(); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("system 'reader': output port 'y' may depend on input ports"),
                        HasSubstr("declare it with an empty dependency list"))));
}

// An event's offset must be finite: +inf passed the check (`!(offset >= 0)` alone), and the event then never
// ran, without a word.
class OffsetEvent final : public LeafSystem {
 public:
  OffsetEvent(double offset, bool publish) {
    set_name("late");
    auto handler = [](Context&) { return EventStatus::Succeeded(); };
    if (publish) {
      DeclarePeriodicPublishEvent(0.1, offset, handler);
    } else {
      DeclarePeriodicDiscreteUpdateEvent(0.1, offset, handler);
    }
  }
};

TEST(ContextTest, AnInfiniteEventOffsetIsRefused) {
  const double inf = std::numeric_limits<double>::infinity();
  for (const bool publish : {true, false}) {
    EXPECT_THAT([&] { OffsetEvent(inf, publish); },
                ::testing::ThrowsMessage<std::invalid_argument>(
                    HasSubstr("system 'late': an event offset must be >= 0 and finite, got inf")))
        << publish;
    EXPECT_NO_THROW(OffsetEvent(1e9, publish));
  }
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// The time must be finite: an infinite time was accepted, and every periodic event and source then saw it.
TEST(ContextTest, SetTimeRefusesANonFiniteTime) {
  test::Decay decay(1.0);
  auto context = decay.CreateDefaultContext();
  for (const double t : {std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                         std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_THAT([&] { context->SetTime(t); },
                ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("time must be finite"))) << t;
  }
  EXPECT_EQ(context->get_time(), 0.0);
}

}  // namespace
}  // namespace kappa
