// libFuzzer target for the scenario reader: diagrams::ReadScenarioJson on arbitrary bytes.
//
// Bad input must be refused with std::invalid_argument or std::runtime_error. Anything else is a finding:
// a crash, a sanitizer report, another exception type (nlohmann::json's own exceptions included: the reader
// must turn them into messages naming the field), or an accepted scenario that does not survive its own
// round trip ScenarioToJson -> ReadScenarioJson unchanged.

#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include "kappa/diagrams/scenario.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  kappa::diagrams::Scenario scenario;
  try {
    scenario = kappa::diagrams::ReadScenarioJson(text, "fuzz.json");
  } catch (const std::invalid_argument&) {
    return 0;
  } catch (const std::runtime_error&) {
    return 0;
  }
  // An accepted scenario is valid, and what it prints reads back to the same scenario. Exceptions here
  // escape on purpose: they are findings.
  scenario.Validate();
  const std::string printed = kappa::diagrams::ScenarioToJson(scenario);
  const std::string again = kappa::diagrams::ScenarioToJson(kappa::diagrams::ReadScenarioJson(printed, "round trip"));
  if (printed != again) __builtin_trap();
  return 0;
}
