// libFuzzer target for the URDF loader: models::UrdfModel::FromString on arbitrary bytes, then, for a model
// that loads, the Simbody dynamics built from it (models::SimbodyDynamics: its construction checks M and
// q̈ at q = 0) evaluated at q = 0 and at a second configuration. The escaping SimTK exceptions of stop 9's
// CI were in construction, and more of them were in evaluation.
//
// The loader's documented failures are std::invalid_argument (malformed or unsupported URDF) and
// std::runtime_error; either is a correct answer to a bad input. Anything else is a finding: a crash, a
// sanitizer report, another exception type (which escapes and aborts), or a model that breaks its own
// invariants (or a non-finite q̈ at rest from dynamics whose constructor accepted the model).

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include <Eigen/Dense>

#include "kappa/models/simbody_manipulator.h"
#include "kappa/models/urdf_loader.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string xml(reinterpret_cast<const char*>(data), size);
  try {
    const kappa::models::UrdfModel model = kappa::models::UrdfModel::FromString(xml, "fuzz.urdf");
    const auto names = model.joint_names();
    if (static_cast<int>(names.size()) != model.num_dofs() || model.joints().size() != names.size()) {
      __builtin_trap();
    }
    for (const auto& joint : model.joints()) {
      if (!(joint.damping >= 0) || (joint.type != "revolute" && joint.type != "continuous" && joint.type != "prismatic")) {
        __builtin_trap();
      }
    }
    const int n = model.num_dofs();
    if (n > 32) return 0;  // O(n^3) checks: keep each input fast
    kappa::models::SimbodyDynamics dynamics(model);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(n), qdot = Eigen::VectorXd::Zero(n), tau = Eigen::VectorXd::Zero(n);
    Eigen::VectorXd qddot(n);
    Eigen::MatrixXd M(n, n);
    dynamics.CalcAcceleration(q, qdot, tau, qddot);
    if (!qddot.allFinite()) __builtin_trap();  // the constructor promised a finite q̈ at rest
    q.setConstant(1.0);
    qdot.setConstant(-0.5);
    tau.setConstant(2.0);
    dynamics.CalcMassMatrix(q, M);
    dynamics.CalcAcceleration(q, qdot, tau, qddot);
    dynamics.CalcCoriolisAndGravity(q, qdot, qddot);
    (void)dynamics.CalcKineticEnergy(q, qdot);
    (void)dynamics.CalcPotentialEnergy(q);
  } catch (const std::invalid_argument&) {
  } catch (const std::runtime_error&) {
  }
  return 0;
}
