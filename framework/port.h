#pragma once

#include <string>
#include <typeinfo>
#include <vector>

#include <Eigen/Core>

#include "kappa/framework/eigen_settings.h"

namespace kappa {

class System;
class Context;

/// What a port carries: a numeric vector of fixed size, or any copyable C++ value ("abstract").
enum class PortKind { kVector, kAbstract };

/// Common description of an input or output port: owning system, index, name, kind, size and value type.
/// Ports are owned by their system and live as long as it does.
class PortBase {
 public:
  PortBase(const PortBase&) = delete;
  PortBase& operator=(const PortBase&) = delete;
  virtual ~PortBase() = default;

  const System& get_system() const { return *system_; }
  int get_index() const { return index_; }
  const std::string& get_name() const { return name_; }
  PortKind get_kind() const { return kind_; }
  /// Number of elements of a vector port; 0 for an abstract port.
  int size() const { return size_; }
  /// The C++ type of the carried value (Eigen::VectorXd for vector ports).
  const std::type_info& value_type() const { return *type_; }
  /// "vector(3)" or the demangled type name, for messages.
  std::string DescribeType() const;
  /// "input port 'q' of system 'name'" or the output equivalent, for messages.
  virtual std::string Describe() const = 0;

 protected:
  PortBase(const System* system, int index, std::string name, PortKind kind, int size, const std::type_info* type)
      : system_(system), index_(index), name_(std::move(name)), kind_(kind), size_(size), type_(type) {}

 private:
  const System* system_;
  int index_;
  std::string name_;
  PortKind kind_;
  int size_;
  const std::type_info* type_;
};

/// An input port. `is_optional()` ports may stay unconnected; reading one that has no value throws.
class InputPortBase : public PortBase {
 public:
  InputPortBase(const System* system, int index, std::string name, PortKind kind, int size,
                const std::type_info* type, bool optional)
      : PortBase(system, index, std::move(name), kind, size, type), optional_(optional) {}
  bool is_optional() const { return optional_; }
  std::string Describe() const override;
  /// True when this port of `context` has a value (connected or fixed).
  bool HasValue(const Context& context) const;

 private:
  bool optional_;
};

/// An output port, with the set of input ports its value depends on directly (its feedthrough).
class OutputPortBase : public PortBase {
 public:
  OutputPortBase(const System* system, int index, std::string name, PortKind kind, int size,
                 const std::type_info* type)
      : PortBase(system, index, std::move(name), kind, size, type) {}
  std::string Describe() const override;
};

/// An input port whose value type T is known statically (Eigen::VectorXd for vector ports).
template <class T>
class InputPort final : public InputPortBase {
 public:
  using InputPortBase::InputPortBase;
  /// The port's value in `context`. Throws std::logic_error naming the port if it has none. On a
  /// subsystem's context whose diagram outputs are not current (the state or the time changed since they
  /// were computed, or never computed), the diagram's outputs are brought up to date first; inside a
  /// block's own functions, which the framework calls in dependency order, the value is read as it stands.
  const T& Eval(const Context& context) const;
};

/// An output port whose value type T is known statically (Eigen::VectorXd for vector ports).
template <class T>
class OutputPort final : public OutputPortBase {
 public:
  using OutputPortBase::OutputPortBase;
  /// Computes and returns the port's value in `context`.
  const T& Eval(const Context& context) const;
};

}  // namespace kappa
