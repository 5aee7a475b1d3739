#include "kappa/models/simbody_manipulator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include <Eigen/Eigenvalues>

#include <fmt/format.h>

#include "kappa/models/urdf_loader_internal.h"

namespace kappa::models {

namespace sb = SimTK;

/// The State and the Simbody-side buffers, sized once so that evaluations do not allocate.
struct SimbodyDynamics::Workspace {
  explicit Workspace(const UrdfModel::Impl& impl)
      : system(impl), state(impl.system.getDefaultState()) {
    const int n = static_cast<int>(impl.joints.size());
    mobility_forces.resize(n);
    residual.resize(n);
    udot.resize(n);
    mass_matrix.resize(n, n);
    dampings.resize(n);
    for (int i = 0; i < n; ++i) dampings[i] = impl.joints[i].damping;
    impl.system.realize(state, sb::Stage::Position);
  }

  // Writes q and q̇ only where they differ: Simbody invalidates every stage above Position (for q) or
  // Velocity (for u) on any write, however small.
  void SetPositions(const double* q) {
    const sb::Vector& current = state.getQ();
    const int n = current.size();
    for (int i = 0; i < n; ++i) {
      if (current[i] != q[i]) {
        sb::Vector& Q = state.updQ();
        for (int j = 0; j < n; ++j) Q[j] = q[j];
        return;
      }
    }
  }
  void SetVelocities(const double* qdot) {
    const sb::Vector& current = state.getU();
    const int n = current.size();
    for (int i = 0; i < n; ++i) {
      if (current[i] != qdot[i]) {
        sb::Vector& U = state.updU();
        for (int j = 0; j < n; ++j) U[j] = qdot[j];
        return;
      }
    }
  }

  const UrdfModel::Impl& system;
  sb::State state;
  sb::Vector mobility_forces;
  sb::Vector residual;
  sb::Vector udot;
  sb::Vector empty;  // "all zero" for Simbody's operators
  sb::Matrix mass_matrix;
  sb::Vector dampings;
};

namespace {

// Simbody reports failures as SimTK::Exception::Base, which is none of the types kappa documents; a call
// into Simbody that fails rethrows `Error` naming the model and what was being done.
template <typename Error>
[[noreturn]] void RethrowFromSimbody(const UrdfModel& model, const std::string& doing, const std::exception& e) {
  throw Error(fmt::format("URDF '{}': Simbody failed {}: {}", model.source(), doing, internal::OneLine(e.what())));
}

}  // namespace

std::unique_ptr<SimbodyDynamics::Workspace> SimbodyDynamics::MakeWorkspace(const UrdfModel& model) {
  try {
    return std::make_unique<Workspace>(*model.impl());
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::invalid_argument>(model, "to place the arm at q = 0", e);
  }
}

SimbodyDynamics::SimbodyDynamics(UrdfModel model)
    : model_(std::move(model)),
      n_(model_.num_dofs()),
      dampings_(n_),
      frictions_(n_),
      friction_velocity_(model_.friction_velocity()),
      stick_slip_(model_.friction_law() == UrdfModel::FrictionLaw::kStickSlip),
      stop_stiffness_(model_.stop_stiffness()),
      stop_dissipation_(model_.stop_dissipation()),
      lower_(Eigen::VectorXd::Constant(n_, -std::numeric_limits<double>::infinity())),
      upper_(Eigen::VectorXd::Constant(n_, std::numeric_limits<double>::infinity())),
      work_(MakeWorkspace(model_)) {
  stick_M_.resize(n_, n_);
  stick_A_.resize(n_, n_);
  stick_llt_ = Eigen::LLT<Eigen::MatrixXd>(n_);
  stick_g_.resize(n_);
  stick_x_.resize(n_);
  for (int i = 0; i < n_; ++i) {
    dampings_[i] = model_.joints()[i].damping;
    frictions_[i] = model_.joints()[i].friction;
    has_friction_ = has_friction_ || frictions_[i] > 0;
    if (stop_stiffness_ > 0) {
      lower_[i] = model_.joints()[i].lower;
      upper_[i] = model_.joints()[i].upper;
      has_stops_ = has_stops_ || std::isfinite(lower_[i]) || std::isfinite(upper_[i]);
    }
  }
  if (n_ == 0) {
    // Simbody's operators index coordinate 0 of an empty vector (SimTK::Exception::IndexOutOfRange).
    throw std::invalid_argument(fmt::format(
        "URDF '{}': robot '{}' has no movable joint (revolute, continuous or prismatic): there are no dynamics "
        "to evaluate",
        model_.source(), model_.robot_name()));
  }
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n_);
  Eigen::MatrixXd M(n_, n_);
  CalcMassMatrix(zero, M);
  // Origins far enough out (|p|^2 past the double range) give an infinite or NaN M; the eigen solver
  // would then report NaN eigenvalues as a "singular" matrix and blame the wrong thing.
  for (Eigen::Index j = 0; j < n_; ++j) {
    for (Eigen::Index i = 0; i < n_; ++i) {
      if (!std::isfinite(M(i, j))) {
        throw std::invalid_argument(fmt::format(
            "URDF '{}': the mass matrix at q = 0 is not finite (entry ({}, {}) = {}, joints '{}' and '{}'): a joint "
            "origin or mass centre of the links they carry is too far out to compute with",
            model_.source(), i, j, M(i, j), model_.joints()[i].name, model_.joints()[j].name));
      }
    }
  }
  // Each link's inertia can be physical while a joint still moves nothing (a point mass on its axis with no
  // inertia about it): M(q) is then singular, and forward dynamics would be NaN from the first step.
  // Singular means to rounding (64 ulps of the largest eigenvalue): a small but real inertia, such as a
  // wrist roll's 1e-12 kg m^2 beside an upper arm's 4, is ill-conditioned, and Simbody's O(n) operators
  // handle it. Cholesky pivots bound the smallest eigenvalue from above, so pivots well clear of zero
  // settle it without the O(n^3) eigen solve, which took 20 s on a 2000-joint chain.
  const double singular = 64 * std::numeric_limits<double>::epsilon();
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(M);
  const bool clear = ldlt.info() == Eigen::Success && ldlt.isPositive() &&
                     ldlt.vectorD().minCoeff() > singular * M.diagonal().maxCoeff();
  if (!clear) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(M);
    const double smallest = eigen.eigenvalues()[0], largest = eigen.eigenvalues()[n_ - 1];
    if (!(smallest > singular * std::max(largest, std::numeric_limits<double>::min()))) {
      // The motion that moves nothing: one joint alone, or several together (two coaxial pins around a
      // massless link turn the same way, and blaming the first said it moved nothing, which was false).
      const Eigen::VectorXd null = eigen.eigenvectors().col(0);
      const double peak = null.cwiseAbs().maxCoeff();
      std::vector<Eigen::Index> involved;
      for (Eigen::Index i = 0; i < n_; ++i) {
        if (std::abs(null[i]) > 0.1 * peak) involved.push_back(i);
      }
      if (involved.size() == 1) {
        throw std::invalid_argument(fmt::format(
            "URDF '{}': the mass matrix is singular at q = 0 (eigenvalues {:.3g} to {:.3g}): joint '{}' moves no mass "
            "or inertia (give the links it carries a mass off its axis or an inertia about it)",
            model_.source(), smallest, largest, model_.joints()[involved[0]].name));
      }
      std::string motion;
      for (const Eigen::Index i : involved) {
        motion += fmt::format("{}{:+.3g} '{}'", motion.empty() ? "" : ", ", null[i] / peak, model_.joints()[i].name);
      }
      throw std::invalid_argument(fmt::format(
          "URDF '{}': the mass matrix is singular at q = 0 (eigenvalues {:.3g} to {:.3g}): joints moving together as "
          "{} move no mass or inertia (the same motion twice, such as two coaxial pins around a massless link: "
          "merge them, or give the link between them a mass)",
          model_.source(), smallest, largest, motion));
    }
  }
  // Finite M, yet gravity can still overflow (a mass of 1e308 kg times g): q̈ at rest would be NaN from the
  // first step, blaming no link.
  Eigen::VectorXd qddot(n_);
  CalcAcceleration(zero, zero, zero, qddot);
  for (int i = 0; i < n_; ++i) {
    if (!std::isfinite(qddot[i])) {
      throw std::invalid_argument(fmt::format(
          "URDF '{}': q̈ at rest (q = q̇ = τ = 0) is not finite (q̈[{}] = {}, joint '{}'): a link's mass or a "
          "gravity force is too large to compute with",
          model_.source(), i, qddot[i], model_.joints()[i].name));
    }
  }
}

SimbodyDynamics::~SimbodyDynamics() = default;
SimbodyDynamics::SimbodyDynamics(SimbodyDynamics&&) noexcept = default;
SimbodyDynamics& SimbodyDynamics::operator=(SimbodyDynamics&&) noexcept = default;

void SimbodyDynamics::CheckSize(const char* method, const char* argument, Eigen::Index size) const {
  if (size != n_) {
    throw std::invalid_argument(fmt::format("SimbodyDynamics({})::{}: '{}' has size {}, expected {} (the number of "
                                            "movable joints)",
                                            model_.robot_name(), method, argument, size, n_));
  }
}

void SimbodyDynamics::CheckFinite(const char* method, const char* argument,
                                  const Eigen::Ref<const Eigen::VectorXd>& v) const {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(fmt::format("SimbodyDynamics({})::{}: '{}' entry {} (joint '{}') is {}, not finite",
                                              model_.robot_name(), method, argument, i, model_.joints()[i].name, v[i]));
    }
  }
}

// Every Simbody call below runs inside try: what Simbody throws (SimTK::Exception::Base, e.g. on a
// configuration where an inertia comes out NaN) reaches the caller as std::runtime_error naming the model
// and the method. The handlers cost nothing until something throws.

template <class Forces>
void SimbodyDynamics::AddJointForces(const double* q, const double* qdot, const signed char* modes,
                                     Forces& forces) const {
  // Without friction or stops, not a term of zeros: the same bits, and no tanh, as before they were modeled.
  if (has_friction_) {
    for (int i = 0; i < n_; ++i) forces[i] -= FrictionForce(i, qdot[i], modes);
  }
  if (has_stops_) {
    for (int i = 0; i < n_; ++i) forces[i] += StopForce(i, q[i], qdot[i]);
  }
}

void SimbodyDynamics::CalcAcceleration(const double* q, const double* qdot, const double* tau, double* qddot) {
  CalcAccelerationWithModes(q, qdot, tau, nullptr, qddot);
}

void SimbodyDynamics::CalcAccelerationWithModes(const double* q, const double* qdot, const double* tau,
                                                const signed char* modes, double* qddot) {
  Workspace& w = *work_;
  const UrdfModel::Impl& sys = w.system;
  try {
    w.SetPositions(q);
    w.SetVelocities(qdot);
    sys.system.realize(w.state, sb::Stage::Velocity);
    for (int i = 0; i < n_; ++i) w.mobility_forces[i] = tau[i] - w.dampings[i] * qdot[i];
    AddJointForces(q, qdot, modes, w.mobility_forces);
    // residual = M·0 + C q̇ − (gravity + τ − D q̇) = −M q̈, so q̈ = −M⁻¹ residual.
    sys.matter.calcResidualForceIgnoringConstraints(w.state, w.mobility_forces, sys.gravity.getBodyForces(w.state),
                                                    w.empty, w.residual);
    sys.matter.multiplyByMInv(w.state, w.residual, w.udot);
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::runtime_error>(model_, "in CalcAcceleration", e);
  }
  for (int i = 0; i < n_; ++i) qddot[i] = -w.udot[i];
}

void SimbodyDynamics::CalcStickSlipAcceleration(const double* q, const double* qdot, const double* tau,
                                                const signed char* modes, double* qddot, double* holding) {
  // The free pass: every other force, the sliding joints' friction, none at the stuck ones (mode 0).
  CalcAccelerationWithModes(q, qdot, tau, modes, qddot);
  bool any_stuck = false;
  for (int i = 0; i < n_; ++i) {
    holding[i] = 0;
    any_stuck = any_stuck || (frictions_[i] > 0 && modes[i] == 0);
  }
  if (!any_stuck) return;
  // g = M q̈_free; then M_FF q̈_F = g_F with q̈_S = 0, solved as one system whose stuck rows and columns are
  // unit (block-diagonal, so its solution is exactly 0 there), and h_S = g_S − (M q̈)_S.
  CalcMassMatrix(Eigen::Map<const Eigen::VectorXd>(q, n_), stick_M_);
  stick_g_.noalias() = stick_M_ * Eigen::Map<const Eigen::VectorXd>(qddot, n_);
  stick_A_ = stick_M_;
  stick_x_ = stick_g_;
  for (int i = 0; i < n_; ++i) {
    if (frictions_[i] > 0 && modes[i] == 0) {
      stick_A_.row(i).setZero();
      stick_A_.col(i).setZero();
      stick_A_(i, i) = 1;
      stick_x_[i] = 0;
    }
  }
  stick_llt_.compute(stick_A_);
  if (stick_llt_.info() != Eigen::Success) {
    std::string at;
    for (int i = 0; i < n_; ++i) at += fmt::format("{}{}", i ? ", " : "", q[i]);
    throw std::runtime_error(fmt::format(
        "SimbodyDynamics({}): the mass matrix of the joints not stuck is not positive definite at q = [{}]",
        model_.robot_name(), at));
  }
  stick_llt_.solveInPlace(stick_x_);
  for (int i = 0; i < n_; ++i) {
    const bool stuck = frictions_[i] > 0 && modes[i] == 0;
    if (stuck) stick_x_[i] = 0;
    qddot[i] = stick_x_[i];
  }
  for (int i = 0; i < n_; ++i) {
    if (frictions_[i] > 0 && modes[i] == 0) holding[i] = stick_g_[i] - stick_M_.row(i).dot(stick_x_);
  }
}

void SimbodyDynamics::CalcAcceleration(const Eigen::Ref<const Eigen::VectorXd>& q,
                                       const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                       const Eigen::Ref<const Eigen::VectorXd>& tau,
                                       Eigen::Ref<Eigen::VectorXd> qddot) {
  CheckSize("CalcAcceleration", "q", q.size());
  CheckSize("CalcAcceleration", "qdot", qdot.size());
  CheckSize("CalcAcceleration", "tau", tau.size());
  CheckSize("CalcAcceleration", "qddot", qddot.size());
  CheckFinite("CalcAcceleration", "q", q);
  CheckFinite("CalcAcceleration", "qdot", qdot);
  CheckFinite("CalcAcceleration", "tau", tau);
  CalcAcceleration(q.data(), qdot.data(), tau.data(), qddot.data());
}

void SimbodyDynamics::CalcAccelerationByRealizing(const Eigen::Ref<const Eigen::VectorXd>& q,
                                                  const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                                  const Eigen::Ref<const Eigen::VectorXd>& tau,
                                                  Eigen::Ref<Eigen::VectorXd> qddot) {
  CheckSize("CalcAccelerationByRealizing", "q", q.size());
  CheckSize("CalcAccelerationByRealizing", "qdot", qdot.size());
  CheckSize("CalcAccelerationByRealizing", "tau", tau.size());
  CheckSize("CalcAccelerationByRealizing", "qddot", qddot.size());
  CheckFinite("CalcAccelerationByRealizing", "q", q);
  CheckFinite("CalcAccelerationByRealizing", "qdot", qdot);
  CheckFinite("CalcAccelerationByRealizing", "tau", tau);
  Workspace& w = *work_;
  const UrdfModel::Impl& sys = w.system;
  try {
    w.SetPositions(q.data());
    w.SetVelocities(qdot.data());
    for (int i = 0; i < n_; ++i) w.mobility_forces[i] = tau[i];
    // Simbody has no Coulomb force element: friction goes in with τ (the dampers are Simbody's own).
    AddJointForces(q.data(), qdot.data(), nullptr, w.mobility_forces);
    sys.applied_forces.setAllMobilityForces(w.state, w.mobility_forces);
    sys.system.realize(w.state, sb::Stage::Acceleration);
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::runtime_error>(model_, "in CalcAccelerationByRealizing", e);
  }
  const sb::Vector& udot = w.state.getUDot();
  for (int i = 0; i < n_; ++i) qddot[i] = udot[i];
}

void SimbodyDynamics::CalcFriction(const Eigen::Ref<const Eigen::VectorXd>& qdot, Eigen::Ref<Eigen::VectorXd> f) const {
  CheckSize("CalcFriction", "qdot", qdot.size());
  CheckSize("CalcFriction", "f", f.size());
  CheckFinite("CalcFriction", "qdot", qdot);
  for (int i = 0; i < n_; ++i) f[i] = FrictionForce(i, qdot[i], nullptr);
}

double SimbodyDynamics::CalcFrictionRate(const Eigen::Ref<const Eigen::VectorXd>& q) {
  return CalcFrictionRate(q, friction_velocity_);
}

Eigen::MatrixXd SimbodyDynamics::PositiveDefiniteMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q) {
  Eigen::MatrixXd M(n_, n_);
  CalcMassMatrix(q, M);
  // Eigen's generalized solver factors M without checking the factorization: check it here.
  if (Eigen::LLT<Eigen::MatrixXd>(M).info() != Eigen::Success) {
    std::string at;  // (fmt::join of doubles set off a false -Wstringop-overflow in GCC 12 here)
    for (int i = 0; i < n_; ++i) at += fmt::format("{}{}", i ? ", " : "", q[i]);
    throw std::runtime_error(fmt::format("SimbodyDynamics({}): the mass matrix M(q) is not positive definite at q = [{}]",
                                         model_.robot_name(), at));
  }
  return M;
}

double SimbodyDynamics::CalcFrictionRate(const Eigen::Ref<const Eigen::VectorXd>& q, double friction_velocity) {
  if (!(friction_velocity > 0) || !std::isfinite(friction_velocity) ||
      !std::isfinite(frictions_.maxCoeff() / friction_velocity)) {
    throw std::invalid_argument(fmt::format(
        "SimbodyDynamics({})::CalcFrictionRate: friction_velocity {} must be > 0 and finite, and F / v_s finite",
        model_.robot_name(), friction_velocity));
  }
  const Eigen::MatrixXd M = PositiveDefiniteMassMatrix(q);
  // Stick–slip friction has no slope: the damping's rate alone.
  const Eigen::VectorXd slope = stick_slip_ ? dampings_ : Eigen::VectorXd(dampings_ + frictions_ / friction_velocity);
  const Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> eigen(Eigen::MatrixXd(slope.asDiagonal()), M,
                                                                        Eigen::EigenvaluesOnly);
  const double largest = eigen.eigenvalues()[n_ - 1];  // ascending
  // A slope near the double range overflows the solver (NaN): too stiff for any step.
  return std::isfinite(largest) ? largest : std::numeric_limits<double>::infinity();
}

double SimbodyDynamics::CalcStopFrequency(const Eigen::Ref<const Eigen::VectorXd>& q) {
  CheckSize("CalcStopFrequency", "q", q.size());
  CheckFinite("CalcStopFrequency", "q", q);
  if (!has_stops_) return 0;
  const Eigen::MatrixXd M = PositiveDefiniteMassMatrix(q);
  Eigen::VectorXd k(n_);
  for (int i = 0; i < n_; ++i) k[i] = std::isfinite(lower_[i]) || std::isfinite(upper_[i]) ? stop_stiffness_ : 0.0;
  const Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> eigen(Eigen::MatrixXd(k.asDiagonal()), M,
                                                                        Eigen::EigenvaluesOnly);
  const double largest = eigen.eigenvalues()[n_ - 1];
  // A stiffness near the double range overflows the solver (NaN): too stiff for any step.
  if (!std::isfinite(largest)) return std::numeric_limits<double>::infinity();
  return std::sqrt(std::max(0.0, largest));
}

void SimbodyDynamics::CalcJointStops(const Eigen::Ref<const Eigen::VectorXd>& q,
                                     const Eigen::Ref<const Eigen::VectorXd>& qdot, Eigen::Ref<Eigen::VectorXd> f) const {
  CheckSize("CalcJointStops", "q", q.size());
  CheckSize("CalcJointStops", "qdot", qdot.size());
  CheckSize("CalcJointStops", "f", f.size());
  CheckFinite("CalcJointStops", "q", q);
  CheckFinite("CalcJointStops", "qdot", qdot);
  for (int i = 0; i < n_; ++i) f[i] = StopForce(i, q[i], qdot[i]);
}

void SimbodyDynamics::CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Ref<Eigen::MatrixXd> M) {
  CheckSize("CalcMassMatrix", "q", q.size());
  CheckSize("CalcMassMatrix", "M (rows)", M.rows());
  CheckSize("CalcMassMatrix", "M (columns)", M.cols());
  CheckFinite("CalcMassMatrix", "q", q);
  Workspace& w = *work_;
  try {
    w.SetPositions(q.data());
    w.system.system.realize(w.state, sb::Stage::Position);
    w.system.matter.calcM(w.state, w.mass_matrix);
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::runtime_error>(model_, "in CalcMassMatrix", e);
  }
  for (int j = 0; j < n_; ++j)
    for (int i = 0; i < n_; ++i) M(i, j) = w.mass_matrix(i, j);
}

void SimbodyDynamics::CalcCoriolisAndGravity(const Eigen::Ref<const Eigen::VectorXd>& q,
                                             const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                             Eigen::Ref<Eigen::VectorXd> b) {
  CheckSize("CalcCoriolisAndGravity", "q", q.size());
  CheckSize("CalcCoriolisAndGravity", "qdot", qdot.size());
  CheckSize("CalcCoriolisAndGravity", "b", b.size());
  CheckFinite("CalcCoriolisAndGravity", "q", q);
  CheckFinite("CalcCoriolisAndGravity", "qdot", qdot);
  Workspace& w = *work_;
  const UrdfModel::Impl& sys = w.system;
  try {
    w.SetPositions(q.data());
    w.SetVelocities(qdot.data());
    sys.system.realize(w.state, sb::Stage::Velocity);
    sys.matter.calcResidualForceIgnoringConstraints(w.state, w.empty, sys.gravity.getBodyForces(w.state), w.empty,
                                                    w.residual);
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::runtime_error>(model_, "in CalcCoriolisAndGravity", e);
  }
  for (int i = 0; i < n_; ++i) b[i] = w.residual[i];
}

double SimbodyDynamics::CalcKineticEnergy(const Eigen::Ref<const Eigen::VectorXd>& q,
                                          const Eigen::Ref<const Eigen::VectorXd>& qdot) {
  CheckSize("CalcKineticEnergy", "q", q.size());
  CheckSize("CalcKineticEnergy", "qdot", qdot.size());
  CheckFinite("CalcKineticEnergy", "q", q);
  CheckFinite("CalcKineticEnergy", "qdot", qdot);
  Workspace& w = *work_;
  try {
    w.SetPositions(q.data());
    w.SetVelocities(qdot.data());
    w.system.system.realize(w.state, sb::Stage::Velocity);
    return w.system.matter.calcKineticEnergy(w.state);
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::runtime_error>(model_, "in CalcKineticEnergy", e);
  }
}

double SimbodyDynamics::CalcPotentialEnergy(const Eigen::Ref<const Eigen::VectorXd>& q) {
  CheckSize("CalcPotentialEnergy", "q", q.size());
  CheckFinite("CalcPotentialEnergy", "q", q);
  Workspace& w = *work_;
  try {
    w.SetPositions(q.data());
    w.system.system.realize(w.state, sb::Stage::Position);
    return w.system.gravity.getPotentialEnergy(w.state);
  } catch (const sb::Exception::Base& e) {
    RethrowFromSimbody<std::runtime_error>(model_, "in CalcPotentialEnergy", e);
  }
}

SimbodyManipulator::SimbodyManipulator(const std::string& urdf_path, const Eigen::Vector3d& gravity)
    : SimbodyManipulator(UrdfModel::FromFile(urdf_path, gravity)) {}

SimbodyManipulator::SimbodyManipulator(UrdfModel model)
    // The model of the free arm a controller knows: joint stops are a plant's (UrdfModel::WithJointStops).
    : dynamics_(model.WithJointStops(0, 0)), theta_(dynamics_.num_dofs() + 1) {
  theta_[0] = 1.0;
  theta_.tail(dynamics_.num_dofs()) = dynamics_.dampings();
}

std::string SimbodyManipulator::name() const { return fmt::format("SimbodyManipulator({})", model().robot_name()); }

void SimbodyManipulator::CalcMassMatrix(const Eigen::Ref<const Eigen::VectorXd>& q,
                                        Eigen::Ref<Eigen::MatrixXd> M) const {
  const int n = num_dofs();
  CheckSize("CalcMassMatrix", "q", q.rows(), 1, n, 1);
  CheckSize("CalcMassMatrix", "M", M.rows(), M.cols(), n, n);
  dynamics_.CalcMassMatrix(q, M);
}

void SimbodyManipulator::CalcKnownForces(const Eigen::Ref<const Eigen::VectorXd>& q,
                                         const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                         Eigen::Ref<Eigen::VectorXd> h) const {
  const int n = num_dofs();
  CheckSize("CalcKnownForces", "q", q.rows(), 1, n, 1);
  CheckSize("CalcKnownForces", "qdot", qdot.rows(), 1, n, 1);
  CheckSize("CalcKnownForces", "h", h.rows(), 1, n, 1);
  dynamics_.CalcFriction(qdot, h);
}

void SimbodyManipulator::CalcForceRegressor(const Eigen::Ref<const Eigen::VectorXd>& q,
                                            const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                            Eigen::Ref<Eigen::MatrixXd> W) const {
  const int n = num_dofs();
  CheckSize("CalcForceRegressor", "q", q.rows(), 1, n, 1);
  CheckSize("CalcForceRegressor", "qdot", qdot.rows(), 1, n, 1);
  CheckSize("CalcForceRegressor", "W", W.rows(), W.cols(), n, n + 1);
  dynamics_.CalcCoriolisAndGravity(q, qdot, W.col(0));
  W.rightCols(n).setZero();
  W.rightCols(n).diagonal() = qdot;
}

void SimbodyManipulator::CalcForwardDynamics(const Eigen::Ref<const Eigen::VectorXd>& q,
                                             const Eigen::Ref<const Eigen::VectorXd>& qdot,
                                             const Eigen::Ref<const Eigen::VectorXd>& tau,
                                             Eigen::Ref<Eigen::VectorXd> qddot) const {
  dynamics_.CalcAcceleration(q, qdot, tau, qddot);
}

}  // namespace kappa::models
