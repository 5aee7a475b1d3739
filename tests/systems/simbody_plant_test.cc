#include "systems/simbody_plant.h"

#include <cmath>
#include <random>
#include <stdexcept>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "diagrams/paper_loop.h"
#include "models/two_link_arm.h"

namespace kappa::systems {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

const std::string kArm = std::string(KAPPA_URDF_DIR) + "/two_link_arm.urdf";

TEST(SimbodyPlantTest, PortsStateAndFeedthrough) {
  SimbodyPlant plant(kArm);
  EXPECT_EQ(plant.num_dofs(), 2);
  EXPECT_EQ(plant.num_continuous_states(), 4);
  EXPECT_EQ(plant.get_tau_input().size(), 2);
  EXPECT_EQ(plant.get_q_output().get_name(), "q");
  EXPECT_EQ(plant.get_qdot_output().get_name(), "qdot");
  EXPECT_FALSE(plant.HasDirectFeedthrough(0, 0));
  EXPECT_FALSE(plant.HasDirectFeedthrough(0, 1));
}

TEST(SimbodyPlantTest, DerivativesMatchTheAnalyticArmAtRandomStates) {
  SimbodyPlant plant(kArm);
  const models::TwoLinkArm arm;
  auto context = plant.CreateDefaultContext();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  Eigen::VectorXd x(4), xdot(4), qddot(2);
  for (int trial = 0; trial < 100; ++trial) {
    for (int i = 0; i < 4; ++i) x[i] = u(rng);
    const Eigen::Vector2d tau(u(rng), u(rng));
    context->SetContinuousState(x);
    context->FixInputPortValue(0, tau);
    plant.CalcTimeDerivatives(*context, xdot);
    arm.CalcForwardDynamics(x.head(2), x.tail(2), tau, qddot);
    EXPECT_NEAR((xdot.head(2) - x.tail(2)).norm(), 0.0, 0.0);
    EXPECT_LT((xdot.tail(2) - qddot).cwiseAbs().maxCoeff(), 1e-10) << "state " << x.transpose();
    EXPECT_EQ(plant.EvalVectorOutput(*context, 0), x.head(2));
  }
}

TEST(SimbodyPlantTest, ClosedLoopMatchesTheAnalyticPlantOverThirtySeconds) {
  diagrams::Scenario scenario;
  scenario.t_final = 30.0;
  scenario.log_period = 0.01;
  diagrams::RunResult runs[2];
  for (int i = 0; i < 2; ++i) {
    scenario.plant = i == 0 ? diagrams::PlantKind::kSimbody : diagrams::PlantKind::kAnalytic;
    auto loop = diagrams::BuildPaperLoop(scenario, diagrams::ControllerKind::kBlf);
    runs[i] = diagrams::RunPaperLoop(scenario, loop);
    ASSERT_TRUE(runs[i].completed) << runs[i].failure;
  }
  ASSERT_EQ(runs[0].rows.size(), runs[1].rows.size());
  ASSERT_EQ(runs[0].columns[1], "q_1");
  double max_dq = 0;
  for (size_t k = 0; k < runs[0].rows.size(); ++k) {
    EXPECT_EQ(runs[0].rows[k][0], runs[1].rows[k][0]);
    max_dq = std::max({max_dq, std::abs(runs[0].rows[k][1] - runs[1].rows[k][1]),
                       std::abs(runs[0].rows[k][2] - runs[1].rows[k][2])});
  }
  EXPECT_LT(max_dq, 1e-6);
  EXPECT_GT(runs[0].rows.size(), 3000u);
}

TEST(SimbodyPlantTest, BadInputsAreNamed) {
  EXPECT_THAT([] { SimbodyPlant("/nonexistent/arm.urdf"); },
              ::testing::ThrowsMessage<std::runtime_error>(HasSubstr("/nonexistent/arm.urdf")));
  EXPECT_THAT([] { SimbodyPlant(kArm, models::UrdfModel::DefaultGravity(), Eigen::Vector3d::Zero()); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("q0 has 3 entries"), HasSubstr("2 movable joints"))));
  EXPECT_THAT([] { SimbodyPlant(kArm, models::UrdfModel::DefaultGravity(), Eigen::Vector2d(0, std::nan(""))); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("q0[1] is nan")));
}

}  // namespace
}  // namespace kappa::systems
