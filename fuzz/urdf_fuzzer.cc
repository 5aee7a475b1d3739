// libFuzzer target for the URDF loader: models::UrdfModel::FromString on arbitrary bytes.
//
// The loader's documented failures are std::invalid_argument (malformed or unsupported URDF) and
// std::runtime_error; either is a correct answer to a bad input. Anything else is a finding: a crash, a
// sanitizer report, another exception type (which escapes and aborts), or a model that breaks its own
// invariants.

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "models/urdf_loader.h"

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
  } catch (const std::invalid_argument&) {
  } catch (const std::runtime_error&) {
  }
  return 0;
}
