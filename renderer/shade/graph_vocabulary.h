// The vocabulary of shade-tree graphs shared by the compiler's passes and the printer: the
// names and types of a graph's inputs and outputs, and the table of user-facing ops with their
// typing rules. Internal to the shade target.
#ifndef RENDERNODE_RENDERER_SHADE_GRAPH_VOCABULARY_H_
#define RENDERNODE_RENDERER_SHADE_GRAPH_VOCABULARY_H_

#include <array>
#include <string>
#include <vector>

#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

inline constexpr std::array<const char*, static_cast<size_t>(ShadeOutput::kCount)> kOutputNames = {
    "base_color",   "roughness", "metallic", "ior",
    "transmission", "emission",  "normal",   "subsurface_depth"};
inline constexpr std::array<ShadeType, static_cast<size_t>(ShadeOutput::kCount)> kOutputTypes = {
    ShadeType::kVec3,  ShadeType::kFloat, ShadeType::kFloat, ShadeType::kFloat,
    ShadeType::kFloat, ShadeType::kVec3,  ShadeType::kVec3,  ShadeType::kFloat};
inline constexpr std::array<const char*, static_cast<size_t>(ShadeInput::kCount)> kInputNames = {
    "uv", "position", "normal", "view", "object_id", "tangent", "bitangent"};
inline constexpr std::array<ShadeType, static_cast<size_t>(ShadeInput::kCount)> kInputTypes = {
    ShadeType::kVec2,  ShadeType::kVec3, ShadeType::kVec3, ShadeType::kVec3,
    ShadeType::kFloat, ShadeType::kVec3, ShadeType::kVec3};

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

// Every user-facing op of the table, in the order the documentation lists them.
const std::vector<OpSpec>& Specs();
// The op named `name`, or null.
const OpSpec* FindSpec(const std::string& name);
// Every op name a graph may use, comma-separated (for error messages).
std::string KnownOps();
// Whether the op's two operands may be swapped (CSE canonicalises their order).
bool IsCommutative(ShadeOp op);

// The compiler's last pass: keeps only what the outputs need and renumbers the instructions in
// schedule order (dead_code.cc).
void EliminateDeadCode(ShadeProgram* program);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_GRAPH_VOCABULARY_H_
