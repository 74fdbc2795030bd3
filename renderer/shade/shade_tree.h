// Shade trees (thesis §3.1.7-3.1.8): a material is a graph of typed nodes whose outputs drive the
// physically based BSDF. One compiler, several backends:
//   ShadeProgram   the checked, folded, CSE'd and dead-code-free IR (this file)
//   ShadeBytecode  a compact register bytecode interpreted per shading point (shade_vm.h)
//   EmitGlsl       GLSL 4.50 source for the rasteriser (shade_emit.h)
//   NativeShader   the same graph as C++, compiled to a shared library (shade_native.h)
//   StaticCost     weighted op and texture-fetch counts for the cost model
//
// The graph format (scene JSON, documented in scenes/README.md):
//   {"nodes": [{"id": "s", "op": "mul", "inputs": {"a": "uv", "b": 8}}, ...],
//    "outputs": {"base_color": "c", "roughness": 0.4}}
// An input is a reference: a node id ("s"), a named output of a node ("loop.acc"), a number or
// an array of 2 or 3 numbers. Region nodes (if, for) and compound blocks have bodies with their
// own nodes; a body sees the nodes of the scopes around it.
//
// Types are float, vec2 and vec3 (colours are vec3). The only implicit conversion is a float
// broadcast to vec2 or vec3 where one of those is expected; anything else is a located error.
#ifndef RENDERNODE_RENDERER_SHADE_SHADE_TREE_H_
#define RENDERNODE_RENDERER_SHADE_SHADE_TREE_H_

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <absl/status/statusor.h>
#include <nlohmann/json_fwd.hpp>

#include "renderer/core/math.h"
#include "renderer/scene/mip_texture.h"

namespace rendernode::renderer {

enum class ShadeType : uint8_t { kFloat = 1, kVec2 = 2, kVec3 = 3 };
inline int Width(ShadeType t) {
  return static_cast<int>(t);
}
const char* TypeName(ShadeType t);

// What a shading point offers the graph. `footprint` is the width of the pixel's footprint in
// texture space (uv units), for mip-map selection.
struct ShadeInputs {
  float u = 0, v = 0;
  Vec3 position{0, 0, 0};
  Vec3 normal{0, 0, 1};
  Vec3 view{0, 0, 1};  // toward the viewer
  float object_id = 0;
  float footprint = 0;
  // Unit world-space directions of increasing u and v in the surface (orthogonal to `normal`;
  // with `normal` the tangent frame of normal maps).
  Vec3 tangent{1, 0, 0};
  Vec3 bitangent{0, 1, 0};
};

// The BSDF inputs a graph drives. Unconnected outputs keep these defaults.
struct ShadeOutputs {
  Vec3 base_color{0.8f, 0.8f, 0.8f};
  float roughness = 0.5f;
  float metallic = 0;
  float ior = 1.5f;
  float transmission = 0;
  Vec3 emission{0, 0, 0};
  Vec3 normal{0, 0, 0};  // world-space shading normal; (0,0,0) = the surface's own
  float subsurface_depth = 0;
};

enum class ShadeOutput : uint8_t {
  kBaseColor,
  kRoughness,
  kMetallic,
  kIor,
  kTransmission,
  kEmission,
  kNormal,
  kSubsurfaceDepth,
  kCount
};
const char* OutputName(ShadeOutput o);
ShadeType OutputType(ShadeOutput o);

enum class ShadeInput : uint8_t {
  kUv,
  kPosition,
  kNormal,
  kView,
  kObjectId,
  kTangent,
  kBitangent,
  kCount
};

enum class ShadeOp : uint8_t {
  kConstant,
  kInput,  // imm[0] = ShadeInput
  kSplat,  // float -> vecN
  // Element-wise on a's type.
  kAdd,
  kSub,
  kMul,
  kDiv,
  kMin,
  kMax,
  kPow,  // pow(max(a, 0), b)
  kNeg,
  kAbs,
  kFloor,
  kFract,
  kSqrt,  // sqrt(max(a, 0))
  kSin,
  kCos,
  kExp,
  kMix,         // a + (b - a) * c
  kClamp,       // min(max(a, b), c)
  kSmoothstep,  // a, b: edges (float), c: x
  kSrgbToLinear,
  kLess,     // float: a < b ? 1 : 0
  kGreater,  // float: a > b ? 1 : 0
  // Vector.
  kDot,
  kCross,
  kNormalize,  // 0 for a zero vector
  kLength,
  kLuminance,  // Rec. 709 weights
  kComponent,  // imm[0] = index
  kCombine,    // vec2(a, b) or vec3(a, b, c)
  kTexture,    // a: vec2 uv; texture = index into textures; vec3 result
  // Structured control flow: region = index into ShadeProgram::regions.
  kIf,            // a: condition (true when > 0.5); no value of its own
  kFor,           // no value of its own
  kRegionResult,  // result imm[0] of region; defined after the region
  kLoopIndex,     // in a for body: the iteration number as a float
  kLoopCarried,   // in a for body: accumulator imm[0]'s value at the start of the iteration
};
const char* OpName(ShadeOp op);

struct ShadeInstr {
  ShadeOp op = ShadeOp::kConstant;
  ShadeType type = ShadeType::kFloat;
  std::array<int, 3> args{-1, -1, -1};  // value ids
  std::array<float, 3> imm{0, 0, 0};    // constant value, input, component or result index
  int region = -1;
  int texture = -1;
};

// An ordered list of instruction ids (a straight-line block; regions nest blocks).
using ShadeBlock = std::vector<int>;

struct ShadeRegion {
  enum class Kind : uint8_t { kIf, kFor } kind = Kind::kIf;
  // if: blocks[0] = then, blocks[1] = else; results[k] = {then value, else value}.
  // for: blocks[0] = body; results[k] = {initial value, value at the end of the body}; the body
  // reads the carried values through kLoopCarried instructions.
  std::vector<ShadeBlock> blocks;
  std::vector<std::array<int, 2>> results;
  int count = 0;  // for: iterations (a compile-time constant)
};

struct ShadeTextureRef {
  std::string file;  // the source image, resolved
  TextureColorSpace color = TextureColorSpace::kAuto;
};

// The compiled IR. Value ids index `instrs`; `body` holds the top-level schedule (topological
// order, regions nested). Immutable and shared between threads.
struct ShadeProgram {
  std::vector<ShadeInstr> instrs;
  ShadeBlock body;
  std::vector<ShadeRegion> regions;
  std::vector<ShadeTextureRef> textures;
  std::array<int, static_cast<size_t>(ShadeOutput::kCount)> outputs;  // value id or -1

  // Canonical listing: equal programs give equal text.
  std::string Dump() const;
  // The program as a graph in the scene format (one node per instruction), so that compiling it
  // again must give the same program.
  nlohmann::json ToGraph() const;
  // True if output o is connected and folded to a constant; then *value (if given) gets it.
  bool ConstantOutput(ShadeOutput o, std::array<float, 3>* value) const;
  int output(ShadeOutput o) const { return outputs[static_cast<size_t>(o)]; }
};

struct ShadeCompileStats {
  int nodes = 0;         // graph nodes, compound bodies counted per use
  int folded = 0;        // instructions replaced by constants
  int cse_hits = 0;      // subexpressions found already computed
  int dead_removed = 0;  // instructions no output needs
  int instructions = 0;  // left in the program
};

struct ShadeCompileResult {
  ShadeProgram program;
  std::vector<std::string> warnings;  // e.g. an output a backend cannot honour
  ShadeCompileStats stats;
};

// Compound blocks by name: {"inputs": {"name": "type", ...}, "nodes": [...], "outputs": {...}}.
using ShadeBlockLibrary = std::map<std::string, const nlohmann::json*>;

// Resolves a texture node's "file" (relative to the scene) to an absolute path, or an error.
class ShadeTextureResolver {
 public:
  virtual ~ShadeTextureResolver() = default;
  virtual absl::StatusOr<std::string> Resolve(const std::string& file) = 0;
};

// The default bound on one evaluation of a graph, in StaticCost's weighted operations: a loop
// of 1024 iterations over a body of ~100 operations. Beyond it, every shading point would cost
// more than thousands of rays.
inline constexpr double kMaxShadeCost = 1e5;

struct ShadeCompileOptions {
  std::string file;   // for error messages: the scene file
  std::string where;  // field path of the graph, e.g. materials[2].graph
  const ShadeBlockLibrary* blocks = nullptr;
  std::string blocks_where = "shader_blocks";
  ShadeTextureResolver* textures = nullptr;  // null: texture nodes resolve "file" as given
  int max_loop_count = 1024;
  // Bound on StaticCost of the compiled program (weighted operations per evaluation).
  double max_cost = kMaxShadeCost;
};

// INVALID_ARGUMENT with "file: where.nodes[i] ("id").field: what" on any error.
absl::StatusOr<ShadeCompileResult> CompileShadeGraph(const nlohmann::json& graph,
                                                     const ShadeCompileOptions& options);

// Weighted operation count of one evaluation (an if costs its condition and its dearer branch,
// a for its count times its body): arithmetic 1, transcendental 4, texture fetch
// kTextureFetchCost.
inline constexpr double kTextureFetchCost = 40;
double StaticCost(const ShadeProgram& program);
// Texture fetches per evaluation, counted like StaticCost.
double TextureFetches(const ShadeProgram& program);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_SHADE_TREE_H_
