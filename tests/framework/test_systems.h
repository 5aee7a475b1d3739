#pragma once

// Small blocks used by the framework tests: each with math simple enough to check by hand.

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "kappa/framework/leaf_system.h"

namespace kappa::test {

/// ẋ = −λ x (scalar), output "x" = x (no feedthrough).
class Decay final : public LeafSystem {
 public:
  explicit Decay(double lambda, double x0 = 1.0) : lambda_(lambda) {
    DeclareContinuousState(Eigen::VectorXd::Constant(1, x0), {"x"});
    DeclareVectorOutputPort(
        "x", 1, [](const Context& c, Eigen::VectorXd* y) { *y = c.get_continuous_state(); }, std::vector<int>{});
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d[0] = -lambda_ * c.get_continuous_state()[0];
  }
  double lambda_;
};

/// Harmonic oscillator ẍ = −ω² x as state [x, v]; input "force" (optional, added to the acceleration),
/// output "x".
class Oscillator final : public LeafSystem {
 public:
  explicit Oscillator(double omega, double x0 = 1.0, double v0 = 0.0) : omega_(omega) {
    DeclareVectorInputPort("force", 1, /*optional=*/true);
    Eigen::VectorXd s(2);
    s << x0, v0;
    DeclareContinuousState(s, {"x", "v"});
    DeclareVectorOutputPort(
        "x", 1, [](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_continuous_state()[0]; },
        std::vector<int>{});
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    const auto s = c.get_continuous_state();
    const double force = get_input_port(0).HasValue(c) ? EvalVectorInput(c, 0)[0] : 0.0;
    d[0] = s[1];
    d[1] = -omega_ * omega_ * s[0] + force;
  }
  double omega_;
};

/// y = k u with a size chosen at construction (direct feedthrough).
class Scale final : public LeafSystem {
 public:
  Scale(int n, double k) : k_(k) {
    DeclareVectorInputPort("u", n);
    DeclareVectorOutputPort("y", n, [this](const Context& c, Eigen::VectorXd* y) { *y = k_ * EvalVectorInput(c, 0); });
  }

 private:
  double k_;
};

/// Integrates its input: ẋ = u, y = x (no feedthrough).
class Accumulate final : public LeafSystem {
 public:
  explicit Accumulate(int n) {
    DeclareVectorInputPort("u", n);
    DeclareContinuousState(Eigen::VectorXd::Zero(n));
    DeclareVectorOutputPort(
        "y", n, [](const Context& c, Eigen::VectorXd* y) { *y = c.get_continuous_state(); }, std::vector<int>{});
  }

 private:
  void DoCalcTimeDerivatives(const Context& c, Eigen::Ref<Eigen::VectorXd> d) const override {
    d = EvalVectorInput(c, 0);
  }
};

/// Output "clock" = t.
class Clock final : public LeafSystem {
 public:
  Clock() {
    DeclareVectorOutputPort(
        "clock", 1, [](const Context& c, Eigen::VectorXd* y) { (*y)[0] = c.get_time(); }, std::vector<int>{});
  }
};

/// An output group from input "u" (size 1): "sum" = [u + t] and "powers" = [u², u³], computed by one
/// function that counts its calls in *calls: a std::function, or with `member` the member Calc given as
/// DeclareVectorOutputGroup<&Powers::Calc>.
class Powers final : public LeafSystem {
 public:
  explicit Powers(int* calls, bool member = false) : calls_(calls) {
    DeclareVectorInputPort("u", 1);
    if (member) {
      DeclareVectorOutputGroup<&Powers::Calc>({{"sum", 1}, {"powers", 2}}, std::vector<int>{0});
    } else {
      DeclareVectorOutputGroup(
          {{"sum", 1}, {"powers", 2}}, [this](const Context& c, Eigen::VectorXd* const* y) { Calc(c, y); },
          std::vector<int>{0});
    }
  }

 private:
  void Calc(const Context& c, Eigen::VectorXd* const* y) const {
    ++*calls_;
    const double u = EvalVectorInput(c, 0)[0];
    (*y[0])[0] = u + c.get_time();
    (*y[1])[0] = u * u;
    (*y[1])[1] = u * u * u;
  }
  int* calls_;
};

/// An abstract output of type std::string.
class Namer final : public LeafSystem {
 public:
  Namer() {
    DeclareAbstractOutputPort<std::string>(
        "label", std::string(), [](const Context&, std::string* s) { *s = "hello"; }, std::vector<int>{});
  }
  const OutputPort<std::string>& label() const {
    return static_cast<const OutputPort<std::string>&>(get_output_port(0));
  }
};

/// An abstract input of type std::string whose length is its vector output.
class Measurer final : public LeafSystem {
 public:
  Measurer() {
    label_ = &DeclareAbstractInputPort<std::string>("label");
    DeclareVectorOutputPort("length", 1, [this](const Context& c, Eigen::VectorXd* y) {
      (*y)[0] = static_cast<double>(label_->Eval(c).size());
    });
  }
  const InputPort<std::string>& label() const { return *label_; }

 private:
  const InputPort<std::string>* label_;
};

/// Abstract input of type int (to test type mismatches).
class IntSink final : public LeafSystem {
 public:
  IntSink() { in_ = &DeclareAbstractInputPort<int>("count"); }
  const InputPort<int>& count() const { return *in_; }

 private:
  const InputPort<int>* in_;
};

/// Output "y" = g·[sin t, t] with numeric parameter "gain" g, computed by a function that counts its calls in
/// `*calls` and throws std::runtime_error while `*fail` is true. No inputs, no state. With `independent`,
/// the output is declared independent of the continuous state (reused at an unchanged time).
class CountingClock final : public LeafSystem {
 public:
  CountingClock(bool independent, int* calls, const bool* fail = nullptr) {
    const int gain = DeclareNumericParameter("gain", Eigen::VectorXd::Ones(1));
    const auto& y = DeclareVectorOutputPort(
        "y", 2,
        [calls, fail, gain](const Context& c, Eigen::VectorXd* out) {
          ++*calls;
          if (fail != nullptr && *fail) throw std::runtime_error("CountingClock: asked to fail");
          const double g = c.get_numeric_parameter(gain)[0];
          (*out)[0] = g * std::sin(c.get_time());
          (*out)[1] = g * c.get_time();
        },
        std::vector<int>{});
    if (independent) DeclareOutputIndependentOfContinuousState(y);
  }
};

/// Declares an output independent of the continuous state in one of the ways LeafSystem must refuse.
class BadIndependentOutput final : public LeafSystem {
 public:
  enum class Way { kMayDependOnInput, kCopiesState, kForeignPort };
  explicit BadIndependentOutput(Way way) {
    DeclareVectorInputPort("u", 1);
    DeclareContinuousState(Eigen::VectorXd::Zero(1));
    const auto& y = DeclareVectorOutputPort("y", 1, [](const Context&, Eigen::VectorXd* out) { out->setZero(); });
    const auto& x = DeclareStateOutputPort("x", 0, 1);
    switch (way) {
      case Way::kMayDependOnInput:
        DeclareOutputIndependentOfContinuousState(y);
        break;
      case Way::kCopiesState:
        DeclareOutputIndependentOfContinuousState(x);
        break;
      case Way::kForeignPort: {
        CountingClock other(false, &calls_);
        DeclareOutputIndependentOfContinuousState(other.get_output_port(0));
        break;
      }
    }
  }

 private:
  void DoCalcTimeDerivatives(const Context&, Eigen::Ref<Eigen::VectorXd> d) const override { d.setZero(); }
  int calls_ = 0;
};

/// Output "y" = its discrete state d (size 1, from 0), declared independent of the continuous state. Its
/// per-step handler, at the first step ending at or after `t_change`, takes d's mutable reference, evaluates
/// y (0 then) and only then writes d = y + 1, as a handler may.
class HeldValue final : public LeafSystem {
 public:
  explicit HeldValue(double t_change) {
    DeclareDiscreteState(Eigen::VectorXd::Zero(1));
    const auto& y = DeclareVectorOutputPort(
        "y", 1, [](const Context& c, Eigen::VectorXd* out) { *out = c.get_discrete_state(0); }, std::vector<int>{});
    DeclareOutputIndependentOfContinuousState(y);
    DeclarePerStepPublishEvent([this, t_change](Context& c) {
      if (c.get_time() >= t_change - 1e-12 && !changed_) {
        changed_ = true;
        Eigen::VectorXd& d = c.get_mutable_discrete_state(0);
        const double y = EvalVectorOutput(c, 0)[0];
        d[0] = y + 1;
      }
      return EventStatus::Succeeded();
    });
  }

 private:
  mutable bool changed_ = false;
};

/// Counts its per-step events in its own abstract state (an int), as a logger appends to its log.
class StepCounter final : public LeafSystem {
 public:
  StepCounter() {
    DeclareAbstractState(0);
    DeclarePerStepPublishEvent([](Context& c) {
      ++c.get_mutable_abstract_state<int>(0);
      return EventStatus::Succeeded();
    });
  }
};

}  // namespace kappa::test
