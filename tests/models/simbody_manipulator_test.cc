#include "kappa/models/simbody_manipulator.h"

#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <vector>
#include <random>
#include <stdexcept>
#include <string>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "kappa/models/two_link_arm.h"

namespace kappa::models {
namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

const std::string kUrdfDir = KAPPA_URDF_DIR;

VectorXd Uniform(std::mt19937& rng, int n, double bound) {
  std::uniform_real_distribution<double> u(-bound, bound);
  VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

// An <inertial> element: mass centre `com` and inertial-frame angles `rpy` in the link frame, `mass`, and
// the tensor I_c about the mass centre in the inertial frame.
std::string InertialXml(const Vector3d& com, const Vector3d& rpy, double mass, const Matrix3d& I_c) {
  return fmt::format(
      R"(<inertial><origin xyz="{} {} {}" rpy="{} {} {}"/><mass value="{}"/>
         <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial>)",
      com.x(), com.y(), com.z(), rpy.x(), rpy.y(), rpy.z(), mass, I_c(0, 0), I_c(0, 1), I_c(0, 2), I_c(1, 1),
      I_c(1, 2), I_c(2, 2));
}

// URDF's rpy is fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll).
Matrix3d RpyRotation(const Vector3d& rpy) {
  return (Eigen::AngleAxisd(rpy.z(), Vector3d::UnitZ()) * Eigen::AngleAxisd(rpy.y(), Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy.x(), Vector3d::UnitX()))
      .toRotationMatrix();
}

TEST(SimbodyManipulatorTest, PaperArmShape) {
  const SimbodyManipulator arm(kUrdfDir + "/two_link_arm.urdf");
  EXPECT_EQ(arm.num_dofs(), 2);
  EXPECT_EQ(arm.num_parameters(), 3);
  EXPECT_EQ(arm.name(), "SimbodyManipulator(two_link_arm)");
  EXPECT_THAT(arm.joint_names(), ElementsAre("shoulder", "elbow"));
  EXPECT_EQ(arm.gravity(), Vector3d(0, 0, -9.81));
  EXPECT_EQ(arm.true_parameters(), Eigen::Vector3d(1.0, 5.3, 1.1));
}

// The URDF's physical parameters reproduce the paper's p1, p2, p3 (docs/simbody.md), so the
// Simbody model and the closed form must agree to rounding.
TEST(SimbodyManipulatorTest, PaperArmMatchesTheAnalyticModel) {
  const SimbodyManipulator sim(kUrdfDir + "/two_link_arm.urdf");
  const TwoLinkArm analytic;
  std::mt19937 rng(7);
  MatrixXd M_sim(2, 2), M_ana(2, 2), W_sim(2, 3), W_ana(2, 3);
  VectorXd qddot_sim(2), qddot_realized(2), qddot_ana(2), b(2);
  for (int k = 0; k < 200; ++k) {
    const VectorXd q = Uniform(rng, 2, M_PI);
    const VectorXd qdot = Uniform(rng, 2, 3.0);
    const VectorXd tau = Uniform(rng, 2, 5.0);
    sim.CalcMassMatrix(q, M_sim);
    analytic.CalcMassMatrix(q, M_ana);
    EXPECT_LT((M_sim - M_ana).cwiseAbs().maxCoeff(), 1e-10) << "q = " << q.transpose();

    // C(q, q̇) q̇ alone: Simbody's b against p3 w(q, q̇).
    sim.dynamics().CalcCoriolisAndGravity(q, qdot, b);
    analytic.CalcForceRegressor(q, qdot, W_ana);
    EXPECT_LT((b - analytic.parameters().p3 * W_ana.col(0)).cwiseAbs().maxCoeff(), 1e-10);

    // W θ = V_m q̇ + F_d q̇ in both splits of the parameters.
    sim.CalcForceRegressor(q, qdot, W_sim);
    EXPECT_LT((W_sim * sim.true_parameters() - W_ana * analytic.true_parameters()).cwiseAbs().maxCoeff(), 1e-10)
        << "q = " << q.transpose() << ", qdot = " << qdot.transpose();

    sim.CalcForwardDynamics(q, qdot, tau, qddot_sim);
    sim.dynamics().CalcAccelerationByRealizing(q, qdot, tau, qddot_realized);
    analytic.CalcForwardDynamics(q, qdot, tau, qddot_ana);
    EXPECT_LT((qddot_sim - qddot_ana).cwiseAbs().maxCoeff(), 1e-10) << "q = " << q.transpose();
    EXPECT_LT((qddot_realized - qddot_ana).cwiseAbs().maxCoeff(), 1e-10) << "q = " << q.transpose();
  }
}

TEST(SimbodyManipulatorTest, KnownForcesAreZeroAndSizesAreChecked) {
  const SimbodyManipulator arm(kUrdfDir + "/two_link_arm.urdf");
  VectorXd h = VectorXd::Constant(2, 7.0);
  arm.CalcKnownForces(VectorXd::Zero(2), VectorXd::Ones(2), h);
  EXPECT_EQ(h, VectorXd::Zero(2));

  MatrixXd W(2, 2);
  try {
    arm.CalcForceRegressor(VectorXd::Zero(2), VectorXd::Zero(2), W);
    ADD_FAILURE() << "accepted a 2x2 regressor";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("SimbodyManipulator(two_link_arm)"), HasSubstr("CalcForceRegressor"),
                                HasSubstr("'W' is 2x2, expected 2x3")));
  }
  VectorXd qddot(2);
  try {
    arm.CalcForwardDynamics(VectorXd::Zero(3), VectorXd::Zero(2), VectorXd::Zero(2), qddot);
    ADD_FAILURE() << "accepted q of size 3";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("two_link_arm"), HasSubstr("'q' has size 3, expected 2")));
  }
}

// The planar three-link arm of models/urdf/planar_three_link.urdf, by hand: link i at absolute angle
// φᵢ = q1 + … + qᵢ, mass centre pᵢ = Σ_{k<i} l_k u(φ_k) + lcᵢ u(φᵢ) with u(φ) = (cos φ, sin φ), so
// ∂pᵢ/∂q_j = Σ_{j≤k<i} l_k u'(φ_k) + lcᵢ u'(φᵢ) for j ≤ i (0 otherwise), and ∂φᵢ/∂q_j = 1 for j ≤ i.
// M = Σᵢ mᵢ Jᵢᵀ Jᵢ + Izzᵢ jᵢ jᵢᵀ; G_j = Σᵢ mᵢ g ∂yᵢ/∂q_j (gravity g along −y); PE = Σᵢ mᵢ g yᵢ.
struct PlanarThreeLink {
  double m[3] = {1.0, 0.8, 0.5};
  double l[3] = {0.4, 0.3, 0.25};
  double lc[3] = {0.2, 0.15, 0.125};
  double izz[3] = {0.02, 0.01, 0.005};
  double g = 9.81;

  // ∂(x, y) of mass centre i / ∂q_j.
  Eigen::Vector2d Jacobian(const VectorXd& q, int i, int j) const {
    Eigen::Vector2d d = Eigen::Vector2d::Zero();
    if (j > i) return d;
    double phi = 0;
    for (int k = 0; k <= i; ++k) {
      phi += q[k];
      const double length = k < i ? l[k] : lc[k];
      if (k >= j) d += length * Eigen::Vector2d(-std::sin(phi), std::cos(phi));
    }
    return d;
  }
  MatrixXd MassMatrix(const VectorXd& q) const {
    MatrixXd M = MatrixXd::Zero(3, 3);
    for (int i = 0; i < 3; ++i) {
      for (int a = 0; a <= i; ++a) {
        for (int b = 0; b <= i; ++b) M(a, b) += m[i] * Jacobian(q, i, a).dot(Jacobian(q, i, b)) + izz[i];
      }
    }
    return M;
  }
  VectorXd Gravity(const VectorXd& q) const {
    VectorXd G = VectorXd::Zero(3);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j <= i; ++j) G[j] += m[i] * g * Jacobian(q, i, j).y();
    return G;
  }
};

TEST(SimbodyManipulatorTest, PlanarThreeLinkMatchesHandDerivedMassMatrixAndGravity) {
  SimbodyManipulator sim(kUrdfDir + "/planar_three_link.urdf", Vector3d(0, -9.81, 0));
  const PlanarThreeLink hand;
  EXPECT_EQ(sim.true_parameters(), Eigen::Vector4d(1.0, 0.5, 0.3, 0.2));
  MatrixXd M(3, 3);
  VectorXd b(3);
  const std::vector<VectorXd> configurations = {
      Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(M_PI / 2, 0, 0), Eigen::Vector3d(0.3, -1.1, 2.0),
      Eigen::Vector3d(-2.5, M_PI, 0.7), Eigen::Vector3d(1.0, 0.5, -M_PI / 2)};
  for (const VectorXd& q : configurations) {
    sim.CalcMassMatrix(q, M);
    EXPECT_LT((M - hand.MassMatrix(q)).cwiseAbs().maxCoeff(), 1e-12) << "q = " << q.transpose();
    sim.dynamics().CalcCoriolisAndGravity(q, VectorXd::Zero(3), b);
    EXPECT_LT((b - hand.Gravity(q)).cwiseAbs().maxCoeff(), 1e-12) << "q = " << q.transpose();
  }
  // At q = 0 the arm is straight along x: M11 = Σ mᵢ xᵢ² + Σ Izz, worked out in numbers.
  sim.CalcMassMatrix(VectorXd::Zero(3), M);
  const double m11 = 1.0 * 0.2 * 0.2 + 0.8 * 0.55 * 0.55 + 0.5 * 0.825 * 0.825 + 0.02 + 0.01 + 0.005;
  EXPECT_NEAR(M(0, 0), m11, 1e-12);
  EXPECT_NEAR(M(2, 2), 0.5 * 0.125 * 0.125 + 0.005, 1e-12);
}

// One link on one joint at the origin, with a skew axis and a rotated, off-centre inertial frame: the
// mapping of <axis> and <inertial><origin rpy> checked against the parallel-axis theorem by hand.
TEST(SimbodyManipulatorTest, SingleLinkMappingOfAxisAndInertialFrame) {
  const Vector3d axis = Vector3d(1, 2, 2) / 3.0;
  const Vector3d com(0.3, -0.1, 0.2);
  const Vector3d rpy(0.4, -0.7, 1.1);
  const double mass = 2.5;
  Matrix3d I_c;  // about the mass centre, in the inertial frame
  I_c << 0.04, 0.002, -0.001, 0.002, 0.05, 0.003, -0.001, 0.003, 0.06;
  const std::string inertial = InertialXml(com, rpy, mass, I_c);
  const auto robot = [&](const std::string& type) {
    return fmt::format(R"(<robot name="one"><link name="world"/>
        <joint name="j" type="{}"><parent link="world"/><child link="body"/><axis xyz="1 2 2"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint><link name="body">{}</link></robot>)",
                       type, inertial);
  };
  const Matrix3d R = RpyRotation(rpy);
  const Matrix3d I_o = R * I_c * R.transpose() + mass * (com.squaredNorm() * Matrix3d::Identity() - com * com.transpose());
  const Vector3d g(0, 0, -9.81);

  SimbodyManipulator pin(UrdfModel::FromString(robot("revolute"), "one.urdf", g));
  MatrixXd M(1, 1);
  VectorXd b(1);
  const double q = 0.8;
  pin.CalcMassMatrix(VectorXd::Constant(1, q), M);
  EXPECT_NEAR(M(0, 0), axis.dot(I_o * axis), 1e-12);
  // Gravity's torque about the axis at angle q, with the mass centre rotated about the axis by q.
  const Vector3d p = Eigen::AngleAxisd(q, axis) * com;
  pin.dynamics().CalcCoriolisAndGravity(VectorXd::Constant(1, q), VectorXd::Zero(1), b);
  EXPECT_NEAR(b[0], -axis.dot(p.cross(mass * g)), 1e-12);
  EXPECT_NEAR(pin.dynamics().CalcPotentialEnergy(VectorXd::Constant(1, q)), -mass * g.dot(p), 1e-12);

  SimbodyManipulator slider(UrdfModel::FromString(robot("prismatic"), "one.urdf", g));
  slider.CalcMassMatrix(VectorXd::Constant(1, q), M);
  EXPECT_NEAR(M(0, 0), mass, 1e-12);
  slider.dynamics().CalcCoriolisAndGravity(VectorXd::Constant(1, q), VectorXd::Zero(1), b);
  EXPECT_NEAR(b[0], -mass * g.dot(axis), 1e-12);
  EXPECT_NEAR(slider.dynamics().CalcPotentialEnergy(VectorXd::Constant(1, q)), -mass * g.dot(com + q * axis), 1e-12);
}

// A CAD export's moving link is often a bare frame with the part welded to it: the welded links move as one
// body, so the frame may be massless. The model is the single link with the part's inertial moved by the
// weld's offset, whether the frame omits <inertial> or states a zero mass, and through two welds.
TEST(SimbodyManipulatorTest, AMovingLinkMayBeMasslessWhenAMassiveLinkIsWeldedToIt) {
  const Vector3d axis = Vector3d(1, 2, 2) / 3.0;
  const Vector3d offset(0.2, 0.1, -0.3);  // the weld's origin in the frame link
  const Vector3d com(0.3, -0.1, 0.2);     // the part's mass centre in its own frame
  const Vector3d rpy(0.4, -0.7, 1.1);
  const double mass = 2.5;
  Matrix3d I_c;
  I_c << 0.04, 0.002, -0.001, 0.002, 0.05, 0.003, -0.001, 0.003, 0.06;
  const std::string part_inertial = InertialXml(com, rpy, mass, I_c);
  const std::string hinge = R"(<joint name="j" type="revolute"><parent link="world"/><child link="frame"/>
      <axis xyz="1 2 2"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>)";
  const std::string weld = fmt::format(R"(<joint name="w" type="fixed"><parent link="frame"/><child link="part"/>
      <origin xyz="{} {} {}"/></joint>)",
                                       offset.x(), offset.y(), offset.z());
  const std::string zero_mass = R"(<inertial><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>)";
  const std::string bare = "<robot name=\"cad\"><link name=\"world\"/>" + hinge + "<link name=\"frame\"/>" + weld +
                           "<link name=\"part\">" + part_inertial + "</link></robot>";
  const std::string stated = "<robot name=\"cad\"><link name=\"world\"/>" + hinge + "<link name=\"frame\">" +
                             zero_mass + "</link>" + weld + "<link name=\"part\">" + part_inertial + "</link></robot>";
  // frame --w--> flange (massless) --w2--> part: the offset split over two welds.
  const std::string two_welds =
      "<robot name=\"cad\"><link name=\"world\"/>" + hinge + "<link name=\"frame\"/>" +
      fmt::format(R"(<joint name="w" type="fixed"><parent link="frame"/><child link="flange"/><origin xyz="{} 0 0"/></joint>
          <link name="flange"/><joint name="w2" type="fixed"><parent link="flange"/><child link="part"/>
          <origin xyz="0 {} {}"/></joint>)",
                  offset.x(), offset.y(), offset.z()) +
      "<link name=\"part\">" + part_inertial + "</link></robot>";

  const Matrix3d R = RpyRotation(rpy);
  const Vector3d c = offset + com;  // the part's mass centre in the frame link
  const Matrix3d I_o = R * I_c * R.transpose() + mass * (c.squaredNorm() * Matrix3d::Identity() - c * c.transpose());
  const Vector3d g(0, 0, -9.81);
  for (const std::string& xml : {bare, stated, two_welds}) {
    SimbodyManipulator arm(UrdfModel::FromString(xml, "cad.urdf", g));
    ASSERT_EQ(arm.num_dofs(), 1);
    MatrixXd M(1, 1);
    VectorXd b(1);
    const double q = 0.8;
    arm.CalcMassMatrix(VectorXd::Constant(1, q), M);
    EXPECT_NEAR(M(0, 0), axis.dot(I_o * axis), 1e-12) << xml;
    const Vector3d p = Eigen::AngleAxisd(q, axis) * c;
    arm.dynamics().CalcCoriolisAndGravity(VectorXd::Constant(1, q), VectorXd::Zero(1), b);
    EXPECT_NEAR(b[0], -axis.dot(p.cross(mass * g)), 1e-12) << xml;
  }
  // A welded link without mass does not make up for a moving link without one.
  const std::string both_bare = "<robot name=\"cad\"><link name=\"world\"/>" + hinge + "<link name=\"frame\"/>" +
                                weld + "<link name=\"part\"/></robot>";
  EXPECT_THAT([&] { UrdfModel::FromString(both_bare, "cad.urdf", g); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  AllOf(HasSubstr("link 'frame'"), HasSubstr("<inertial> is missing"),
                        HasSubstr("or one that carries a link with a mass, may be massless"))));
}

// An axis is a direction whatever its length: (1e200, 2e200, 2e200) overflowed the norm to inf, Simbody
// normalized it to zero and the first evaluation threw a SimTK exception; (1e-13, 2e-13, 2e-13) was
// refused as a zero vector. Both give the dynamics of the axis (1, 2, 2)/3.
TEST(SimbodyManipulatorTest, AxisLengthDoesNotMatter) {
  const auto robot = [](const std::string& axis) {
    return fmt::format(R"(<robot name="one"><link name="world"/>
        <joint name="j" type="revolute"><parent link="world"/><child link="body"/><axis xyz="{}"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint><link name="body"><inertial>
        <origin xyz="0.3 -0.1 0.2"/><mass value="2.5"/>
        <inertia ixx="0.04" ixy="0.002" ixz="-0.001" iyy="0.05" iyz="0.003" izz="0.06"/></inertial></link></robot>)",
                       axis);
  };
  SimbodyManipulator unit(UrdfModel::FromString(robot("0.3333333333333333 0.6666666666666666 0.6666666666666666"),
                                                "unit.urdf"));
  MatrixXd M_unit(1, 1), M(1, 1);
  VectorXd b_unit(1), b(1), qddot_unit(1), qddot(1);
  const VectorXd q = VectorXd::Constant(1, 0.8), qdot = VectorXd::Constant(1, -0.3), tau = VectorXd::Constant(1, 0.2);
  unit.CalcMassMatrix(q, M_unit);
  unit.dynamics().CalcCoriolisAndGravity(q, qdot, b_unit);
  unit.CalcForwardDynamics(q, qdot, tau, qddot_unit);
  for (const char* axis : {"1e200 2e200 2e200", "1e-13 2e-13 2e-13", "1 2 2"}) {
    SCOPED_TRACE(axis);
    SimbodyManipulator arm(UrdfModel::FromString(robot(axis), "scaled.urdf"));
    arm.CalcMassMatrix(q, M);
    arm.dynamics().CalcCoriolisAndGravity(q, qdot, b);
    arm.CalcForwardDynamics(q, qdot, tau, qddot);
    EXPECT_NEAR(M(0, 0), M_unit(0, 0), 1e-15);
    EXPECT_NEAR(b[0], b_unit[0], 1e-14);
    EXPECT_NEAR(qddot[0], qddot_unit[0], 1e-13);
  }
}

// A wrist roll with 1e-12 kg m^2 about its axis beside an upper arm of ~4 kg m^2: M(0) has eigenvalues
// 1e-12 to ~4, ill-conditioned but not singular. It was refused as "moves no mass or inertia"; it loads,
// and forward dynamics solves M q̈ = τ − b − D q̇ to the precision the conditioning allows.
TEST(SimbodyManipulatorTest, SmallButRealInertiaIsNotSingular) {
  std::ifstream in(kUrdfDir + "/two_link_arm.urdf");
  std::string xml((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string wrist = R"(
  <joint name="wrist_roll" type="continuous">
    <parent link="forearm"/><child link="hand"/><origin xyz="0.4 0 0"/><axis xyz="1 0 0"/>
  </joint>
  <link name="hand"><inertial><origin xyz="0 0 0"/><mass value="0.001"/>
    <inertia ixx="1e-12" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial></link>
</robot>)";
  xml.replace(xml.rfind("</robot>"), 8, wrist);
  SimbodyManipulator arm(UrdfModel::FromString(xml, "wrist.urdf"));
  ASSERT_EQ(arm.num_dofs(), 3);
  const VectorXd q = VectorXd::Zero(3), qdot = VectorXd::Zero(3);
  VectorXd tau(3), qddot(3), b(3);
  tau << 0.5, -0.2, 1e-12;
  arm.CalcForwardDynamics(q, qdot, tau, qddot);
  MatrixXd M(3, 3);
  arm.CalcMassMatrix(q, M);
  arm.dynamics().CalcCoriolisAndGravity(q, qdot, b);
  // At rest the dampers do nothing: M q̈ = τ − b, checked row by row against each row's own scale.
  const VectorXd residual = M * qddot - (tau - b);
  EXPECT_NEAR(residual[0], 0, 1e-12);
  EXPECT_NEAR(residual[1], 0, 1e-12);
  EXPECT_NEAR(residual[2], 0, 1e-20);
  EXPECT_NEAR(qddot[2], 1.0, 1e-3);  // 1e-12 N m on 1e-12 kg m^2, nothing coupled at q = 0
}

// Simbody throws its own exception type (SimTK::Exception::Base) on a NaN configuration. The checked
// methods refuse non-finite arguments first, naming the joint; the unchecked hot-path CalcAcceleration
// passes Simbody's refusal on as std::runtime_error naming the model.
TEST(SimbodyManipulatorTest, NonFiniteArgumentsAreRefusedNamingTheJoint) {
  SimbodyDynamics dynamics(UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf"));
  const double nan = std::nan("");
  VectorXd q(2), ok = VectorXd::Zero(2), out(2);
  q << 0.1, nan;
  MatrixXd M(2, 2);
  const auto message = [](const std::function<void()>& f) -> std::string {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "did not throw invalid_argument";
  };
  EXPECT_THAT(message([&] { dynamics.CalcMassMatrix(q, M); }),
              AllOf(HasSubstr("CalcMassMatrix"), HasSubstr("'q' entry 1 (joint 'elbow') is nan, not finite")));
  EXPECT_THAT(message([&] { dynamics.CalcAcceleration(ok, q, ok, out); }),
              HasSubstr("'qdot' entry 1 (joint 'elbow') is nan"));
  EXPECT_THAT(message([&] { dynamics.CalcAcceleration(ok, ok, VectorXd::Constant(2, INFINITY), out); }),
              HasSubstr("'tau' entry 0 (joint 'shoulder') is inf"));
  EXPECT_THAT(message([&] { dynamics.CalcAccelerationByRealizing(q, ok, ok, out); }), HasSubstr("joint 'elbow'"));
  EXPECT_THAT(message([&] { dynamics.CalcCoriolisAndGravity(q, ok, out); }), HasSubstr("joint 'elbow'"));
  EXPECT_THAT(message([&] { dynamics.CalcKineticEnergy(q, ok); }), HasSubstr("joint 'elbow'"));
  EXPECT_THAT(message([&] { dynamics.CalcPotentialEnergy(q); }), HasSubstr("joint 'elbow'"));

  const double raw_q[2] = {0.1, nan}, zero[2] = {0, 0};
  double raw_out[2];
  try {
    dynamics.CalcAcceleration(raw_q, zero, zero, raw_out);
    ADD_FAILURE() << "a NaN q went through Simbody without an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), AllOf(HasSubstr("two_link_arm.urdf"), HasSubstr("Simbody failed in CalcAcceleration")));
  }
  // The State recovers: the next evaluation at a finite q is exact again.
  VectorXd expected(2), again(2);
  const TwoLinkArm analytic;
  analytic.CalcForwardDynamics(ok, ok, ok, expected);
  dynamics.CalcAcceleration(ok, ok, ok, again);
  EXPECT_NEAR((again - expected).norm(), 0, 1e-12);
}

// Integrates [q, q̇, w] with ẇ = q̇ᵀ(τ − D q̇), the power of the joint forces and dampers, by classical RK4
// and checks KE + PE − w stays at its initial value: d/dt (KE + PE) = q̇ᵀ (τ − D q̇) for any correct
// M, C, G, D. Returns the largest drift and, in `energy_change`, |ΔE| over the run (so that the test can
// show that energy did move).
double EnergyDrift(SimbodyManipulator& arm, const VectorXd& q0, const VectorXd& qdot0,
                   const std::function<VectorXd(double)>& tau, double horizon, double step, double* energy_change) {
  const int n = arm.num_dofs();
  SimbodyDynamics& dyn = arm.dynamics();
  const VectorXd& D = dyn.dampings();
  const auto f = [&](double t, const VectorXd& x) {
    VectorXd dx(2 * n + 1);
    const VectorXd q = x.head(n), qdot = x.segment(n, n), u = tau(t);
    VectorXd qddot(n);
    arm.CalcForwardDynamics(q, qdot, u, qddot);
    dx << qdot, qddot, qdot.dot(u - D.cwiseProduct(qdot));
    return dx;
  };
  const auto energy = [&](const VectorXd& x) {
    return dyn.CalcKineticEnergy(x.head(n), x.segment(n, n)) + dyn.CalcPotentialEnergy(x.head(n));
  };
  VectorXd x(2 * n + 1);
  x << q0, qdot0, 0.0;
  const double e0 = energy(x);
  double drift = 0;
  double t = 0;
  *energy_change = 0;
  const int steps = static_cast<int>(std::lround(horizon / step));
  for (int k = 0; k < steps; ++k) {
    const VectorXd k1 = f(t, x);
    const VectorXd k2 = f(t + step / 2, x + step / 2 * k1);
    const VectorXd k3 = f(t + step / 2, x + step / 2 * k2);
    const VectorXd k4 = f(t + step, x + step * k3);
    x += step / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    t += step;
    const double e = energy(x);
    drift = std::max(drift, std::abs(e - x[2 * n] - e0));
    *energy_change = std::max(*energy_change, std::abs(e - e0));
  }
  return drift;
}

TEST(SimbodyManipulatorTest, PlanarThreeLinkEnergyBalance) {
  SimbodyManipulator arm(kUrdfDir + "/planar_three_link.urdf", Vector3d(0, -9.81, 0));
  const auto tau = [](double t) { return VectorXd(Eigen::Vector3d(2 * std::sin(3 * t), -1 + std::cos(t), 0.5)); };
  double change = 0;
  const double drift = EnergyDrift(arm, Eigen::Vector3d(0.3, -0.5, 1.0), Eigen::Vector3d(1.0, -2.0, 0.5), tau, 1.0,
                                   1e-3, &change);
  EXPECT_GT(change, 0.5);  // J: gravity, τ and damping all did work
  EXPECT_LT(drift, 1e-9 * std::max(1.0, change));
}

TEST(SimbodyManipulatorTest, SpatialArmEnergyBalance) {
  SimbodyManipulator arm(kUrdfDir + "/spatial_arm.urdf");
  ASSERT_EQ(arm.num_dofs(), 4);
  const auto tau = [](double t) {
    return VectorXd(Eigen::Vector4d(0.5 * std::sin(2 * t), 8 + std::cos(t), 3 * std::sin(t), 0.05));
  };
  double change = 0;
  const double drift = EnergyDrift(arm, Eigen::Vector4d(0.2, 0.4, 0.05, -0.3), Eigen::Vector4d(1.5, -0.5, 0.2, 2.0),
                                   tau, 1.0, 1e-3, &change);
  EXPECT_GT(change, 0.5);
  EXPECT_LT(drift, 1e-9 * std::max(1.0, change));
}

// For the spatial arm, three different Simbody computations must agree: M from calcM, b from inverse
// dynamics and q̈ from the articulated-body operator (and from a full realize), through
// M q̈ + b + D q̇ = τ; KE from Simbody's body velocities equals ½ q̇ᵀ M q̇; and G = ∂PE/∂q.
TEST(SimbodyManipulatorTest, SpatialArmIsSelfConsistent) {
  SimbodyManipulator arm(kUrdfDir + "/spatial_arm.urdf");
  SimbodyDynamics& dyn = arm.dynamics();
  std::mt19937 rng(11);
  MatrixXd M(4, 4);
  VectorXd b(4), g(4), qddot(4), qddot_realized(4);
  for (int k = 0; k < 100; ++k) {
    const VectorXd q = Uniform(rng, 4, 2.0);
    const VectorXd qdot = Uniform(rng, 4, 2.0);
    const VectorXd tau = Uniform(rng, 4, 10.0);
    arm.CalcMassMatrix(q, M);
    EXPECT_LT((M - M.transpose()).cwiseAbs().maxCoeff(), 1e-14);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<MatrixXd>(M).eigenvalues().minCoeff(), 0);
    dyn.CalcCoriolisAndGravity(q, qdot, b);
    arm.CalcForwardDynamics(q, qdot, tau, qddot);
    dyn.CalcAccelerationByRealizing(q, qdot, tau, qddot_realized);
    EXPECT_LT((M * qddot + b + dyn.dampings().cwiseProduct(qdot) - tau).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_LT((qddot - qddot_realized).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_NEAR(dyn.CalcKineticEnergy(q, qdot), 0.5 * qdot.dot(M * qdot), 1e-12);

    dyn.CalcCoriolisAndGravity(q, VectorXd::Zero(4), g);
    for (int j = 0; j < 4; ++j) {
      const double h = 1e-6;
      VectorXd qp = q, qm = q;
      qp[j] += h;
      qm[j] -= h;
      const double dpe = (dyn.CalcPotentialEnergy(qp) - dyn.CalcPotentialEnergy(qm)) / (2 * h);
      EXPECT_NEAR(g[j], dpe, 1e-7) << "coordinate " << j;
    }
  }
}

TEST(SimbodyManipulatorTest, RawPointerAccelerationMatchesEigenOverload) {
  SimbodyDynamics dyn(UrdfModel::FromFile(kUrdfDir + "/spatial_arm.urdf"));
  const double q[4] = {0.1, -0.2, 0.03, 0.4};
  const double qdot[4] = {0.5, 0.1, -0.1, 1.0};
  const double tau[4] = {1, 9, 2, 0.1};
  double qddot[4];
  dyn.CalcAcceleration(q, qdot, tau, qddot);
  VectorXd expected(4);
  dyn.CalcAccelerationByRealizing(Eigen::Map<const VectorXd>(q, 4), Eigen::Map<const VectorXd>(qdot, 4),
                                  Eigen::Map<const VectorXd>(tau, 4), expected);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(qddot[i], expected[i], 1e-12);
}

// From a second mutation review: each test below fails on a mutant of the code that every other test passed.
// The realizing path refuses a non-finite torque as CalcAcceleration does (Simbody took it and gave a
// non-finite q̈ without a word).
TEST(SimbodyManipulatorTest, RealizingRefusesANonFiniteTorqueNamingTheJoint) {
  SimbodyDynamics dynamics(UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf"));
  const VectorXd ok = VectorXd::Zero(2);
  VectorXd tau(2), out(2);
  tau << 0.0, std::nan("");
  EXPECT_THAT([&] { dynamics.CalcAccelerationByRealizing(ok, ok, tau, out); },
              ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("CalcAccelerationByRealizing"),
                                                         HasSubstr("'tau' entry 1 (joint 'elbow') is nan, not finite"))));
  EXPECT_THAT([&] { dynamics.CalcAccelerationByRealizing(ok, ok, VectorXd::Constant(2, INFINITY), out); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("'tau' entry 0 (joint 'shoulder') is inf")));
}


// One pin about z carrying mass 2 at 0.3 m (izz 0.04 about its centre): I = 0.04 + 2 * 0.3^2 = 0.22 kg m^2,
// gravity along the axis (no torque), and <dynamics damping friction>.
std::string FrictionPin(double damping, double friction) {
  return fmt::format(R"(<robot name="pin"><link name="world"/>
      <joint name="hinge" type="continuous"><parent link="world"/><child link="body"/><axis xyz="0 0 1"/>
      <dynamics damping="{}" friction="{}"/></joint>
      <link name="body"><inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link></robot>)",
                     damping, friction);
}

// The paper's arm with Coulomb friction on both joints (the file gives damping only).
UrdfModel PaperArmWithFriction(double shoulder, double elbow) {
  std::ifstream in(kUrdfDir + "/two_link_arm.urdf");
  std::string urdf((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  for (const auto& [damping, friction] : {std::pair{"5.3", shoulder}, {"1.1", elbow}}) {
    const std::string tag = fmt::format(R"(<dynamics damping="{}"/>)", damping);
    const auto at = urdf.find(tag);
    EXPECT_NE(at, std::string::npos) << tag;
    urdf.replace(at, tag.size(), fmt::format(R"(<dynamics damping="{}" friction="{}"/>)", damping, friction));
  }
  return UrdfModel::FromString(urdf, "friction_arm.urdf");
}

// <dynamics friction> F is applied as -F tanh(qdot / v_s) with the damping, on both of Simbody's paths: the
// pin's q̈ written out from its inertia.
TEST(SimbodyManipulatorTest, CoulombFrictionIsRegularizedOverTheFrictionVelocity) {
  const double I = 0.22, d = 0.5, F = 0.7, v_s = 0.02;
  const UrdfModel loaded = UrdfModel::FromString(FrictionPin(d, F), "pin.urdf");
  EXPECT_EQ(loaded.friction_velocity(), UrdfModel::kDefaultFrictionVelocity);
  EXPECT_EQ(UrdfModel::kDefaultFrictionVelocity, 0.01);
  const UrdfModel model = loaded.WithFrictionVelocity(v_s);
  EXPECT_EQ(model.friction_velocity(), v_s);
  EXPECT_EQ(loaded.friction_velocity(), 0.01);  // a copy: the original keeps its own
  EXPECT_EQ(model.impl(), loaded.impl());        // sharing one Simbody system
  SimbodyDynamics dynamics(model);
  EXPECT_EQ(dynamics.frictions(), VectorXd::Constant(1, F));
  EXPECT_EQ(dynamics.friction_velocity(), v_s);
  VectorXd qddot(1), realized(1), f(1);
  for (const double qdot : {-2.0, -0.03, -1e-3, 0.0, 4e-3, 0.02, 0.5}) {
    for (const double tau : {0.0, 0.3, -1.5}) {
      const VectorXd q = VectorXd::Constant(1, 0.4), u = VectorXd::Constant(1, qdot), t = VectorXd::Constant(1, tau);
      const double expected = (tau - d * qdot - F * std::tanh(qdot / v_s)) / I;
      dynamics.CalcAcceleration(q, u, t, qddot);
      dynamics.CalcAccelerationByRealizing(q, u, t, realized);
      EXPECT_NEAR(qddot[0], expected, 1e-12 * std::max(1.0, std::abs(expected))) << qdot << ", " << tau;
      EXPECT_NEAR(realized[0], expected, 1e-12 * std::max(1.0, std::abs(expected))) << qdot << ", " << tau;
    }
    dynamics.CalcFriction(VectorXd::Constant(1, qdot), f);
    EXPECT_NEAR(f[0], F * std::tanh(qdot / v_s), 1e-15);
  }
  // Sliding fast, the full F (to rounding); at rest, none.
  dynamics.CalcFriction(VectorXd::Constant(1, -1.0), f);
  EXPECT_EQ(f[0], -F);
  dynamics.CalcFriction(VectorXd::Zero(1), f);
  EXPECT_EQ(f[0], 0.0);

  for (const double bad : {0.0, -1e-3, std::numeric_limits<double>::infinity(), std::nan("")}) {
    EXPECT_THAT([&] { (void)loaded.WithFrictionVelocity(bad); },
                ::testing::ThrowsMessage<std::invalid_argument>(AllOf(
                    HasSubstr("URDF 'pin.urdf'"), HasSubstr(fmt::format("friction velocity v_s = {} must be > 0", bad)))));
  }
  EXPECT_THAT([&] { dynamics.CalcFriction(VectorXd::Zero(2), f); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("'qdot' has size 2, expected 1")));
  EXPECT_THAT([&] { dynamics.CalcFriction(VectorXd::Constant(1, NAN), f); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("'qdot' entry 0 (joint 'hinge') is nan")));
}

// The URDF's own model knows the friction: its h0, so that M q̈ + h0 + W θ = τ still holds with the plant's q̈.
TEST(SimbodyManipulatorTest, TheUrdfModelKnowsItsFrictionAsKnownForces) {
  const SimbodyManipulator arm(PaperArmWithFriction(3.0, 0.5).WithFrictionVelocity(0.05));
  std::mt19937 rng(11);
  MatrixXd M(2, 2), W(2, 3);
  VectorXd h(2), qddot(2);
  for (int k = 0; k < 100; ++k) {
    const VectorXd q = Uniform(rng, 2, M_PI), qdot = Uniform(rng, 2, k < 50 ? 0.1 : 3.0), tau = Uniform(rng, 2, 5.0);
    arm.CalcMassMatrix(q, M);
    arm.CalcKnownForces(q, qdot, h);
    arm.CalcForceRegressor(q, qdot, W);
    arm.CalcForwardDynamics(q, qdot, tau, qddot);
    EXPECT_NEAR(h[0], 3.0 * std::tanh(qdot[0] / 0.05), 1e-15);
    EXPECT_NEAR(h[1], 0.5 * std::tanh(qdot[1] / 0.05), 1e-15);
    EXPECT_LT((M * qddot + h + W * arm.true_parameters() - tau).cwiseAbs().maxCoeff(), 1e-10) << k;
  }
}

// The joints' stiffness at q̇ = 0: the largest λ of diag(D + F / v_s) x = λ M(q) x, checked against the
// eigenvalues of M⁻¹ diag(D + F / v_s) by Eigen's general (non-symmetric) solver, and (D + F / v_s) / I for a pin.
// Stick–slip on the paper's arm (F = 3 and 0.5 N m): in every mode, the stuck joints' holding forces, applied
// as torques through the sliding law's own q̈ (CalcAcceleration, Simbody's O(n) path, where q̇ = 0 at a stuck
// joint means no friction), give q̈ = 0 at the stuck joints and the free joints' q̈ that the stuck solve
// gave; a sliding joint feels ∓F whatever its q̇; and the law adds no stiffness (the damping's rate alone).
TEST(SimbodyManipulatorTest, StickSlipHoldingForcesKeepTheStuckJointsStill) {
  const UrdfModel model = PaperArmWithFriction(3.0, 0.5).WithFrictionLaw(UrdfModel::FrictionLaw::kStickSlip);
  SimbodyDynamics dynamics(model);
  SimbodyDynamics smooth(PaperArmWithFriction(3.0, 0.5));
  ASSERT_TRUE(dynamics.stick_slip());
  std::mt19937 rng(5);
  VectorXd qddot(2), holding(2), check(2);
  for (int k = 0; k < 60; ++k) {
    const std::vector<signed char> modes{static_cast<signed char>(k % 3 - 1), static_cast<signed char>((k / 3) % 3 - 1)};
    const VectorXd q = Uniform(rng, 2, M_PI), tau = Uniform(rng, 2, 5.0);
    VectorXd qdot = Uniform(rng, 2, 2.0);
    for (int i = 0; i < 2; ++i) {
      if (modes[i] == 0) qdot[i] = 0;  // a stuck joint is at rest
    }
    dynamics.CalcStickSlipAcceleration(q.data(), qdot.data(), tau.data(), modes.data(), qddot.data(), holding.data());
    // The sliding joints' friction as the modes give it, whatever q̇ says, and the stuck ones' holding forces.
    VectorXd applied = tau;
    for (int i = 0; i < 2; ++i) {
      const double F = i == 0 ? 3.0 : 0.5;
      if (modes[i] == 0) {
        applied[i] -= holding[i];
      } else {
        applied[i] -= F * modes[i] - F * ((qdot[i] > 0) - (qdot[i] < 0));  // CalcAcceleration applies F sign(q̇)
        EXPECT_EQ(holding[i], 0.0);
      }
    }
    dynamics.CalcAcceleration(q, qdot, applied, check);
    for (int i = 0; i < 2; ++i) {
      if (modes[i] == 0) {
        EXPECT_EQ(qddot[i], 0.0) << k;
      }
      EXPECT_NEAR(check[i], qddot[i], 1e-10 * (1 + std::abs(qddot[i]))) << k << " joint " << i;
    }
  }
  const VectorXd q = VectorXd::Constant(2, 0.3);
  EXPECT_NEAR(dynamics.CalcFrictionRate(q), smooth.CalcFrictionRate(q, std::numeric_limits<double>::max()), 1e-12);
  EXPECT_GT(smooth.CalcFrictionRate(q), 10 * dynamics.CalcFrictionRate(q));
}

TEST(SimbodyManipulatorTest, FrictionRateIsTheLargestEigenvalueOfTheJointsSlope) {
  SimbodyDynamics pin(UrdfModel::FromString(FrictionPin(0.5, 0.7), "pin.urdf").WithFrictionVelocity(0.02));
  EXPECT_NEAR(pin.CalcFrictionRate(VectorXd::Constant(1, 1.0)), (0.5 + 0.7 / 0.02) / 0.22, 1e-9);
  EXPECT_NEAR(pin.CalcFrictionRate(VectorXd::Constant(1, 1.0), 0.07), (0.5 + 0.7 / 0.07) / 0.22, 1e-9);
  SimbodyDynamics arm(PaperArmWithFriction(3.0, 0.5));
  SimbodyDynamics frictionless(UrdfModel::FromFile(kUrdfDir + "/two_link_arm.urdf"));
  std::mt19937 rng(5);
  MatrixXd M(2, 2);
  for (int k = 0; k < 20; ++k) {
    const VectorXd q = Uniform(rng, 2, M_PI);
    arm.CalcMassMatrix(q, M);
    for (const auto& [dynamics, slope] : {std::pair{&arm, Eigen::Vector2d(5.3 + 3.0 / 0.01, 1.1 + 0.5 / 0.01)},
                                          {&frictionless, Eigen::Vector2d(5.3, 1.1)}}) {
      const Eigen::EigenSolver<MatrixXd> general(M.inverse() * slope.asDiagonal());
      const double largest = general.eigenvalues().real().maxCoeff();
      EXPECT_NEAR(dynamics->CalcFrictionRate(q), largest, 1e-9 * largest) << q.transpose();
    }
  }
  EXPECT_THAT([&] { frictionless.CalcFrictionRate(VectorXd::Zero(3)); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("'q' has size 3, expected 2")));
  EXPECT_THAT([&] { frictionless.CalcFrictionRate(VectorXd::Zero(2), 0.0); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("friction_velocity 0 must be > 0")));
  // A v_s so small that F / v_s overflows is refused naming the joint (it was blamed on M(q)).
  EXPECT_THAT([] { (void)UrdfModel::FromString(FrictionPin(0.5, 0.7), "pin.urdf").WithFrictionVelocity(1e-320); },
              ::testing::ThrowsMessage<std::invalid_argument>(
                  HasSubstr("v_s = 1e-320 is too small: joint 'hinge''s <dynamics friction> 0.7 / v_s overflows")));
}

// A pin about z (I = 0.22 kg m^2, as FrictionPin) limited to [-0.5, 0.5] rad.
std::string LimitedPin() {
  return R"(<robot name="pin"><link name="world"/>
      <joint name="hinge" type="revolute"><parent link="world"/><child link="body"/><axis xyz="0 0 1"/>
      <limit lower="-0.5" upper="0.5" effort="10" velocity="10"/></joint>
      <link name="body"><inertial><origin xyz="0.3 0 0"/><mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/></inertial></link></robot>)";
}

// Joint stops push back past a limit with Hunt and Crossley's −k x (1 + d q̇), never pulling, on both of
// Simbody's paths; within the limits, and without stops, nothing.
TEST(SimbodyManipulatorTest, JointStopsPushBackPastTheLimitsAndNeverPull) {
  const double I = 0.22, k = 400, d = 0.5;
  const UrdfModel loaded = UrdfModel::FromString(LimitedPin(), "pin.urdf");
  EXPECT_EQ(loaded.stop_stiffness(), 0.0);
  const UrdfModel model = loaded.WithJointStops(k, d);
  EXPECT_EQ(model.stop_stiffness(), k);
  EXPECT_EQ(model.stop_dissipation(), d);
  SimbodyDynamics dynamics(model);
  EXPECT_TRUE(dynamics.has_joint_stops());
  EXPECT_FALSE(SimbodyDynamics(loaded).has_joint_stops());
  EXPECT_FALSE(SimbodyDynamics(UrdfModel::FromString(FrictionPin(0, 0), "c.urdf").WithJointStops(k, d)).has_joint_stops())
      << "a continuous joint has no limit to stop at";
  struct Case {
    double q, qdot, force;
  };
  const Case cases[] = {
      {0.6, 0.3, -k * 0.1 * (1 + d * 0.3)},       // past the upper limit, going further: pushed back, harder
      {0.6, -1.0, -k * 0.1 * (1 - d * 1.0)},      // leaving: less
      {0.6, -5.0, 0.0},                           // leaving fast: the law would pull; it does not
      {-0.55, -0.2, k * 0.05 * (1 + d * 0.2)},    // past the lower limit
      {-0.55, 3.0, 0.0},                          // leaving it fast
      {0.5, 2.0, 0.0},                            // touching: no force yet
      {0.1, 1.0, 0.0},                            // inside
  };
  VectorXd qddot(1), realized(1), f(1);
  for (const Case& c : cases) {
    const VectorXd q = VectorXd::Constant(1, c.q), u = VectorXd::Constant(1, c.qdot), tau = VectorXd::Constant(1, 0.7);
    dynamics.CalcJointStops(q, u, f);
    EXPECT_NEAR(f[0], c.force, 1e-12) << c.q << ", " << c.qdot;
    dynamics.CalcAcceleration(q, u, tau, qddot);
    dynamics.CalcAccelerationByRealizing(q, u, tau, realized);
    EXPECT_NEAR(qddot[0], (0.7 + c.force) / I, 1e-11) << c.q << ", " << c.qdot;
    EXPECT_NEAR(realized[0], (0.7 + c.force) / I, 1e-11) << c.q << ", " << c.qdot;
  }
  // The contact's frequency: √(k / I) for one pin; 0 without stops.
  EXPECT_NEAR(dynamics.CalcStopFrequency(VectorXd::Zero(1)), std::sqrt(k / I), 1e-9);
  EXPECT_EQ(SimbodyDynamics(loaded).CalcStopFrequency(VectorXd::Zero(1)), 0.0);
  // The model a controller knows is the free arm's: no stops in its q̈.
  const SimbodyManipulator known(model);
  known.CalcForwardDynamics(VectorXd::Constant(1, 0.6), VectorXd::Constant(1, 0.3), VectorXd::Constant(1, 0.7), qddot);
  EXPECT_NEAR(qddot[0], 0.7 / I, 1e-12);
  for (const auto& bad : {std::pair{-1.0, 0.0}, {1.0, -0.1}, {std::nan(""), 0.0}, {1.0, INFINITY}}) {
    // (A structured binding cannot be captured by a lambda in C++17.)
    EXPECT_THAT([&] { (void)loaded.WithJointStops(bad.first, bad.second); },
                ::testing::ThrowsMessage<std::invalid_argument>(AllOf(HasSubstr("URDF 'pin.urdf': the joint stops'"),
                                                                      HasSubstr("must be >= 0 and finite"))));
  }
}

}  // namespace
}  // namespace kappa::models
