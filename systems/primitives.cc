#include "kappa/systems/primitives.h"

#include <cmath>
#include <limits>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa::systems {

namespace {
void RequireFinite(const char* block, const char* what, const Eigen::Ref<const Eigen::MatrixXd>& m) {
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    if (!std::isfinite(m.data()[i])) {
      throw std::invalid_argument(fmt::format("{}: {} has a non-finite entry {}", block, what, m.data()[i]));
    }
  }
}
// The sum of port sizes, each >= 1, summed in 64 bits: Multiplexer({INT_MAX, 1}) overflowed int and was
// refused for a size of -2147483648 that nobody gave.
int TotalSize(const char* block, const char* port, const std::vector<int>& sizes) {
  long long total = 0;
  for (size_t i = 0; i < sizes.size(); ++i) {
    if (sizes[i] < 1) throw std::invalid_argument(fmt::format("{}: {}{} has size {}; need >= 1", block, port, i, sizes[i]));
    total += sizes[i];
  }
  if (total > std::numeric_limits<int>::max()) {
    throw std::invalid_argument(fmt::format("{}: the sizes of {}0... add up to {}, more than the largest port size {}",
                                            block, port, total, std::numeric_limits<int>::max()));
  }
  return static_cast<int>(total);
}
}  // namespace

std::vector<double> Adder::AllPlus(int num_inputs) {
  if (num_inputs < 1) throw std::invalid_argument(fmt::format("Adder: the number of inputs must be >= 1, got {}", num_inputs));
  return std::vector<double>(static_cast<size_t>(num_inputs), 1.0);
}

Eigen::VectorXd Integrator::ZeroState(int n) {
  if (n < 1) throw std::invalid_argument(fmt::format("Integrator: the state size must be >= 1, got {}", n));
  return Eigen::VectorXd::Zero(n);
}

Gain::Gain(int n, double k) {
  if (n < 1) throw std::invalid_argument(fmt::format("Gain: the size must be >= 1, got {}", n));
  if (!std::isfinite(k)) throw std::invalid_argument(fmt::format("Gain: the gain must be finite, got {}", k));
  // k·I is kept as k alone: an n×n matrix would cost n² doubles for n numbers' worth of work.
  scalar_ = k;
  u_ = &DeclareVectorInputPort("u", n);
  y_ = &DeclareVectorOutputPort<&Gain::CalcOutput>("y", n);
}

Gain::Gain(const Eigen::MatrixXd& K) : K_(K) {
  if (K.size() == 0) throw std::invalid_argument("Gain: the gain matrix is empty");
  RequireFinite("Gain", "the gain matrix", K);
  u_ = &DeclareVectorInputPort("u", static_cast<int>(K.cols()));
  y_ = &DeclareVectorOutputPort<&Gain::CalcOutput>("y", static_cast<int>(K.rows()));
}

void Gain::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  const Eigen::VectorXd& u = EvalInput(context, *u_);
  if (scalar_) {
    // k·I: one multiply per entry.
    const double k = *scalar_;
    for (Eigen::Index i = 0; i < u.size(); ++i) (*y)[i] = k * u[i];
    return;
  }
  // Small gains are multiplied coefficient by coefficient: Eigen's blocked kernel costs more at these sizes.
  if (K_.rows() <= 8 && K_.cols() <= 8) {
    y->noalias() = K_.lazyProduct(u);
  } else {
    y->noalias() = K_ * u;
  }
}

Adder::Adder(int n, std::vector<double> signs) : signs_(std::move(signs)) {
  if (n < 1) throw std::invalid_argument(fmt::format("Adder: the size must be >= 1, got {}", n));
  if (signs_.empty()) throw std::invalid_argument("Adder: needs at least one input");
  for (size_t i = 0; i < signs_.size(); ++i) {
    if (signs_[i] != 1.0 && signs_[i] != -1.0) {
      throw std::invalid_argument(fmt::format("Adder: the sign of input u{} must be +1 or -1, got {}", i, signs_[i]));
    }
    DeclareVectorInputPort(fmt::format("u{}", i), n);
  }
  y_ = &DeclareVectorOutputPort<&Adder::CalcOutput>("y", n);
}

void Adder::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  y->setZero();
  for (size_t i = 0; i < signs_.size(); ++i) *y += signs_[i] * EvalVectorInput(context, static_cast<int>(i));
}

Multiplexer::Multiplexer(std::vector<int> sizes) : sizes_(std::move(sizes)) {
  if (sizes_.empty()) throw std::invalid_argument("Multiplexer: needs at least one input");
  const int total = TotalSize("Multiplexer", "input u", sizes_);
  for (size_t i = 0; i < sizes_.size(); ++i) DeclareVectorInputPort(fmt::format("u{}", i), sizes_[i]);
  y_ = &DeclareVectorOutputPort<&Multiplexer::CalcOutput>("y", total);
}

void Multiplexer::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  int offset = 0;
  for (size_t i = 0; i < sizes_.size(); ++i) {
    y->segment(offset, sizes_[i]) = EvalVectorInput(context, static_cast<int>(i));
    offset += sizes_[i];
  }
}

Demultiplexer::Demultiplexer(std::vector<int> sizes) {
  if (sizes.empty()) throw std::invalid_argument("Demultiplexer: needs at least one output");
  const int total = TotalSize("Demultiplexer", "output y", sizes);
  int offset = 0;  // below total, which TotalSize checked fits an int
  for (const int size : sizes) {
    offsets_.push_back(offset);
    offset += size;
  }
  u_ = &DeclareVectorInputPort("u", total);
  for (size_t i = 0; i < sizes.size(); ++i) {
    const int offset = offsets_[i], size = sizes[i];
    DeclareVectorOutputPort(fmt::format("y{}", i), size, [this, offset, size](const Context& c, Eigen::VectorXd* y) {
      *y = EvalInput(c, *u_).segment(offset, size);
    });
  }
}

Integrator::Integrator(const Eigen::VectorXd& x0) {
  if (x0.size() == 0) throw std::invalid_argument("Integrator: the state size must be >= 1");
  RequireFinite("Integrator", "the initial state", x0);
  const int n = static_cast<int>(x0.size());
  u_ = &DeclareVectorInputPort("u", n);
  DeclareContinuousState(x0);
  y_ = &DeclareStateOutputPort("y", 0, n);
}

void Integrator::DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  derivatives = EvalInput(context, *u_);
}

ZeroOrderHold::ZeroOrderHold(int n, double period, double offset, const Eigen::VectorXd& initial) : period_(period) {
  if (n < 1) throw std::invalid_argument(fmt::format("ZeroOrderHold: the size must be >= 1, got {}", n));
  if (initial.size() != 0 && initial.size() != n) {
    throw std::invalid_argument(
        fmt::format("ZeroOrderHold: the initial value has {} entries for an input of size {}", initial.size(), n));
  }
  RequireFinite("ZeroOrderHold", "the initial value", initial);
  u_ = &DeclareVectorInputPort("u", n);
  const int held = DeclareDiscreteState(initial.size() == 0 ? Eigen::VectorXd::Zero(n) : initial);
  y_ = &DeclareVectorOutputPort(
      "y", n, [held](const Context& c, Eigen::VectorXd* y) { *y = c.get_discrete_state(held); }, std::vector<int>{});
  DeclareOutputIndependentOfContinuousState(*y_);
  DeclarePeriodicDiscreteUpdateEvent(period, offset, [this, held](Context& c) {
    c.get_mutable_discrete_state(held) = EvalInput(c, *u_);
    return EventStatus::Succeeded();
  });
}

}  // namespace kappa::systems
