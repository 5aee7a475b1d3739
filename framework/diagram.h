#pragma once

#include <memory>
#include <string>
#include <vector>

#include "kappa/framework/leaf_system.h"
#include "kappa/framework/system.h"

namespace kappa {

class DiagramBuilder;

/// A system made of subsystems connected output → input, built by DiagramBuilder. A Diagram is a System,
/// so diagrams nest. At Build() it flattens itself to its leaf systems and computes, once, the order in
/// which their outputs are evaluated; a context's outputs are then brought up to date by one sweep in that
/// order. Its continuous state is the concatenation of its leaves' states, in the order they were added.
class Diagram final : public System {
 public:
  /// One leaf of the flattened diagram: the system, its "outer/inner" path name, its state offset.
  struct Leaf {
    const LeafSystem* system;
    std::string path;
    int state_offset;
  };

  ~Diagram() override;

  bool is_diagram() const override { return true; }
  void EvalAllOutputs(const Context& context) const override;
  bool HasDirectFeedthrough(int input, int output) const override;

  int num_subsystems() const { return static_cast<int>(systems_.size()); }
  /// Subsystem `i`, in the order they were added; throws std::out_of_range naming the diagram for an index
  /// it does not have.
  const System& get_subsystem(int i) const;
  /// The subsystem called `name` (a direct child); throws std::invalid_argument listing the names.
  const System& GetSubsystemByName(const std::string& name) const;

  /// The context of `subsystem` (a child at any depth) inside `root`, a context of this diagram.
  /// Throws std::invalid_argument if `subsystem` is not part of this diagram.
  Context& GetMutableSubsystemContext(const System& subsystem, Context& root) const;
  const Context& GetSubsystemContext(const System& subsystem, const Context& root) const;

  /// The flattened leaves, in the order their contexts appear in Context::leaf_contexts().
  const std::vector<Leaf>& leaves() const { return leaves_; }
  /// Leaf outputs as (leaf index, output port) pairs, in evaluation order.
  const std::vector<std::pair<int, int>>& evaluation_order() const { return order_; }
  /// The outputs a derivative evaluation computes: those that reach, through direct feedthrough, an input
  /// of a leaf with continuous state (loggers' and monitors' inputs wait for the events that read them).
  const std::vector<std::pair<int, int>>& derivative_evaluation_order() const { return derivative_order_; }

  /// Graphviz text of the diagram: each leaf a record node with its named input and output ports, each
  /// connection an edge, nested diagrams as clusters, exported ports as plain nodes.
  std::string ToDot() const;
  /// The same picture as a `subgraph cluster_<id>` labelled `label`, its node names prefixed with `id_`, to
  /// put several diagrams into one graph (the caller writes the enclosing `digraph { ... }`). Throws
  /// std::invalid_argument naming the id unless it is a non-empty run of letters, digits and '_'.
  std::string ToDotSubgraph(const std::string& id, const std::string& label) const;

 private:
  friend class DiagramBuilder;
  struct PortRef {
    int system;
    int port;
  };
  struct Source {
    enum class Kind { kNone, kLeafOutput, kDiagramInput };
    Kind kind = Kind::kNone;
    int index = -1;  // leaf index or diagram input index
    int port = -1;   // output port of the leaf
  };

  /// Takes the systems from `systems` and gives them back there if a check of the diagram throws, so that
  /// the builder still owns them (and the pointers AddSystem returned stay valid).
  Diagram(std::string name, std::vector<std::unique_ptr<System>>& systems,
          std::vector<std::pair<PortRef, PortRef>> connections, std::vector<std::pair<std::string, PortRef>> inputs,
          std::vector<std::pair<std::string, PortRef>> outputs);
  void Flatten();
  Source ResolveOutput(int system, int port) const;
  void ComputeEvaluationOrder();
  std::string DescribeLeafPort(int leaf, int port, bool input) const;
  /// Nodes of this diagram's leaves (first leaf index `leaf_begin`) and clusters of its subdiagrams, named
  /// after `prefix`; `cluster` is this diagram's path of subsystem indices ("" at the top).
  void EmitDot(std::string* out, int leaf_begin, const std::string& prefix, const std::string& cluster,
               const std::string& indent) const;
  void EmitDotGraph(std::string* out, const std::string& prefix, const std::string& indent) const;
  const Context* FindSubsystemContext(const System& subsystem, const Context& context) const;

  void DoBuildContext(Context& context) const override;
  void DoFinalizeRootContext(Context& root) const override;
  void DoSetInputSource(Context& context, int i, const AbstractValue* source) const override;
  void DoCheckSubcontextInputFixable(const Context& root, const Context& subcontext, int i) const override;
  void DispatchTimeDerivatives(const Context& context, Eigen::Ref<Eigen::VectorXd> derivatives) const override;
  std::string LocateFailure(const Context& context, const std::exception& failure, bool derivatives) const override;
  void DoEvalOutput(const Context& context, int i) const override;

  std::vector<std::unique_ptr<System>> systems_;
  std::vector<std::pair<PortRef, PortRef>> connections_;
  std::vector<std::vector<PortRef>> input_exports_;  // [diagram input]: the subsystem ports it feeds
  std::vector<PortRef> output_exports_;
  std::vector<int> state_offsets_;  // per subsystem
  std::vector<int> leaf_begin_;     // per subsystem: index of its first flattened leaf
  std::vector<int> leaf_count_;     // per subsystem
  std::vector<Leaf> leaves_;
  std::vector<std::vector<Source>> leaf_inputs_;          // [leaf][input port]
  std::vector<Source> output_sources_;                   // [diagram output]
  std::vector<std::vector<std::pair<int, int>>> fanout_;  // [diagram input] -> (leaf, input port)
  std::vector<std::pair<int, int>> order_;
  std::vector<std::pair<int, int>> derivative_order_;  // the part of order_ that feeds leaves with state
  std::vector<int> leaves_with_state_;
  // The same orders resolved for the hot loops: no index chasing through leaves_ per output.
  struct OutputStep {
    const LeafSystem* system;
    LeafSystem::OutputRunner run;  // system->GetOutputRunner(port)
    int leaf;
    int port;
  };
  struct StateStep {
    const LeafSystem* system;
    int leaf;
    int offset;
    int size;
  };
  std::vector<OutputStep> order_plan_, derivative_plan_;
  std::vector<StateStep> state_plan_;
};

}  // namespace kappa
