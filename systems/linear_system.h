#pragma once

#include <memory>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"

namespace kappa::systems {

/// A continuous-time linear time-invariant system in state-space form:
///
///     ẋ = A x + B u,   y = C x + D u.
///
/// Input "u" (the columns of B), output "y" (the rows of C), continuous state x (the rows of A), starting at
/// `x0` (zeros if empty). Output y depends on u directly only when D has a nonzero entry: a strictly proper
/// system (D = 0 or empty: a filter, an actuator's lag, an observer) may close a loop without making it
/// algebraic, e.g. between the saturation and the plant of the paper's loop.
class LinearSystem final : public LeafSystem {
 public:
  /// Throws std::invalid_argument naming the matrix and both sizes unless A is square with at least one
  /// row, B has A's rows and at least one column, C has A's columns and at least one row, D is empty (zero)
  /// or has C's rows and B's columns, and x0 is empty or has A's rows; and naming the matrix and the entry
  /// for a non-finite entry.
  LinearSystem(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& C,
               const Eigen::MatrixXd& D = Eigen::MatrixXd(), const Eigen::VectorXd& x0 = Eigen::VectorXd());

  /// n independent first-order lags of time constant T: T ẏ = u − y (A = −I/T, B = I/T, C = I, D = 0), from
  /// y(0) = y0 (zeros if empty). The step response is 1 − e^(−t/T). Throws std::invalid_argument for n < 1,
  /// a T that is not positive and finite or so small that 1/T is not finite, or a y0 that is not empty, of
  /// size n and finite.
  static std::unique_ptr<LinearSystem> FirstOrderLag(int n, double time_constant,
                                                     const Eigen::VectorXd& y0 = Eigen::VectorXd());

  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

  const Eigen::MatrixXd& A() const { return A_; }
  const Eigen::MatrixXd& B() const { return B_; }
  const Eigen::MatrixXd& C() const { return C_; }
  /// The feedthrough, of C's rows and B's columns (zeros when none was given).
  const Eigen::MatrixXd& D() const { return D_; }
  /// Whether y depends on u directly (D has a nonzero entry).
  bool has_direct_feedthrough() const { return feedthrough_; }

 private:
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;

  Eigen::MatrixXd A_, B_, C_, D_;
  bool feedthrough_ = false;
  bool small_ = false;  // every matrix at most 8×8: products coefficient by coefficient
  const InputPort<Eigen::VectorXd>* u_ = nullptr;
  const OutputPort<Eigen::VectorXd>* y_ = nullptr;
};

/// The discrete-time counterpart, updated at t_k = offset + k·period:
///
///     x ← A x + B u(t_k)  at each t_k,   y(t) = C x + D u(t)  with the x held at t.
///
/// (after the update at t_k, x holds x[k+1] of the recursion x[k+1] = A x[k] + B u[k] from x[0] = x0.) Same
/// ports, shapes and messages as LinearSystem, its state discrete: a digital filter or controller. Without
/// feedthrough (D = 0 or empty) y depends on no input and is reused across a step's stages.
class DiscreteLinearSystem final : public LeafSystem {
 public:
  /// Throws std::invalid_argument as LinearSystem does (naming DiscreteLinearSystem), and for a period that is
  /// not positive and finite or an offset that is negative or not finite.
  DiscreteLinearSystem(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& C,
                       const Eigen::MatrixXd& D, double period, double offset = 0.0,
                       const Eigen::VectorXd& x0 = Eigen::VectorXd());

  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

  const Eigen::MatrixXd& A() const { return A_; }
  const Eigen::MatrixXd& B() const { return B_; }
  const Eigen::MatrixXd& C() const { return C_; }
  const Eigen::MatrixXd& D() const { return D_; }
  bool has_direct_feedthrough() const { return feedthrough_; }
  double period() const { return period_; }
  double offset() const { return offset_; }
  /// The index of x among the block's discrete-state groups (Context::get_discrete_state).
  int state_index() const { return state_; }

 private:
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;

  Eigen::MatrixXd A_, B_, C_, D_;
  bool feedthrough_ = false;
  double period_, offset_;
  int state_ = 0, scratch_ = 0;
  const InputPort<Eigen::VectorXd>* u_ = nullptr;
  const OutputPort<Eigen::VectorXd>* y_ = nullptr;
};

}  // namespace kappa::systems
