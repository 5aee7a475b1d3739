#include "kappa/framework/value.h"

#include <cxxabi.h>

#include <cstdlib>

#include <fmt/format.h>

namespace kappa {

std::string DemangledTypeName(const std::type_info& type) {
  int status = 0;
  std::unique_ptr<char, void (*)(void*)> name(abi::__cxa_demangle(type.name(), nullptr, nullptr, &status),
                                              std::free);
  return status == 0 && name ? std::string(name.get()) : std::string(type.name());
}

std::string AbstractValue::TypeMismatch(const std::string& holder, const std::type_info& requested) const {
  return fmt::format("{} holds a value of type '{}', not of the requested type '{}'", holder, type_name(),
                     DemangledTypeName(requested));
}

void AbstractValue::ThrowTypeMismatch(const std::type_info& requested) const {
  throw std::logic_error(TypeMismatch("AbstractValue", requested));
}

}  // namespace kappa
