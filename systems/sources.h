#pragma once

#include <functional>
#include <string>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"

namespace kappa::systems {

/// Output "y" (size of `value`): a constant vector. No inputs, no state.
class ConstantSource final : public LeafSystem {
 public:
  /// Throws std::invalid_argument for an empty `value`, and naming the entry if it has a NaN or Inf.
  explicit ConstantSource(const Eigen::VectorXd& value);
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;
  const OutputPort<Eigen::VectorXd>* y_;
  int value_index_;
};

/// Output "y" (n) = f(t), from a user function of time. Declared independent of the continuous state: the
/// function is called once per distinct time, so it must depend on t alone. No inputs, no state.
class FunctionSource final : public LeafSystem {
 public:
  /// Writes y(t) into y (already of size n). Assigning a vector of another size resizes y, which the output's
  /// check then refuses, naming the port (through an Eigen::Ref, the longer write went past its end, silently
  /// in Release); a function taking Eigen::Ref still works, unchecked.
  using Function = std::function<void(double t, Eigen::VectorXd& y)>;
  /// Throws std::invalid_argument if n < 1 or `function` is empty.
  FunctionSource(int n, Function function);
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  const OutputPort<Eigen::VectorXd>* y_;
  Function function_;
};

/// Output "y" = amplitude ⊙ sin(frequency ⊙ t + phase) + offset, entry by entry (frequency in rad/s,
/// phase in rad). Numeric parameters "amplitude", "frequency", "phase", "offset" (n each), which a context
/// may change. No inputs, no state.
class SineSource final : public LeafSystem {
 public:
  /// Throws std::invalid_argument naming the fields for empty vectors or vectors of different sizes, and
  /// naming the field and entry for a NaN or Inf.
  SineSource(const Eigen::VectorXd& amplitude, const Eigen::VectorXd& frequency, const Eigen::VectorXd& phase,
             const Eigen::VectorXd& offset);
  /// A scalar sine: y = amplitude sin(frequency t + phase) + offset.
  SineSource(double amplitude, double frequency, double phase = 0.0, double offset = 0.0);
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;
  const OutputPort<Eigen::VectorXd>* y_;
  int amplitude_, frequency_, phase_, offset_;  // parameter indices
};

/// Output "y": `initial` before `step_time`, `final` after it, with the jump resolved exactly: a
/// discrete update at step_time (an event time, so a step ends there) switches the held value, so the
/// step that ends at step_time integrates `initial` throughout and the next one `final`. (A function of
/// time alone cannot do this: both steps evaluate the source at step_time.) Away from step_time the output
/// is a function of time whatever is held: `initial` before step_time − PeriodicEventWindow(t), `final`
/// after step_time (so a context evaluated on its own, never simulated, reads the step too). Between the two
/// it is the held value, which the switch may set early: where a step ends or a segment starts within the
/// window before step_time (at t = 0 for a step at 1e-12), the switch runs there, and the steps from then on
/// integrate `final`. A segment that
/// starts before step_time (the clock moved back, see Simulator::AdvanceTo) holds `initial` again, so that
/// the step ending at step_time once more integrates `initial` throughout. No inputs, no continuous state.
class StepSource final : public LeafSystem {
 public:
  /// Throws std::invalid_argument for a step_time that is negative or not finite, vectors of different or
  /// zero sizes, or a NaN or Inf entry.
  StepSource(double step_time, const Eigen::VectorXd& initial, const Eigen::VectorXd& final);
  /// A scalar step from `initial` to `final`.
  StepSource(double step_time, double initial, double final);
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too
  double step_time() const { return step_time_; }

 private:
  const OutputPort<Eigen::VectorXd>* y_;
  double step_time_;
  Eigen::VectorXd initial_, final_;
};

/// A reference trajectory and its first two time derivatives, from a user function of time.
/// Outputs "q_d", "qdot_d", "qddot_d" (n each), declared independent of the continuous state: the function
/// is called once per distinct time, so it must depend on t alone. No inputs, no state.
class TrajectorySource final : public LeafSystem {
 public:
  /// Writes q_d(t), q̇_d(t), q̈_d(t) into the three vectors (already of size n). As FunctionSource's: a
  /// vector assigned another size is refused, naming the output.
  using Function = std::function<void(double t, Eigen::VectorXd& q, Eigen::VectorXd& qdot, Eigen::VectorXd& qddot)>;

  /// Throws std::invalid_argument if n < 1 or `function` is empty.
  TrajectorySource(int n, Function function);

  int size() const { return n_; }
  /// Evaluates the trajectory at time t (s) outside any diagram (design checks, plots). Throws
  /// std::invalid_argument naming the source unless the three vectors given have size n, and
  /// std::runtime_error (as the outputs' check does) if the trajectory function resized them.
  void Evaluate(double t, Eigen::VectorXd& q, Eigen::VectorXd& qdot, Eigen::VectorXd& qddot) const;
  /// The same into vectors of any storage: fixed-size (Eigen::Vector2d), a segment of a larger vector, a
  /// Map. Evaluated into vectors of its own and copied (it allocates); throws like the other.
  void Evaluate(double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qdot,
                Eigen::Ref<Eigen::VectorXd> qddot) const;

  const OutputPort<Eigen::VectorXd>& get_q_d_output() const { return *q_; }
  const OutputPort<Eigen::VectorXd>& get_qdot_d_output() const { return *qdot_; }
  const OutputPort<Eigen::VectorXd>& get_qddot_d_output() const { return *qddot_; }

 private:
  void CalcOutputs(const Context& context, Eigen::VectorXd* const* outputs) const;
  const OutputPort<Eigen::VectorXd>* q_;
  const OutputPort<Eigen::VectorXd>* qdot_;
  const OutputPort<Eigen::VectorXd>* qddot_;
  int n_;
  Function function_;
};

/// A sinusoid per joint, alternating sine and cosine as the paper's reference does: joint i (1-based) follows
/// q_d,i(t) = a_i sin(w_i t) for odd i and a_i cos(w_i t) for even i (rad, rad/s), with exact derivatives.
/// The defaults are the paper's two joints, q_d(t) = [a1 sin(w1 t), a2 cos(w2 t)] with a1 = 0.5, w1 = 1,
/// a2 = 2, w2 = 1/4; an arm of n joints takes n of each (a joint with a_i = 0 is held at 0).
struct SinusoidalReference {
  Eigen::VectorXd a = Eigen::Vector2d(0.5, 2.0);   ///< a_1 … a_n, rad
  Eigen::VectorXd w = Eigen::Vector2d(1.0, 0.25);  ///< w_1 … w_n, rad/s
  /// n, the number of joints (a's size).
  int num_joints() const { return static_cast<int>(a.size()); }
  /// Resizes a and w to n joints, keeping the first entries; new joints get a_i = 0, w_i = 1 (held at 0).
  void Resize(int n);
  /// Throws std::invalid_argument naming the fields ('a3', 1-based) if there is no joint, a and w differ in
  /// size, a value is not finite or a·w² overflows. The function refuses vectors of another size than n.
  TrajectorySource::Function AsFunction() const;
};

}  // namespace kappa::systems
