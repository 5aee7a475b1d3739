#include "kappa/models/manipulator_model.h"

#include <stdexcept>

#include <fmt/format.h>

namespace kappa::models {

namespace {
constexpr int kMaxDofs = 8;
constexpr int kMaxParams = 16;
}  // namespace

void ManipulatorModel::CheckSize(const char* method, const char* argument, Eigen::Index rows, Eigen::Index cols,
                                 Eigen::Index want_rows, Eigen::Index want_cols) const {
  if (rows != want_rows || cols != want_cols) {
    throw std::invalid_argument(fmt::format("{}::{}: '{}' is {}x{}, expected {}x{}", name(), method, argument, rows,
                                            cols, want_rows, want_cols));
  }
}

void ManipulatorModel::CalcDynamicsTerms(const double* q, const double* qdot, double* M, double* h0,
                                         double* W) const {
  const int n = num_dofs();
  const int m = num_parameters();
  const Eigen::Map<const Eigen::VectorXd> q_map(q, n), qdot_map(qdot, n);
  Eigen::Map<Eigen::MatrixXd> M_map(M, n, n), W_map(W, n, m);
  Eigen::Map<Eigen::VectorXd> h0_map(h0, n);
  CalcMassMatrix(q_map, M_map);
  CalcKnownForces(q_map, qdot_map, h0_map);
  CalcForceRegressor(q_map, qdot_map, W_map);
}

void ManipulatorModel::CalcForwardDynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                                           const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                           const Eigen::Ref<const Eigen::VectorXd>& tau,
                                           Eigen::Ref<Eigen::VectorXd> qddot) const {
  const int n = num_dofs();
  const int m = num_parameters();
  if (n > kMaxDofs || m > kMaxParams) {
    throw std::invalid_argument(fmt::format(
        "ManipulatorModel '{}': the default CalcForwardDynamics supports n <= {} and m <= {}, got n={}, "
        "m={}; override it",
        name(), kMaxDofs, kMaxParams, n, m));
  }
  // Fixed-capacity storage keeps the hot path free of heap allocation.
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDofs, kMaxDofs> M(n, n);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDofs, kMaxParams> W(n, m);
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDofs, 1> h(n);
  CalcMassMatrix(q, M);
  CalcKnownForces(q, qdot, h);
  CalcForceRegressor(q, qdot, W);
  h.noalias() += W * true_parameters();
  h = tau - h;
  const Eigen::LLT<decltype(M)> llt(M);
  if (llt.info() != Eigen::Success) {
    // Eigen's LLT stops at the failing pivot and solves with the half-finished factor: finite, wrong
    // accelerations, integrated without a word.
    std::string at;
    for (int i = 0; i < n; ++i) at += fmt::format("{}{}", i == 0 ? "" : ", ", q[i]);
    throw std::runtime_error(fmt::format(
        "ManipulatorModel '{}': the mass matrix M(q) is not positive definite at q = [{}] (its Cholesky "
        "factorization failed); a manipulator's M(q) must be",
        name(), at));
  }
  qddot = llt.solve(h);
}

void ManipulatorModel::CalcJointAccelerations(const double* q, const double* qdot, const double* tau,
                                              double* qddot) const {
  const int n = num_dofs();
  using ConstMap = Eigen::Map<const Eigen::VectorXd>;
  Eigen::Map<Eigen::VectorXd> qddot_map(qddot, n);
  CalcForwardDynamics(ConstMap(q, n), ConstMap(qdot, n), ConstMap(tau, n), qddot_map);
}

}  // namespace kappa::models
