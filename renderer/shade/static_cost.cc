// What a compiled program costs per evaluation, statically (the cost model's material
// complexity): weighted ops and texture fetches, a branch at its dearer side, a loop at its
// count times its body.
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {
namespace {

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

double StaticCost(const ShadeProgram& program) {
  return BlockCost(program, program.body, false);
}

double TextureFetches(const ShadeProgram& program) {
  return BlockCost(program, program.body, true);
}

}  // namespace rendernode::renderer
