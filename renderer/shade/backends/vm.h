// The CPU backend of the shade-tree compiler: a compact register bytecode interpreted once per
// shading point. Every IR value has its own register (no reuse, so no allocation pass); an if
// is a conditional jump, a for a counted loop with its accumulators in fixed registers.
#ifndef RENDERNODE_RENDERER_SHADE_BACKENDS_VM_H_
#define RENDERNODE_RENDERER_SHADE_BACKENDS_VM_H_

#include <cstdint>
#include <string>
#include <vector>

#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

// Texture lookups for a program's textures (by index into ShadeProgram::textures).
class ShadeTextureSampler {
 public:
  virtual ~ShadeTextureSampler() = default;
  // Linear RGB at (u, v) (v up, repeat wrap), filtered over a footprint `width` uv units wide.
  virtual Vec3 Sample(int texture, float u, float v, float width) const = 0;
};

// Inputs and outputs as flat float arrays (the native backend's calling convention).
// u v position normal view object_id footprint tangent bitangent
inline constexpr int kShadeInputFloats = 19;
inline constexpr int kShadeOutputFloats = 14;  // ShadeOutputs field order
void PackInputs(const ShadeInputs& in, float* out);
// Writes the floats of the outputs `program` connects into `outputs`.
void UnpackOutputs(const ShadeProgram& program, const float* in, ShadeOutputs* outputs);
// Offset of output o in the packed outputs.
int OutputOffset(ShadeOutput o);

class ShadeBytecode {
 public:
  explicit ShadeBytecode(const ShadeProgram& program);

  // Evaluates the graph; outputs the program does not drive are left as they are.
  void Eval(const ShadeInputs& inputs,
            const ShadeTextureSampler* textures,
            ShadeOutputs* outputs) const;

  size_t size() const { return code_.size(); }
  int registers() const { return static_cast<int>(initial_.size()); }
  std::string Disassemble() const;

 private:
  enum class Vm : uint8_t { kPure, kInput, kTexture, kMove, kJumpIfNot, kJump, kLoopTest, kStep };
  struct Code {
    Vm vm = Vm::kPure;
    ShadeOp op = ShadeOp::kAdd;
    uint8_t width = 1;  // argument width (pure ops), floats moved (kMove)
    uint16_t dst = 0, a = 0, b = 0, c = 0;
    float imm = 0;  // component index, input, loop count
    int32_t target = 0;
    bool has_b = false, has_c = false;
  };
  struct Output {
    ShadeOutput output;
    uint16_t reg;
  };
  void EmitBlock(const ShadeProgram& p, const ShadeBlock& block);
  uint16_t Reg(int value) const { return reg_[static_cast<size_t>(value)]; }
  void Move(uint16_t dst, uint16_t src, int width);

  std::vector<Code> code_;
  std::vector<float> initial_;  // register file at the start: constants, zeros elsewhere
  std::vector<uint16_t> reg_;   // IR value -> first register
  std::vector<Output> outputs_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_BACKENDS_VM_H_
