#pragma once

// A user's model of a chosen constant inertia, to feed the plant and the controllers an M(q) that no real
// arm has (one that is not positive definite).

#include <string>
#include <utility>

#include <Eigen/Dense>

#include "kappa/models/manipulator_model.h"

namespace kappa::test_support {

/// M(q) = `M` for every q (n = M.rows() joints), m parameters, h₀ = 0 and W(q, q̇) = q̇ in its first n
/// columns (W(i, i) = q̇ᵢ).
class ConstantInertia final : public models::ManipulatorModel {
 public:
  ConstantInertia(Eigen::MatrixXd M, int m, std::string name)
      : M_(std::move(M)), theta_(Eigen::VectorXd::Ones(m)), name_(std::move(name)) {}
  int num_dofs() const override { return static_cast<int>(M_.rows()); }
  int num_parameters() const override { return static_cast<int>(theta_.size()); }
  std::string name() const override { return name_; }
  const Eigen::VectorXd& true_parameters() const override { return theta_; }
  void CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>&, Eigen::Ref<Eigen::MatrixXd> M) const override {
    M = M_;
  }
  void CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>&, const Eigen::Ref<const Eigen::VectorXd>&,
                       Eigen::Ref<Eigen::VectorXd> h) const override {
    h.setZero();
  }
  void CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>&, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                          Eigen::Ref<Eigen::MatrixXd> W) const override {
    W.setZero();
    for (Eigen::Index i = 0; i < M_.rows() && i < W.cols(); ++i) W(i, i) = qdot[i];
  }

 private:
  Eigen::MatrixXd M_;
  Eigen::VectorXd theta_;
  std::string name_;
};

}  // namespace kappa::test_support
