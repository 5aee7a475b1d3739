#include "kappa/systems/simbody_plant.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <stdexcept>

#include <fmt/format.h>

#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/random_source.h"

namespace kappa::systems {

namespace {
Eigen::VectorXd InitialOrZero(const models::UrdfModel& model, const char* field, const Eigen::VectorXd& v) {
  const int n = model.num_dofs();
  if (v.size() == 0) return Eigen::VectorXd::Zero(n);
  if (v.size() != n) {
    throw std::invalid_argument(fmt::format("SimbodyPlant ('{}'): {} has {} entries, the URDF has {} movable joints",
                                            model.source(), field, v.size(), n));
  }
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      throw std::invalid_argument(fmt::format("SimbodyPlant ('{}'): {}[{}] is {}", model.source(), field, i, v[i]));
    }
  }
  return v;
}
}  // namespace

SimbodyPlant::SimbodyPlant(const std::string& urdf_path, const Eigen::Vector3d& gravity, const Eigen::VectorXd& q0,
                           const Eigen::VectorXd& qdot0)
    : SimbodyPlant(models::UrdfModel::FromFile(urdf_path, gravity), q0, qdot0) {}

SimbodyPlant::SimbodyPlant(models::UrdfModel model, const Eigen::VectorXd& q0, const Eigen::VectorXd& qdot0) {
  const Eigen::VectorXd q_init = InitialOrZero(model, "q0", q0);
  const Eigen::VectorXd qdot_init = InitialOrZero(model, "qdot0", qdot0);
  dynamics_ = std::make_unique<models::SimbodyDynamics>(std::move(model));
  n_ = dynamics_->num_dofs();
  tau_ = &DeclareVectorInputPort("tau", n_);
  Eigen::VectorXd x0(2 * n_);
  x0 << q_init, qdot_init;
  DeclareContinuousState(x0, JointStateNames(n_));
  q_ = &DeclareStateOutputPort("q", 0, n_);
  qdot_ = &DeclareStateOutputPort("qdot", n_, n_);
  // The fast rates a fixed step must follow, where there are any.
  if (!dynamics_->dampings().isZero(0) || !dynamics_->frictions().isZero(0)) {
    DeclareFastestRate("damping and Coulomb friction at qdot = 0", RateKind::kDecay, [this](const Context& c) {
      return CalcFastestDecayRate(c.get_continuous_state().head(n_));
    });
  }
  if (dynamics_->has_joint_stops()) {
    DeclareFastestRate("joint-stop contact", RateKind::kOscillation, [this](const Context& c) {
      return CalcFastestOscillation(c.get_continuous_state().head(n_));
    });
  }
  // A stop's force has a corner where the joint meets its limit: the simulator ends a step there.
  const models::UrdfModel& urdf = dynamics_->model();
  if (urdf.stop_stiffness() > 0) {
    for (int i = 0; i < n_; ++i) {
      const models::UrdfJoint& joint = urdf.joints()[static_cast<size_t>(i)];
      for (const auto& [side, bound] : {std::pair{"upper", joint.upper}, {"lower", joint.lower}}) {
        if (!std::isfinite(bound)) continue;
        DeclareWitnessFunction(fmt::format("q[{}] = {} limit of '{}'", i, side, joint.name),
                               WitnessDirection::kCrossesZero,
                               [i, bound = bound](const Context& c) { return c.get_continuous_state()[i] - bound; });
      }
    }
  }
}

SimbodyPlant::~SimbodyPlant() = default;

std::vector<Eigen::VectorXd> SimbodyPlant::RateConfigurations(const models::UrdfModel& model, const Eigen::VectorXd& q0) {
  constexpr double kPi = 3.14159265358979323846;
  const auto& joints = model.joints();
  const int n = model.num_dofs();
  std::vector<Eigen::VectorXd> configurations;
  if (q0.size() == n) configurations.push_back(q0);
  Eigen::VectorXd straight(n);
  for (int i = 0; i < n; ++i) straight[i] = std::clamp(0.0, joints[i].lower, joints[i].upper);
  configurations.push_back(straight);
  std::mt19937_64 generator(20261219);
  for (int k = 0; k < 64; ++k) {
    Eigen::VectorXd q(n);
    for (int i = 0; i < n; ++i) {
      const bool has_lower = std::isfinite(joints[i].lower), has_upper = std::isfinite(joints[i].upper);
      const double lower = has_lower ? joints[i].lower : has_upper ? joints[i].upper - 2 * kPi : -kPi;
      const double upper = has_upper ? joints[i].upper : lower + 2 * kPi;
      q[i] = lower + RandomSource::UnitUniform(generator) * (upper - lower);
    }
    configurations.push_back(q);
  }
  return configurations;
}

namespace {
// The largest of rate(q) over q and the model's own configurations, those computed once into *sampled.
double LargestRate(const models::UrdfModel& model, const Eigen::VectorXd& q, double* sampled,
                   const std::function<double(const Eigen::VectorXd&)>& rate) {
  const auto larger = [](double a, double b) { return std::isnan(b) || b > a ? b : a; };  // NaN wins
  if (*sampled < 0) {
    double largest = 0;
    for (const Eigen::VectorXd& at : SimbodyPlant::RateConfigurations(model, {})) largest = larger(largest, rate(at));
    *sampled = largest;
  }
  return q.size() == model.num_dofs() ? larger(*sampled, rate(q)) : *sampled;
}
}  // namespace

double SimbodyPlant::CalcFastestDecayRate(const Eigen::VectorXd& q) const {
  if (dynamics_->dampings().isZero(0) && dynamics_->frictions().isZero(0)) return 0;
  return LargestRate(model(), q, &sampled_decay_, [this](const Eigen::VectorXd& at) { return dynamics_->CalcFrictionRate(at); });
}

double SimbodyPlant::CalcFastestOscillation(const Eigen::VectorXd& q) const {
  if (!dynamics_->has_joint_stops()) return 0;
  return LargestRate(model(), q, &sampled_oscillation_,
                     [this](const Eigen::VectorXd& at) { return dynamics_->CalcStopFrequency(at); });
}

void SimbodyPlant::DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  const auto x = context.get_continuous_state();
  derivatives.head(n_) = x.tail(n_);
  dynamics_->CalcAcceleration(x.data(), x.data() + n_, EvalInput(context, *tau_).data(), derivatives.data() + n_);
}

}  // namespace kappa::systems
