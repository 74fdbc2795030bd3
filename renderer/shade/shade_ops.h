// The arithmetic of shade-tree instructions, shared by the constant folder and the bytecode
// interpreter so that folding never changes a result. Internal to the renderer.
#ifndef RENDERNODE_RENDERER_SHADE_SHADE_OPS_H_
#define RENDERNODE_RENDERER_SHADE_SHADE_OPS_H_

#include <algorithm>
#include <cmath>

#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer::shade_ops {

inline float SrgbToLinear(float c) {
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

inline float Smoothstep(float e0, float e1, float x) {
  const float d = e1 - e0;
  const float t = d != 0 ? std::clamp((x - e0) / d, 0.0f, 1.0f) : (x < e0 ? 0.0f : 1.0f);
  return t * t * (3 - 2 * t);
}

// Element-wise ops: every argument has the result's width.
inline float Scalar(ShadeOp op, float a, float b, float c) {
  switch (op) {
    case ShadeOp::kAdd:
      return a + b;
    case ShadeOp::kSub:
      return a - b;
    case ShadeOp::kMul:
      return a * b;
    case ShadeOp::kDiv:
      return a / b;
    case ShadeOp::kMin:
      return std::min(a, b);
    case ShadeOp::kMax:
      return std::max(a, b);
    case ShadeOp::kPow:
      return std::pow(std::max(a, 0.0f), b);
    case ShadeOp::kNeg:
      return -a;
    case ShadeOp::kAbs:
      return std::abs(a);
    case ShadeOp::kFloor:
      return std::floor(a);
    case ShadeOp::kFract:
      return a - std::floor(a);
    case ShadeOp::kSqrt:
      return std::sqrt(std::max(a, 0.0f));
    case ShadeOp::kSin:
      return std::sin(a);
    case ShadeOp::kCos:
      return std::cos(a);
    case ShadeOp::kExp:
      return std::exp(a);
    case ShadeOp::kMix:
      return a + (b - a) * c;
    case ShadeOp::kClamp:
      return std::min(std::max(a, b), c);
    case ShadeOp::kSmoothstep:
      return Smoothstep(a, b, c);
    case ShadeOp::kSrgbToLinear:
      return SrgbToLinear(a);
    case ShadeOp::kLess:
      return a < b ? 1.0f : 0.0f;
    case ShadeOp::kGreater:
      return a > b ? 1.0f : 0.0f;
    default:
      return 0;
  }
}

inline bool IsElementWise(ShadeOp op) {
  return op >= ShadeOp::kAdd && op <= ShadeOp::kGreater;
}

// Any pure value op (not constants, inputs, textures or control flow). `n` is the width of the
// arguments (for element-wise ops, also of the result; for a splat, of the result); imm is the
// instruction's immediate.
inline void Apply(
    ShadeOp op, int n, float imm, const float* a, const float* b, const float* c, float* out) {
  if (IsElementWise(op)) {
    for (int i = 0; i < n; ++i) {
      out[i] = Scalar(op, a[i], b != nullptr ? b[i] : 0, c != nullptr ? c[i] : 0);
    }
    return;
  }
  switch (op) {
    case ShadeOp::kSplat:  // n: the result's width
      for (int i = 0; i < n; ++i) {
        out[i] = a[0];
      }
      return;
    case ShadeOp::kDot: {
      float s = 0;
      for (int i = 0; i < n; ++i) {
        s += a[i] * b[i];
      }
      out[0] = s;
      return;
    }
    case ShadeOp::kCross:
      out[0] = a[1] * b[2] - a[2] * b[1];
      out[1] = a[2] * b[0] - a[0] * b[2];
      out[2] = a[0] * b[1] - a[1] * b[0];
      return;
    case ShadeOp::kLength:
    case ShadeOp::kNormalize: {
      float s = 0;
      for (int i = 0; i < n; ++i) {
        s += a[i] * a[i];
      }
      const float length = std::sqrt(s);
      if (op == ShadeOp::kLength) {
        out[0] = length;
        return;
      }
      for (int i = 0; i < n; ++i) {
        out[i] = length > 0 ? a[i] / length : 0.0f;
      }
      return;
    }
    case ShadeOp::kLuminance:
      out[0] = 0.2126f * a[0] + 0.7152f * a[1] + 0.0722f * a[2];
      return;
    case ShadeOp::kComponent:
      out[0] = a[static_cast<int>(imm)];
      return;
    case ShadeOp::kCombine:
      out[0] = a[0];
      out[1] = b[0];
      if (c != nullptr) {
        out[2] = c[0];
      }
      return;
    default:
      return;
  }
}

}  // namespace rendernode::renderer::shade_ops

#endif  // RENDERNODE_RENDERER_SHADE_SHADE_OPS_H_
