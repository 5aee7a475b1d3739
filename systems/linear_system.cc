#include "kappa/systems/linear_system.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

namespace kappa::systems {

namespace {

constexpr const char* kBlock = "LinearSystem";

std::string Shape(const Eigen::MatrixXd& m) { return fmt::format("{}x{}", m.rows(), m.cols()); }

void RequireFinite(const char* block, const char* what, const Eigen::MatrixXd& m) {
  for (Eigen::Index j = 0; j < m.cols(); ++j) {
    for (Eigen::Index i = 0; i < m.rows(); ++i) {
      if (!std::isfinite(m(i, j))) {
        throw std::invalid_argument(fmt::format("{}: {}({}, {}) is {}; every entry must be finite", block, what, i, j, m(i, j)));
      }
    }
  }
}

void RequireFinite(const char* who, const char* what, const Eigen::VectorXd& v) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(fmt::format("{}: {}[{}] is {}; every entry must be finite", who, what, i, v[i]));
    }
  }
}

// The matrices checked before the block declares anything: a shape error names the matrix and both sizes.
void CheckShapes(const char* block, const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& C,
                 const Eigen::MatrixXd& D, const Eigen::VectorXd& x0) {
  if (A.rows() == 0 || A.rows() != A.cols()) {
    throw std::invalid_argument(
        fmt::format("{}: A must be square with at least one row (the state's size), got {}", block, Shape(A)));
  }
  if (B.rows() != A.rows() || B.cols() == 0) {
    throw std::invalid_argument(fmt::format(
        "{}: B is {}; it needs A's {} rows and at least one column (the input's size)", block, Shape(B), A.rows()));
  }
  if (C.cols() != A.rows() || C.rows() == 0) {
    throw std::invalid_argument(fmt::format(
        "{}: C is {}; it needs A's {} columns and at least one row (the output's size)", block, Shape(C), A.rows()));
  }
  if (D.size() != 0 && (D.rows() != C.rows() || D.cols() != B.cols())) {
    throw std::invalid_argument(fmt::format(
        "{}: D is {}; it must be empty (no feedthrough) or {}x{} (C's rows by B's columns)", block, Shape(D), C.rows(), B.cols()));
  }
  if (x0.size() != 0 && x0.size() != A.rows()) {
    throw std::invalid_argument(fmt::format("{}: the initial state x0 has {} entries; A has {} rows (empty for zeros)",
                                            block, x0.size(), A.rows()));
  }
  RequireFinite(block, "A", A);
  RequireFinite(block, "B", B);
  RequireFinite(block, "C", C);
  RequireFinite(block, "D", D);
  RequireFinite(block, "x0", x0);
}

}  // namespace

LinearSystem::LinearSystem(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& C,
                           const Eigen::MatrixXd& D, const Eigen::VectorXd& x0) {
  CheckShapes(kBlock, A, B, C, D, x0);
  A_ = A;
  B_ = B;
  C_ = C;
  D_ = D.size() == 0 ? Eigen::MatrixXd::Zero(C.rows(), B.cols()) : D;
  feedthrough_ = (D_.array() != 0.0).any();
  small_ = A_.rows() <= 8 && B_.cols() <= 8 && C_.rows() <= 8;
  const int n = static_cast<int>(A_.rows());
  u_ = &DeclareVectorInputPort("u", static_cast<int>(B_.cols()));
  DeclareContinuousState(x0.size() == 0 ? Eigen::VectorXd::Zero(n) : x0);
  // Without feedthrough y reads the state alone: a loop through u is then not algebraic.
  y_ = &DeclareVectorOutputPort<&LinearSystem::CalcOutput>(
      "y", static_cast<int>(C_.rows()), feedthrough_ ? Dependencies(std::nullopt) : Dependencies(std::vector<int>{}));
}

std::unique_ptr<LinearSystem> LinearSystem::FirstOrderLag(int n, double time_constant, const Eigen::VectorXd& y0) {
  if (n < 1) throw std::invalid_argument(fmt::format("{}::FirstOrderLag: the size must be >= 1, got {}", kBlock, n));
  if (!(time_constant > 0) || !std::isfinite(time_constant) || !std::isfinite(1.0 / time_constant)) {
    throw std::invalid_argument(fmt::format(
        "{}::FirstOrderLag: the time constant must be positive and finite with a finite inverse, got {}", kBlock,
        time_constant));
  }
  if (y0.size() != 0 && y0.size() != n) {
    throw std::invalid_argument(fmt::format(
        "{}::FirstOrderLag: the initial output y0 has {} entries for a lag of size {} (empty for zeros)", kBlock, y0.size(), n));
  }
  RequireFinite("LinearSystem::FirstOrderLag", "the initial output y0", y0);
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  return std::make_unique<LinearSystem>(-I / time_constant, I / time_constant, I, Eigen::MatrixXd(), y0);
}

void LinearSystem::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  const auto x = context.get_continuous_state();
  if (small_) {
    y->noalias() = C_.lazyProduct(x);
    if (feedthrough_) y->noalias() += D_.lazyProduct(EvalInput(context, *u_));
  } else {
    y->noalias() = C_ * x;
    if (feedthrough_) y->noalias() += D_ * EvalInput(context, *u_);
  }
}

void LinearSystem::DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  const auto x = context.get_continuous_state();
  const Eigen::VectorXd& u = EvalInput(context, *u_);
  if (small_) {
    derivatives.noalias() = A_.lazyProduct(x);
    derivatives.noalias() += B_.lazyProduct(u);
  } else {
    derivatives.noalias() = A_ * x;
    derivatives.noalias() += B_ * u;
  }
}

}  // namespace kappa::systems

namespace kappa::systems {

DiscreteLinearSystem::DiscreteLinearSystem(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B, const Eigen::MatrixXd& C,
                                           const Eigen::MatrixXd& D, double period, double offset,
                                           const Eigen::VectorXd& x0)
    : period_(period), offset_(offset) {
  constexpr const char* kDiscrete = "DiscreteLinearSystem";
  CheckShapes(kDiscrete, A, B, C, D, x0);
  if (!(period > 0) || !std::isfinite(period)) {
    throw std::invalid_argument(fmt::format("{}: the period must be positive and finite, got {}", kDiscrete, period));
  }
  if (!(offset >= 0) || !std::isfinite(offset)) {
    throw std::invalid_argument(fmt::format("{}: the offset must be >= 0 and finite, got {}", kDiscrete, offset));
  }
  A_ = A;
  B_ = B;
  C_ = C;
  D_ = D.size() == 0 ? Eigen::MatrixXd::Zero(C.rows(), B.cols()) : D;
  feedthrough_ = (D_.array() != 0.0).any();
  const int n = static_cast<int>(A_.rows());
  u_ = &DeclareVectorInputPort("u", static_cast<int>(B_.cols()));
  state_ = DeclareDiscreteState(x0.size() == 0 ? Eigen::VectorXd::Zero(n) : x0);
  scratch_ = DeclareCacheEntry(Eigen::VectorXd(Eigen::VectorXd::Zero(n)));
  y_ = &DeclareVectorOutputPort<&DiscreteLinearSystem::CalcOutput>(
      "y", static_cast<int>(C_.rows()), feedthrough_ ? Dependencies(std::nullopt) : Dependencies(std::vector<int>{}));
  // Without feedthrough y is a function of the held state alone: reused across a step's stages.
  if (!feedthrough_) DeclareOutputIndependentOfContinuousState(*y_);
  DeclarePeriodicDiscreteUpdateEvent(period, offset, [this](Context& c) {
    // x ← A x + B u into scratch first: x is read while the product is formed.
    Eigen::VectorXd& next = c.get_cache_entry<Eigen::VectorXd>(scratch_);
    Eigen::VectorXd& x = c.get_mutable_discrete_state(state_);
    next.noalias() = A_ * x;
    next.noalias() += B_ * EvalInput(c, *u_);
    x = next;
    return EventStatus::Succeeded();
  });
}

void DiscreteLinearSystem::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  const Eigen::VectorXd& x = context.get_discrete_state(state_);
  y->noalias() = C_ * x;
  if (feedthrough_) y->noalias() += D_ * EvalInput(context, *u_);
}

}  // namespace kappa::systems
