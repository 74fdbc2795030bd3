// Random numbers and sample warps. All functions are pure; a Pcg32 is owned by one thread.
#ifndef RENDERNODE_RENDERER_CORE_SAMPLING_H_
#define RENDERNODE_RENDERER_CORE_SAMPLING_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include "renderer/core/math.h"

namespace rendernode::renderer {

// 64-bit mix (SplitMix64 finaliser); used to derive independent per-pixel streams.
constexpr uint64_t MixBits(uint64_t v) {
  v ^= v >> 31;
  v *= 0x7fb5d329728ea185ULL;
  v ^= v >> 27;
  v *= 0x81dadef4bc2dd44dULL;
  v ^= v >> 33;
  return v;
}

// PCG32 (O'Neill 2014): small state, good statistics, cheap to seed per pixel.
class Pcg32 {
 public:
  Pcg32(uint64_t seed, uint64_t stream) {
    inc_ = (stream << 1u) | 1u;
    state_ = 0;
    NextUint();
    state_ += seed;
    NextUint();
  }

  uint32_t NextUint() {
    const uint64_t old = state_;
    state_ = old * 6364136223846793005ULL + inc_;
    const auto xorshifted = static_cast<uint32_t>(((old >> 18u) ^ old) >> 27u);
    const auto rot = static_cast<uint32_t>(old >> 59u);
    return (xorshifted >> rot) | (xorshifted << ((~rot + 1u) & 31u));
  }
  // Uniform in [0, 1).
  float NextFloat() { return static_cast<float>(NextUint() >> 8) * 0x1p-24f; }
  std::array<float, 2> Next2D() { return {NextFloat(), NextFloat()}; }
  // The position in the stream (the increment is fixed by the constructor's stream): a render
  // that stops between sample passes saves it and continues the same sequence later.
  uint64_t state() const { return state_; }
  void set_state(uint64_t state) { state_ = state; }

 private:
  uint64_t state_;
  uint64_t inc_;
};

// The random stream of one pixel of one frame: a pure function of (seed, frame, x, y), so the
// image does not depend on the order or thread in which pixels are rendered.
inline Pcg32 PixelRng(uint64_t seed, int frame, int x, int y) {
  const uint64_t pixel =
      (static_cast<uint64_t>(static_cast<uint32_t>(y)) << 32) | static_cast<uint32_t>(x);
  const uint64_t s = MixBits(
      seed ^ MixBits(static_cast<uint64_t>(static_cast<int64_t>(frame)) + 0x9e3779b97f4a7c15ULL));
  return Pcg32(MixBits(s ^ pixel), MixBits(pixel + s));
}

// The random stream of the `index`-th of a frame's sequences that every pixel shares (a light
// path, a cache record): hashed into seed and increment, since PCG streams that differ only in
// their increment are correlated.
inline Pcg32 SequenceRng(uint64_t seed, int frame, uint64_t index) {
  const uint64_t s = MixBits(
      seed ^ MixBits(static_cast<uint64_t>(static_cast<int64_t>(frame)) + 0x5851f42d4c957f2dULL));
  return Pcg32(MixBits(s ^ index), MixBits(index + s + 0x9e3779b97f4a7c15ULL));
}

// sin and cos of an angle |x| <= pi/4 by minimax polynomials, within two ulp of the correctly
// rounded values over that range. The concentric map's angles never leave it, and libm's sincosf
// spends most of its time reducing arbitrary arguments to it.
inline void SinCosWithinQuarterPi(float x, float* sin_x, float* cos_x) {
  const float x2 = x * x;
  *sin_x = x + x * x2 * (-1.6666654611e-1f + x2 * (8.3321608736e-3f + x2 * -1.9515295891e-4f));
  *cos_x = 1 - 0.5f * x2 +
           x2 * x2 *
               (4.166664568298827e-2f + x2 * (-1.388731625493765e-3f + x2 * 2.443315711809948e-5f));
}

// Concentric map of the square onto the unit disk (Shirley-Chiu). Inline, as the cosine
// hemisphere below: both run at every diffuse bounce. In the half of the square nearer the y
// axis the angle is pi/2 - phi, whose cos and sin are phi's sin and cos.
inline std::array<float, 2> SampleUniformDisk(std::array<float, 2> u) {
  const float ox = 2 * u[0] - 1;
  const float oy = 2 * u[1] - 1;
  if (ox == 0 && oy == 0) {
    return {0, 0};
  }
  // Which half is a coin toss per sample: selects by mask, not branches the processor would
  // mispredict half the time.
  const bool x_major = std::abs(ox) > std::abs(oy);
  auto pick = [x_major](float if_x_major, float otherwise) {
    return SelectByMask(x_major, if_x_major, otherwise);
  };
  const float r = pick(ox, oy);
  const float phi = (kPi / 4) * (pick(oy, ox) / r);
  float sin_phi, cos_phi;
  SinCosWithinQuarterPi(phi, &sin_phi, &cos_phi);
  return {r * pick(cos_phi, sin_phi), r * pick(sin_phi, cos_phi)};
}

// Cosine-weighted direction in the local frame (z up); pdf = cos(theta) / pi.
inline Vec3 SampleCosineHemisphere(std::array<float, 2> u) {
  const auto d = SampleUniformDisk(u);
  const float z = std::sqrt(std::max(0.0f, 1 - d[0] * d[0] - d[1] * d[1]));
  return {d[0], d[1], z};
}
inline float CosineHemispherePdf(float cos_theta) {
  return cos_theta > 0 ? cos_theta * kInvPi : 0;
}

// Uniform direction on the unit sphere; pdf = 1 / (4 pi).
Vec3 SampleUniformSphere(std::array<float, 2> u);
inline constexpr float kUniformSpherePdf = 1.0f / (4.0f * kPi);

// Veach's power heuristic (beta = 2) for two strategies with one sample each.
inline float PowerHeuristic(float pdf_a, float pdf_b) {
  const float a = pdf_a * pdf_a;
  const float b = pdf_b * pdf_b;
  return a + b > 0 ? a / (a + b) : 0;
}
// PowerHeuristic(pdf_a, pdf_b) / pdf_a in one division, pdf_a / (pdf_a^2 + pdf_b^2): the weight a
// sample of strategy a carries over its pdf (0 when both vanish, as above).
inline float PowerHeuristicOverPdf(float pdf_a, float pdf_b) {
  const float sum = pdf_a * pdf_a + pdf_b * pdf_b;
  return sum > 0 ? pdf_a / sum : 0;
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_SAMPLING_H_
