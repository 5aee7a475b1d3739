// Framework overhead: each diagram against a hand-written loop of the same equations with the same
// integrator and steps, measured in this process and printed as ratios (medians of interleaved repeats).
//
//   ./build/bench/framework_bench [--repeats N] [--only chain|paper]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Dense>
#include <fmt/format.h>

#include "kappa/diagrams/paper_loop.h"
#include "kappa/framework/diagram_builder.h"
#include "kappa/framework/simulator.h"
#include "kappa/models/two_link_arm.h"
#include "kappa/systems/blf_adaptive_controller.h"
#include "kappa/systems/manipulator_plant.h"
#include "kappa/systems/primitives.h"
#include "kappa/systems/saturation.h"
#include "kappa/systems/simbody_plant.h"
#include "kappa/systems/sources.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(const std::function<void()>& f) {
  const auto start = Clock::now();
  f();
  return std::chrono::duration<double>(Clock::now() - start).count();
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Runs `a` and `b` alternately `repeats` times; returns {median a, median b}.
std::pair<double, double> Compare(int repeats, const std::function<void()>& a, const std::function<void()>& b) {
  std::vector<double> ta, tb;
  for (int i = 0; i < repeats; ++i) {
    ta.push_back(Seconds(a));
    tb.push_back(Seconds(b));
  }
  return {Median(ta), Median(tb)};
}

// Classic RK4 on a fixed-size state, the way one writes it by hand.
template <int N, class F>
Eigen::Matrix<double, N, 1> HandRk4(F f, Eigen::Matrix<double, N, 1> x, double h, int steps) {
  using V = Eigen::Matrix<double, N, 1>;
  double t = 0;
  for (int i = 0; i < steps; ++i) {
    const V k1 = f(t, x);
    const V k2 = f(t + h / 2, V(x + h / 2 * k1));
    const V k3 = f(t + h / 2, V(x + h / 2 * k2));
    const V k4 = f(t + h, V(x + h * k3));
    x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    t = (i + 1) * h;
  }
  return x;
}

volatile double g_sink = 0;

void GainChain(int k, int repeats) {
  const double h = 1e-3, t_final = 10.0;
  const int steps = static_cast<int>(std::lround(t_final / h));
  std::vector<double> gains(k, 1.0);
  gains[0] = -1.0;
  kappa::DiagramBuilder builder;
  auto* integrator = builder.AddNamedSystem("integrator", std::make_unique<kappa::systems::Integrator>(Eigen::VectorXd::Ones(1)));
  const kappa::OutputPortBase* previous = &integrator->get_output_port();
  for (int i = 0; i < k; ++i) {
    auto* gain = builder.AddNamedSystem(fmt::format("gain{}", i), std::make_unique<kappa::systems::Gain>(1, gains[i]));
    builder.Connect(*previous, gain->get_input_port());
    previous = &gain->get_output_port();
  }
  builder.Connect(*previous, integrator->get_input_port());
  auto diagram = builder.Build();
  double x_framework = 0, x_hand = 0;
  auto framework = [&] {
    kappa::Simulator simulator(*diagram);
    kappa::IntegratorConfig config;
    config.fixed_step = h;
    simulator.set_integrator(kappa::MakeIntegrator("rk4", config));
    simulator.AdvanceTo(t_final);
    x_framework = simulator.get_context().get_continuous_state()[0];
  };
  auto hand = [&] {
    auto f = [&](double, const Eigen::Matrix<double, 1, 1>& x) {
      Eigen::Matrix<double, 1, 1> y = x;
      for (int i = 0; i < k; ++i) y *= gains[i];
      return y;
    };
    x_hand = HandRk4<1>(f, Eigen::Matrix<double, 1, 1>::Ones(), h, steps)[0];
  };
  const auto [tf, th] = Compare(repeats, framework, hand);
  g_sink = x_framework + x_hand;
  std::printf("gain chain k=%-3d  framework %8.3f ms  hand %8.3f ms  ratio %6.2f  (|dx| = %.1e)\n", k, tf * 1e3,
              th * 1e3, tf / th, std::abs(x_framework - x_hand));
}

// The paper's closed loop written by hand: state [q, q̇, θ̂, r₁, vec K_d, vec K₂] (17), analytic arm.
Eigen::Matrix<double, 17, 1> PaperLoopByHand(const kappa::diagrams::Scenario& s, double h, int steps) {
  using V = Eigen::Matrix<double, 17, 1>;
  const kappa::models::TwoLinkArm::Parameters p;
  const double alpha = s.design.alpha, kappa = s.design.kappa();
  const double limit = s.design.tau_max / std::sqrt(2.0);
  const Eigen::Matrix2d K1 = s.blf_K1, Gd = s.blf_Gamma_d, G2 = s.blf_Gamma_2;
  const Eigen::Matrix3d G = s.blf_Gamma;
  const double a1 = s.reference.a[0], w1 = s.reference.w[0], a2 = s.reference.a[1], w2 = s.reference.w[1];
  auto f = [&](double t, const V& x) {
    const Eigen::Vector2d q = x.segment<2>(0), qd = x.segment<2>(2);
    const Eigen::Vector3d th = x.segment<3>(4);
    const Eigen::Vector2d r1 = x.segment<2>(7);
    const Eigen::Map<const Eigen::Matrix2d> K2(x.data() + 13);
    const Eigen::Vector2d q_d(a1 * std::sin(w1 * t), a2 * std::cos(w2 * t));
    const Eigen::Vector2d qdot_d(a1 * w1 * std::cos(w1 * t), -a2 * w2 * std::sin(w2 * t));
    const Eigen::Vector2d qddot_d(-a1 * w1 * w1 * std::sin(w1 * t),
                                  -a2 * w2 * w2 * std::cos(w2 * t));
    const double c2 = std::cos(q[1]), s2 = std::sin(q[1]);
    Eigen::Matrix2d M;
    M << p.p1 + 2 * p.p3 * c2, p.p2 + p.p3 * c2, p.p2 + p.p3 * c2, p.p2;
    Eigen::Matrix<double, 2, 3> W;
    W << -s2 * (2 * qd[0] * qd[1] + qd[1] * qd[1]), qd[0], 0, s2 * qd[0] * qd[0], 0, qd[1];
    const Eigen::Vector2d e = q - q_d, edot = qd - qdot_d, r = edot + alpha * e;
    const Eigen::Vector2d v = W * th + M * (qddot_d - alpha * edot - K1 * r);
    const Eigen::Vector2d tau = v.cwiseMax(-limit).cwiseMin(limit);
    const Eigen::Vector2d dtau = tau - v, rd = r - r1;
    const double b = kappa * kappa - r.squaredNorm();
    const Eigen::Matrix2d Minv = M.inverse();
    const Eigen::Vector2d weighted = r / b + rd;
    V dx;
    dx.segment<2>(0) = qd;
    dx.segment<2>(2) = Minv * (tau - W * Eigen::Vector3d(p.p3, p.fd1, p.fd2));
    dx.segment<3>(4) = G * (-(W.transpose() * (Minv * weighted)));
    dx.segment<2>(7) = -K1 * r1 + K2 * dtau;
    Eigen::Map<Eigen::Matrix2d>(dx.data() + 9) = -(Gd * weighted) * dtau.transpose();
    Eigen::Map<Eigen::Matrix2d>(dx.data() + 13) = -((G2 * r) / b) * dtau.transpose();
    return dx;
  };
  V x = V::Zero();
  x.segment<2>(0) = s.q0;
  x.segment<2>(2) = s.qdot0;
  return HandRk4<17>(f, x, h, steps);
}

// The same loop as a diagram (reference, BLF controller, saturation, plant), witnesses off so the steps match.
std::unique_ptr<kappa::Diagram> PaperLoopDiagram(const kappa::diagrams::Scenario& s, std::unique_ptr<kappa::System> plant) {
  auto arm = std::make_shared<const kappa::models::TwoLinkArm>();
  kappa::DiagramBuilder b;
  auto* ref = b.AddNamedSystem("reference", std::make_unique<kappa::systems::TrajectorySource>(2, s.reference.AsFunction()));
  auto* c = b.AddNamedSystem("controller", std::make_unique<kappa::systems::BlfAdaptiveController>(arm, s.blf_gains()));
  auto* sat = b.AddNamedSystem("saturation", kappa::systems::Saturation::PaperInput(2, s.design.tau_max));
  plant->set_name("plant");
  auto* p = b.AddSystem(std::move(plant));
  b.Connect(ref->get_q_d_output(), c->get_q_d_input());
  b.Connect(ref->get_qdot_d_output(), c->get_qdot_d_input());
  b.Connect(ref->get_qddot_d_output(), c->get_qddot_d_input());
  b.Connect(p->GetOutputPort("q"), c->get_q_input());
  b.Connect(p->GetOutputPort("qdot"), c->get_qdot_input());
  b.Connect(c->get_v_output(), sat->get_input_port());
  b.Connect(sat->get_output_port(), p->GetInputPort("tau"));
  b.Connect(sat->get_output_port(), c->get_tau_input());
  return b.Build("paper_loop");
}

Eigen::VectorXd SimulateDiagram(const kappa::Diagram& diagram, const kappa::diagrams::Scenario& s, double t_final) {
  kappa::Simulator simulator(diagram);
  kappa::IntegratorConfig config;
  config.fixed_step = s.dt;
  simulator.set_integrator(kappa::MakeIntegrator("rk4", config));
  simulator.set_witness_localization(false);
  auto& context = simulator.get_mutable_context();
  // State order: controller (θ̂, r₁, K_d, K₂: 13) then plant (q, q̇: 4).
  context.get_mutable_continuous_state().tail(4) << s.q0, s.qdot0;
  simulator.AdvanceTo(t_final);
  return simulator.get_context().get_continuous_state();
}

void PaperLoop(int repeats, bool with_simbody) {
  kappa::diagrams::Scenario s;
  const double t_final = 10.0;
  const int steps = static_cast<int>(std::lround(t_final / s.dt));
  auto arm = std::make_shared<const kappa::models::TwoLinkArm>();
  auto analytic = PaperLoopDiagram(s, std::make_unique<kappa::systems::ManipulatorPlant>(arm));
  auto simbody = PaperLoopDiagram(s, std::make_unique<kappa::systems::SimbodyPlant>(s.ResolvedUrdf()));
  Eigen::VectorXd x_framework;
  Eigen::Matrix<double, 17, 1> x_hand;
  const auto [tf, th] = Compare(
      repeats, [&] { x_framework = SimulateDiagram(*analytic, s, t_final); }, [&] { x_hand = PaperLoopByHand(s, s.dt, steps); });
  const double dq = (x_framework.tail(4).head(2) - x_hand.head(2)).cwiseAbs().maxCoeff();
  std::printf("paper loop (analytic arm, rk4 h=1e-3, 10 s)  framework %8.2f ms  hand %8.2f ms  ratio %5.2f  (max |dq| = %.1e)\n",
              tf * 1e3, th * 1e3, tf / th, dq);
  if (!with_simbody) return;
  Eigen::VectorXd x_simbody;
  const auto [ts, ta] = Compare(
      std::max(3, repeats / 3), [&] { x_simbody = SimulateDiagram(*simbody, s, t_final); },
      [&] { x_framework = SimulateDiagram(*analytic, s, t_final); });
  std::printf("paper loop, Simbody plant vs analytic plant  simbody %8.2f ms  analytic %8.2f ms  ratio %5.2f  (max |dq| = %.1e)\n",
              ts * 1e3, ta * 1e3, ts / ta, (x_simbody.tail(4).head(2) - x_framework.tail(4).head(2)).cwiseAbs().maxCoeff());
  std::printf("  final q: simbody [%.17g, %.17g], analytic [%.17g, %.17g]\n", x_simbody[13], x_simbody[14], x_framework[13], x_framework[14]);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"kappa framework overhead: diagrams against hand-written loops of the same equations"};
  int repeats = 15;
  std::string only;
  app.add_option("--repeats", repeats, "interleaved runs per comparison (the median is printed)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--only", only, "run one group: chain (gain chains) or paper (the paper's closed loop)")
      ->check(CLI::IsMember({"chain", "paper"}));
  CLI11_PARSE(app, argc, argv);
  std::printf("kappa framework overhead (median of %d interleaved runs; ratio = framework / hand-written)\n", repeats);
  if (only.empty() || only == "chain") {
    for (int k : {1, 10, 100}) GainChain(k, repeats);
  }
  if (only.empty() || only == "paper") PaperLoop(repeats, only.empty());
  return 0;
}
