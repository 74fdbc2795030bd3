#include "renderer/shade/graph_vocabulary.h"

#include <absl/strings/str_join.h>

namespace rendernode::renderer {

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

}  // namespace rendernode::renderer
