#include "renderer/shade/backends/vm.h"

#include <cstring>
#include <map>

#include <absl/strings/str_cat.h>

#include "renderer/shade/shade_ops.h"

namespace rendernode::renderer {
namespace {

constexpr std::array<int, static_cast<size_t>(ShadeOutput::kCount)> kOutputOffsets = {0, 3, 4,  5,
                                                                                      6, 7, 10, 13};

// Registers of a small program live on the stack.
constexpr size_t kStackRegisters = 256;

}  // namespace

int OutputOffset(ShadeOutput o) {
  return kOutputOffsets[static_cast<size_t>(o)];
}

void PackInputs(const ShadeInputs& in, float* out) {
  const float values[kShadeInputFloats] = {
      in.u,         in.v,           in.position.x,  in.position.y, in.position.z,
      in.normal.x,  in.normal.y,    in.normal.z,    in.view.x,     in.view.y,
      in.view.z,    in.object_id,   in.footprint,   in.tangent.x,  in.tangent.y,
      in.tangent.z, in.bitangent.x, in.bitangent.y, in.bitangent.z};
  std::memcpy(out, values, sizeof values);
}

void UnpackOutputs(const ShadeProgram& program, const float* in, ShadeOutputs* out) {
  auto vec = [&](ShadeOutput o) {
    const float* f = in + OutputOffset(o);
    return Vec3(f[0], f[1], f[2]);
  };
  auto connected = [&](ShadeOutput o) { return program.output(o) >= 0; };
  if (connected(ShadeOutput::kBaseColor)) {
    out->base_color = vec(ShadeOutput::kBaseColor);
  }
  if (connected(ShadeOutput::kRoughness)) {
    out->roughness = in[OutputOffset(ShadeOutput::kRoughness)];
  }
  if (connected(ShadeOutput::kMetallic)) {
    out->metallic = in[OutputOffset(ShadeOutput::kMetallic)];
  }
  if (connected(ShadeOutput::kIor)) {
    out->ior = in[OutputOffset(ShadeOutput::kIor)];
  }
  if (connected(ShadeOutput::kTransmission)) {
    out->transmission = in[OutputOffset(ShadeOutput::kTransmission)];
  }
  if (connected(ShadeOutput::kEmission)) {
    out->emission = vec(ShadeOutput::kEmission);
  }
  if (connected(ShadeOutput::kNormal)) {
    out->normal = vec(ShadeOutput::kNormal);
  }
  if (connected(ShadeOutput::kSubsurfaceDepth)) {
    out->subsurface_depth = in[OutputOffset(ShadeOutput::kSubsurfaceDepth)];
  }
}

ShadeBytecode::ShadeBytecode(const ShadeProgram& p) {
  // One register range per value; a for's accumulator k shares one range between its
  // loop-carried value in the body and its result after the loop.
  reg_.assign(p.instrs.size(), 0);
  std::map<std::pair<int, int>, uint16_t> carried;
  size_t next = 0;
  auto allocate = [&](int width) {
    const auto r = static_cast<uint16_t>(next);
    next += static_cast<size_t>(width);
    return r;
  };
  for (size_t i = 0; i < p.instrs.size(); ++i) {
    const ShadeInstr& in = p.instrs[i];
    if (in.op == ShadeOp::kIf || in.op == ShadeOp::kFor) {
      continue;
    }
    const bool loop_value =
        in.op == ShadeOp::kLoopCarried ||
        (in.op == ShadeOp::kRegionResult &&
         p.regions[static_cast<size_t>(in.region)].kind == ShadeRegion::Kind::kFor);
    if (loop_value) {
      const auto key = std::make_pair(in.region, static_cast<int>(in.imm[0]));
      if (!carried.contains(key)) {
        carried[key] = allocate(Width(in.type));
      }
      reg_[i] = carried[key];
    } else {
      reg_[i] = allocate(Width(in.type));
    }
  }
  initial_.assign(next, 0.0f);
  for (size_t i = 0; i < p.instrs.size(); ++i) {
    const ShadeInstr& in = p.instrs[i];
    if (in.op == ShadeOp::kConstant) {
      for (int k = 0; k < Width(in.type); ++k) {
        initial_[reg_[i] + static_cast<size_t>(k)] = in.imm[static_cast<size_t>(k)];
      }
    }
  }
  EmitBlock(p, p.body);
  for (size_t o = 0; o < p.outputs.size(); ++o) {
    if (p.outputs[o] >= 0) {
      outputs_.push_back({static_cast<ShadeOutput>(o), Reg(p.outputs[o])});
    }
  }
}

void ShadeBytecode::Move(uint16_t dst, uint16_t src, int width) {
  if (dst == src) {
    return;
  }
  Code c;
  c.vm = Vm::kMove;
  c.dst = dst;
  c.a = src;
  c.width = static_cast<uint8_t>(width);
  code_.push_back(c);
}

void ShadeBytecode::EmitBlock(const ShadeProgram& p, const ShadeBlock& block) {
  for (int id : block) {
    const ShadeInstr& in = p.instrs[static_cast<size_t>(id)];
    switch (in.op) {
      case ShadeOp::kConstant:
      case ShadeOp::kRegionResult:
      case ShadeOp::kLoopCarried:
      case ShadeOp::kLoopIndex:
        break;  // constants are preloaded; the others are written by their region's code
      case ShadeOp::kInput: {
        Code c;
        c.vm = Vm::kInput;
        c.dst = Reg(id);
        c.imm = in.imm[0];
        code_.push_back(c);
        break;
      }
      case ShadeOp::kTexture: {
        Code c;
        c.vm = Vm::kTexture;
        c.dst = Reg(id);
        c.a = Reg(in.args[0]);
        c.imm = static_cast<float>(in.texture);
        code_.push_back(c);
        break;
      }
      case ShadeOp::kIf: {
        const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
        std::vector<std::pair<uint16_t, int>> results;  // register, width
        for (size_t k = 0; k < p.instrs.size(); ++k) {
          const ShadeInstr& x = p.instrs[k];
          if (x.op == ShadeOp::kRegionResult && x.region == in.region) {
            results.resize(std::max(results.size(), static_cast<size_t>(x.imm[0]) + 1));
            results[static_cast<size_t>(x.imm[0])] = {reg_[k], Width(x.type)};
          }
        }
        Code test;
        test.vm = Vm::kJumpIfNot;
        test.a = Reg(in.args[0]);
        const size_t test_at = code_.size();
        code_.push_back(test);
        EmitBlock(p, r.blocks[0]);
        for (size_t k = 0; k < results.size(); ++k) {
          Move(results[k].first, Reg(r.results[k][0]), results[k].second);
        }
        Code jump;
        jump.vm = Vm::kJump;
        const size_t jump_at = code_.size();
        code_.push_back(jump);
        code_[test_at].target = static_cast<int32_t>(code_.size());
        EmitBlock(p, r.blocks[1]);
        for (size_t k = 0; k < results.size(); ++k) {
          Move(results[k].first, Reg(r.results[k][1]), results[k].second);
        }
        code_[jump_at].target = static_cast<int32_t>(code_.size());
        break;
      }
      case ShadeOp::kFor: {
        const ShadeRegion& r = p.regions[static_cast<size_t>(in.region)];
        std::vector<std::pair<uint16_t, int>> acc(r.results.size());
        int index = -1;
        for (size_t k = 0; k < p.instrs.size(); ++k) {
          const ShadeInstr& x = p.instrs[k];
          if (x.region != in.region) {
            continue;
          }
          if (x.op == ShadeOp::kRegionResult || x.op == ShadeOp::kLoopCarried) {
            acc[static_cast<size_t>(x.imm[0])] = {reg_[k], Width(x.type)};
          } else if (x.op == ShadeOp::kLoopIndex) {
            index = static_cast<int>(k);
          }
        }
        for (size_t k = 0; k < acc.size(); ++k) {
          Move(acc[k].first, Reg(r.results[k][0]), acc[k].second);
        }
        // The index register counts iterations (a float: exact far beyond the bound).
        const uint16_t counter = index >= 0 ? Reg(index) : static_cast<uint16_t>(initial_.size());
        if (index < 0) {
          initial_.push_back(0);
        }
        Code zero;
        zero.vm = Vm::kStep;
        zero.dst = counter;
        zero.imm = 0;  // set
        code_.push_back(zero);
        Code test;
        test.vm = Vm::kLoopTest;
        test.a = counter;
        test.imm = static_cast<float>(r.count);
        const size_t test_at = code_.size();
        code_.push_back(test);
        EmitBlock(p, r.blocks[0]);
        // Parallel copy of the next values into the accumulators, through scratch registers
        // when a next value is itself an accumulator.
        bool reads_carried = false;
        for (const auto& res : r.results) {
          const ShadeInstr& x = p.instrs[static_cast<size_t>(res[1])];
          reads_carried = reads_carried || (x.op == ShadeOp::kLoopCarried && x.region == in.region);
        }
        std::vector<uint16_t> scratch;
        for (size_t k = 0; k < acc.size(); ++k) {
          if (reads_carried) {
            scratch.push_back(static_cast<uint16_t>(initial_.size()));
            initial_.resize(initial_.size() + static_cast<size_t>(acc[k].second), 0.0f);
            Move(scratch.back(), Reg(r.results[k][1]), acc[k].second);
          } else {
            Move(acc[k].first, Reg(r.results[k][1]), acc[k].second);
          }
        }
        for (size_t k = 0; k < scratch.size(); ++k) {
          Move(acc[k].first, scratch[k], acc[k].second);
        }
        Code step;
        step.vm = Vm::kStep;
        step.dst = counter;
        step.imm = 1;  // increment
        code_.push_back(step);
        Code back;
        back.vm = Vm::kJump;
        back.target = static_cast<int32_t>(test_at);
        code_.push_back(back);
        code_[test_at].target = static_cast<int32_t>(code_.size());
        break;
      }
      default: {
        Code c;
        c.vm = Vm::kPure;
        c.op = in.op;
        c.dst = Reg(id);
        c.a = Reg(in.args[0]);
        c.width = static_cast<uint8_t>(Width(
            in.op == ShadeOp::kSplat ? in.type : p.instrs[static_cast<size_t>(in.args[0])].type));
        c.has_b = in.args[1] >= 0;
        c.has_c = in.args[2] >= 0;
        c.b = c.has_b ? Reg(in.args[1]) : 0;
        c.c = c.has_c ? Reg(in.args[2]) : 0;
        c.imm = in.imm[0];
        code_.push_back(c);
        break;
      }
    }
  }
}

void ShadeBytecode::Eval(const ShadeInputs& inputs,
                         const ShadeTextureSampler* textures,
                         ShadeOutputs* outputs) const {
  float stack[kStackRegisters];
  std::vector<float> heap;
  float* r = stack;
  if (initial_.size() > kStackRegisters) {
    heap.resize(initial_.size());
    r = heap.data();
  }
  std::memcpy(r, initial_.data(), initial_.size() * sizeof(float));
  const size_t n = code_.size();
  for (size_t pc = 0; pc < n;) {
    const Code& c = code_[pc];
    switch (c.vm) {
      case Vm::kPure:
        shade_ops::Apply(c.op, c.width, c.imm, r + c.a, c.has_b ? r + c.b : nullptr,
                         c.has_c ? r + c.c : nullptr, r + c.dst);
        ++pc;
        break;
      case Vm::kInput: {
        float* d = r + c.dst;
        auto put = [d](const Vec3& v) {
          d[0] = v.x;
          d[1] = v.y;
          d[2] = v.z;
        };
        switch (static_cast<ShadeInput>(static_cast<int>(c.imm))) {
          case ShadeInput::kUv:
            d[0] = inputs.u;
            d[1] = inputs.v;
            break;
          case ShadeInput::kPosition:
            put(inputs.position);
            break;
          case ShadeInput::kNormal:
            put(inputs.normal);
            break;
          case ShadeInput::kView:
            put(inputs.view);
            break;
          case ShadeInput::kTangent:
            put(inputs.tangent);
            break;
          case ShadeInput::kBitangent:
            put(inputs.bitangent);
            break;
          default:
            d[0] = inputs.object_id;
            break;
        }
        ++pc;
        break;
      }
      case Vm::kTexture: {
        const Vec3 t = textures != nullptr ? textures->Sample(static_cast<int>(c.imm), r[c.a],
                                                              r[c.a + 1], inputs.footprint)
                                           : Vec3(0);
        r[c.dst] = t.x;
        r[c.dst + 1] = t.y;
        r[c.dst + 2] = t.z;
        ++pc;
        break;
      }
      case Vm::kMove:
        for (int k = 0; k < c.width; ++k) {
          r[c.dst + k] = r[c.a + k];
        }
        ++pc;
        break;
      case Vm::kJumpIfNot:
        pc = r[c.a] > 0.5f ? pc + 1 : static_cast<size_t>(c.target);
        break;
      case Vm::kJump:
        pc = static_cast<size_t>(c.target);
        break;
      case Vm::kLoopTest:
        pc = r[c.a] < c.imm ? pc + 1 : static_cast<size_t>(c.target);
        break;
      case Vm::kStep:
        r[c.dst] = c.imm == 0 ? 0.0f : r[c.dst] + 1;
        ++pc;
        break;
    }
  }
  for (const Output& o : outputs_) {
    const float* v = r + o.reg;
    switch (o.output) {
      case ShadeOutput::kBaseColor:
        outputs->base_color = Vec3(v[0], v[1], v[2]);
        break;
      case ShadeOutput::kRoughness:
        outputs->roughness = v[0];
        break;
      case ShadeOutput::kMetallic:
        outputs->metallic = v[0];
        break;
      case ShadeOutput::kIor:
        outputs->ior = v[0];
        break;
      case ShadeOutput::kTransmission:
        outputs->transmission = v[0];
        break;
      case ShadeOutput::kEmission:
        outputs->emission = Vec3(v[0], v[1], v[2]);
        break;
      case ShadeOutput::kNormal:
        outputs->normal = Vec3(v[0], v[1], v[2]);
        break;
      default:
        outputs->subsurface_depth = v[0];
        break;
    }
  }
}

std::string ShadeBytecode::Disassemble() const {
  static constexpr const char* kNames[] = {"pure",        "input", "texture",   "move",
                                           "jump_if_not", "jump",  "loop_test", "step"};
  std::string out;
  for (size_t i = 0; i < code_.size(); ++i) {
    const Code& c = code_[i];
    absl::StrAppend(&out, i, ": ", kNames[static_cast<int>(c.vm)]);
    if (c.vm == Vm::kPure) {
      absl::StrAppend(&out, " ", OpName(c.op), "/", c.width);
    }
    absl::StrAppend(&out, " r", c.dst, " r", c.a);
    if (c.has_b) {
      absl::StrAppend(&out, " r", c.b);
    }
    if (c.has_c) {
      absl::StrAppend(&out, " r", c.c);
    }
    absl::StrAppend(&out, " imm ", c.imm, " -> ", c.target, "\n");
  }
  return out;
}

}  // namespace rendernode::renderer
