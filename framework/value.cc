#include "kappa/framework/value.h"

#include <cxxabi.h>

#include <cstdlib>
#include <cstring>
#include <string>

#include <fmt/format.h>

namespace kappa {

std::string DemangledTypeName(const std::type_info& type) {
  int status = 0;
  std::unique_ptr<char, void (*)(void*)> name(abi::__cxa_demangle(type.name(), nullptr, nullptr, &status),
                                              std::free);
  return status == 0 && name ? std::string(name.get()) : std::string(type.name());
}

std::string WithoutFunctionScopes(const std::string& name) {
  const auto ends_with = [](const std::string& text, size_t end, const char* tail) {
    const size_t length = std::char_traits<char>::length(tail);
    return end >= length && text.compare(end - length, length, tail) == 0;
  };
  size_t start = 0;  // where the name kept begins
  int depth = 0;     // inside <>, (), {} or []: a "::" there is not one of the name's own scopes
  for (size_t i = 0; i < name.size(); ++i) {
    // An operator's name is not a bracket ("operator<", "operator()", "operator->").
    if (name.compare(i, 8, "operator") == 0) {
      i += 8;
      if (name.compare(i, 2, "()") == 0 || name.compare(i, 2, "[]") == 0) {
        i += 1;
        continue;
      }
      while (i < name.size() && std::strchr("<>=!+-*/%^&|~,", name[i]) != nullptr) ++i;
      --i;
      continue;
    }
    const char c = name[i];
    if (c == '<' || c == '(' || c == '{' || c == '[') ++depth;
    if (c == '>' || c == ')' || c == '}' || c == ']') --depth;
    if (depth != 0 || c != ':' || i + 1 >= name.size() || name[i + 1] != ':') continue;
    // The scope before this "::", without its qualifiers: a function's ends in its parameter list, a
    // lambda's in its braces; main, a class's scope only in `main`, is printed bare.
    size_t end = i;
    for (bool trimmed = true; trimmed;) {
      trimmed = false;
      for (const char* qualifier : {" const", " volatile", " &&", " &", " noexcept"}) {
        if (ends_with(name, end, qualifier)) {
          end -= std::char_traits<char>::length(qualifier);
          trimmed = true;
        }
      }
    }
    const bool function = (ends_with(name, end, ")") && !ends_with(name, end, "(anonymous namespace)")) ||
                          ends_with(name, end, "}") || (start == 0 && end == 4 && name.compare(0, 4, "main") == 0);
    if (function) start = i + 2;
    ++i;
  }
  return name.substr(start);
}

std::string AbstractValue::TypeMismatch(const std::string& holder, const std::type_info& requested) const {
  return fmt::format("{} holds a value of type '{}', not of the requested type '{}'", holder, type_name(),
                     DemangledTypeName(requested));
}

void AbstractValue::ThrowTypeMismatch(const std::type_info& requested) const {
  throw std::logic_error(TypeMismatch("AbstractValue", requested));
}

}  // namespace kappa
