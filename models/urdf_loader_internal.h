#pragma once

// Private to the Simbody-compiled sources of kappa_simbody (and their tests and benchmarks): it includes
// Simbody, so every translation unit that includes it must be compiled with NDEBUG undefined
// (docs/simbody.md, item 1).

#include <string>
#include <vector>

#include <Simbody.h>

#include "kappa/models/urdf_loader.h"

namespace kappa::models {

/// The Simbody system of a UrdfModel. Built once by the loader, then only read: evaluations happen in
/// States owned by the callers (a Simbody System keeps no evaluation results of its own).
struct UrdfModel::Impl {
  Impl() : matter(system), forces(system) {}
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;

  std::string robot_name;
  std::string source;
  std::vector<UrdfJoint> joints;
  Eigen::Vector3d gravity_vector;

  SimTK::MultibodySystem system;
  SimTK::SimbodyMatterSubsystem matter;
  SimTK::GeneralForceSubsystem forces;
  /// Uniform gravity on every body.
  SimTK::Force::Gravity gravity;
  /// Joint forces applied by callers that realize the State to Stage::Acceleration.
  SimTK::Force::DiscreteForces applied_forces;
  /// The mobilized body of each movable joint, in coordinate order. Each has one q and one u, and
  /// coordinate i is q[i] and u[i] of the matter subsystem.
  std::vector<SimTK::MobilizedBodyIndex> joint_bodies;
  /// True if some joint has non-zero damping (and hence a MobilityLinearDamper).
  bool has_dampers = false;
};

namespace internal {

/// A SimTK exception's what() spans several indented lines (where it was thrown, the method, the
/// condition); kappa's error messages are one line, so runs of white space become one space.
inline std::string OneLine(const char* text) {
  std::string out;
  bool space = false;
  for (const char* c = text; *c != '\0'; ++c) {
    if (*c == ' ' || *c == '\t' || *c == '\n' || *c == '\r') {
      space = !out.empty();
      continue;
    }
    if (space) out += ' ';
    space = false;
    out += *c;
  }
  return out;
}

}  // namespace internal

}  // namespace kappa::models
