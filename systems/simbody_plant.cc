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
  if (dynamics_->stick_slip() && !dynamics_->frictions().isZero(0)) DeclareStickSlip(qdot_init);
  // The fast rates a fixed step must follow, where there are any.
  if (!dynamics_->dampings().isZero(0) || !dynamics_->frictions().isZero(0)) {
    // (Stick–slip friction adds no rate: the damping's alone.)
    DeclareFastestRate(dynamics_->stick_slip() ? "damping" : "damping and Coulomb friction at qdot = 0",
                       RateKind::kDecay, [this](const Context& c) {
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

namespace {
// How far past 0 a sliding joint's s q̇ must fall to count as reversed (rad/s, or m/s): its witness crosses
// there, not at 0, so that a joint just released (q̇ = 0 exactly) that turns back is still caught.
constexpr double kReversal = 1e-12;
}  // namespace

void SimbodyPlant::DeclareStickSlip(const Eigen::VectorXd& qdot0) {
  const Eigen::VectorXd& friction = dynamics_->frictions();
  // Until settled: sliding with a nonzero initial q̇, stuck at rest.
  std::vector<signed char> modes(static_cast<size_t>(n_), 1);
  for (int i = 0; i < n_; ++i) {
    if (friction[i] > 0) modes[i] = static_cast<signed char>((qdot0[i] > 0) - (qdot0[i] < 0));
  }
  modes_ = DeclareAbstractState(modes);
  stick_slip_cache_ = DeclareCacheEntry(StickSlip{~0ul, Eigen::VectorXd::Zero(n_), Eigen::VectorXd::Zero(n_), modes});
  DeclareSegmentStartEvent([this](Context& c) {
    SettleFrictionModes(c);
    return EventStatus::Succeeded();
  });
  // After every step's events (and at Initialize and each segment's start, after the periodic events there):
  // an input that jumped at an event (a step, a sample, noise), which no witness sees cross, may leave a
  // joint held past F; the modes are settled again then. Nothing is written while they agree.
  DeclarePerStepPublishEvent([this](Context& c) {
    if (FrictionModesAgree(c)) return EventStatus::Succeeded();
    // A sliding joint past its reversal here crossed it unseen (witness localization off): stopped, as its
    // witness would have stopped it, before the modes are settled.
    auto x = c.get_mutable_continuous_state();
    auto& modes = c.get_mutable_abstract_state<std::vector<signed char>>(modes_);
    for (int i = 0; i < n_; ++i) {
      if (modes[i] != 0 && modes[i] * x[n_ + i] < -kReversal && dynamics_->frictions()[i] > 0) {
        x[n_ + i] = 0;
        modes[i] = 0;
      } else if (modes[i] == 0 && x[n_ + i] != 0) {
        modes[i] = static_cast<signed char>(x[n_ + i] > 0 ? 1 : -1);
      }
    }
    Settle(c);
    return EventStatus::Succeeded();
  });
  for (int i = 0; i < n_; ++i) {
    if (!(friction[i] > 0)) continue;
    const std::string& joint = dynamics_->model().joints()[static_cast<size_t>(i)].name;
    // Sliding: s q̇ falls through −kReversal. The joint is stopped there (q̇ = 0) and the modes settled.
    DeclareWitnessFunction(
        fmt::format("q̇[{}] of '{}' reaches 0 sliding", i, joint), WitnessDirection::kPositiveThenNonPositive,
        [this, i](const Context& c) {
          const signed char mode = GetFrictionModes(c)[static_cast<size_t>(i)];
          return mode == 0 ? 1.0 : mode * c.get_continuous_state()[n_ + i] + kReversal;
        },
        [this, i](Context& c) {
          c.get_mutable_continuous_state()[n_ + i] = 0;
          c.get_mutable_abstract_state<std::vector<signed char>>(modes_)[static_cast<size_t>(i)] = 0;
          Settle(c);
          return EventStatus::Succeeded();
        });
    // Stuck: F − |h| falls to 0 (its step ends where |h| >= F), and the modes are settled, which releases it.
    DeclareWitnessFunction(
        fmt::format("'{}' breaks free of its friction", joint), WitnessDirection::kPositiveThenNonPositive,
        [this, i, F = friction[i]](const Context& c) {
          if (GetFrictionModes(c)[static_cast<size_t>(i)] != 0) return 1.0;
          return F - std::abs(EvalStickSlip(c).holding[i]);
        },
        [this](Context& c) {
          Settle(c);
          return EventStatus::Succeeded();
        });
  }
}

const std::vector<signed char>& SimbodyPlant::GetFrictionModes(const Context& context) const {
  static const std::vector<signed char> none;
  if (!stick_slip()) return none;
  return context.get_abstract_state<std::vector<signed char>>(modes_);
}

const SimbodyPlant::StickSlip& SimbodyPlant::EvalStickSlip(const Context& context) const {
  auto& entry = context.get_cache_entry<StickSlip>(stick_slip_cache_);
  if (entry.version != context.version()) {
    entry.version = ~0ul;  // a throw below leaves nothing stale
    const auto x = context.get_continuous_state();
    // A joint moving is never stuck: modes set for another state (a context whose state was written without
    // SettleFrictionModes) slide it with its q̇'s sign instead.
    const std::vector<signed char>& modes = GetFrictionModes(context);
    const signed char* used = modes.data();
    for (int i = 0; i < n_; ++i) {
      if (modes[i] == 0 && x[n_ + i] != 0) {
        entry.modes = modes;
        for (int j = 0; j < n_; ++j) {
          if (entry.modes[j] == 0 && x[n_ + j] != 0) entry.modes[j] = static_cast<signed char>(x[n_ + j] > 0 ? 1 : -1);
        }
        used = entry.modes.data();
        break;
      }
    }
    dynamics_->CalcStickSlipAcceleration(x.data(), x.data() + n_, EvalInput(context, *tau_).data(), used,
                                         entry.qddot.data(), entry.holding.data());
    entry.version = context.version();
  }
  return entry;
}

bool SimbodyPlant::FrictionModesAgree(const Context& context) const {
  const Eigen::VectorXd& friction = dynamics_->frictions();
  const auto qdot = context.get_continuous_state().tail(n_);
  const std::vector<signed char>& modes = GetFrictionModes(context);
  bool any_stuck = false;
  for (int i = 0; i < n_; ++i) {
    if (!(friction[i] > 0)) continue;
    if (modes[i] == 0) {
      if (qdot[i] != 0) return false;
      any_stuck = true;
    } else if (modes[i] * qdot[i] < -kReversal) {
      return false;
    }
  }
  if (!any_stuck) return true;
  const StickSlip& now = EvalStickSlip(context);
  for (int i = 0; i < n_; ++i) {
    if (friction[i] > 0 && modes[i] == 0 && std::abs(now.holding[i]) >= friction[i]) return false;
  }
  return true;
}

void SimbodyPlant::SettleFrictionModes(Context& context) const {
  if (!stick_slip()) return;
  RequireOwnContext(context, "SimbodyPlant", "SettleFrictionModes");
  const auto qdot = context.get_continuous_state().tail(n_);
  auto& modes = context.get_mutable_abstract_state<std::vector<signed char>>(modes_);
  for (int i = 0; i < n_; ++i) {
    if (dynamics_->frictions()[i] > 0) modes[i] = static_cast<signed char>((qdot[i] > 0) - (qdot[i] < 0));
  }
  Settle(context);
}

void SimbodyPlant::Settle(Context& context) const {
  const Eigen::VectorXd& friction = dynamics_->frictions();
  // One joint switched per turn, the lowest-numbered that disagrees (a rule of least index: "the one most
  // past F first" repeated a set of modes on five- and seven-joint arms). Within the cap, a review's 15,000
  // random arms of 2 to 7 joints all settled, in at most 107 switches.
  const int cap = 64 + 16 * n_ * n_;
  auto& modes = context.get_mutable_abstract_state<std::vector<signed char>>(modes_);
  for (int turn = 0; turn < cap; ++turn) {
    bool switched = false;
    for (int i = 0; i < n_ && !switched; ++i) {
      if (!(friction[i] > 0)) continue;
      const StickSlip& now = EvalStickSlip(context);
      if (modes[i] == 0) {
        if (std::abs(now.holding[i]) >= friction[i]) {
          // Held at |h| >= F: free toward h. At |h| = F too: a witness crossing of F − |h| ends its step where
          // that is <= 0, maybe exactly 0, and a joint left stuck there would see no crossing again.
          modes[i] = static_cast<signed char>(now.holding[i] > 0 ? 1 : -1);
          context.get_mutable_abstract_state<std::vector<signed char>>(modes_);  // (invalidates the cache)
          switched = true;
        }
      } else if (context.get_continuous_state()[n_ + i] == 0 && now.qddot[i] * modes[i] < 0) {
        // At rest and sliding, but accelerating against its friction's direction: stuck, if its friction holds
        // it there (|h| < F, the one test of both ways: at |h| = F, where q̈ rounds either way, it slides on).
        // Otherwise it slides toward h, which is the other way than it was (q̈ against the mode and |h| >= F
        // mean h against it), unless h rounds to the old mode's side at |h| = F: then no switch.
        const signed char sliding = modes[i];
        modes[i] = 0;
        context.get_mutable_abstract_state<std::vector<signed char>>(modes_);
        const double h = EvalStickSlip(context).holding[i];
        if (std::abs(h) < friction[i]) {
          switched = true;
        } else {
          modes[i] = static_cast<signed char>(h > 0 ? 1 : -1);
          switched = modes[i] != sliding;
          context.get_mutable_abstract_state<std::vector<signed char>>(modes_);
        }
      }
    }
    if (!switched) return;
  }
  throw std::runtime_error(fmt::format(
      "SimbodyPlant '{}': the stick-slip friction modes did not settle in {} switches at t = {} (URDF '{}')",
      GetDescription(), cap, context.get_time(), dynamics_->model().source()));
}

void SimbodyPlant::DoCalcTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  const auto x = context.get_continuous_state();
  derivatives.head(n_) = x.tail(n_);
  if (stick_slip()) {
    derivatives.tail(n_) = EvalStickSlip(context).qddot;
    return;
  }
  dynamics_->CalcAcceleration(x.data(), x.data() + n_, EvalInput(context, *tau_).data(), derivatives.data() + n_);
}

}  // namespace kappa::systems
