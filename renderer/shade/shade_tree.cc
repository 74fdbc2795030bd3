#include "renderer/shade/shade_tree.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <set>
#include <tuple>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <absl/strings/str_join.h>
#include <nlohmann/json.hpp>

#include "common/json_text.h"
#include "common/status_macros.h"
#include "renderer/shade/graph_vocabulary.h"
#include "renderer/shade/shade_ops.h"

namespace rendernode::renderer {
using nlohmann::json;

namespace {

// The bytecode addresses registers with 16 bits (with room for loop scratch registers).
constexpr int kMaxProgramFloats = 32768;

std::string Show(const json& value) {
  return ShowJson(value);
}

struct Value {
  int id = -1;
  ShadeType type = ShadeType::kFloat;
};

// Where instructions go: a block and its CSE table; lookups also see the enclosing blocks,
// whose values dominate this one.
struct Emitter {
  ShadeBlock* block = nullptr;
  const Emitter* parent = nullptr;
  std::map<std::vector<uint32_t>, int> table;
};

struct Node {
  const json* value = nullptr;
  std::string id;
  std::string where;  // field path of the node
  int state = 0;      // 0: not lowered, 1: being lowered, 2: done
  std::map<std::string, Value> outputs;
  std::string first_output;
};

// A name scope: the nodes of one graph body, plus predeclared names (block parameters, a loop's
// index and accumulators). `outer` is the enclosing scope for lookups (null for a block body).
struct Scope {
  const Scope* outer = nullptr;
  Emitter* emitter = nullptr;
  std::map<std::string, Node> nodes;  // id -> node
  std::vector<Node*> order;           // as listed
  std::map<std::string, Value> names;
};

// Compound blocks are instantiated recursively; deeper call chains are refused.
constexpr size_t kMaxBlockNesting = 64;

class Compiler {
 public:
  explicit Compiler(const ShadeCompileOptions& options) : options_(options) {}

  absl::StatusOr<ShadeCompileResult> Run(const json& graph) {
    const std::string where = options_.where.empty() ? "graph" : options_.where;
    if (!graph.is_object()) {
      return Error(where,
                   absl::StrCat("expected an object with nodes and outputs, got ", Show(graph)));
    }
    for (const auto& [key, unused] : graph.items()) {
      if (key != "nodes" && key != "outputs" && key != "backend") {
        return Error(absl::StrCat(where, ".", key),
                     "unknown field (expected nodes, outputs, backend)");
      }
    }
    ShadeBlock top;
    Emitter emitter{&top, nullptr, {}};
    Scope scope;
    scope.emitter = &emitter;
    RN_RETURN_IF_ERROR(LowerBody(graph, where, &scope));
    if (!graph.contains("outputs") || !graph["outputs"].is_object()) {
      return Error(absl::StrCat(where, ".outputs"),
                   "required: an object naming the BSDF inputs the graph drives");
    }
    const json& outputs = graph["outputs"];
    program_.outputs.fill(-1);
    for (const auto& [name, ref] : outputs.items()) {
      const auto it = std::find(kOutputNames.begin(), kOutputNames.end(), name);
      const std::string field = absl::StrCat(where, ".outputs.", name);
      if (it == kOutputNames.end()) {
        return Error(field, absl::StrCat("unknown output (expected ",
                                         absl::StrJoin(kOutputNames, ", "), ")"));
      }
      const auto o = static_cast<size_t>(it - kOutputNames.begin());
      RN_ASSIGN_OR_RETURN(Value v, Reference(scope, ref, field));
      RN_ASSIGN_OR_RETURN(v, Convert(*scope.emitter, v, kOutputTypes[o], field));
      program_.outputs[o] = v.id;
    }
    if (program_.outputs[0] < 0) {
      return Error(absl::StrCat(where, ".outputs"),
                   "required: base_color (every material needs a colour output)");
    }
    if (program_.outputs[static_cast<size_t>(ShadeOutput::kSubsurfaceDepth)] >= 0) {
      result_.warnings.push_back(
          absl::StrCat(options_.file, ": ", where,
                       ".outputs.subsurface_depth: the path tracer backend has no subsurface "
                       "transport; the value only feeds the cost model"));
    }
    RN_RETURN_IF_ERROR(CheckUncalledBlocks());
    program_.body = std::move(top);
    const int emitted = static_cast<int>(program_.instrs.size());
    EliminateDeadCode(&program_);
    int floats = 0;
    for (const ShadeInstr& in : program_.instrs) {
      floats += Width(in.type);
    }
    if (floats > kMaxProgramFloats) {
      return Error(where, absl::StrCat("the graph is too large: ", program_.instrs.size(),
                                       " instructions need ", floats, " registers (at most ",
                                       kMaxProgramFloats, ")"));
    }
    // Loops multiply: four nested loops of 1024 are 10^12 operations per shading point, a
    // frame that never ends. The cost backend's count bounds one evaluation.
    if (const double cost = StaticCost(program_); cost > options_.max_cost) {
      return Error(
          where,
          absl::StrCat("one evaluation of the graph costs ", absl::StrFormat("%.3g", cost),
                       " weighted operations (at most ", absl::StrFormat("%.3g", options_.max_cost),
                       "); reduce its loop counts or nesting"));
    }
    result_.stats.instructions = static_cast<int>(program_.instrs.size());
    result_.stats.dead_removed = emitted - result_.stats.instructions - discarded_;
    result_.program = std::move(program_);
    return std::move(result_);
  }

 private:
  absl::Status Error(const std::string& field, const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(options_.file, ": ", field, ": ", what));
  }

  // Lowers every node of a body ({"nodes": [...]}) in order, into `scope`.
  absl::Status LowerBody(const json& body, const std::string& where, Scope* scope) {
    if (!body.contains("nodes")) {
      return absl::OkStatus();
    }
    const json& nodes = body["nodes"];
    if (!nodes.is_array()) {
      return Error(absl::StrCat(where, ".nodes"), "expected an array of nodes");
    }
    for (size_t i = 0; i < nodes.size(); ++i) {
      const json& n = nodes[i];
      const std::string at = absl::StrCat(where, ".nodes[", i, "]");
      if (!n.is_object() || !n.contains("id") || !n["id"].is_string()) {
        return Error(at, "a node needs a string \"id\"");
      }
      const std::string id = n["id"].get<std::string>();
      if (id.empty() || id.find('.') != std::string::npos || id[0] == '@') {
        return Error(absl::StrCat(at, ".id"),
                     absl::StrCat("invalid id \"", id, "\" (non-empty, without '.')"));
      }
      if (scope->nodes.contains(id) || scope->names.contains(id)) {
        return Error(absl::StrCat(at, ".id"), absl::StrCat("duplicate id \"", id, "\""));
      }
      Node& node = scope->nodes[id];
      scope->order.push_back(&node);
      node.value = &n;
      node.id = id;
      node.where = absl::StrCat(at, " (\"", id, "\")");
    }
    for (Node* node : scope->order) {
      RN_RETURN_IF_ERROR(Lower(*scope, node));
    }
    return absl::OkStatus();
  }

  // Resolves a reference: a node id, "id.output", a number or an array of 2-3 numbers.
  absl::StatusOr<Value> Reference(const Scope& scope, const json& ref, const std::string& field) {
    if (ref.is_number()) {
      return Constant(*scope.emitter, ShadeType::kFloat, {ref.get<float>(), 0, 0});
    }
    if (ref.is_array()) {
      if ((ref.size() != 2 && ref.size() != 3) ||
          !std::all_of(ref.begin(), ref.end(), [](const json& x) { return x.is_number(); })) {
        return Error(
            field, absl::StrCat("expected a number, 2 or 3 numbers or a node id, got ", Show(ref)));
      }
      std::array<float, 3> v{0, 0, 0};
      for (size_t i = 0; i < ref.size(); ++i) {
        v[i] = ref[i].get<float>();
      }
      return Constant(*scope.emitter, ref.size() == 2 ? ShadeType::kVec2 : ShadeType::kVec3, v);
    }
    if (!ref.is_string()) {
      return Error(field,
                   absl::StrCat("expected a node id, a number or an array, got ", Show(ref)));
    }
    const std::string text = ref.get<std::string>();
    const size_t dot = text.find('.');
    const std::string id = text.substr(0, dot);
    const std::string output = dot == std::string::npos ? "" : text.substr(dot + 1);
    for (const Scope* s = &scope; s != nullptr; s = s->outer) {
      if (const auto it = s->names.find(id); it != s->names.end()) {
        if (!output.empty()) {
          return Error(field, absl::StrCat("\"", id, "\" has no output \"", output, "\""));
        }
        return it->second;
      }
      const auto it = s->nodes.find(id);
      if (it == s->nodes.end()) {
        continue;
      }
      Node& node = const_cast<Node&>(it->second);
      RN_RETURN_IF_ERROR(Lower(*s, &node));
      const std::string name = output.empty() ? node.first_output : output;
      const auto out = node.outputs.find(name);
      if (out == node.outputs.end()) {
        std::vector<std::string> names;
        for (const auto& [n, unused] : node.outputs) {
          names.push_back(n);
        }
        return Error(field, absl::StrCat("node \"", id, "\" has no output \"", output,
                                         "\" (it has ", absl::StrJoin(names, ", "), ")"));
      }
      return out->second;
    }
    std::string hint;
    if (std::find(kInputNames.begin(), kInputNames.end(), id) != kInputNames.end()) {
      hint = absl::StrCat(" (add a node {\"id\": \"", id, "\", \"op\": \"", id, "\"})");
    }
    return Error(field, absl::StrCat("no node \"", id, "\" in scope", hint));
  }

  absl::StatusOr<Value> Input(const Scope& scope, Node& node, const char* name) {
    const json& n = *node.value;
    if (!n.contains("inputs") || !n["inputs"].contains(name)) {
      return Error(absl::StrCat(node.where, ".inputs"), absl::StrCat("required: \"", name, "\""));
    }
    return Reference(scope, n["inputs"][name], absl::StrCat(node.where, ".inputs.", name));
  }

  absl::Status Lower(const Scope& scope, Node* node) {
    if (node->state == 2) {
      return absl::OkStatus();
    }
    if (node->state == 1) {
      // A cycle: the path from this node round to itself.
      const auto start = std::find(stack_.begin(), stack_.end(), node);
      std::vector<std::string> path;
      for (auto it = start; it != stack_.end(); ++it) {
        path.push_back((*it)->id);
      }
      path.push_back(node->id);
      return Error(node->where, absl::StrCat("cycle: ", absl::StrJoin(path, " -> "),
                                             " (only a for region may carry values round)"));
    }
    node->state = 1;
    stack_.push_back(node);
    ++result_.stats.nodes;
    absl::Status status = LowerNode(scope, node);
    stack_.pop_back();
    node->state = 2;
    return status;
  }

  absl::Status CheckKeys(const Node& node, std::initializer_list<const char*> allowed) {
    for (const auto& item : node.value->items()) {
      const std::string& key = item.key();
      if (key == "id" || key == "op" ||
          std::find_if(allowed.begin(), allowed.end(), [&](const char* a) { return key == a; }) !=
              allowed.end()) {
        continue;
      }
      return Error(absl::StrCat(node.where, ".", key), "unknown field");
    }
    return absl::OkStatus();
  }

  absl::Status CheckInputNames(const Node& node, const std::vector<const char*>& expected) {
    if (!node.value->contains("inputs")) {
      return absl::OkStatus();
    }
    const json& inputs = (*node.value)["inputs"];
    if (!inputs.is_object()) {
      return Error(absl::StrCat(node.where, ".inputs"), "expected an object");
    }
    for (const auto& item : inputs.items()) {
      const std::string& key = item.key();
      if (std::find_if(expected.begin(), expected.end(), [&](const char* e) { return key == e; }) ==
          expected.end()) {
        return Error(absl::StrCat(node.where, ".inputs.", key),
                     absl::StrCat("unknown input (", node.value->at("op").get<std::string>(),
                                  " takes ", absl::StrJoin(expected, ", "), ")"));
      }
    }
    return absl::OkStatus();
  }

  void SetOutput(Node* node, const std::string& name, Value v) {
    if (node->outputs.empty()) {
      node->first_output = name;
    }
    node->outputs[name] = v;
  }

  absl::Status LowerNode(const Scope& scope, Node* node) {
    const json& n = *node->value;
    if (!n.contains("op") || !n["op"].is_string()) {
      return Error(node->where, absl::StrCat("a node needs a string \"op\" (", KnownOps(), ")"));
    }
    const std::string op = n["op"].get<std::string>();
    if (op == "constant") {
      return LowerConstant(scope, node);
    }
    if (const auto it = std::find(kInputNames.begin(), kInputNames.end(), op);
        it != kInputNames.end()) {
      RN_RETURN_IF_ERROR(CheckKeys(*node, {}));
      const auto i = static_cast<size_t>(it - kInputNames.begin());
      ShadeInstr instr;
      instr.op = ShadeOp::kInput;
      instr.type = kInputTypes[i];
      instr.imm[0] = static_cast<float>(i);
      SetOutput(node, "value", Emit(*scope.emitter, instr));
      return absl::OkStatus();
    }
    if (op == "texture") {
      return LowerTexture(scope, node);
    }
    if (op == "if") {
      return LowerIf(scope, node);
    }
    if (op == "for") {
      return LowerFor(scope, node);
    }
    if (op == "block") {
      return LowerCall(scope, node);
    }
    if (op == "splat") {
      return LowerSplat(scope, node);
    }
    return LowerOp(scope, node, op);
  }

  absl::Status LowerConstant(const Scope& scope, Node* node) {
    const json& n = *node->value;
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"value"}));
    if (!n.contains("value")) {
      return Error(absl::StrCat(node->where, ".value"), "required");
    }
    const json& value = n["value"];
    if (value.is_string()) {
      return Error(absl::StrCat(node->where, ".value"), "expected a number or 2-3 numbers");
    }
    RN_ASSIGN_OR_RETURN(Value v, Reference(scope, value, absl::StrCat(node->where, ".value")));
    SetOutput(node, "value", v);
    return absl::OkStatus();
  }

  // An explicit broadcast (what the compiler inserts where a float meets a vector).
  absl::Status LowerSplat(const Scope& scope, Node* node) {
    const json& n = *node->value;
    Emitter& e = *scope.emitter;
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"type", "inputs"}));
    RN_RETURN_IF_ERROR(CheckInputNames(*node, {"x"}));
    const std::string type_field = absl::StrCat(node->where, ".type");
    if (!n.contains("type")) {
      return Error(type_field, "required: vec2 or vec3");
    }
    RN_ASSIGN_OR_RETURN(const ShadeType type, ParseType(n["type"], type_field));
    RN_ASSIGN_OR_RETURN(const Value x, Input(scope, *node, "x"));
    if (x.type != ShadeType::kFloat || type == ShadeType::kFloat) {
      return Error(absl::StrCat(node->where, ".inputs.x"),
                   absl::StrCat("type mismatch: a splat makes a vector of a float, got ",
                                TypeName(x.type), " to ", TypeName(type)));
    }
    RN_ASSIGN_OR_RETURN(const Value v, Convert(e, x, type, type_field));
    SetOutput(node, "value", v);
    return absl::OkStatus();
  }

  // A node of the op table: its inputs, type-checked by the op's rule, then one instruction.
  absl::Status LowerOp(const Scope& scope, Node* node, const std::string& op) {
    const json& n = *node->value;
    const OpSpec* spec = FindSpec(op);
    if (spec == nullptr) {
      return Error(absl::StrCat(node->where, ".op"),
                   absl::StrCat("unknown op \"", op, "\" (expected one of ", KnownOps(), ")"));
    }
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"inputs", "index"}));
    RN_RETURN_IF_ERROR(CheckInputNames(*node, spec->inputs));
    if (spec->rule != Rule::kComponent && n.contains("index")) {
      return Error(absl::StrCat(node->where, ".index"), "only component nodes take an index");
    }
    std::vector<Value> args;
    for (const char* name : spec->inputs) {
      RN_ASSIGN_OR_RETURN(Value v, Input(scope, *node, name));
      args.push_back(v);
    }
    ShadeInstr instr;
    instr.op = spec->op;
    RN_RETURN_IF_ERROR(TypeByRule(scope, *node, *spec, &args, &instr));
    for (size_t i = 0; i < args.size(); ++i) {
      instr.args[i] = args[i].id;
    }
    SetOutput(node, "value", Emit(*scope.emitter, instr));
    return absl::OkStatus();
  }

  // Checks `args` against the op's typing rule (converting broadcasts) and sets the result type
  // (and a component's index) on `instr`.
  absl::Status TypeByRule(const Scope& scope,
                          const Node& node,
                          const OpSpec& op,
                          std::vector<Value>* arguments,
                          ShadeInstr* result) {
    const json& n = *node.value;
    Emitter& e = *scope.emitter;
    std::vector<Value>& args = *arguments;
    ShadeInstr& instr = *result;
    const OpSpec* spec = &op;
    auto field = [&](size_t i) { return absl::StrCat(node.where, ".inputs.", spec->inputs[i]); };
    auto expect = [&](size_t i, std::initializer_list<ShadeType> types,
                      const std::string& what) -> absl::Status {
      if (std::find(types.begin(), types.end(), args[i].type) == types.end()) {
        return Error(field(i), absl::StrCat("type mismatch: expected ", what, ", got ",
                                            TypeName(args[i].type)));
      }
      return absl::OkStatus();
    };
    switch (spec->rule) {
      case Rule::kElementWise: {
        ShadeType t = ShadeType::kFloat;
        size_t setter = 0;
        for (size_t i = 0; i < args.size(); ++i) {
          if (!spec->sets_type[i] || args[i].type == ShadeType::kFloat) {
            continue;
          }
          if (t != ShadeType::kFloat && args[i].type != t) {
            return Error(field(i),
                         absl::StrCat("type mismatch: ", spec->inputs[setter], " is ", TypeName(t),
                                      ", ", spec->inputs[i], " is ", TypeName(args[i].type),
                                      " (only a float broadcasts to a vector)"));
          }
          t = args[i].type;
          setter = i;
        }
        for (size_t i = 0; i < args.size(); ++i) {
          if (args[i].type != t && args[i].type != ShadeType::kFloat) {
            return Error(field(i), absl::StrCat("type mismatch: expected float or ", TypeName(t),
                                                ", got ", TypeName(args[i].type)));
          }
          RN_ASSIGN_OR_RETURN(args[i], Convert(e, args[i], t, field(i)));
        }
        instr.type = t;
        break;
      }
      case Rule::kCompare:
        RN_RETURN_IF_ERROR(expect(0, {ShadeType::kFloat}, "float"));
        RN_RETURN_IF_ERROR(expect(1, {ShadeType::kFloat}, "float"));
        instr.type = ShadeType::kFloat;
        break;
      case Rule::kDot:
        RN_RETURN_IF_ERROR(expect(0, {ShadeType::kVec2, ShadeType::kVec3}, "vec2 or vec3"));
        RN_RETURN_IF_ERROR(expect(1, {args[0].type}, TypeName(args[0].type)));
        instr.type = ShadeType::kFloat;
        break;
      case Rule::kCross:
        RN_RETURN_IF_ERROR(expect(0, {ShadeType::kVec3}, "vec3"));
        RN_RETURN_IF_ERROR(expect(1, {ShadeType::kVec3}, "vec3"));
        instr.type = ShadeType::kVec3;
        break;
      case Rule::kVector:
      case Rule::kLength:
        RN_RETURN_IF_ERROR(expect(0, {ShadeType::kVec2, ShadeType::kVec3}, "vec2 or vec3"));
        instr.type = spec->rule == Rule::kVector ? args[0].type : ShadeType::kFloat;
        break;
      case Rule::kLuminance:
        RN_RETURN_IF_ERROR(expect(0, {ShadeType::kVec3}, "vec3"));
        instr.type = ShadeType::kFloat;
        break;
      case Rule::kComponent: {
        RN_RETURN_IF_ERROR(expect(0, {ShadeType::kVec2, ShadeType::kVec3}, "vec2 or vec3"));
        const int width = Width(args[0].type);
        if (!n.contains("index") || !n["index"].is_number_integer() || n["index"].get<int>() < 0 ||
            n["index"].get<int>() >= width) {
          return Error(
              absl::StrCat(node.where, ".index"),
              absl::StrCat(
                  "required: an integer in [0, ", width - 1, "] for a ", TypeName(args[0].type),
                  n.contains("index") ? absl::StrCat(", got ", Show(n["index"])) : std::string()));
        }
        instr.imm[0] = static_cast<float>(n["index"].get<int>());
        instr.type = ShadeType::kFloat;
        break;
      }
      case Rule::kCombine:
        for (size_t i = 0; i < args.size(); ++i) {
          RN_RETURN_IF_ERROR(expect(i, {ShadeType::kFloat}, "float"));
        }
        instr.type = args.size() == 2 ? ShadeType::kVec2 : ShadeType::kVec3;
        break;
    }
    return absl::OkStatus();
  }

  absl::Status LowerTexture(const Scope& scope, Node* node) {
    const json& n = *node->value;
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"file", "inputs", "colorspace"}));
    RN_RETURN_IF_ERROR(CheckInputNames(*node, {"uv"}));
    if (!n.contains("file") || !n["file"].is_string()) {
      return Error(absl::StrCat(node->where, ".file"), "required: the image file");
    }
    ShadeTextureRef ref;
    ref.file = n["file"].get<std::string>();
    if (n.contains("colorspace")) {
      const json& c = n["colorspace"];
      if (c == "srgb") {
        ref.color = TextureColorSpace::kSrgb;
      } else if (c == "linear") {
        ref.color = TextureColorSpace::kLinear;
      } else if (c != "auto") {
        return Error(absl::StrCat(node->where, ".colorspace"),
                     absl::StrCat("expected \"auto\", \"srgb\" or \"linear\", got ", Show(c)));
      }
    }
    if (options_.textures != nullptr) {
      absl::StatusOr<std::string> path = options_.textures->Resolve(ref.file);
      if (!path.ok()) {
        return absl::Status(path.status().code(), absl::StrCat(options_.file, ": ", node->where,
                                                               ".file: ", path.status().message()));
      }
      ref.file = *path;
    }
    Value uv;
    if (n.contains("inputs") && n["inputs"].contains("uv")) {
      RN_ASSIGN_OR_RETURN(uv, Input(scope, *node, "uv"));
      if (uv.type != ShadeType::kVec2) {
        return Error(absl::StrCat(node->where, ".inputs.uv"),
                     absl::StrCat("type mismatch: expected vec2, got ", TypeName(uv.type)));
      }
    } else {
      ShadeInstr in;
      in.op = ShadeOp::kInput;
      in.type = ShadeType::kVec2;
      in.imm[0] = static_cast<float>(ShadeInput::kUv);
      uv = Emit(*scope.emitter, in);
    }
    int index = -1;
    for (size_t i = 0; i < program_.textures.size(); ++i) {
      if (program_.textures[i].file == ref.file && program_.textures[i].color == ref.color) {
        index = static_cast<int>(i);
      }
    }
    if (index < 0) {
      index = static_cast<int>(program_.textures.size());
      program_.textures.push_back(ref);
    }
    ShadeInstr instr;
    instr.op = ShadeOp::kTexture;
    instr.type = ShadeType::kVec3;
    instr.args[0] = uv.id;
    instr.texture = index;
    SetOutput(node, "value", Emit(*scope.emitter, instr));
    return absl::OkStatus();
  }

  // A body's outputs: {"name": ref}, resolved in `body_scope`.
  absl::StatusOr<std::vector<std::pair<std::string, Value>>> BodyOutputs(const json& body,
                                                                         const std::string& where,
                                                                         const Scope& body_scope) {
    if (!body.contains("outputs") || !body["outputs"].is_object() || body["outputs"].empty()) {
      return Error(absl::StrCat(where, ".outputs"), "required: an object of named outputs");
    }
    std::vector<std::pair<std::string, Value>> out;
    for (const auto& [name, ref] : body["outputs"].items()) {
      RN_ASSIGN_OR_RETURN(Value v,
                          Reference(body_scope, ref, absl::StrCat(where, ".outputs.", name)));
      out.emplace_back(name, v);
    }
    return out;
  }

  absl::Status CheckBodyKeys(const json& body, const std::string& where) {
    if (!body.is_object()) {
      return Error(where, "expected an object with nodes and outputs");
    }
    for (const auto& [key, unused] : body.items()) {
      if (key != "nodes" && key != "outputs") {
        return Error(absl::StrCat(where, ".", key), "unknown field (expected nodes, outputs)");
      }
    }
    return absl::OkStatus();
  }

  absl::Status LowerIf(const Scope& scope, Node* node) {
    const json& n = *node->value;
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"condition", "then", "else"}));
    const std::string cond_field = absl::StrCat(node->where, ".condition");
    if (!n.contains("condition")) {
      return Error(cond_field, "required");
    }
    RN_ASSIGN_OR_RETURN(const Value cond, Reference(scope, n["condition"], cond_field));
    if (cond.type != ShadeType::kFloat) {
      return Error(cond_field,
                   absl::StrCat("type mismatch: expected float, got ", TypeName(cond.type)));
    }
    for (const char* key : {"then", "else"}) {
      if (!n.contains(key)) {
        return Error(absl::StrCat(node->where, ".", key), "required");
      }
      RN_RETURN_IF_ERROR(CheckBodyKeys(n[key], absl::StrCat(node->where, ".", key)));
    }
    const int region = static_cast<int>(program_.regions.size());
    program_.regions.emplace_back();
    std::array<ShadeBlock, 2> blocks;
    std::array<Emitter, 2> emitters;
    std::array<std::vector<std::pair<std::string, Value>>, 2> outs;
    for (size_t b = 0; b < 2; ++b) {
      const char* key = b == 0 ? "then" : "else";
      const std::string where = absl::StrCat(node->where, ".", key);
      emitters[b] = Emitter{&blocks[b], scope.emitter, {}};
      Scope body;
      body.outer = &scope;
      body.emitter = &emitters[b];
      RN_RETURN_IF_ERROR(LowerBody(n[key], where, &body));
      RN_ASSIGN_OR_RETURN(outs[b], BodyOutputs(n[key], where, body));
    }
    // Both branches must define the same outputs with the same types.
    std::map<std::string, Value> other(outs[1].begin(), outs[1].end());
    if (other.size() != outs[0].size()) {
      return Error(node->where, "then and else must define the same outputs");
    }
    std::vector<std::array<int, 2>> results;
    for (const auto& [name, v] : outs[0]) {
      const auto it = other.find(name);
      if (it == other.end()) {
        return Error(absl::StrCat(node->where, ".else.outputs"),
                     absl::StrCat("missing output \"", name, "\" that then defines"));
      }
      if (it->second.type != v.type) {
        return Error(absl::StrCat(node->where, ".else.outputs.", name),
                     absl::StrCat("type mismatch: then gives ", TypeName(v.type), ", else ",
                                  TypeName(it->second.type)));
      }
      results.push_back({v.id, it->second.id});
    }
    const ShadeInstr& c = program_.instrs[static_cast<size_t>(cond.id)];
    if (c.op == ShadeOp::kConstant) {
      // Constant condition: the taken branch's code runs in place, the other is dropped.
      const int taken = c.imm[0] > 0.5f ? 0 : 1;
      for (int id : blocks[static_cast<size_t>(taken)]) {
        scope.emitter->block->push_back(id);
      }
      scope.emitter->table.merge(emitters[static_cast<size_t>(taken)].table);
      discarded_ += static_cast<int>(blocks[static_cast<size_t>(1 - taken)].size());
      result_.stats.folded += 1;
      for (size_t k = 0; k < outs[0].size(); ++k) {
        const int id = results[k][static_cast<size_t>(taken)];
        SetOutput(node, outs[0][k].first, {id, outs[0][k].second.type});
      }
      return absl::OkStatus();
    }
    ShadeRegion& r = program_.regions[static_cast<size_t>(region)];
    r.kind = ShadeRegion::Kind::kIf;
    r.blocks = {std::move(blocks[0]), std::move(blocks[1])};
    r.results = results;
    ShadeInstr instr;
    instr.op = ShadeOp::kIf;
    instr.args[0] = cond.id;
    instr.region = region;
    EmitRaw(*scope.emitter, instr);
    for (size_t k = 0; k < outs[0].size(); ++k) {
      ShadeInstr res;
      res.op = ShadeOp::kRegionResult;
      res.type = outs[0][k].second.type;
      res.region = region;
      res.imm[0] = static_cast<float>(k);
      SetOutput(node, outs[0][k].first, EmitRaw(*scope.emitter, res));
    }
    return absl::OkStatus();
  }

  absl::Status LowerFor(const Scope& scope, Node* node) {
    const json& n = *node->value;
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"count", "accumulators", "body"}));
    const std::string count_field = absl::StrCat(node->where, ".count");
    if (!n.contains("count")) {
      return Error(count_field, "required: the number of iterations (a constant)");
    }
    RN_ASSIGN_OR_RETURN(const Value count, Reference(scope, n["count"], count_field));
    const ShadeInstr& c = program_.instrs[static_cast<size_t>(count.id)];
    if (count.type != ShadeType::kFloat || c.op != ShadeOp::kConstant) {
      return Error(count_field,
                   absl::StrCat("unbounded loop: the count must fold to a constant (got a ",
                                TypeName(count.type), " computed at shading time)"));
    }
    const float iterations = c.imm[0];
    if (iterations != std::floor(iterations) || iterations < 0 ||
        iterations > static_cast<float>(options_.max_loop_count)) {
      return Error(count_field, absl::StrCat("expected an integer in [0, ", options_.max_loop_count,
                                             "], got ", iterations));
    }
    const std::string acc_field = absl::StrCat(node->where, ".accumulators");
    if (!n.contains("accumulators") || !n["accumulators"].is_object() ||
        n["accumulators"].empty()) {
      return Error(acc_field, "required: {name: initial value} for the values the loop carries");
    }
    if (!n.contains("body")) {
      return Error(absl::StrCat(node->where, ".body"), "required");
    }
    const std::string body_where = absl::StrCat(node->where, ".body");
    RN_RETURN_IF_ERROR(CheckBodyKeys(n["body"], body_where));
    std::vector<std::pair<std::string, Value>> inits;
    for (const auto& [name, ref] : n["accumulators"].items()) {
      if (name == "index") {
        return Error(absl::StrCat(acc_field, ".index"), "\"index\" names the iteration number");
      }
      RN_ASSIGN_OR_RETURN(Value v, Reference(scope, ref, absl::StrCat(acc_field, ".", name)));
      inits.emplace_back(name, v);
    }
    const int region = static_cast<int>(program_.regions.size());
    program_.regions.emplace_back();
    ShadeBlock block;
    Emitter emitter{&block, scope.emitter, {}};
    Scope body;
    body.outer = &scope;
    body.emitter = &emitter;
    ShadeInstr index;
    index.op = ShadeOp::kLoopIndex;
    index.region = region;
    body.names["index"] = EmitRaw(emitter, index);
    for (size_t k = 0; k < inits.size(); ++k) {
      ShadeInstr carried;
      carried.op = ShadeOp::kLoopCarried;
      carried.type = inits[k].second.type;
      carried.region = region;
      carried.imm[0] = static_cast<float>(k);
      body.names[inits[k].first] = EmitRaw(emitter, carried);
    }
    RN_RETURN_IF_ERROR(LowerBody(n["body"], body_where, &body));
    RN_ASSIGN_OR_RETURN(const auto outs, BodyOutputs(n["body"], body_where, body));
    std::map<std::string, Value> by_name(outs.begin(), outs.end());
    std::vector<std::array<int, 2>> results;
    for (const auto& [name, init] : inits) {
      const auto it = by_name.find(name);
      if (it == by_name.end()) {
        return Error(absl::StrCat(body_where, ".outputs"),
                     absl::StrCat("missing the next value of accumulator \"", name, "\""));
      }
      if (it->second.type != init.type) {
        return Error(absl::StrCat(body_where, ".outputs.", name),
                     absl::StrCat("type mismatch: the accumulator is ", TypeName(init.type),
                                  ", the body gives ", TypeName(it->second.type)));
      }
      results.push_back({init.id, it->second.id});
    }
    for (const auto& entry : by_name) {
      const std::string& name = entry.first;
      if (std::none_of(inits.begin(), inits.end(),
                       [&](const auto& i) { return i.first == name; })) {
        return Error(absl::StrCat(body_where, ".outputs.", name),
                     "not an accumulator (a body's outputs are its accumulators' next values)");
      }
    }
    if (iterations == 0) {
      discarded_ += static_cast<int>(block.size());
      result_.stats.folded += 1;
      for (const auto& [name, init] : inits) {
        SetOutput(node, name, init);
      }
      return absl::OkStatus();
    }
    ShadeRegion& r = program_.regions[static_cast<size_t>(region)];
    r.kind = ShadeRegion::Kind::kFor;
    r.blocks = {std::move(block)};
    r.results = results;
    r.count = static_cast<int>(iterations);
    ShadeInstr instr;
    instr.op = ShadeOp::kFor;
    instr.region = region;
    EmitRaw(*scope.emitter, instr);
    for (size_t k = 0; k < inits.size(); ++k) {
      ShadeInstr res;
      res.op = ShadeOp::kRegionResult;
      res.type = inits[k].second.type;
      res.region = region;
      res.imm[0] = static_cast<float>(k);
      SetOutput(node, inits[k].first, EmitRaw(*scope.emitter, res));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<ShadeType> ParseType(const json& t, const std::string& field) {
    if (t == "float") {
      return ShadeType::kFloat;
    }
    if (t == "vec2") {
      return ShadeType::kVec2;
    }
    if (t == "vec3" || t == "color") {
      return ShadeType::kVec3;
    }
    return Error(field, absl::StrCat("expected float, vec2, vec3 or color, got ", Show(t)));
  }

  // Instantiates compound block `name` with the given parameter values, its code going to
  // `emitter`; returns its outputs.
  absl::StatusOr<std::vector<std::pair<std::string, Value>>> Instantiate(
      const std::string& name,
      const std::map<std::string, Value>& params,
      Emitter* emitter,
      const std::string& caller) {
    if (std::find(block_stack_.begin(), block_stack_.end(), name) != block_stack_.end()) {
      std::vector<std::string> path = block_stack_;
      path.push_back(name);
      const auto start = std::find(path.begin(), path.end(), name);
      return Error(caller,
                   absl::StrCat("recursion: block ", absl::StrJoin(start, path.end(), " -> "),
                                " (blocks may nest but not call themselves)"));
    }
    if (block_stack_.size() >= kMaxBlockNesting) {
      return Error(caller, absl::StrCat("blocks nest more than ", kMaxBlockNesting,
                                        " calls deep (block ", Snippet(name), ")"));
    }
    const json& block = *options_.blocks->at(name);
    const std::string where = absl::StrCat(options_.blocks_where, ".", name);
    Scope body;
    body.emitter = emitter;
    body.names = params;
    block_stack_.push_back(name);
    absl::Status status = LowerBody(block, where, &body);
    absl::StatusOr<std::vector<std::pair<std::string, Value>>> outs =
        status.ok() ? BodyOutputs(block, where, body) : status;
    block_stack_.pop_back();
    called_.insert(name);
    return outs;
  }

  // The declared parameters of a block: {"name": "type"}.
  absl::StatusOr<std::vector<std::pair<std::string, ShadeType>>> BlockParams(
      const std::string& name) {
    const json& block = *options_.blocks->at(name);
    const std::string where = absl::StrCat(options_.blocks_where, ".", name);
    if (!block.is_object()) {
      return Error(where, "expected an object with inputs, nodes and outputs");
    }
    for (const auto& [key, unused] : block.items()) {
      if (key != "name" && key != "inputs" && key != "nodes" && key != "outputs") {
        return Error(absl::StrCat(where, ".", key),
                     "unknown field (expected name, inputs, nodes, outputs)");
      }
    }
    std::vector<std::pair<std::string, ShadeType>> params;
    if (block.contains("inputs")) {
      if (!block["inputs"].is_object()) {
        return Error(absl::StrCat(where, ".inputs"), "expected {name: type}");
      }
      for (const auto& [p, t] : block["inputs"].items()) {
        RN_ASSIGN_OR_RETURN(const ShadeType type, ParseType(t, absl::StrCat(where, ".inputs.", p)));
        params.emplace_back(p, type);
      }
    }
    return params;
  }

  absl::Status LowerCall(const Scope& scope, Node* node) {
    const json& n = *node->value;
    RN_RETURN_IF_ERROR(CheckKeys(*node, {"block", "inputs"}));
    const std::string block_field = absl::StrCat(node->where, ".block");
    if (!n.contains("block") || !n["block"].is_string()) {
      return Error(block_field, "required: the name of a shader block");
    }
    const std::string name = n["block"].get<std::string>();
    if (options_.blocks == nullptr || !options_.blocks->contains(name)) {
      return Error(block_field, absl::StrCat("no shader block named \"", name, "\""));
    }
    RN_ASSIGN_OR_RETURN(const auto params, BlockParams(name));
    std::vector<const char*> names;
    for (const auto& [p, unused] : params) {
      names.push_back(p.c_str());
    }
    RN_RETURN_IF_ERROR(CheckInputNames(*node, names));
    std::map<std::string, Value> values;
    for (const auto& [p, type] : params) {
      const std::string field = absl::StrCat(node->where, ".inputs.", p);
      RN_ASSIGN_OR_RETURN(Value v, Input(scope, *node, p.c_str()));
      RN_ASSIGN_OR_RETURN(v, Convert(*scope.emitter, v, type, field));
      values[p] = v;
    }
    RN_ASSIGN_OR_RETURN(const auto outs, Instantiate(name, values, scope.emitter, node->where));
    for (const auto& [o, v] : outs) {
      SetOutput(node, o, v);
    }
    return absl::OkStatus();
  }

  // Blocks no material calls are still checked, with opaque parameter values.
  absl::Status CheckUncalledBlocks() {
    if (options_.blocks == nullptr) {
      return absl::OkStatus();
    }
    for (const auto& [name, unused] : *options_.blocks) {
      if (called_.contains(name)) {
        continue;
      }
      RN_ASSIGN_OR_RETURN(const auto params, BlockParams(name));
      ShadeBlock scratch;
      Emitter emitter{&scratch, nullptr, {}};
      const int before = static_cast<int>(program_.instrs.size());
      std::map<std::string, Value> values;
      for (const auto& [p, type] : params) {
        ShadeInstr opaque;
        opaque.op = ShadeOp::kLoopCarried;  // stands for "some value of this type"
        opaque.type = type;
        opaque.region = -2;
        opaque.imm[0] = static_cast<float>(values.size());
        values[p] = EmitRaw(emitter, opaque);
      }
      RN_RETURN_IF_ERROR(
          Instantiate(name, values, &emitter, absl::StrCat(options_.blocks_where, ".", name))
              .status());
      discarded_ += static_cast<int>(program_.instrs.size()) - before;
    }
    return absl::OkStatus();
  }

  absl::StatusOr<Value> Convert(Emitter& e, Value v, ShadeType to, const std::string& field) {
    if (v.type == to) {
      return v;
    }
    if (v.type != ShadeType::kFloat) {
      return Error(
          field, absl::StrCat("type mismatch: expected ", TypeName(to), ", got ", TypeName(v.type),
                              " (only a float converts, by broadcasting)"));
    }
    ShadeInstr splat;
    splat.op = ShadeOp::kSplat;
    splat.type = to;
    splat.args[0] = v.id;
    return Emit(e, splat);
  }

  Value Constant(Emitter& e, ShadeType type, std::array<float, 3> v) {
    ShadeInstr c;
    c.op = ShadeOp::kConstant;
    c.type = type;
    c.imm = v;
    return Emit(e, c);
  }

  std::vector<uint32_t> Key(const ShadeInstr& in) const {
    std::vector<uint32_t> key = {static_cast<uint32_t>(in.op), static_cast<uint32_t>(in.type)};
    std::array<int, 3> args = in.args;
    if (IsCommutative(in.op)) {
      std::sort(args.begin(), args.begin() + 2);
    }
    for (int a : args) {
      key.push_back(static_cast<uint32_t>(a));
    }
    for (float f : in.imm) {
      uint32_t bits;
      std::memcpy(&bits, &f, sizeof bits);
      key.push_back(bits);
    }
    key.push_back(static_cast<uint32_t>(in.texture));
    key.push_back(static_cast<uint32_t>(in.region));
    return key;
  }

  // Appends without folding or CSE (control flow, loop variables).
  Value EmitRaw(Emitter& e, const ShadeInstr& instr) {
    const int id = static_cast<int>(program_.instrs.size());
    program_.instrs.push_back(instr);
    e.block->push_back(id);
    return {id, instr.type};
  }

  // Appends with constant folding and CSE by hash-consing.
  Value Emit(Emitter& e, ShadeInstr instr) {
    const bool pure = instr.op != ShadeOp::kConstant && instr.op != ShadeOp::kInput &&
                      instr.op != ShadeOp::kTexture;
    if (pure) {
      std::array<const float*, 3> args{nullptr, nullptr, nullptr};
      bool all_constant = true;
      int arg_width = 1;
      for (size_t i = 0; i < 3; ++i) {
        if (instr.args[i] < 0) {
          continue;
        }
        const ShadeInstr& a = program_.instrs[static_cast<size_t>(instr.args[i])];
        all_constant = all_constant && a.op == ShadeOp::kConstant;
        args[i] = a.imm.data();
        if (i == 0) {
          arg_width = Width(a.type);
        }
      }
      if (all_constant) {
        if (instr.op == ShadeOp::kSplat) {
          arg_width = Width(instr.type);
        }
        std::array<float, 3> out{0, 0, 0};
        shade_ops::Apply(instr.op, arg_width, instr.imm[0], args[0], args[1], args[2], out.data());
        for (int i = Width(instr.type); i < 3; ++i) {
          out[static_cast<size_t>(i)] = 0;
        }
        ++result_.stats.folded;
        return Constant(e, instr.type, out);
      }
    }
    const std::vector<uint32_t> key = Key(instr);
    for (const Emitter* s = &e; s != nullptr; s = s->parent) {
      if (const auto it = s->table.find(key); it != s->table.end()) {
        if (instr.op != ShadeOp::kConstant) {
          ++result_.stats.cse_hits;
        }
        return {it->second, instr.type};
      }
    }
    const Value v = EmitRaw(e, instr);
    e.table[key] = v.id;
    return v;
  }

  const ShadeCompileOptions& options_;
  ShadeProgram program_;
  ShadeCompileResult result_;
  std::vector<Node*> stack_;
  std::vector<std::string> block_stack_;
  std::set<std::string> called_;
  int discarded_ = 0;  // instructions dropped by folding regions, not by dead-code elimination
};

}  // namespace

const char* TypeName(ShadeType t) {
  switch (t) {
    case ShadeType::kFloat:
      return "float";
    case ShadeType::kVec2:
      return "vec2";
    case ShadeType::kVec3:
      return "vec3";
  }
  return "?";
}

const char* OutputName(ShadeOutput o) {
  return kOutputNames[static_cast<size_t>(o)];
}

ShadeType OutputType(ShadeOutput o) {
  return kOutputTypes[static_cast<size_t>(o)];
}

const char* OpName(ShadeOp op) {
  switch (op) {
    case ShadeOp::kConstant:
      return "constant";
    case ShadeOp::kInput:
      return "input";
    case ShadeOp::kSplat:
      return "splat";
    case ShadeOp::kTexture:
      return "texture";
    case ShadeOp::kIf:
      return "if";
    case ShadeOp::kFor:
      return "for";
    case ShadeOp::kRegionResult:
      return "result";
    case ShadeOp::kLoopIndex:
      return "index";
    case ShadeOp::kLoopCarried:
      return "carried";
    case ShadeOp::kCombine:
      return "combine";
    default:
      for (const OpSpec& s : Specs()) {
        if (s.op == op) {
          return s.name;
        }
      }
      return "?";
  }
}

bool ShadeProgram::ConstantOutput(ShadeOutput o, std::array<float, 3>* value) const {
  const int id = output(o);
  if (id < 0) {
    return false;
  }
  const ShadeInstr& in = instrs[static_cast<size_t>(id)];
  if (in.op != ShadeOp::kConstant) {
    return false;
  }
  if (value != nullptr) {
    *value = in.imm;
  }
  return true;
}

absl::StatusOr<ShadeCompileResult> CompileShadeGraph(const json& graph,
                                                     const ShadeCompileOptions& options) {
  return Compiler(options).Run(graph);
}

}  // namespace rendernode::renderer
