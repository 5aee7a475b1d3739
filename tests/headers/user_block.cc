// A block of a user's own, written against kappa's public headers the way the README says to, compiled with
// strict warnings as errors (tests/CMakeLists.txt: KAPPA_STRICT_WARNINGS): -Wconversion, -Wsign-conversion,
// -Wshadow, -Wold-style-cast and the rest, which a user's project may set, reach kappa's headers and the
// templates they instantiate in the user's code (DeclareVectorOutputPort<&S::Calc>, output groups, abstract
// ports, EvalInput), through add_subdirectory where they are not system headers. Exits 0 when the diagram
// computes what the block's equations give.
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/sources.h"
#include "kappa/systems/vector_logger.h"

namespace {

struct Label {
  std::string text;
};

// ẋ = u; outputs y = gain · x, a group (t, u), a label and x itself; a counter of 0.1 s ticks; a witness at
// x₀ = 0.5.
class Accumulator final : public kappa::LeafSystem {
 public:
  Accumulator() {
    u_ = &DeclareVectorInputPort("u", 2);
    label_in_ = &DeclareAbstractInputPort<Label>("label", /*optional=*/true);
    DeclareContinuousState(Eigen::VectorXd::Zero(2), {"x0", "x1"});
    ticks_ = DeclareDiscreteState(Eigen::VectorXd::Zero(1));
    gain_ = DeclareNumericParameter("gain", Eigen::VectorXd::Constant(1, 2.0));
    y_ = &DeclareVectorOutputPort<&Accumulator::CalcY>("y", 2, std::vector<int>{});
    group_ = DeclareVectorOutputGroup<&Accumulator::CalcTimeAndInput>({{"t", 1}, {"u_copy", 2}});
    label_out_ = &DeclareAbstractOutputPort<Label>("name", Label{"accumulator"},
                                                   [](const kappa::Context&, Label* l) { l->text = "accumulator"; });
    x_ = &DeclareStateOutputPort("x", 0, 2);
    DeclarePeriodicDiscreteUpdateEvent(0.1, 0.0, [this](kappa::Context& c) {
      c.get_mutable_discrete_state(ticks_)[0] += 1;
      return kappa::EventStatus::Succeeded();
    });
    DeclareWitnessFunction("x0 = 0.5", kappa::WitnessDirection::kCrossesZero,
                           [](const kappa::Context& c) { return c.get_continuous_state()[0] - 0.5; });
  }
  const kappa::InputPort<Eigen::VectorXd>& u() const { return *u_; }
  const kappa::OutputPort<Eigen::VectorXd>& y() const { return *y_; }
  const kappa::OutputPort<Eigen::VectorXd>& x() const { return *x_; }
  const kappa::OutputPort<Eigen::VectorXd>& u_copy() const { return *group_[1]; }
  const kappa::OutputPort<Label>& name() const { return *label_out_; }
  int ticks_index() const { return ticks_; }

 private:
  void CalcY(const kappa::Context& c, Eigen::VectorXd* y) const {
    *y = EvalNumericParameter(c, gain_)[0] * c.get_continuous_state();
  }
  void CalcTimeAndInput(const kappa::Context& c, Eigen::VectorXd* const* out) const {
    (*out[0])[0] = c.get_time();
    *out[1] = EvalInput(c, *u_);
  }
  void DoCalcTimeDerivatives(const kappa::Context& c, Eigen::Ref<Eigen::VectorXd> xdot) const override {
    xdot = EvalInput(c, *u_);
  }

  const kappa::InputPort<Eigen::VectorXd>* u_ = nullptr;
  const kappa::InputPort<Label>* label_in_ = nullptr;
  const kappa::OutputPort<Eigen::VectorXd>* y_ = nullptr;
  const kappa::OutputPort<Eigen::VectorXd>* x_ = nullptr;
  const kappa::OutputPort<Label>* label_out_ = nullptr;
  std::vector<const kappa::OutputPort<Eigen::VectorXd>*> group_;
  int ticks_ = -1, gain_ = -1;
};

}  // namespace

int main() try {
  kappa::DiagramBuilder b;
  auto* source = b.AddNamedSystem("source", std::make_unique<kappa::systems::ConstantSource>(Eigen::Vector2d(1, 2)));
  auto* block = b.AddNamedSystem("block", std::make_unique<Accumulator>());
  auto* log = b.AddNamedSystem("log", std::make_unique<kappa::systems::VectorLogger>(
                                          2, 0.25, std::vector<std::string>{"y0", "y1"}));
  b.Connect(source->get_output_port(), block->u());
  b.Connect(block->y(), log->get_input_port());
  auto diagram = b.Build("user_diagram");
  kappa::Simulator simulator(*diagram);
  simulator.AdvanceTo(1.0);
  const kappa::Context& context = diagram->GetSubsystemContext(*block, simulator.get_context());
  const Eigen::VectorXd& x = block->x().Eval(context);
  const kappa::systems::VectorLog& samples = log->GetLog(diagram->GetSubsystemContext(*log, simulator.get_context()));
  int failed = 0;
  const auto check = [&failed](bool ok, const char* what) {
    if (!ok) std::fprintf(stderr, "user_block: FAILED: %s\n", what);
    failed |= !ok;
  };
  // x(1) = ∫₀¹ u dt = (1, 2), to rounding (RK4 is exact on a constant derivative); y = 2 x.
  check(std::abs(x[0] - 1.0) < 1e-12 && std::abs(x[1] - 2.0) < 1e-12, "x(1) = (1, 2)");
  check(block->u_copy().Eval(context) == Eigen::Vector2d(1, 2), "the group's u_copy is u");
  check(block->name().Eval(context).text == "accumulator", "the abstract output");
  // Ticks at 0, 0.1, …, 1.0.
  check(context.get_discrete_state(block->ticks_index())[0] == 11.0, "eleven ticks by t = 1");
  // Samples at 0, 0.25, 0.5, 0.75, 1: y = 2 t (1, 2).
  check(samples.num_samples() == 5, "five samples");
  for (int k = 0; k < samples.num_samples(); ++k) {
    const double t = samples.times[static_cast<std::size_t>(k)];
    check(std::abs(samples.sample(k)[1] - 4 * t) < 1e-12, "y1 = 4 t at each sample");
  }
  // The block alone, as docs/blocks.md tests one: a context of its own, an input fixed, a state set.
  Accumulator alone;
  auto own = alone.CreateDefaultContext();
  own->FixInputPortValue(alone.u().get_index(), Eigen::Vector2d(1, 2));
  own->SetContinuousState(Eigen::Vector2d(0.5, 0.25));
  check(alone.y().Eval(*own) == Eigen::Vector2d(1.0, 0.5), "y = gain x on a context of the block's own");
  std::printf("user_block: x(1) = (%.15g, %.15g), %d samples\n", x[0], x[1], samples.num_samples());
  return failed;
} catch (const std::exception& e) {
  std::fprintf(stderr, "user_block: error: %s\n", e.what());
  return 2;
}
