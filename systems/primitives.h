#pragma once

#include <optional>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/leaf_system.h"

namespace kappa::systems {

/// y = K u. Input "u" (columns of K), output "y" (rows of K), direct feedthrough.
class Gain final : public LeafSystem {
 public:
  /// y = k u for vectors of size n. Throws std::invalid_argument for n < 1 or a non-finite k.
  Gain(int n, double k);
  /// y = K u. Throws std::invalid_argument for an empty or non-finite K.
  explicit Gain(const Eigen::MatrixXd& K);
  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;
  const InputPort<Eigen::VectorXd>* u_;
  const OutputPort<Eigen::VectorXd>* y_;
  Eigen::MatrixXd K_;
  std::optional<double> scalar_;  // set when K = k I: multiplied entry by entry
};

/// y = Σ sᵢ uᵢ. Inputs "u0", "u1", ... (size n each), output "y" (n), direct feedthrough.
class Adder final : public LeafSystem {
 public:
  /// `signs` has one entry (+1 or −1) per input. Throws std::invalid_argument for n < 1, no inputs or a
  /// sign that is neither +1 nor −1.
  Adder(int n, std::vector<double> signs);
  /// All-plus adder of `num_inputs` inputs of size n (the size first, as in the signed form: the two had
  /// their arguments in opposite orders). Throws std::invalid_argument for num_inputs < 1 or n < 1.
  Adder(int n, int num_inputs) : Adder(n, AllPlus(num_inputs)) {}
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  static std::vector<double> AllPlus(int num_inputs);
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;
  const OutputPort<Eigen::VectorXd>* y_;
  std::vector<double> signs_;
};

/// Concatenates inputs "u0", "u1", ... (of the given sizes) into output "y".
class Multiplexer final : public LeafSystem {
 public:
  /// Throws std::invalid_argument for no inputs or a size < 1.
  explicit Multiplexer(std::vector<int> sizes);
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  void CalcOutput(const Context& context, Eigen::VectorXd* y) const;
  const OutputPort<Eigen::VectorXd>* y_;
  std::vector<int> sizes_;
};

/// Splits input "u" into outputs "y0", "y1", ... of the given sizes, each depending only on "u".
class Demultiplexer final : public LeafSystem {
 public:
  /// Throws std::invalid_argument for no outputs or a size < 1.
  explicit Demultiplexer(std::vector<int> sizes);
  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too

 private:
  const InputPort<Eigen::VectorXd>* u_;
  std::vector<int> offsets_;
};

/// ẋ = u, y = x. Input "u" (n), output "y" (n, no direct feedthrough), state x (n, default `x0`).
class Integrator final : public LeafSystem {
 public:
  /// Zero initial state; throws std::invalid_argument for n < 1.
  explicit Integrator(int n) : Integrator(ZeroState(n)) {}
  /// Throws std::invalid_argument for an empty or non-finite x0.
  explicit Integrator(const Eigen::VectorXd& x0);
  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too

 private:
  static Eigen::VectorXd ZeroState(int n);
  void DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;
  const InputPort<Eigen::VectorXd>* u_;
  const OutputPort<Eigen::VectorXd>* y_;
};

/// Samples input "u" at t = offset + k·period and holds it on output "y" (no direct feedthrough). The held
/// value is discrete state, starting at `initial` (zeros if empty), which y holds until the first sample.
class ZeroOrderHold final : public LeafSystem {
 public:
  /// Throws std::invalid_argument for n < 1, a period that is not positive and finite, or an `initial` that
  /// is not empty, of size n and finite.
  ZeroOrderHold(int n, double period, double offset = 0.0, const Eigen::VectorXd& initial = Eigen::VectorXd());
  const InputPort<Eigen::VectorXd>& get_input_port() const { return *u_; }
  using System::get_input_port;  // get_input_port(i) too
  const OutputPort<Eigen::VectorXd>& get_output_port() const { return *y_; }
  using System::get_output_port;  // get_output_port(i) too
  double period() const { return period_; }

 private:
  const InputPort<Eigen::VectorXd>* u_;
  const OutputPort<Eigen::VectorXd>* y_;
  double period_;
};

}  // namespace kappa::systems
