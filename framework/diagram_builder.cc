#include "framework/diagram_builder.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa {

namespace {
std::string ShortTypeName(const System& system) {
  std::string name = DemangledTypeName(typeid(system));
  const auto colon = name.rfind("::");
  if (colon != std::string::npos) name = name.substr(colon + 2);
  std::string snake;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    if (std::isupper(static_cast<unsigned char>(c))) {
      if (i > 0) snake += '_';
      snake += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    } else if (std::isalnum(static_cast<unsigned char>(c))) {
      snake += c;
    }
  }
  return snake;
}
}  // namespace

void DiagramBuilder::CheckNotBuilt() const {
  if (built_) throw std::logic_error("DiagramBuilder: Build() was already called; make a new builder");
}

void DiagramBuilder::AddSystemImpl(std::unique_ptr<System> system) {
  CheckNotBuilt();
  if (!system) throw std::invalid_argument("DiagramBuilder::AddSystem: the system is null");
  if (IsAdded(*system)) {
    throw std::invalid_argument(
        fmt::format("DiagramBuilder::AddSystem: system '{}' was already added", system->GetDescription()));
  }
  if (system->get_name().empty()) {
    system->set_name(fmt::format("{}_{}", ShortTypeName(*system), systems_.size()));
  }
  index_of_.emplace(system.get(), static_cast<int>(systems_.size()));
  systems_.push_back(std::move(system));
}

bool DiagramBuilder::IsAdded(const System& system) const { return index_of_.count(&system) > 0; }

int DiagramBuilder::IndexOf(const System& system, const PortBase& port, const char* what) const {
  if (const auto found = index_of_.find(&system); found != index_of_.end()) return found->second;
  throw std::invalid_argument(fmt::format("DiagramBuilder::{}: {} belongs to system '{}', which was not added to "
                                          "this builder",
                                          what, port.Describe(), system.GetDescription()));
}

void DiagramBuilder::ConnectImpl(const OutputPortBase& source, const InputPortBase& destination) {
  CheckNotBuilt();
  const int from = IndexOf(source.get_system(), source, "Connect");
  const int to = IndexOf(destination.get_system(), destination, "Connect");
  if (source.get_kind() != destination.get_kind() || source.value_type() != destination.value_type()) {
    throw std::invalid_argument(fmt::format("DiagramBuilder::Connect: type mismatch: {} carries {} but {} expects {}",
                                            source.Describe(), source.DescribeType(), destination.Describe(),
                                            destination.DescribeType()));
  }
  if (source.get_kind() == PortKind::kVector && source.size() != destination.size()) {
    throw std::invalid_argument(fmt::format("DiagramBuilder::Connect: size mismatch: {} has size {} but {} has size {}",
                                            source.Describe(), source.size(), destination.Describe(),
                                            destination.size()));
  }
  if (const auto found = source_of_.find({to, destination.get_index()}); found != source_of_.end()) {
    const Diagram::PortRef out = found->second;
    throw std::invalid_argument(fmt::format(
        "DiagramBuilder::Connect: {} is already connected to {}; an input can have only one source",
        destination.Describe(), systems_[out.system]->get_output_port(out.port).Describe()));
  }
  for (const auto& [name, in] : inputs_) {
    if (in.system == to && in.port == destination.get_index()) {
      throw std::invalid_argument(fmt::format(
          "DiagramBuilder::Connect: {} is already exported as diagram input '{}'; it cannot also be connected",
          destination.Describe(), name));
    }
  }
  connections_.push_back({{from, source.get_index()}, {to, destination.get_index()}});
  source_of_.emplace(std::make_pair(to, destination.get_index()), Diagram::PortRef{from, source.get_index()});
}

int DiagramBuilder::ExportInput(const InputPortBase& port, std::string name) {
  CheckNotBuilt();
  const int system = IndexOf(port.get_system(), port, "ExportInput");
  if (name.empty()) name = port.get_name();
  // The diagram's inputs are the distinct names, in the order they were first exported.
  std::vector<const std::string*> names;
  const InputPortBase* first = nullptr;  // the first port exported under `name`
  int index = -1;
  for (const auto& [existing, in] : inputs_) {
    if (std::none_of(names.begin(), names.end(), [&](const std::string* n) { return *n == existing; })) {
      names.push_back(&existing);
    }
    if (existing == name && first == nullptr) {
      index = static_cast<int>(names.size()) - 1;
      first = &systems_[in.system]->get_input_port(in.port);
    }
    if (in.system == system && in.port == port.get_index()) {
      throw std::invalid_argument(
          fmt::format("DiagramBuilder::ExportInput: {} is already exported as '{}'", port.Describe(), existing));
    }
  }
  if (first != nullptr) {
    // Another port under a name already exported: the diagram's input feeds both (a controller and a
    // monitor reading one signal), so they must take the same values.
    if (first->get_kind() != port.get_kind() || first->value_type() != port.value_type() ||
        (port.get_kind() == PortKind::kVector && first->size() != port.size())) {
      throw std::invalid_argument(fmt::format(
          "DiagramBuilder::ExportInput: the diagram's input '{}' feeds {}, which takes {}; {} takes {}: one input "
          "feeds ports of one type and size",
          name, first->Describe(), first->DescribeType(), port.Describe(), port.DescribeType()));
    }
  }
  if (const auto found = source_of_.find({system, port.get_index()}); found != source_of_.end()) {
    const Diagram::PortRef out = found->second;
    throw std::invalid_argument(fmt::format("DiagramBuilder::ExportInput: {} is already connected to {}",
                                            port.Describe(), systems_[out.system]->get_output_port(out.port).Describe()));
  }
  inputs_.push_back({std::move(name), {system, port.get_index()}});
  return first != nullptr ? index : static_cast<int>(names.size());
}

int DiagramBuilder::ExportOutput(const OutputPortBase& port, std::string name) {
  CheckNotBuilt();
  const int system = IndexOf(port.get_system(), port, "ExportOutput");
  if (name.empty()) name = port.get_name();
  for (const auto& [existing, out] : outputs_) {
    if (existing == name) {
      throw std::invalid_argument(
          fmt::format("DiagramBuilder::ExportOutput: the diagram already has an output named '{}'", name));
    }
  }
  outputs_.push_back({std::move(name), {system, port.get_index()}});
  return static_cast<int>(outputs_.size()) - 1;
}

std::unique_ptr<Diagram> DiagramBuilder::Build(std::string name) {
  CheckNotBuilt();
  if (systems_.empty()) throw std::invalid_argument(fmt::format("DiagramBuilder::Build('{}'): no systems were added", name));
  std::map<std::string, int> names;
  for (size_t i = 0; i < systems_.size(); ++i) {
    if (systems_[i]->get_name().find('/') != std::string::npos) {
      throw std::invalid_argument(fmt::format(
          "DiagramBuilder::Build('{}'): system name '{}' contains '/', which separates the names of a path in "
          "messages (axis_x/sensor)",
          name, systems_[i]->get_name()));
    }
    auto [it, inserted] = names.emplace(systems_[i]->get_name(), static_cast<int>(i));
    if (!inserted) {
      throw std::invalid_argument(fmt::format(
          "DiagramBuilder::Build('{}'): duplicate system name '{}' (systems {} and {}); names must be unique", name,
          systems_[i]->get_name(), it->second, i));
    }
  }
  // Diagram's constructor is private: std::make_unique cannot reach it. Its checks (an unconnected input,
  // an algebraic loop) may throw: the systems then come back to this builder, with the connections and
  // exports, so that the caller can mend the diagram and build again.
  std::unique_ptr<Diagram> diagram(new Diagram(std::move(name), systems_, connections_, inputs_, outputs_));
  built_ = true;
  index_of_.clear();
  source_of_.clear();
  connections_.clear();
  inputs_.clear();
  outputs_.clear();
  return diagram;
}

}  // namespace kappa
