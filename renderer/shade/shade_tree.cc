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
#include "renderer/shade/shade_ops.h"

namespace rendernode::renderer {
using nlohmann::json;

namespace {

constexpr std::array<const char*, static_cast<size_t>(ShadeOutput::kCount)> kOutputNames = {
    "base_color",   "roughness", "metallic", "ior",
    "transmission", "emission",  "normal",   "subsurface_depth"};
constexpr std::array<ShadeType, static_cast<size_t>(ShadeOutput::kCount)> kOutputTypes = {
    ShadeType::kVec3,  ShadeType::kFloat, ShadeType::kFloat, ShadeType::kFloat,
    ShadeType::kFloat, ShadeType::kVec3,  ShadeType::kVec3,  ShadeType::kFloat};
constexpr std::array<const char*, static_cast<size_t>(ShadeInput::kCount)> kInputNames = {
    "uv", "position", "normal", "view", "object_id", "tangent", "bitangent"};
constexpr std::array<ShadeType, static_cast<size_t>(ShadeInput::kCount)> kInputTypes = {
    ShadeType::kVec2,  ShadeType::kVec3, ShadeType::kVec3, ShadeType::kVec3,
    ShadeType::kFloat, ShadeType::kVec3, ShadeType::kVec3};

// The bytecode addresses registers with 16 bits (with room for loop scratch registers).
constexpr int kMaxProgramFloats = 32768;

std::string Show(const json& value) {
  return ShowJson(value);
}

// How the inputs of a user-facing op are typed.
enum class Rule {
  kElementWise,  // every input has the result type T; floats broadcast to T
  kCompare,      // float inputs, float result
  kDot,          // two vectors of one type, float result
  kCross,        // vec3, vec3 -> vec3
  kVector,       // one vector -> the same type (normalize)
  kLength,       // one vector -> float
  kLuminance,    // vec3 -> float
  kComponent,    // one vector + "index" -> float
  kCombine,      // floats -> vec2 / vec3
};

struct OpSpec {
  const char* name;
  ShadeOp op;
  std::vector<const char*> inputs;
  Rule rule;
  // kElementWise: inputs that must be float (edges of smoothstep) are broadcast too; this lists
  // the ones whose own type may set T (the others must be float or T).
  std::vector<bool> sets_type;
};

const std::vector<OpSpec>& Specs() {
  static const std::vector<OpSpec> specs = [] {
    std::vector<OpSpec> s;
    auto binary = [&](const char* name, ShadeOp op) {
      s.push_back({name, op, {"a", "b"}, Rule::kElementWise, {true, true}});
    };
    auto unary = [&](const char* name, ShadeOp op) {
      s.push_back({name, op, {"x"}, Rule::kElementWise, {true}});
    };
    binary("add", ShadeOp::kAdd);
    binary("sub", ShadeOp::kSub);
    binary("mul", ShadeOp::kMul);
    binary("div", ShadeOp::kDiv);
    binary("min", ShadeOp::kMin);
    binary("max", ShadeOp::kMax);
    binary("pow", ShadeOp::kPow);
    unary("neg", ShadeOp::kNeg);
    unary("abs", ShadeOp::kAbs);
    unary("floor", ShadeOp::kFloor);
    unary("fract", ShadeOp::kFract);
    unary("sqrt", ShadeOp::kSqrt);
    unary("sin", ShadeOp::kSin);
    unary("cos", ShadeOp::kCos);
    unary("exp", ShadeOp::kExp);
    unary("srgb_to_linear", ShadeOp::kSrgbToLinear);
    s.push_back({"mix", ShadeOp::kMix, {"a", "b", "t"}, Rule::kElementWise, {true, true, false}});
    s.push_back(
        {"clamp", ShadeOp::kClamp, {"x", "lo", "hi"}, Rule::kElementWise, {true, false, false}});
    s.push_back({"smoothstep",
                 ShadeOp::kSmoothstep,
                 {"edge0", "edge1", "x"},
                 Rule::kElementWise,
                 {false, false, true}});
    s.push_back({"less", ShadeOp::kLess, {"a", "b"}, Rule::kCompare, {}});
    s.push_back({"greater", ShadeOp::kGreater, {"a", "b"}, Rule::kCompare, {}});
    s.push_back({"dot", ShadeOp::kDot, {"a", "b"}, Rule::kDot, {}});
    s.push_back({"cross", ShadeOp::kCross, {"a", "b"}, Rule::kCross, {}});
    s.push_back({"normalize", ShadeOp::kNormalize, {"x"}, Rule::kVector, {}});
    s.push_back({"length", ShadeOp::kLength, {"x"}, Rule::kLength, {}});
    s.push_back({"luminance", ShadeOp::kLuminance, {"color"}, Rule::kLuminance, {}});
    s.push_back({"component", ShadeOp::kComponent, {"x"}, Rule::kComponent, {}});
    s.push_back({"vec2", ShadeOp::kCombine, {"x", "y"}, Rule::kCombine, {}});
    s.push_back({"vec3", ShadeOp::kCombine, {"x", "y", "z"}, Rule::kCombine, {}});
    return s;
  }();
  return specs;
}

const OpSpec* FindSpec(const std::string& name) {
  for (const OpSpec& s : Specs()) {
    if (name == s.name) {
      return &s;
    }
  }
  return nullptr;
}

std::string KnownOps() {
  std::vector<std::string> names = {"constant",  "uv",      "position",  "normal",  "view",
                                    "object_id", "tangent", "bitangent", "texture", "if",
                                    "for",       "block",   "splat"};
  for (const OpSpec& s : Specs()) {
    names.push_back(s.name);
  }
  return absl::StrJoin(names, ", ");
}

bool IsCommutative(ShadeOp op) {
  return op == ShadeOp::kAdd || op == ShadeOp::kMul || op == ShadeOp::kMin || op == ShadeOp::kMax ||
         op == ShadeOp::kDot;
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

double BlockCost(const ShadeProgram& p, const ShadeBlock& b, bool fetches_only);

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
    EliminateDeadCode();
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
    if (const double cost = BlockCost(program_, program_.body, false); cost > options_.max_cost) {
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
    Emitter& e = *scope.emitter;
    if (op == "constant") {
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
    if (const auto it = std::find(kInputNames.begin(), kInputNames.end(), op);
        it != kInputNames.end()) {
      RN_RETURN_IF_ERROR(CheckKeys(*node, {}));
      const auto i = static_cast<size_t>(it - kInputNames.begin());
      ShadeInstr instr;
      instr.op = ShadeOp::kInput;
      instr.type = kInputTypes[i];
      instr.imm[0] = static_cast<float>(i);
      SetOutput(node, "value", Emit(e, instr));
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
      // An explicit broadcast (what the compiler inserts where a float meets a vector).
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
    auto field = [&](size_t i) { return absl::StrCat(node->where, ".inputs.", spec->inputs[i]); };
    auto expect = [&](size_t i, std::initializer_list<ShadeType> types,
                      const std::string& what) -> absl::Status {
      if (std::find(types.begin(), types.end(), args[i].type) == types.end()) {
        return Error(field(i), absl::StrCat("type mismatch: expected ", what, ", got ",
                                            TypeName(args[i].type)));
      }
      return absl::OkStatus();
    };
    ShadeInstr instr;
    instr.op = spec->op;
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
              absl::StrCat(node->where, ".index"),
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
    for (size_t i = 0; i < args.size(); ++i) {
      instr.args[i] = args[i].id;
    }
    SetOutput(node, "value", Emit(e, instr));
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

  // Keeps only what the outputs need and renumbers in schedule order.
  void EliminateDeadCode() {
    ShadeProgram& p = program_;
    std::vector<bool> live(p.instrs.size(), false);
    // Per region, which results are needed.
    std::vector<std::vector<bool>> live_results(p.regions.size());
    for (size_t r = 0; r < p.regions.size(); ++r) {
      live_results[r].assign(p.regions[r].results.size(), false);
    }
    std::vector<int> work;
    auto mark = [&](int id) {
      if (id >= 0 && !live[static_cast<size_t>(id)]) {
        live[static_cast<size_t>(id)] = true;
        work.push_back(id);
      }
    };
    for (int id : p.outputs) {
      mark(id);
    }
    auto need_result = [&](int region, size_t k) {
      auto& lr = live_results[static_cast<size_t>(region)];
      if (lr[k]) {
        return;
      }
      lr[k] = true;
      const ShadeRegion& r = p.regions[static_cast<size_t>(region)];
      mark(r.results[k][0]);
      mark(r.results[k][1]);
    };
    // The kIf/kFor instruction of each region, found from the schedule.
    std::vector<int> region_instr(p.regions.size(), -1);
    std::function<void(const ShadeBlock&)> find = [&](const ShadeBlock& b) {
      for (int id : b) {
        const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
        if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
          region_instr[static_cast<size_t>(in.region)] = id;
          for (const ShadeBlock& inner : p.regions[static_cast<size_t>(in.region)].blocks) {
            find(inner);
          }
        }
      }
    };
    find(p.body);
    while (!work.empty()) {
      const int id = work.back();
      work.pop_back();
      const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
      for (int a : in.args) {
        mark(a);
      }
      if (in.op == ShadeOp::kRegionResult || in.op == ShadeOp::kLoopCarried) {
        need_result(in.region, static_cast<size_t>(in.imm[0]));
        mark(region_instr[static_cast<size_t>(in.region)]);
      }
      if (in.op == ShadeOp::kLoopIndex) {
        mark(region_instr[static_cast<size_t>(in.region)]);
      }
    }
    // Rebuild in schedule order.
    ShadeProgram out;
    out.textures.clear();
    std::vector<int> new_id(p.instrs.size(), -1);
    std::vector<int> new_texture(p.textures.size(), -1);
    std::vector<int> new_region(p.regions.size(), -1);
    std::vector<std::vector<int>> new_result(p.regions.size());
    std::function<ShadeBlock(const ShadeBlock&)> rebuild = [&](const ShadeBlock& b) {
      ShadeBlock nb;
      for (int id : b) {
        if (!live[static_cast<size_t>(id)]) {
          continue;
        }
        ShadeInstr in = p.instrs[static_cast<size_t>(id)];
        for (int& a : in.args) {
          if (a >= 0) {
            a = new_id[static_cast<size_t>(a)];
          }
        }
        if (in.texture >= 0) {
          int& t = new_texture[static_cast<size_t>(in.texture)];
          if (t < 0) {
            t = static_cast<int>(out.textures.size());
            out.textures.push_back(p.textures[static_cast<size_t>(in.texture)]);
          }
          in.texture = t;
        }
        if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
          const auto r = static_cast<size_t>(in.region);
          new_region[r] = static_cast<int>(out.regions.size());
          out.regions.emplace_back();
          auto& map = new_result[r];
          map.assign(p.regions[r].results.size(), -1);
          int next = 0;
          for (size_t k = 0; k < map.size(); ++k) {
            if (live_results[r][k]) {
              map[k] = next++;
            }
          }
        }
        if (in.region >= 0) {
          const auto r = static_cast<size_t>(in.region);
          if (in.op == ShadeOp::kRegionResult || in.op == ShadeOp::kLoopCarried) {
            in.imm[0] = static_cast<float>(new_result[r][static_cast<size_t>(in.imm[0])]);
          }
          in.region = new_region[r];
        }
        // Loop-carried values are defined before the body runs, so the body's results may refer
        // to them; everything else is defined where it stands.
        new_id[static_cast<size_t>(id)] = static_cast<int>(out.instrs.size());
        out.instrs.push_back(in);
        nb.push_back(new_id[static_cast<size_t>(id)]);
        if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
          const auto r = static_cast<size_t>(p.instrs[static_cast<size_t>(id)].region);
          const ShadeRegion& old = p.regions[r];
          ShadeRegion nr;
          nr.kind = old.kind;
          nr.count = old.count;
          // An if's condition and a for's initial values come before the region; its results
          // are defined in the blocks.
          for (const ShadeBlock& inner : old.blocks) {
            nr.blocks.push_back(rebuild(inner));
          }
          for (size_t k = 0; k < old.results.size(); ++k) {
            if (live_results[r][k]) {
              nr.results.push_back({new_id[static_cast<size_t>(old.results[k][0])],
                                    new_id[static_cast<size_t>(old.results[k][1])]});
            }
          }
          out.regions[static_cast<size_t>(new_region[r])] = std::move(nr);
        }
      }
      return nb;
    };
    out.body = rebuild(p.body);
    for (size_t o = 0; o < p.outputs.size(); ++o) {
      out.outputs[o] = p.outputs[o] >= 0 ? new_id[static_cast<size_t>(p.outputs[o])] : -1;
    }
    program_ = std::move(out);
  }

  const ShadeCompileOptions& options_;
  ShadeProgram program_;
  ShadeCompileResult result_;
  std::vector<Node*> stack_;
  std::vector<std::string> block_stack_;
  std::set<std::string> called_;
  int discarded_ = 0;  // instructions dropped by folding regions, not by dead-code elimination
};

// --- Listing and graph form -----------------------------------------------------------------

std::string Imm(const ShadeInstr& in) {
  std::vector<std::string> parts;
  for (int i = 0; i < Width(in.type); ++i) {
    parts.push_back(absl::StrCat(in.imm[static_cast<size_t>(i)]));
  }
  return absl::StrJoin(parts, " ");
}

void DumpBlock(const ShadeProgram& p, const ShadeBlock& b, int depth, std::string* out) {
  const std::string indent(static_cast<size_t>(2 * depth), ' ');
  for (int id : b) {
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    absl::StrAppend(out, indent, "%", id, " = ", OpName(in.op), " ", TypeName(in.type));
    for (int a : in.args) {
      if (a >= 0) {
        absl::StrAppend(out, " %", a);
      }
    }
    switch (in.op) {
      case ShadeOp::kConstant:
        absl::StrAppend(out, " ", Imm(in));
        break;
      case ShadeOp::kInput:
        absl::StrAppend(out, " ", kInputNames[static_cast<size_t>(in.imm[0])]);
        break;
      case ShadeOp::kComponent:
      case ShadeOp::kRegionResult:
      case ShadeOp::kLoopCarried:
        absl::StrAppend(out, " #", in.imm[0]);
        break;
      case ShadeOp::kTexture:
        absl::StrAppend(out, " ", p.textures[static_cast<size_t>(in.texture)].file, " ",
                        ColorSpaceName(p.textures[static_cast<size_t>(in.texture)].color));
        break;
      default:
        break;
    }
    if (in.region >= 0) {
      absl::StrAppend(out, " region ", in.region);
    }
    absl::StrAppend(out, "\n");
    if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
      const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
      if (in.op == ShadeOp::kFor) {
        absl::StrAppend(out, indent, "  count ", r.count, "\n");
      }
      for (size_t k = 0; k < r.blocks.size(); ++k) {
        absl::StrAppend(out, indent, k == 0 ? "  {\n" : "  } else {\n");
        DumpBlock(p, r.blocks[k], depth + 2, out);
      }
      absl::StrAppend(out, indent, "  }\n");
      for (size_t k = 0; k < r.results.size(); ++k) {
        absl::StrAppend(out, indent, "  result #", k, " = %", r.results[k][0], " %",
                        r.results[k][1], "\n");
      }
    }
  }
}

std::string Ref(int id) {
  return absl::StrCat("v", id);
}

std::string ResultName(size_t k) {
  return absl::StrFormat("r%03d", k);
}

// `names`: how values that are not nodes of their own are referred to (region results, loop
// variables); a body gets a copy, so its names do not leak out.
json BlockToGraph(const ShadeProgram& p, const ShadeBlock& b, std::map<int, std::string>* names) {
  json nodes = json::array();
  auto ref = [&](int id) -> json {
    if (const auto it = names->find(id); it != names->end()) {
      return it->second;
    }
    return Ref(id);
  };
  for (int id : b) {
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    json n = {{"id", Ref(id)}};
    switch (in.op) {
      case ShadeOp::kLoopIndex:
      case ShadeOp::kLoopCarried:
      case ShadeOp::kRegionResult:
        continue;  // named through `names`
      case ShadeOp::kConstant: {
        n["op"] = "constant";
        if (in.type == ShadeType::kFloat) {
          n["value"] = in.imm[0];
        } else {
          json v = json::array();
          for (int i = 0; i < Width(in.type); ++i) {
            v.push_back(in.imm[static_cast<size_t>(i)]);
          }
          n["value"] = v;
        }
        break;
      }
      case ShadeOp::kInput:
        n["op"] = kInputNames[static_cast<size_t>(in.imm[0])];
        break;
      case ShadeOp::kSplat:
        n["op"] = "splat";
        n["type"] = TypeName(in.type);
        n["inputs"] = {{"x", ref(in.args[0])}};
        break;
      case ShadeOp::kTexture: {
        const ShadeTextureRef& t = p.textures[static_cast<size_t>(in.texture)];
        n["op"] = "texture";
        n["file"] = t.file;
        n["colorspace"] = ColorSpaceName(t.color);
        n["inputs"] = {{"uv", ref(in.args[0])}};
        break;
      }
      case ShadeOp::kComponent:
        n["op"] = "component";
        n["index"] = static_cast<int>(in.imm[0]);
        n["inputs"] = {{"x", ref(in.args[0])}};
        break;
      case ShadeOp::kIf:
      case ShadeOp::kFor: {
        const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
        std::map<int, std::string> inner = *names;
        for (size_t k = 0; k < p.instrs.size(); ++k) {
          const ShadeInstr& x = p.instrs[k];
          if (x.region != in.region) {
            continue;
          }
          const auto slot = static_cast<size_t>(x.imm[0]);
          if (x.op == ShadeOp::kLoopCarried) {
            inner[static_cast<int>(k)] = ResultName(slot);
          } else if (x.op == ShadeOp::kLoopIndex) {
            inner[static_cast<int>(k)] = "index";
          }
        }
        auto body = [&](size_t block, size_t side) {
          std::map<int, std::string> scope = inner;
          json g = BlockToGraph(p, r.blocks[block], &scope);
          json outs = json::object();
          for (size_t k = 0; k < r.results.size(); ++k) {
            const int v = r.results[k][side];
            outs[ResultName(k)] = scope.contains(v) ? json(scope.at(v)) : json(Ref(v));
          }
          g["outputs"] = outs;
          return g;
        };
        if (in.op == ShadeOp::kIf) {
          n["op"] = "if";
          n["condition"] = ref(in.args[0]);
          n["then"] = body(0, 0);
          n["else"] = body(1, 1);
        } else {
          n["op"] = "for";
          n["count"] = r.count;
          json acc = json::object();
          for (size_t k = 0; k < r.results.size(); ++k) {
            acc[ResultName(k)] = ref(r.results[k][0]);
          }
          n["accumulators"] = acc;
          n["body"] = body(0, 1);
        }
        // Later references to the results are "vN.rK".
        for (size_t k = 0; k < p.instrs.size(); ++k) {
          const ShadeInstr& x = p.instrs[k];
          if (x.region == in.region && x.op == ShadeOp::kRegionResult) {
            (*names)[static_cast<int>(k)] =
                absl::StrCat(Ref(id), ".", ResultName(static_cast<size_t>(x.imm[0])));
          }
        }
        break;
      }
      case ShadeOp::kCombine:
        n["op"] = in.type == ShadeType::kVec2 ? "vec2" : "vec3";
        [[fallthrough]];
      default: {
        const OpSpec* spec = nullptr;
        for (const OpSpec& s : Specs()) {
          if (s.op == in.op && (in.op != ShadeOp::kCombine || n["op"] == s.name)) {
            spec = &s;
            break;
          }
        }
        n["op"] = spec->name;
        json inputs = json::object();
        for (size_t i = 0; i < spec->inputs.size(); ++i) {
          inputs[spec->inputs[i]] = ref(in.args[i]);
        }
        n["inputs"] = inputs;
        break;
      }
    }
    nodes.push_back(n);
  }
  return {{"nodes", nodes}};
}

double BlockCost(const ShadeProgram& p, const ShadeBlock& b, bool fetches_only) {
  double cost = 0;
  for (int id : b) {
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    switch (in.op) {
      case ShadeOp::kConstant:
      case ShadeOp::kInput:
      case ShadeOp::kRegionResult:
      case ShadeOp::kLoopIndex:
      case ShadeOp::kLoopCarried:
        break;
      case ShadeOp::kTexture:
        cost += fetches_only ? 1 : kTextureFetchCost;
        break;
      case ShadeOp::kIf: {
        const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
        cost += (fetches_only ? 0 : 1) + std::max(BlockCost(p, r.blocks[0], fetches_only),
                                                  BlockCost(p, r.blocks[1], fetches_only));
        break;
      }
      case ShadeOp::kFor: {
        const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
        cost += r.count * ((fetches_only ? 0 : 1) + BlockCost(p, r.blocks[0], fetches_only));
        break;
      }
      case ShadeOp::kPow:
      case ShadeOp::kSqrt:
      case ShadeOp::kSin:
      case ShadeOp::kCos:
      case ShadeOp::kExp:
      case ShadeOp::kNormalize:
      case ShadeOp::kLength:
      case ShadeOp::kSrgbToLinear:
        cost += fetches_only ? 0 : 4;
        break;
      default:
        cost += fetches_only ? 0 : 1;
        break;
    }
  }
  return cost;
}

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

std::string ShadeProgram::Dump() const {
  std::string out;
  DumpBlock(*this, body, 0, &out);
  for (size_t o = 0; o < outputs.size(); ++o) {
    if (outputs[o] >= 0) {
      absl::StrAppend(&out, kOutputNames[o], " = %", outputs[o], "\n");
    }
  }
  return out;
}

json ShadeProgram::ToGraph() const {
  std::map<int, std::string> names;
  json g = BlockToGraph(*this, body, &names);
  json outs = json::object();
  for (size_t o = 0; o < outputs.size(); ++o) {
    if (outputs[o] >= 0) {
      outs[kOutputNames[o]] = names.contains(outputs[o]) ? names.at(outputs[o]) : Ref(outputs[o]);
    }
  }
  g["outputs"] = outs;
  return g;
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

double StaticCost(const ShadeProgram& program) {
  return BlockCost(program, program.body, false);
}

double TextureFetches(const ShadeProgram& program) {
  return BlockCost(program, program.body, true);
}

}  // namespace rendernode::renderer
