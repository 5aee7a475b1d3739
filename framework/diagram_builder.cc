#include "kappa/framework/diagram_builder.h"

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
  if (!SameType(destination, source)) {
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
  if (const auto found = exported_as_.find({to, destination.get_index()}); found != exported_as_.end()) {
    throw std::invalid_argument(fmt::format(
        "DiagramBuilder::Connect: {} is already exported as diagram input '{}'; it cannot also be connected",
        destination.Describe(), found->second));
  }
  connections_.push_back({{from, source.get_index()}, {to, destination.get_index()}});
  source_of_.emplace(std::make_pair(to, destination.get_index()), Diagram::PortRef{from, source.get_index()});
}

bool DiagramBuilder::SameType(const PortBase& input, const PortBase& other) {
  return input.get_kind() == other.get_kind() && input.value_type() == other.value_type() &&
         (input.get_kind() != PortKind::kVector || input.size() == other.size());
}

void DiagramBuilder::CheckFreeToExport(const char* method, int system, const InputPortBase& port) const {
  if (const auto found = exported_as_.find({system, port.get_index()}); found != exported_as_.end()) {
    throw std::invalid_argument(
        fmt::format("DiagramBuilder::{}: {} is already exported as '{}'", method, port.Describe(), found->second));
  }
  if (const auto found = source_of_.find({system, port.get_index()}); found != source_of_.end()) {
    const Diagram::PortRef out = found->second;
    throw std::invalid_argument(fmt::format("DiagramBuilder::{}: {} is already connected to {}", method,
                                            port.Describe(), systems_[out.system]->get_output_port(out.port).Describe()));
  }
}

int DiagramBuilder::ExportInput(const InputPortBase& port, std::string name) {
  CheckNotBuilt();
  const int system = IndexOf(port.get_system(), port, "ExportInput");
  if (name.empty()) name = port.get_name();
  if (input_index_.count(name) != 0) {
    throw std::invalid_argument(fmt::format(
        "DiagramBuilder::ExportInput: the diagram already has an input named '{}' (to feed {} from it too, use "
        "ConnectInput(\"{}\", port))",
        name, port.Describe(), name));
  }
  CheckFreeToExport("ExportInput", system, port);
  const int index = static_cast<int>(exported_inputs_.size());
  input_index_.emplace(name, index);
  exported_inputs_.push_back({name, {system, port.get_index()}});
  exported_as_.emplace(std::make_pair(system, port.get_index()), name);
  inputs_.push_back({std::move(name), {system, port.get_index()}});
  return index;
}

void DiagramBuilder::ConnectInput(const std::string& name, const InputPortBase& port) {
  CheckNotBuilt();
  const int system = IndexOf(port.get_system(), port, "ConnectInput");
  const auto found = input_index_.find(name);
  if (found == input_index_.end()) {
    std::string known;
    for (const ExportedInput& input : exported_inputs_) {
      known += fmt::format("{}'{}'", known.empty() ? "" : ", ", input.name);
    }
    throw std::invalid_argument(fmt::format("DiagramBuilder::ConnectInput: the diagram has no input named '{}' (its "
                                            "inputs: {}); export one with ExportInput first",
                                            name, known.empty() ? "none" : known));
  }
  const Diagram::PortRef first = exported_inputs_[static_cast<size_t>(found->second)].from;
  const InputPortBase& fed = systems_[first.system]->get_input_port(first.port);
  if (!SameType(fed, port)) {
    throw std::invalid_argument(fmt::format(
        "DiagramBuilder::ConnectInput: the diagram's input '{}' feeds {}, which takes {}; {} takes {}: one input "
        "feeds ports of one type and size",
        name, fed.Describe(), fed.DescribeType(), port.Describe(), port.DescribeType()));
  }
  CheckFreeToExport("ConnectInput", system, port);
  exported_as_.emplace(std::make_pair(system, port.get_index()), name);
  inputs_.push_back({name, {system, port.get_index()}});
}

void DiagramBuilder::ConnectInput(int index, const InputPortBase& port) {
  if (index < 0 || index >= static_cast<int>(exported_inputs_.size())) {
    throw std::invalid_argument(fmt::format("DiagramBuilder::ConnectInput: the diagram has {} inputs; there is no "
                                            "input {}",
                                            exported_inputs_.size(), index));
  }
  ConnectInput(exported_inputs_[static_cast<size_t>(index)].name, port);
}

int DiagramBuilder::ExportOutput(const OutputPortBase& port, std::string name) {
  CheckNotBuilt();
  const int system = IndexOf(port.get_system(), port, "ExportOutput");
  if (name.empty()) name = port.get_name();
  if (!output_names_.insert(name).second) {
    throw std::invalid_argument(
        fmt::format("DiagramBuilder::ExportOutput: the diagram already has an output named '{}'", name));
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
  exported_inputs_.clear();
  input_index_.clear();
  exported_as_.clear();
  outputs_.clear();
  output_names_.clear();
  return diagram;
}

}  // namespace kappa
