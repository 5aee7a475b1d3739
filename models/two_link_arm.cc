#include "kappa/models/two_link_arm.h"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <utility>

#include <fmt/format.h>

namespace kappa::models {

namespace {
void RequireFinite(const char* field, double value) {
  if (!std::isfinite(value)) {
    throw std::invalid_argument(fmt::format("TwoLinkArm: parameter '{}' must be finite, got {}", field, value));
  }
}
// sin q₂ and cos q₂, remembered for the last q₂ asked on this thread. A controller and a plant built on the
// arm ask for the same q₂ in every derivative evaluation (the plant's state is the controller's input), and
// a pure function may be memoized: the answer is bit-identical either way.
struct SinCos {
  double s, c;
};
SinCos SinCosOf(double q2) {
  // Keyed on the bits, so that -0.0 and +0.0 (equal as numbers, with sines of opposite sign) are told
  // apart; the key starts as a NaN pattern that no argument asked for shares a result with.
  std::uint64_t bits;
  std::memcpy(&bits, &q2, sizeof bits);
  thread_local std::uint64_t last = ~std::uint64_t{0};
  thread_local SinCos value{std::nan(""), std::nan("")};
  if (bits != last) {
    value = {std::sin(q2), std::cos(q2)};
    last = bits;
  }
  return value;
}
}  // namespace

TwoLinkArm::TwoLinkArm() : TwoLinkArm(Parameters{}) {}

TwoLinkArm::TwoLinkArm(const Parameters& p) : parameters_(p), theta_(3) {
  RequireFinite("p1", p.p1);
  RequireFinite("p2", p.p2);
  RequireFinite("p3", p.p3);
  RequireFinite("fd1", p.fd1);
  RequireFinite("fd2", p.fd2);
  if (p.p2 <= 0) throw std::invalid_argument(fmt::format("TwoLinkArm: parameter 'p2' must be > 0, got {}", p.p2));
  if (p.p3 < 0) throw std::invalid_argument(fmt::format("TwoLinkArm: parameter 'p3' must be >= 0, got {}", p.p3));
  if (p.fd1 < 0) throw std::invalid_argument(fmt::format("TwoLinkArm: parameter 'fd1' must be >= 0, got {}", p.fd1));
  if (p.fd2 < 0) throw std::invalid_argument(fmt::format("TwoLinkArm: parameter 'fd2' must be >= 0, got {}", p.fd2));
  // det M = p2 (p1 − p2) − p3² c2², smallest at c2² = 1.
  if (p.p2 * (p.p1 - p.p2) - p.p3 * p.p3 <= 0) {
    throw std::invalid_argument(fmt::format(
        "TwoLinkArm: parameters p1={}, p2={}, p3={} give an inertia that is not positive definite for every q "
        "(need p2 (p1 - p2) > p3^2)",
        p.p1, p.p2, p.p3));
  }
  theta_ << p.p3, p.fd1, p.fd2;
}

void TwoLinkArm::CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Ref<Eigen::MatrixXd> M) const {
  CheckSize("CalcMassMatrix", "q", q.rows(), q.cols(), 2, 1);
  CheckSize("CalcMassMatrix", "M", M.rows(), M.cols(), 2, 2);
  const double c2 = std::cos(q[1]);
  const auto& p = parameters_;
  M(0, 0) = p.p1 + 2 * p.p3 * c2;
  M(0, 1) = M(1, 0) = p.p2 + p.p3 * c2;
  M(1, 1) = p.p2;
}

void TwoLinkArm::CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                 Eigen::Ref<Eigen::VectorXd> h) const {
  CheckSize("CalcKnownForces", "q", q.rows(), q.cols(), 2, 1);
  CheckSize("CalcKnownForces", "qdot", qdot.rows(), qdot.cols(), 2, 1);
  CheckSize("CalcKnownForces", "h", h.rows(), h.cols(), 2, 1);
  h.setZero();
}

void TwoLinkArm::CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>& q,
                                    const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                    Eigen::Ref<Eigen::MatrixXd> W) const {
  CheckSize("CalcForceRegressor", "q", q.rows(), q.cols(), 2, 1);
  CheckSize("CalcForceRegressor", "qdot", qdot.rows(), qdot.cols(), 2, 1);
  CheckSize("CalcForceRegressor", "W", W.rows(), W.cols(), 2, 3);
  const double s2 = std::sin(q[1]);
  W(0, 0) = -s2 * (2 * qdot[0] * qdot[1] + qdot[1] * qdot[1]);
  W(1, 0) = s2 * qdot[0] * qdot[0];
  W(0, 1) = qdot[0];
  W(1, 1) = 0;
  W(0, 2) = 0;
  W(1, 2) = qdot[1];
}

void TwoLinkArm::CalcDynamicsTerms(const double* q, const double* qdot, double* M, double* h0, double* W) const {
  const auto& p = parameters_;
  const auto [s2, c2] = SinCosOf(q[1]);
  M[0] = p.p1 + 2 * p.p3 * c2;  // column-major: M(0,0), M(1,0), M(0,1), M(1,1)
  M[1] = M[2] = p.p2 + p.p3 * c2;
  M[3] = p.p2;
  h0[0] = h0[1] = 0.0;
  W[0] = -s2 * (2 * qdot[0] * qdot[1] + qdot[1] * qdot[1]);  // W(0,0), W(1,0), W(0,1), W(1,1), W(0,2), W(1,2)
  W[1] = s2 * qdot[0] * qdot[0];
  W[2] = qdot[0];
  W[3] = 0;
  W[4] = 0;
  W[5] = qdot[1];
}

void TwoLinkArm::CalcForwardDynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                                     const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                     const Eigen::Ref<const Eigen::VectorXd>& tau,
                                     Eigen::Ref<Eigen::VectorXd> qddot) const {
  for (const auto& [argument, v] : {std::pair<const char*, Eigen::Index>{"q", q.size()}, {"qdot", qdot.size()},
                                    {"tau", tau.size()}, {"qddot", qddot.size()}}) {
    CheckSize("CalcForwardDynamics", argument, v, 1, 2, 1);
  }
  // Eigen::Ref of a vector is contiguous (inner stride 1).
  CalcJointAccelerations(q.data(), qdot.data(), tau.data(), qddot.data());
}

void TwoLinkArm::CalcJointAccelerations(const double* q, const double* qdot, const double* tau, double* qddot) const {
  const auto& p = parameters_;
  const auto [s2, c2] = SinCosOf(q[1]);
  const double m11 = p.p1 + 2 * p.p3 * c2;
  const double m12 = p.p2 + p.p3 * c2;
  const double m22 = p.p2;
  const double f1 = tau[0] + p.p3 * s2 * (2 * qdot[0] * qdot[1] + qdot[1] * qdot[1]) - p.fd1 * qdot[0];
  const double f2 = tau[1] - p.p3 * s2 * qdot[0] * qdot[0] - p.fd2 * qdot[1];
  const double det = m11 * m22 - m12 * m12;
  qddot[0] = (m22 * f1 - m12 * f2) / det;
  qddot[1] = (m11 * f2 - m12 * f1) / det;
}

}  // namespace kappa::models
