#pragma once

#include <memory>
#include <stdexcept>
#include <string>
#include <typeinfo>
#include <utility>

namespace kappa {

/// Human-readable (demangled) name of a C++ type, for error messages.
std::string DemangledTypeName(const std::type_info& type);

/// A demangled name without the scope of a function it is declared in, as a message shows a type: a class
/// declared in a function ("main::{lambda()#13}::operator()() const::Relay", "run(int) &::Local::Inner",
/// "main::Local") by its own name and what follows ("Relay", "Local::Inner", "Local"); a namespace's scope,
/// "(anonymous namespace)" included, stays. Never throws but std::bad_alloc.
std::string WithoutFunctionScopes(const std::string& name);

/// A type-erased, copyable value: what an abstract port carries and what abstract state holds.
class AbstractValue {
 public:
  virtual ~AbstractValue() = default;
  /// A deep copy of this value.
  virtual std::unique_ptr<AbstractValue> Clone() const = 0;
  /// Copies `other`'s value into this one. Throws std::logic_error naming both types if they differ.
  virtual void SetFrom(const AbstractValue& other) = 0;
  /// The type of the held value.
  const std::type_info& type() const { return *type_; }
  std::string type_name() const { return DemangledTypeName(type()); }

  /// "<holder> holds a value of type '<held>', not of the requested type '<requested>'": the message of
  /// every typed read that finds another type (a port, an abstract state, a bare value).
  std::string TypeMismatch(const std::string& holder, const std::type_info& requested) const;
  /// True if the held value is a T.
  template <class T>
  bool holds() const {
    // The type_info objects are usually one and the same; comparing them covers copies across libraries.
    return type_ == &typeid(T) || *type_ == typeid(T);
  }
  /// The held value; throws std::logic_error naming both types if it is not a T.
  template <class T>
  const T& get_value() const;
  /// The held value, mutable; throws std::logic_error naming both types if it is not a T.
  template <class T>
  T& get_mutable_value();

 protected:
  explicit AbstractValue(const std::type_info& type) : type_(&type) {}
  // Copies only as part of a Value<T> of the same T: assigning one value onto another through base
  // references would relabel its type.
  AbstractValue(const AbstractValue&) = default;
  AbstractValue& operator=(const AbstractValue&) = delete;
  [[noreturn]] void ThrowTypeMismatch(const std::type_info& requested) const;

 private:
  // Not virtual: a typed read is a pointer comparison, not a virtual call (caches are read in the hot loop).
  const std::type_info* type_;
};

/// An AbstractValue holding a T (T must be copy-constructible).
template <class T>
class Value final : public AbstractValue {
 public:
  Value() : AbstractValue(typeid(T)) {}
  explicit Value(T value) : AbstractValue(typeid(T)), value_(std::move(value)) {}
  std::unique_ptr<AbstractValue> Clone() const override { return std::make_unique<Value<T>>(value_); }
  void SetFrom(const AbstractValue& other) override { value_ = other.get_value<T>(); }
  const T& get() const { return value_; }
  T& get_mutable() { return value_; }

 private:
  T value_{};
};

template <class T>
const T& AbstractValue::get_value() const {
  if (!holds<T>()) ThrowTypeMismatch(typeid(T));
  return static_cast<const Value<T>&>(*this).get();
}

template <class T>
T& AbstractValue::get_mutable_value() {
  if (!holds<T>()) ThrowTypeMismatch(typeid(T));
  return static_cast<Value<T>&>(*this).get_mutable();
}

}  // namespace kappa
