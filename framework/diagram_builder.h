#pragma once

#include <map>
#include <memory>
#include <set>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "kappa/framework/diagram.h"

namespace kappa {

/// Assembles a Diagram: add systems, connect output → input, export ports, Build().
///
/// Connect() checks kinds, sizes and value types at once; connecting typed ports whose value types differ
/// does not compile. Build() checks the whole: names, unconnected inputs, algebraic loops. Every error is
/// a std::invalid_argument (std::logic_error for a builder used after Build) naming systems and ports.
class DiagramBuilder {
 public:
  DiagramBuilder() = default;
  DiagramBuilder(const DiagramBuilder&) = delete;
  DiagramBuilder& operator=(const DiagramBuilder&) = delete;

  /// Takes ownership of `system` and returns it as its own type. A system without a name is given
  /// "<type>_<k>"; names must be unique within a diagram.
  template <class S>
  S* AddSystem(std::unique_ptr<S> system) {
    S* raw = system.get();
    AddSystemImpl(std::unique_ptr<System>(std::move(system)));
    return raw;
  }
  /// Constructs a S from `args` in place and adds it.
  template <class S, class... Args>
  S* AddSystem(Args&&... args) {
    return AddSystem(std::make_unique<S>(std::forward<Args>(args)...));
  }
  /// Sets `system`'s name to `name` and adds it.
  template <class S>
  S* AddNamedSystem(std::string name, std::unique_ptr<S> system) {
    system->set_name(std::move(name));
    return AddSystem(std::move(system));
  }

  /// Connects ports of the same static value type.
  template <class T>
  void Connect(const OutputPort<T>& source, const InputPort<T>& destination) {
    ConnectImpl(source, destination);
  }
  /// Typed ports of different value types cannot be connected: this overload is chosen, and deleted.
  template <class A, class B>
  void Connect(const OutputPort<A>& source, const InputPort<B>& destination) = delete;
  /// Connects ports whose types are checked at run time (e.g. a diagram's exported ports).
  void Connect(const OutputPortBase& source, const InputPortBase& destination) { ConnectImpl(source, destination); }

  /// Makes `port` an input of the diagram, named `name` (default: the port's name). Returns its index.
  /// A name already taken is refused (two ports' default names collide easily): ConnectInput feeds a
  /// second port from an input on purpose.
  int ExportInput(const InputPortBase& port, std::string name = "");
  /// Feeds `port` too from the diagram's input `name` (or `index`), exported with ExportInput: a controller
  /// and a monitor in a sub-diagram reading one signal. The ports must be of one type and size; the input
  /// is optional only if every port it feeds is. Throws std::invalid_argument naming the input and the
  /// ports otherwise, or if `port` is already exported or connected.
  void ConnectInput(const std::string& name, const InputPortBase& port);
  void ConnectInput(int index, const InputPortBase& port);
  /// Makes `port` an output of the diagram, named `name` (default: the port's name). Returns its index.
  int ExportOutput(const OutputPortBase& port, std::string name = "");

  /// True once `system` has been added to this builder.
  bool IsAdded(const System& system) const;

  /// Checks the diagram and builds it. The builder is empty afterwards.
  std::unique_ptr<Diagram> Build(std::string name = "diagram");

 private:
  void AddSystemImpl(std::unique_ptr<System> system);
  void ConnectImpl(const OutputPortBase& source, const InputPortBase& destination);
  int IndexOf(const System& system, const PortBase& port, const char* what) const;
  void CheckNotBuilt() const;
  /// Throws std::invalid_argument (from `method`) if `port` of system `system` is already exported or connected.
  void CheckFreeToExport(const char* method, int system, const InputPortBase& port) const;
  /// True if an input port of `input`'s kind, value type and (for a vector) size accepts what `other` carries.
  static bool SameType(const PortBase& input, const PortBase& other);

  std::vector<std::unique_ptr<System>> systems_;
  // Lookups that kept Build near-linear: scanning systems_ and connections_ for each Connect made a chain of
  // 100000 blocks take 37 s to build.
  std::unordered_map<const System*, int> index_of_;  // into systems_
  std::map<std::pair<int, int>, Diagram::PortRef> source_of_;  // (system, input port) -> the output feeding it
  std::vector<std::pair<Diagram::PortRef, Diagram::PortRef>> connections_;
  std::vector<std::pair<std::string, Diagram::PortRef>> inputs_;  // a name more than once: ConnectInput
  // The diagram's inputs in the order exported, each with the port it was exported from.
  struct ExportedInput {
    std::string name;
    Diagram::PortRef from;
  };
  std::vector<ExportedInput> exported_inputs_;
  std::map<std::string, int> input_index_;  // name -> index into exported_inputs_
  std::map<std::pair<int, int>, std::string> exported_as_;  // (system, input port) -> the input feeding it
  std::vector<std::pair<std::string, Diagram::PortRef>> outputs_;
  std::set<std::string> output_names_;  // outputs_' names (a scan of outputs_ per export was quadratic)
  bool built_ = false;
};

}  // namespace kappa
