// Cost of forward dynamics q̈(q, q̇, τ) of the paper's two-link arm through Simbody, by several call
// sequences, against kappa's wrappers and the closed form. Every call sees a new (q, q̇, τ), as in a
// simulation, so Simbody's lazy realization cannot reuse anything between calls.
//
// Prints, per case, the median over repetitions of the mean time per call, and its ratio to the cheapest
// raw Simbody sequence measured in this run. Also checks that all cases give the same q̈.
//
// Includes Simbody: compile with NDEBUG undefined (docs/simbody.md).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>

#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/models/urdf_loader_internal.h"
#include "kappa/systems/simbody_plant.h"

namespace {

namespace sb = SimTK;
using kappa::models::SimbodyDynamics;
using kappa::models::SimbodyManipulator;
using kappa::models::TwoLinkArm;
using kappa::models::UrdfModel;

constexpr int kNumStates = 256;
constexpr int kCallsPerRepetition = 5000;
constexpr int kRepetitions = 31;

struct Sample {
  Eigen::Vector2d q, qdot, tau;
};

enum class Kind { kRawSimbody, kWrapper, kComponent };

struct Case {
  std::string name;
  Kind kind;
  std::function<void(const Sample&, double* qddot)> run;
  double ns_per_call = 0;
  double checksum = 0;
};

// Mean ns per call of one repetition of `c`; c.checksum keeps the results observable.
double TimeOneRepetition(Case& c, const std::vector<Sample>& samples) {
  double qddot[2] = {0, 0};
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < kCallsPerRepetition; ++k) {
    c.run(samples[k % kNumStates], qddot);
    c.checksum += qddot[0];
  }
  const auto stop = std::chrono::steady_clock::now();
  return std::chrono::duration<double, std::nano>(stop - start).count() / kCallsPerRepetition;
}

}  // namespace

int main() {
  const UrdfModel model = UrdfModel::FromFile(std::string(KAPPA_URDF_DIR) + "/two_link_arm.urdf");
  const UrdfModel::Impl& sys = *model.impl();
  const double d[2] = {model.joints()[0].damping, model.joints()[1].damping};

  std::mt19937 rng(3);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), rate(-3, 3), torque(-5, 5);
  std::vector<Sample> samples(kNumStates);
  for (Sample& s : samples) {
    s.q << angle(rng), angle(rng);
    s.qdot << rate(rng), rate(rng);
    s.tau << torque(rng), torque(rng);
  }

  // One State per raw sequence, made once.
  sb::State state = sys.system.getDefaultState();
  sb::Vector f(2), residual(2), udot(2), empty;
  sb::Vector_<sb::SpatialVec> A_GB;
  sb::Matrix M(2, 2);
  const auto set_qu = [&](const Sample& s) {
    sb::Vector& q = state.updQ();
    q[0] = s.q[0];
    q[1] = s.q[1];
    sb::Vector& u = state.updU();
    u[0] = s.qdot[0];
    u[1] = s.qdot[1];
  };

  SimbodyDynamics dynamics(model);
  const SimbodyManipulator manipulator(model);
  // The plant block, evaluated as a simulator does: new state and input in its context, then ẋ.
  const kappa::systems::SimbodyPlant plant(model);
  auto plant_context = plant.CreateDefaultContext();
  plant_context->FixInputPortValue(0, Eigen::Vector2d::Zero());
  Eigen::VectorXd plant_x(4), plant_xdot(4);
  const TwoLinkArm analytic;
  Eigen::Vector2d out;

  std::vector<Case> cases = {
      {"raw: DiscreteForces + realize(Acceleration) + getUDot", Kind::kRawSimbody,
       [&](const Sample& s, double* qddot) {
         set_qu(s);
         f[0] = s.tau[0];
         f[1] = s.tau[1];
         sys.applied_forces.setAllMobilityForces(state, f);
         sys.system.realize(state, sb::Stage::Acceleration);
         qddot[0] = state.getUDot()[0];
         qddot[1] = state.getUDot()[1];
       }},
      {"raw: realize(Velocity) + residual(gravity, tau - D qdot) + multiplyByMInv", Kind::kRawSimbody,
       [&](const Sample& s, double* qddot) {
         set_qu(s);
         sys.system.realize(state, sb::Stage::Velocity);
         f[0] = s.tau[0] - d[0] * s.qdot[0];
         f[1] = s.tau[1] - d[1] * s.qdot[1];
         sys.matter.calcResidualForceIgnoringConstraints(state, f, sys.gravity.getBodyForces(state), empty,
                                                         residual);
         sys.matter.multiplyByMInv(state, residual, udot);
         qddot[0] = -udot[0];
         qddot[1] = -udot[1];
       }},
      {"raw: realize(Dynamics) + calcAccelerationIgnoringConstraints", Kind::kRawSimbody,
       [&](const Sample& s, double* qddot) {
         set_qu(s);
         sys.system.realize(state, sb::Stage::Dynamics);
         f[0] = s.tau[0] - d[0] * s.qdot[0];
         f[1] = s.tau[1] - d[1] * s.qdot[1];
         sys.matter.calcAccelerationIgnoringConstraints(state, f, sys.gravity.getBodyForces(state), udot, A_GB);
         qddot[0] = udot[0];
         qddot[1] = udot[1];
       }},
      {"raw: realize(Velocity) + calcM + residual + Eigen 2x2 LLT", Kind::kRawSimbody,
       [&](const Sample& s, double* qddot) {
         set_qu(s);
         sys.system.realize(state, sb::Stage::Velocity);
         sys.matter.calcM(state, M);
         f[0] = s.tau[0] - d[0] * s.qdot[0];
         f[1] = s.tau[1] - d[1] * s.qdot[1];
         sys.matter.calcResidualForceIgnoringConstraints(state, f, sys.gravity.getBodyForces(state), empty,
                                                         residual);
         Eigen::Matrix2d Me;
         Me << M(0, 0), M(0, 1), M(1, 0), M(1, 1);
         const Eigen::Vector2d x = Me.llt().solve(-Eigen::Vector2d(residual[0], residual[1]));
         qddot[0] = x[0];
         qddot[1] = x[1];
       }},
      {"kappa: SimbodyDynamics::CalcAcceleration (pointers)", Kind::kWrapper,
       [&](const Sample& s, double* qddot) { dynamics.CalcAcceleration(s.q.data(), s.qdot.data(), s.tau.data(), qddot); }},
      {"kappa: SimbodyPlant block (set state and tau, CalcTimeDerivatives)", Kind::kWrapper,
       [&](const Sample& s, double* qddot) {
         plant_x << s.q, s.qdot;
         plant_context->SetContinuousState(plant_x);
         plant_context->FixInputPortValue(0, s.tau);
         plant.CalcTimeDerivatives(*plant_context, plant_xdot);
         qddot[0] = plant_xdot[2];
         qddot[1] = plant_xdot[3];
       }},
      {"kappa: SimbodyDynamics::CalcAccelerationByRealizing", Kind::kWrapper,
       [&](const Sample& s, double* qddot) {
         dynamics.CalcAccelerationByRealizing(s.q, s.qdot, s.tau, out);
         qddot[0] = out[0];
         qddot[1] = out[1];
       }},
      {"kappa: SimbodyManipulator::CalcForwardDynamics", Kind::kWrapper,
       [&](const Sample& s, double* qddot) {
         manipulator.CalcForwardDynamics(s.q, s.qdot, s.tau, out);
         qddot[0] = out[0];
         qddot[1] = out[1];
       }},
      {"kappa: SimbodyManipulator via M, W, default ManipulatorModel solve", Kind::kWrapper,
       [&](const Sample& s, double* qddot) {
         manipulator.ManipulatorModel::CalcForwardDynamics(s.q, s.qdot, s.tau, out);
         qddot[0] = out[0];
         qddot[1] = out[1];
       }},
      {"analytic: TwoLinkArm::CalcForwardDynamics", Kind::kWrapper,
       [&](const Sample& s, double* qddot) {
         analytic.CalcForwardDynamics(s.q, s.qdot, s.tau, out);
         qddot[0] = out[0];
         qddot[1] = out[1];
       }},
  };

  // Every sequence must compute the same thing before its time means anything.
  double worst = 0;
  for (const Sample& s : samples) {
    double reference[2];
    cases.back().run(s, reference);
    for (const Case& c : cases) {
      if (c.kind == Kind::kComponent) continue;
      double qddot[2];
      c.run(s, qddot);
      worst = std::max({worst, std::abs(qddot[0] - reference[0]), std::abs(qddot[1] - reference[1])});
    }
  }
  std::printf("max |qddot - analytic| over %d states and all cases: %.2e rad/s^2\n", kNumStates, worst);
  if (worst > 1e-9) {
    std::fprintf(stderr, "cases disagree; timings are meaningless\n");
    return 1;
  }

  // Parts of the sequences above, not sequences: they do not compute q̈.
  cases.push_back({"part: updQ + updU + realize(Position)", Kind::kComponent, [&](const Sample& s, double* qddot) {
                     set_qu(s);
                     sys.system.realize(state, sb::Stage::Position);
                     qddot[0] = state.getQ()[0];
                   }});
  cases.push_back({"part: updQ + updU + realize(Velocity)", Kind::kComponent, [&](const Sample& s, double* qddot) {
                     set_qu(s);
                     sys.system.realize(state, sb::Stage::Velocity);
                     qddot[0] = state.getQ()[0];
                   }});
  cases.push_back({"part: updQ + updU + realize(Velocity) + gravity.getBodyForces", Kind::kComponent,
                   [&](const Sample& s, double* qddot) {
                     set_qu(s);
                     sys.system.realize(state, sb::Stage::Velocity);
                     qddot[0] = sys.gravity.getBodyForces(state)[1][1][2];
                   }});

  Eigen::Matrix2d mass_matrix;
  cases.push_back({"part: SimbodyDynamics::CalcMassMatrix", Kind::kComponent, [&](const Sample& s, double* qddot) {
                     dynamics.CalcMassMatrix(s.q, mass_matrix);
                     qddot[0] = mass_matrix(0, 1);
                   }});
  cases.push_back({"part: SimbodyDynamics::CalcCoriolisAndGravity", Kind::kComponent,
                   [&](const Sample& s, double* qddot) {
                     dynamics.CalcCoriolisAndGravity(s.q, s.qdot, out);
                     qddot[0] = out[0];
                   }});

  double cheapest_raw = 1e300;
  double checksum = 0;
  // Repetitions are interleaved across cases so that a slow spell of the machine hits all of them alike.
  std::vector<std::vector<double>> times(cases.size());
  for (Case& c : cases) TimeOneRepetition(c, samples);  // warm-up
  for (int r = 0; r < kRepetitions; ++r) {
    for (std::size_t i = 0; i < cases.size(); ++i) times[i].push_back(TimeOneRepetition(cases[i], samples));
  }
  for (std::size_t i = 0; i < cases.size(); ++i) {
    Case& c = cases[i];
    std::nth_element(times[i].begin(), times[i].begin() + kRepetitions / 2, times[i].end());
    c.ns_per_call = times[i][kRepetitions / 2];
    checksum += c.checksum;
    if (c.kind == Kind::kRawSimbody) cheapest_raw = std::min(cheapest_raw, c.ns_per_call);
  }
  std::printf("%-72s %10s %10s\n", "two-link arm, q̈ from (q, q̇, τ)", "ns/call", "vs raw min");
  for (const Case& c : cases) {
    std::printf("%-72s %10.1f %10.3f\n", c.name.c_str(), c.ns_per_call, c.ns_per_call / cheapest_raw);
  }
  std::printf("(median of %d repetitions x %d calls; ratio to the cheapest raw Simbody sequence above; "
              "checksum %.6g)\n",
              kRepetitions, kCallsPerRepetition, checksum);
  return 0;
}
