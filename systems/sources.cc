#include "kappa/systems/sources.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <tuple>

#include <fmt/format.h>

namespace kappa::systems {

ConstantSource::ConstantSource(const Eigen::VectorXd& value) {
  if (value.size() < 1) throw std::invalid_argument("ConstantSource: the value must have size >= 1, got an empty one");
  for (Eigen::Index i = 0; i < value.size(); ++i) {
    if (!std::isfinite(value[i])) {
      throw std::invalid_argument(fmt::format("ConstantSource: entry {} of the value is {}", i, value[i]));
    }
  }
  value_index_ = DeclareNumericParameter("value", value);
  y_ = &DeclareVectorOutputPort("y", static_cast<int>(value.size()), &ConstantSource::CalcOutput,
                                std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*y_);
}

void ConstantSource::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  *y = EvalNumericParameter(context, value_index_);
}

FunctionSource::FunctionSource(int n, Function function) : function_(std::move(function)) {
  if (n < 1) throw std::invalid_argument(fmt::format("FunctionSource: the size must be >= 1, got {}", n));
  if (!function_) throw std::invalid_argument("FunctionSource: the function is empty");
  y_ = &DeclareVectorOutputPort(
      "y", n, [this](const Context& c, Eigen::VectorXd* y) { function_(c.get_time(), *y); }, std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*y_);
}

SineSource::SineSource(const Eigen::VectorXd& amplitude, const Eigen::VectorXd& frequency,
                       const Eigen::VectorXd& phase, const Eigen::VectorXd& offset) {
  const Eigen::Index n = amplitude.size();
  if (n == 0) throw std::invalid_argument("SineSource: 'amplitude' is empty");
  for (const auto& [name, v] : {std::pair<const char*, const Eigen::VectorXd*>{"frequency", &frequency},
                                {"phase", &phase}, {"offset", &offset}}) {
    if (v->size() != n) {
      throw std::invalid_argument(
          fmt::format("SineSource: '{}' has {} entries, 'amplitude' has {}", name, v->size(), n));
    }
  }
  // The framework refuses a NaN or Inf entry, naming the parameter and the entry.
  amplitude_ = DeclareNumericParameter("amplitude", amplitude);
  frequency_ = DeclareNumericParameter("frequency", frequency);
  phase_ = DeclareNumericParameter("phase", phase);
  offset_ = DeclareNumericParameter("offset", offset);
  y_ = &DeclareVectorOutputPort("y", static_cast<int>(n), &SineSource::CalcOutput, std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*y_);
}

SineSource::SineSource(double amplitude, double frequency, double phase, double offset)
    : SineSource(Eigen::VectorXd::Constant(1, amplitude), Eigen::VectorXd::Constant(1, frequency),
                 Eigen::VectorXd::Constant(1, phase), Eigen::VectorXd::Constant(1, offset)) {}

void SineSource::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  const double t = context.get_time();
  const Eigen::VectorXd& a = EvalNumericParameter(context, amplitude_);
  const Eigen::VectorXd& w = EvalNumericParameter(context, frequency_);
  const Eigen::VectorXd& phi = EvalNumericParameter(context, phase_);
  const Eigen::VectorXd& b = EvalNumericParameter(context, offset_);
  for (Eigen::Index i = 0; i < y->size(); ++i) (*y)[i] = a[i] * std::sin(w[i] * t + phi[i]) + b[i];
}

StepSource::StepSource(double step_time, const Eigen::VectorXd& initial, const Eigen::VectorXd& final)
    : step_time_(step_time), initial_(initial), final_(final) {
  if (!(step_time >= 0) || !std::isfinite(step_time)) {
    throw std::invalid_argument(fmt::format("StepSource: the step time must be >= 0 and finite, got {}", step_time));
  }
  if (initial.size() == 0 || initial.size() != final.size()) {
    throw std::invalid_argument(fmt::format("StepSource: the initial and final values must have the same size >= 1, got {} "
                                            "and {} entries",
                                            initial.size(), final.size()));
  }
  for (const auto& [name, v] : {std::pair<const char*, const Eigen::VectorXd*>{"initial", &initial}, {"final", &final}}) {
    for (Eigen::Index i = 0; i < v->size(); ++i) {
      if (!std::isfinite((*v)[i])) {
        throw std::invalid_argument(fmt::format("StepSource: entry {} of the {} value is {}", i, name, (*v)[i]));
      }
    }
  }
  const int held = DeclareDiscreteState(initial);
  y_ = &DeclareVectorOutputPort(
      "y", static_cast<int>(initial.size()),
      [this, held](const Context& c, Eigen::VectorXd* y) {
        const double t = c.get_time();
        if (t > step_time_) {
          *y = final_;
        } else if (t + PeriodicEventWindow(t) < step_time_) {
          *y = initial_;
        } else {
          *y = c.get_discrete_state(held);  // at step_time, or within the window before it that runs the switch
        }
      },
      std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*y_);
  // Once: the next event time, step_time + DBL_MAX, is never reached.
  DeclarePeriodicDiscreteUpdateEvent(std::numeric_limits<double>::max(), step_time, [this, held](Context& c) {
    c.get_mutable_discrete_state(held) = final_;
    return EventStatus::Succeeded();
  });
  // A segment that starts before step_time (the clock moved back after the switch) holds `initial` again:
  // otherwise the step ending at step_time, whose last stage is evaluated there, saw `final` (an rk4 error
  // of h/6 · (final − initial)). It runs before the periodic events due at the segment's start, so a
  // switch due then (within their rounding window of step_time) is not undone; and not after steps.
  DeclareSegmentStartEvent([this, held](Context& c) {
    if (c.get_time() < step_time_) c.get_mutable_discrete_state(held) = initial_;
    return EventStatus::Succeeded();
  });
}

StepSource::StepSource(double step_time, double initial, double final)
    : StepSource(step_time, Eigen::VectorXd::Constant(1, initial), Eigen::VectorXd::Constant(1, final)) {}

TrajectorySource::TrajectorySource(int n, Function function) : n_(n), function_(std::move(function)) {
  if (n < 1) throw std::invalid_argument(fmt::format("TrajectorySource: the size must be >= 1, got {}", n));
  if (!function_) throw std::invalid_argument("TrajectorySource: the trajectory function is empty");
  // One call of the function gives all three outputs, so they are one output group. They depend on time
  // alone: a context reuses them at an unchanged time (rk4's two midpoint stages share one).
  const auto ports =
      DeclareVectorOutputGroup<&TrajectorySource::CalcOutputs>({{"q_d", n}, {"qdot_d", n}, {"qddot_d", n}}, std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*ports[0]);
  q_ = ports[0];
  qdot_ = ports[1];
  qddot_ = ports[2];
}

void TrajectorySource::CalcOutputs(const Context& context, Eigen::VectorXd* const* outputs) const {
  function_(context.get_time(), *outputs[0], *outputs[1], *outputs[2]);
}

namespace {
std::invalid_argument EvaluateSizeError(const TrajectorySource& source) {
  return std::invalid_argument(
      fmt::format("TrajectorySource '{}': Evaluate needs vectors of size {}", source.GetDescription(), source.size()));
}
}  // namespace

void TrajectorySource::Evaluate(double t, Eigen::VectorXd& q, Eigen::VectorXd& qdot, Eigen::VectorXd& qddot) const {
  if (q.size() != n_ || qdot.size() != n_ || qddot.size() != n_) throw EvaluateSizeError(*this);
  function_(t, q, qdot, qddot);
  if (q.size() != n_ || qdot.size() != n_ || qddot.size() != n_) {
    // The function's fault, not the caller's: a runtime_error, as the outputs' check throws for the same.
    throw std::runtime_error(fmt::format(
        "TrajectorySource '{}': the trajectory function resized its vectors to {}, {} and {} (size {} expected)",
        GetDescription(), q.size(), qdot.size(), qddot.size(), n_));
  }
}

void TrajectorySource::Evaluate(double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qdot,
                                Eigen::Ref<Eigen::VectorXd> qddot) const {
  if (q.size() != n_ || qdot.size() != n_ || qddot.size() != n_) throw EvaluateSizeError(*this);
  Eigen::VectorXd q_own(n_), qdot_own(n_), qddot_own(n_);
  Evaluate(t, q_own, qdot_own, qddot_own);
  q = q_own;
  qdot = qdot_own;
  qddot = qddot_own;
}

void SinusoidalReference::Resize(int n) {
  const Eigen::Index old = std::min<Eigen::Index>(a.size(), w.size());
  Eigen::VectorXd new_a = Eigen::VectorXd::Zero(n), new_w = Eigen::VectorXd::Ones(n);
  const Eigen::Index kept = std::min<Eigen::Index>(old, n);
  new_a.head(kept) = a.head(kept);
  new_w.head(kept) = w.head(kept);
  a = std::move(new_a);
  w = std::move(new_w);
}

TrajectorySource::Function SinusoidalReference::AsFunction() const {
  if (a.size() == 0) throw std::invalid_argument("SinusoidalReference: no joint (field 'a' is empty)");
  if (a.size() != w.size()) {
    throw std::invalid_argument(fmt::format(
        "SinusoidalReference: {} amplitudes 'a' but {} frequencies 'w': give one of each per joint", a.size(), w.size()));
  }
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    for (auto [name, value] : {std::pair{"a", a[i]}, {"w", w[i]}}) {
      if (!std::isfinite(value)) {
        throw std::invalid_argument(
            fmt::format("SinusoidalReference: field '{}{}' must be finite, got {}", name, i + 1, value));
      }
    }
    // a·w² overflowing (a1 = 1e300, w1 = 1e10) made q̈_d infinite at every t, refused only later by the
    // design check, naming no field.
    if (!std::isfinite(a[i] * w[i] * w[i]) || !std::isfinite(a[i] * w[i])) {
      throw std::invalid_argument(fmt::format(
          "SinusoidalReference: fields 'a{0}' = {1} and 'w{0}' = {2} make the reference's derivatives overflow "
          "(a{0}·w{0}² = {3})",
          i + 1, a[i], w[i], a[i] * w[i] * w[i]));
    }
  }
  const int n = num_joints();
  const auto wrong_size = [n](Eigen::Index size) {
    // A TrajectorySource of another size would have it write past (or short of) its vectors.
    return std::invalid_argument(fmt::format(
        "SinusoidalReference: the reference is for {} joints; it was asked for {} (make the TrajectorySource of "
        "size {})",
        n, size, n));
  };
  if (n == 2) {
    // The paper's arm, unrolled (the same operations as the loop below, so the same bits): the loop cost the
    // paper's closed loop 0.42M instructions more in bench/framework_bench (65.59M against 65.17M).
    const double a1 = a[0], w1 = w[0], a2 = a[1], w2 = w[1];
    return [a1, w1, a2, w2, wrong_size](double t, Eigen::VectorXd& q, Eigen::VectorXd& qdot, Eigen::VectorXd& qddot) {
      if (q.size() != 2 || qdot.size() != 2 || qddot.size() != 2) throw wrong_size(q.size());
      const double s1 = std::sin(w1 * t), c1 = std::cos(w1 * t);
      const double s2 = std::sin(w2 * t), c2 = std::cos(w2 * t);
      q << a1 * s1, a2 * c2;
      qdot << a1 * w1 * c1, -a2 * w2 * s2;
      qddot << -a1 * w1 * w1 * s1, -a2 * w2 * w2 * c2;
    };
  }
  return [a = a, w = w, n, wrong_size](double t, Eigen::VectorXd& q, Eigen::VectorXd& qdot, Eigen::VectorXd& qddot) {
    if (q.size() != n || qdot.size() != n || qddot.size() != n) throw wrong_size(q.size());
    for (int i = 0; i < n; ++i) {
      const double s = std::sin(w[i] * t), c = std::cos(w[i] * t);
      if (i % 2 == 0) {  // joints 1, 3, …: a sin(w t)
        q[i] = a[i] * s;
        qdot[i] = a[i] * w[i] * c;
        qddot[i] = -a[i] * w[i] * w[i] * s;
      } else {  // joints 2, 4, …: a cos(w t)
        q[i] = a[i] * c;
        qdot[i] = -a[i] * w[i] * s;
        qddot[i] = -a[i] * w[i] * w[i] * c;
      }
    }
  };
}

}  // namespace kappa::systems
