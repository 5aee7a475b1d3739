#include "kappa/framework/diagram.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <functional>
#include <map>
#include <stdexcept>

#include <fmt/format.h>

namespace kappa {

Diagram::Diagram(std::string name, std::vector<std::unique_ptr<System>>& systems,
                 std::vector<std::pair<PortRef, PortRef>> connections, std::vector<std::pair<std::string, PortRef>> inputs,
                 std::vector<std::pair<std::string, PortRef>> outputs)
    : systems_(std::move(systems)), connections_(std::move(connections)) {
  // Messages name subsystems by their path below the outermost diagram (System::GetDescription), from the
  // checks of Build on.
  for (auto& system : systems_) system->parent_ = this;
  try {
    set_name(std::move(name));
    // A name given more than once is one input feeding each of its ports (DiagramBuilder::ConnectInput
    // checked that they agree), optional only if all of them are.
    std::vector<std::string> names;
    std::map<std::string, size_t> index;
    for (auto& [port_name, ref] : inputs) {
      const auto [found, added] = index.emplace(port_name, names.size());
      if (added) {
        names.push_back(port_name);
        input_exports_.emplace_back();
      }
      input_exports_[found->second].push_back(ref);
    }
    for (size_t j = 0; j < names.size(); ++j) {
      const InputPortBase* like = &systems_[input_exports_[j][0].system]->get_input_port(input_exports_[j][0].port);
      for (const PortRef& ref : input_exports_[j]) {
        const InputPortBase& port = systems_[ref.system]->get_input_port(ref.port);
        if (!port.is_optional()) like = &port;
      }
      AddInputPortLike(names[j], *like);
    }
    for (auto& [port_name, ref] : outputs) {
      AddOutputPortLike(port_name, systems_[ref.system]->get_output_port(ref.port));
      output_exports_.push_back(ref);
    }
    Flatten();
    ComputeEvaluationOrder();
  } catch (...) {
    for (auto& system : systems_) system->parent_ = nullptr;
    systems = std::move(systems_);
    throw;
  }
}

Diagram::~Diagram() = default;

const System& Diagram::get_subsystem(int i) const {
  if (i < 0 || i >= num_subsystems()) {
    throw std::out_of_range(fmt::format("diagram '{}' has {} subsystems; there is no subsystem {}", GetDescription(),
                                        num_subsystems(), i));
  }
  return *systems_[i];
}

Diagram::Source Diagram::ResolveOutput(int system, int port) const {
  const System& s = *systems_[system];
  if (!s.is_diagram()) return {Source::Kind::kLeafOutput, leaf_begin_[system], port};
  Source inner = static_cast<const Diagram&>(s).output_sources_[port];
  inner.index += leaf_begin_[system];
  return inner;
}

void Diagram::Flatten() {
  int offset = 0;
  for (const auto& system : systems_) {
    state_offsets_.push_back(offset);
    leaf_begin_.push_back(static_cast<int>(leaves_.size()));
    if (system->is_diagram()) {
      const auto& child = static_cast<const Diagram&>(*system);
      for (const Leaf& leaf : child.leaves_) {
        leaves_.push_back({leaf.system, system->get_name() + "/" + leaf.path, offset + leaf.state_offset});
      }
    } else {
      leaves_.push_back({static_cast<const LeafSystem*>(system.get()), system->get_name(), offset});
    }
    leaf_count_.push_back(static_cast<int>(leaves_.size()) - leaf_begin_.back());
    offset += system->num_continuous_states();
  }
  set_num_continuous_states(offset);

  // Where each input of subsystem `k` comes from, in this diagram's terms (looked up, not scanned for: a scan
  // of the connections per input made large diagrams quadratic to build).
  std::map<std::pair<int, int>, PortRef> connected;
  for (const auto& [out, in] : connections_) connected.emplace(std::make_pair(in.system, in.port), out);
  std::map<std::pair<int, int>, int> exported;
  for (size_t j = 0; j < input_exports_.size(); ++j) {
    for (const PortRef& ref : input_exports_[j]) {
      exported.emplace(std::make_pair(ref.system, ref.port), static_cast<int>(j));
    }
  }
  auto source_of_subsystem_input = [&](int k, int port) -> Source {
    if (const auto found = connected.find({k, port}); found != connected.end()) {
      return ResolveOutput(found->second.system, found->second.port);
    }
    if (const auto found = exported.find({k, port}); found != exported.end()) {
      return {Source::Kind::kDiagramInput, found->second, -1};
    }
    return {};
  };

  leaf_inputs_.resize(leaves_.size());
  for (size_t k = 0; k < systems_.size(); ++k) {
    const System& system = *systems_[k];
    if (!system.is_diagram()) {
      auto& sources = leaf_inputs_[leaf_begin_[k]];
      for (int p = 0; p < system.num_input_ports(); ++p) sources.push_back(source_of_subsystem_input(k, p));
      continue;
    }
    const auto& child = static_cast<const Diagram&>(system);
    for (size_t l = 0; l < child.leaves_.size(); ++l) {
      auto& sources = leaf_inputs_[leaf_begin_[k] + l];
      for (Source s : child.leaf_inputs_[l]) {
        if (s.kind == Source::Kind::kLeafOutput) {
          s.index += leaf_begin_[k];
        } else if (s.kind == Source::Kind::kDiagramInput) {
          s = source_of_subsystem_input(static_cast<int>(k), s.index);
        }
        sources.push_back(s);
      }
    }
  }

  for (size_t l = 0; l < leaves_.size(); ++l) {
    for (size_t p = 0; p < leaf_inputs_[l].size(); ++p) {
      const InputPortBase& port = leaves_[l].system->get_input_port(static_cast<int>(p));
      if (leaf_inputs_[l][p].kind == Source::Kind::kNone && !port.is_optional()) {
        throw std::invalid_argument(fmt::format(
            "DiagramBuilder::Build('{}'): input port '{}' of system '{}' is not connected (connect it, export it, "
            "or declare it optional)",
            GetDescription(), port.get_name(), leaves_[l].path));
      }
    }
  }

  fanout_.resize(input_exports_.size());
  for (size_t l = 0; l < leaves_.size(); ++l) {
    for (size_t p = 0; p < leaf_inputs_[l].size(); ++p) {
      const Source& s = leaf_inputs_[l][p];
      if (s.kind == Source::Kind::kDiagramInput) fanout_[s.index].push_back({static_cast<int>(l), static_cast<int>(p)});
    }
  }
  for (const PortRef& ref : output_exports_) output_sources_.push_back(ResolveOutput(ref.system, ref.port));
  for (size_t l = 0; l < leaves_.size(); ++l) {
    if (leaves_[l].system->num_continuous_states() > 0) leaves_with_state_.push_back(static_cast<int>(l));
  }
}

std::string Diagram::DescribeLeafPort(int leaf, int port, bool input) const {
  const LeafSystem& s = *leaves_[leaf].system;
  return fmt::format("'{}' {} '{}'", s.GetDescription(), input ? "input" : "output",
                     input ? s.get_input_port(port).get_name() : s.get_output_port(port).get_name());
}

void Diagram::ComputeEvaluationOrder() {
  // Nodes are leaf output ports. Output (l, o) waits for every output feeding an input it depends on
  // directly; a cycle of such waits is an algebraic loop.
  std::vector<int> first_node(leaves_.size() + 1, 0);
  for (size_t l = 0; l < leaves_.size(); ++l) first_node[l + 1] = first_node[l] + leaves_[l].system->num_output_ports();
  const int num_nodes = first_node.back();
  enum class Mark { kNew, kActive, kDone };
  std::vector<Mark> mark(num_nodes, Mark::kNew);
  // Depth first with an explicit stack: a recursive walk overflowed the call stack (a segfault) on a chain
  // of 100000 blocks added in the order opposite to their dataflow.
  struct Frame {
    int leaf, output;
    int via_input;            // the input through which the walk went deeper, for the loop's message
    std::vector<int> inputs;  // the inputs `output` depends on directly
    size_t next;              // the next of them to follow
  };
  std::vector<Frame> stack;
  const auto push = [&](int l, int o) {
    mark[first_node[l] + o] = Mark::kActive;
    stack.push_back({l, o, -1, leaves_[l].system->GetDirectFeedthroughInputs(o), 0});
  };
  const auto visit = [&](int l0, int o0) {
    if (mark[first_node[l0] + o0] == Mark::kDone) return;
    push(l0, o0);
    while (!stack.empty()) {
      Frame& frame = stack.back();
      if (frame.next == frame.inputs.size()) {
        mark[first_node[frame.leaf] + frame.output] = Mark::kDone;
        order_.push_back({frame.leaf, frame.output});
        stack.pop_back();
        continue;
      }
      const int input = frame.inputs[frame.next++];
      const Source& s = leaf_inputs_[frame.leaf][input];
      if (s.kind != Source::Kind::kLeafOutput) continue;
      frame.via_input = input;
      const Mark seen = mark[first_node[s.index] + s.port];
      if (seen == Mark::kDone) continue;
      if (seen == Mark::kActive) {
        size_t first = 0;
        while (stack[first].leaf != s.index || stack[first].output != s.port) ++first;
        // In dataflow order: the output reached again feeds the input of the newest frame, whose output feeds
        // the one before...
        std::string cycle = DescribeLeafPort(s.index, s.port, false);
        for (size_t i = stack.size(); i-- > first;) {
          cycle += " -> " + DescribeLeafPort(stack[i].leaf, stack[i].via_input, true) + " -> " +
                   DescribeLeafPort(stack[i].leaf, stack[i].output, false);
        }
        throw std::invalid_argument(fmt::format(
            "DiagramBuilder::Build('{}'): algebraic loop: {} (each output depends directly on the input before it; "
            "break the loop with state or declare narrower output dependencies)",
            GetDescription(), cycle));
      }
      push(s.index, s.port);  // `frame` is not used after this: push_back may move it
    }
  };
  for (size_t l = 0; l < leaves_.size(); ++l) {
    for (int o = 0; o < leaves_[l].system->num_output_ports(); ++o) visit(static_cast<int>(l), o);
  }

  // Derivatives need only the outputs that reach a leaf with state: mark its inputs' sources, then walk
  // the order backwards (consumers before producers) through the direct feedthrough.
  std::vector<char> needed(num_nodes, 0);
  auto mark_source = [&](const Source& s) {
    if (s.kind == Source::Kind::kLeafOutput) needed[first_node[s.index] + s.port] = 1;
  };
  for (int l : leaves_with_state_) {
    for (const Source& s : leaf_inputs_[l]) mark_source(s);
  }
  for (auto it = order_.rbegin(); it != order_.rend(); ++it) {
    const auto [l, o] = *it;
    if (!needed[first_node[l] + o]) continue;
    for (int input : leaves_[l].system->GetDirectFeedthroughInputs(o)) mark_source(leaf_inputs_[l][input]);
  }
  for (const auto& [l, o] : order_) {
    if (needed[first_node[l] + o]) derivative_order_.push_back({l, o});
  }
  // A plan computes each output group once, at the first of its ports in the order: the group's ports
  // share their dependencies, so those are all computed by then.
  auto make_plan = [&](const std::vector<std::pair<int, int>>& order, std::vector<OutputStep>* plan) {
    std::vector<char> planned(num_nodes, 0);
    for (const auto& [l, o] : order) {
      const int leader = leaves_[l].system->GetOutputGroupLeader(o);
      if (planned[first_node[l] + leader]) continue;
      planned[first_node[l] + leader] = 1;
      plan->push_back({leaves_[l].system, leaves_[l].system->GetOutputRunner(leader), l, leader});
    }
  };
  make_plan(order_, &order_plan_);
  make_plan(derivative_order_, &derivative_plan_);
  for (int l : leaves_with_state_) {
    state_plan_.push_back({leaves_[l].system, l, leaves_[l].state_offset, leaves_[l].system->num_continuous_states()});
  }
}

bool Diagram::HasDirectFeedthrough(int input, int output) const {
  get_input_port(input);
  get_output_port(output);
  // Whether the diagram input is among the sources the output reaches through direct feedthrough: a walk
  // with its own stack (a recursive one overflowed the call stack on long chains).
  std::vector<std::vector<bool>> seen(leaves_.size());
  for (size_t l = 0; l < leaves_.size(); ++l) seen[l].assign(leaves_[l].system->num_output_ports(), false);
  std::vector<Source> pending{output_sources_[output]};
  while (!pending.empty()) {
    const Source s = pending.back();
    pending.pop_back();
    if (s.kind == Source::Kind::kDiagramInput) {
      if (s.index == input) return true;
      continue;
    }
    if (s.kind != Source::Kind::kLeafOutput || seen[s.index][s.port]) continue;
    seen[s.index][s.port] = true;
    for (int i : leaves_[s.index].system->GetDirectFeedthroughInputs(s.port)) pending.push_back(leaf_inputs_[s.index][i]);
  }
  return false;
}

const System& Diagram::GetSubsystemByName(const std::string& name) const {
  std::string names;
  for (const auto& s : systems_) {
    if (s->get_name() == name) return *s;
    names += (names.empty() ? "'" : ", '") + s->get_name() + "'";
  }
  throw std::invalid_argument(
      fmt::format("diagram '{}' has no subsystem named '{}' (its subsystems: {})", GetDescription(), name, names));
}

const Context* Diagram::FindSubsystemContext(const System& subsystem, const Context& context) const {
  for (size_t k = 0; k < systems_.size(); ++k) {
    if (systems_[k].get() == &subsystem) return &context.subcontext(static_cast<int>(k));
  }
  for (size_t k = 0; k < systems_.size(); ++k) {
    if (!systems_[k]->is_diagram()) continue;
    const auto& child = static_cast<const Diagram&>(*systems_[k]);
    if (const Context* found = child.FindSubsystemContext(subsystem, context.subcontext(static_cast<int>(k)))) {
      return found;
    }
  }
  return nullptr;
}

const Context& Diagram::GetSubsystemContext(const System& subsystem, const Context& root) const {
  if (&root.get_system() != this) {
    throw std::invalid_argument(fmt::format("diagram '{}': GetSubsystemContext was given a context of {}",
                                            GetDescription(), internal::ContextOwner(*this, root)));
  }
  const Context* found = FindSubsystemContext(subsystem, root);
  if (found == nullptr) {
    throw std::invalid_argument(
        fmt::format("system '{}' is not a subsystem of diagram '{}'", subsystem.GetDescription(), GetDescription()));
  }
  return *found;
}

Context& Diagram::GetMutableSubsystemContext(const System& subsystem, Context& root) const {
  root.Invalidate();
  return const_cast<Context&>(GetSubsystemContext(subsystem, root));
}

void Diagram::DoBuildContext(Context& context) const {
  context.inputs_.assign(num_input_ports(), nullptr);
  context.fixed_inputs_.resize(num_input_ports());
  context.outputs_.assign(num_output_ports(), nullptr);
  for (size_t k = 0; k < systems_.size(); ++k) {
    context.children_.push_back(MakeSubcontext(*systems_[k], *context.root_, context.xc_ + state_offsets_[k]));
  }
}

void Diagram::DoFinalizeRootContext(Context& root) const {
  std::function<void(Context&)> collect = [&](Context& c) {
    if (!c.get_system().is_diagram()) {
      root.leaves_.push_back(&c);
      return;
    }
    for (auto& child : c.children_) collect(*child);
  };
  collect(root);
  for (size_t l = 0; l < leaves_.size(); ++l) {
    for (size_t p = 0; p < leaf_inputs_[l].size(); ++p) {
      const Source& s = leaf_inputs_[l][p];
      if (s.kind == Source::Kind::kLeafOutput) root.leaves_[l]->inputs_[p] = root.leaves_[s.index]->outputs_[s.port];
    }
  }
  // Every diagram context's outputs, the nested ones' too (in their own leaf numbering, from their first
  // leaf on), are the storage of the leaf outputs they export.
  std::function<void(const Diagram&, Context&, int)> wire = [&](const Diagram& d, Context& c, int first_leaf) {
    for (size_t j = 0; j < d.output_sources_.size(); ++j) {
      const Source& s = d.output_sources_[j];
      c.outputs_[j] = root.leaves_[first_leaf + s.index]->outputs_[s.port];
    }
    for (size_t k = 0; k < d.systems_.size(); ++k) {
      if (d.systems_[k]->is_diagram()) {
        wire(static_cast<const Diagram&>(*d.systems_[k]), *c.children_[k], first_leaf + d.leaf_begin_[k]);
      }
    }
  };
  wire(*this, root, 0);
}

void Diagram::DoSetInputSource(Context& context, int i, const AbstractValue* source) const {
  if (!context.is_root()) {
    throw std::logic_error(fmt::format("diagram '{}' is nested: its input '{}' is fed by its parent diagram and "
                                       "cannot be fixed",
                                       GetDescription(), get_input_port(i).get_name()));
  }
  for (const auto& [leaf, port] : fanout_[i]) context.leaves_[leaf]->inputs_[port] = source;
}

void Diagram::DoCheckSubcontextInputFixable(const Context& root, const Context& subcontext, int i) const {
  const auto& leaf_contexts = root.leaf_contexts();
  for (size_t l = 0; l < leaf_contexts.size(); ++l) {
    if (leaf_contexts[l] != &subcontext) continue;
    const Source& s = leaf_inputs_[l][i];
    if (s.kind == Source::Kind::kLeafOutput) {
      throw std::invalid_argument(fmt::format(
          "cannot fix {} in its subcontext: diagram '{}' connects it to {} (a fixed value would silently replace "
          "the connection)",
          subcontext.get_system().get_input_port(i).Describe(), GetDescription(), DescribeLeafPort(s.index, s.port, false)));
    }
    if (s.kind == Source::Kind::kDiagramInput) {
      throw std::invalid_argument(fmt::format(
          "cannot fix {} in its subcontext: it is fed by input '{}' of diagram '{}'; fix that one in the diagram's "
          "context",
          subcontext.get_system().get_input_port(i).Describe(), get_input_port(s.index).get_name(), GetDescription()));
    }
    return;  // an optional input left unconnected: fixing it is how it gets a value
  }
  // A nested diagram's context.
  throw std::logic_error(fmt::format("diagram '{}' is nested: its input '{}' is fed by its parent diagram and "
                                     "cannot be fixed",
                                     subcontext.get_system().GetDescription(),
                                     subcontext.get_system().get_input_port(i).get_name()));
}

void Diagram::EvalAllOutputs(const Context& context) const {
  if (context.outputs_current()) return;
  if (!context.is_root()) {
    throw std::logic_error(fmt::format("diagram '{}' is nested: evaluate it through its root diagram's context",
                                       GetDescription()));
  }
  const auto& leaf_contexts = context.leaf_contexts();
  const internal::ContextAccess::Evaluating evaluating(context);
  for (const OutputStep& step : order_plan_) step.run(*step.system, *leaf_contexts[step.leaf], step.port);
  context.set_outputs_current(true);
}

void Diagram::DoEvalOutput(const Context& context, int) const { EvalAllOutputs(context); }

std::string Diagram::LocateFailure(const Context& context, const std::exception& failure, bool derivatives) const {
  const auto& leaf_contexts = context.leaf_contexts();
  const internal::ContextAccess::Evaluating evaluating(context);
  Eigen::VectorXd xdot(num_continuous_states());
  for (const OutputStep& step : derivatives ? derivative_plan_ : order_plan_) {
    if (auto found = step.system->FailsAgain(*leaf_contexts[step.leaf], step.port, xdot, failure)) return *found;
  }
  if (!derivatives) return "";
  for (const StateStep& step : state_plan_) {
    auto segment = xdot.segment(step.offset, step.size);
    if (auto found = step.system->FailsAgain(*leaf_contexts[step.leaf], -1, segment, failure)) return *found;
  }
  return "";
}

void Diagram::DispatchTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const {
  if (!context.is_root()) {
    throw std::logic_error(fmt::format("diagram '{}' is nested: evaluate it through its root diagram's context",
                                       GetDescription()));
  }
  const auto& leaf_contexts = context.leaf_contexts();
  const internal::ContextAccess::Evaluating evaluating(context);
  if (!context.outputs_current()) {
    for (const OutputStep& step : derivative_plan_) step.run(*step.system, *leaf_contexts[step.leaf], step.port);
  }
  for (const StateStep& step : state_plan_) {
    step.system->CalcLeafTimeDerivativesUnchecked(*leaf_contexts[step.leaf], derivatives.segment(step.offset, step.size));
  }
  // One finite check over every leaf's derivatives; the leaf at fault names itself.
  if (LeafSystem::AllFinite(derivatives.data(), derivatives.size())) return;
  for (const StateStep& step : state_plan_) {
    const auto segment = derivatives.segment(step.offset, step.size);
    if (!LeafSystem::AllFinite(segment.data(), segment.size())) {
      step.system->ThrowNonFiniteDerivative(*leaf_contexts[step.leaf], segment);
    }
  }
}

namespace {
// A name inside a double-quoted DOT string: `specials` and backslashes escaped, line breaks as \n (an
// unescaped quote in a diagram's name made the whole file a syntax error).
std::string Escape(const std::string& text, const char* specials) {
  std::string out;
  for (char c : text) {
    if (c == '\n') {
      out += "\\n";
    } else if (c != '\r') {
      if (c == '\\' || std::strchr(specials, c) != nullptr) out += '\\';
      out += c;
    }
  }
  return out;
}

std::string EscapeQuoted(const std::string& text) { return Escape(text, "\""); }

// A name inside an HTML-like label: the markup characters as entities, line breaks as <BR/>.
std::string EscapeHtml(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\n': out += "<BR/>"; break;
      case '\r': break;
      default: out += c;
    }
  }
  return out;
}

// A column of port cells ("i0", "i1", … or "o0", …), or nothing for no ports.
std::string PortColumn(const System& s, bool inputs) {
  const int n = inputs ? s.num_input_ports() : s.num_output_ports();
  if (n == 0) return "";
  std::string cells;
  for (int p = 0; p < n; ++p) {
    const std::string& name = inputs ? s.get_input_port(p).get_name() : s.get_output_port(p).get_name();
    cells += fmt::format("<TR><TD PORT=\"{}{}\">{}</TD></TR>", inputs ? 'i' : 'o', p, EscapeHtml(name));
  }
  return fmt::format("<TD><TABLE BORDER=\"0\" CELLBORDER=\"1\" CELLSPACING=\"0\">{}</TABLE></TD>", cells);
}

}  // namespace

// Leaves are HTML-like tables (inputs | name | outputs): Graphviz 2.43 loses an edge between record-shaped
// nodes on one rank inside a cluster ("flat edge between adjacent nodes one of which has a record shape"),
// and failed on a diagram nested two deep. Clusters are named by their path of subsystem indices, unique
// at any depth (the first leaf's index was shared by a diagram and its first subdiagram).
void Diagram::EmitDot(std::string* out, int leaf_begin, const std::string& prefix, const std::string& cluster,
                      const std::string& indent) const {
  for (size_t k = 0; k < systems_.size(); ++k) {
    const System& s = *systems_[k];
    const int first = leaf_begin + leaf_begin_[k];
    if (s.is_diagram()) {
      const std::string id = cluster.empty() ? std::to_string(k) : fmt::format("{}_{}", cluster, k);
      *out += fmt::format("{}subgraph cluster_{}{} {{\n{}  label=\"{}\";\n", indent, prefix, id, indent,
                          EscapeQuoted(s.get_name()));
      static_cast<const Diagram&>(s).EmitDot(out, first, prefix, id, indent + "  ");
      *out += indent + "}\n";
      continue;
    }
    *out += fmt::format("{}{}L{} [shape=plaintext, label=<<TABLE BORDER=\"1\" CELLBORDER=\"0\" CELLSPACING=\"0\" CELLPADDING=\"0\"><TR>{}<TD CELLPADDING=\"4\">{}</TD>{}</TR></TABLE>>];\n",
                        indent, prefix, first, PortColumn(s, true), EscapeHtml(s.get_name()), PortColumn(s, false));
  }
}

void Diagram::EmitDotGraph(std::string* out, const std::string& prefix, const std::string& indent) const {
  EmitDot(out, 0, prefix, "", indent);
  for (int j = 0; j < num_input_ports(); ++j) {
    *out += fmt::format("{}{}in{} [shape=plaintext, label=\"{}\"];\n", indent, prefix, j,
                        EscapeQuoted(get_input_port(j).get_name()));
    for (const auto& [l, p] : fanout_[j]) *out += fmt::format("{}{}in{} -> {}L{}:i{};\n", indent, prefix, j, prefix, l, p);
  }
  for (size_t l = 0; l < leaves_.size(); ++l) {
    for (size_t p = 0; p < leaf_inputs_[l].size(); ++p) {
      const Source& s = leaf_inputs_[l][p];
      if (s.kind == Source::Kind::kLeafOutput) {
        *out += fmt::format("{}{}L{}:o{} -> {}L{}:i{};\n", indent, prefix, s.index, s.port, prefix, l, p);
      }
    }
  }
  for (int j = 0; j < num_output_ports(); ++j) {
    *out += fmt::format("{}{}out{} [shape=plaintext, label=\"{}\"];\n", indent, prefix, j,
                        EscapeQuoted(get_output_port(j).get_name()));
    *out += fmt::format("{}{}L{}:o{} -> {}out{};\n", indent, prefix, output_sources_[j].index, output_sources_[j].port,
                        prefix, j);
  }
}

std::string Diagram::ToDot() const {
  std::string out = fmt::format("digraph \"{}\" {{\n  rankdir=LR;\n  node [shape=plaintext, fontsize=10];\n",
                                EscapeQuoted(get_name()));
  EmitDotGraph(&out, "", "  ");
  out += "}\n";
  return out;
}

std::string Diagram::ToDotSubgraph(const std::string& id, const std::string& label) const {
  if (id.empty() || !std::all_of(id.begin(), id.end(), [](unsigned char c) { return std::isalnum(c) || c == '_'; })) {
    throw std::invalid_argument(fmt::format(
        "diagram '{}': ToDotSubgraph needs an id of letters, digits and '_' (it prefixes node names), got '{}'",
        GetDescription(), id));
  }
  std::string out = fmt::format("  subgraph cluster_{} {{\n    label=\"{}\";\n", id, EscapeQuoted(label));
  EmitDotGraph(&out, id + "_", "    ");
  out += "  }\n";
  return out;
}

}  // namespace kappa
