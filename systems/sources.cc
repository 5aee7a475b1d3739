#include "systems/sources.h"

#include <cmath>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa::systems {

ConstantSource::ConstantSource(const Eigen::VectorXd& value) {
  for (Eigen::Index i = 0; i < value.size(); ++i) {
    if (!std::isfinite(value[i])) {
      throw std::invalid_argument(fmt::format("ConstantSource: entry {} of the value is {}", i, value[i]));
    }
  }
  value_index_ = DeclareNumericParameter("value", value);
  y_ = &DeclareVectorOutputPort("y", static_cast<int>(value.size()), &ConstantSource::CalcOutput,
                                std::vector<int>{});
}

void ConstantSource::CalcOutput(const Context& context, Eigen::VectorXd* y) const {
  *y = context.get_numeric_parameter(value_index_);
}

TrajectorySource::TrajectorySource(int n, Function function) : n_(n), function_(std::move(function)) {
  if (n < 1) throw std::invalid_argument(fmt::format("TrajectorySource: the size must be >= 1, got {}", n));
  if (n > 16) throw std::invalid_argument(fmt::format("TrajectorySource: at most 16 entries are supported, got {}", n));
  if (!function_) throw std::invalid_argument("TrajectorySource: the trajectory function is empty");
  // The three outputs come from one call; each output evaluates it, which is cheap next to the rest.
  q_ = &DeclareVectorOutputPort(
      "q_d", n,
      [this](const Context& c, Eigen::VectorXd* y) {
        Eigen::Matrix<double, Eigen::Dynamic, 2, 0, 16, 2> d(n_, 2);
        function_(c.get_time(), *y, d.col(0), d.col(1));
      },
      std::vector<int>{});
  qdot_ = &DeclareVectorOutputPort(
      "qdot_d", n,
      [this](const Context& c, Eigen::VectorXd* y) {
        Eigen::Matrix<double, Eigen::Dynamic, 2, 0, 16, 2> d(n_, 2);
        function_(c.get_time(), d.col(0), *y, d.col(1));
      },
      std::vector<int>{});
  qddot_ = &DeclareVectorOutputPort(
      "qddot_d", n,
      [this](const Context& c, Eigen::VectorXd* y) {
        Eigen::Matrix<double, Eigen::Dynamic, 2, 0, 16, 2> d(n_, 2);
        function_(c.get_time(), d.col(0), d.col(1), *y);
      },
      std::vector<int>{});
}

void TrajectorySource::Evaluate(double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qdot,
                                Eigen::Ref<Eigen::VectorXd> qddot) const {
  if (q.size() != n_ || qdot.size() != n_ || qddot.size() != n_) {
    throw std::invalid_argument(fmt::format("TrajectorySource '{}': Evaluate needs vectors of size {}", GetDescription(), n_));
  }
  function_(t, q, qdot, qddot);
}

TrajectorySource::Function SinusoidalReference::AsFunction() const {
  for (auto [name, value] : {std::pair{"a1", a1}, {"w1", w1}, {"a2", a2}, {"w2", w2}}) {
    if (!std::isfinite(value)) {
      throw std::invalid_argument(fmt::format("SinusoidalReference: field '{}' must be finite, got {}", name, value));
    }
  }
  const SinusoidalReference r = *this;
  return [r](double t, Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> qdot,
             Eigen::Ref<Eigen::VectorXd> qddot) {
    const double s1 = std::sin(r.w1 * t), c1 = std::cos(r.w1 * t);
    const double s2 = std::sin(r.w2 * t), c2 = std::cos(r.w2 * t);
    q << r.a1 * s1, r.a2 * c2;
    qdot << r.a1 * r.w1 * c1, -r.a2 * r.w2 * s2;
    qddot << -r.a1 * r.w1 * r.w1 * s1, -r.a2 * r.w2 * r.w2 * c2;
  };
}

}  // namespace kappa::systems
