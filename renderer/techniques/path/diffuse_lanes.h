// Four diffuse path vertices at once, for the path tracer's batches: their shading frame,
// next-event estimation of a quad light, and the cosine-weighted BSDF sample.
//
// A batch's paths at diffuse surfaces all run the same arithmetic on different data, which is
// what SIMD registers are for. Each lane here computes exactly what the scalar code computes
// for one path (Frame::FromNormal, PrepareDirectLightFrom with a DiffuseBsdf, a quad light, no
// media and the power heuristic; DiffuseBsdf::Sample and ScatterBsdf), operation for operation
// in the same order, so every lane's result is the scalar result bit for bit: IEEE square roots
// and divisions, no reciprocal approximations, and the same comparison at every branch the
// scalar code takes (each becomes a lane mask). The build targets baseline x86-64, which has no
// fused multiply-add for the compiler to contract either code into. The path tracer's test of
// its batches against its single rays holds this to the bit.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_PATH_DIFFUSE_LANES_H_
#define RENDERNODE_RENDERER_TECHNIQUES_PATH_DIFFUSE_LANES_H_

#include <xmmintrin.h>

#include <array>
#include <cstdint>
#include <limits>

#include "renderer/core/math.h"

namespace rendernode::renderer::lanes {

inline constexpr int kWidth = 4;

// Four floats, and four lane masks (all bits set: true), as the compiler's vector types: their
// operators work lane by lane.
using F4 = float __attribute__((vector_size(16)));
using M4 = int32_t __attribute__((vector_size(16)));

// Three components of four lanes.
struct V3 {
  F4 x, y, z;
};

inline V3 operator+(const V3& a, const V3& b) {
  return {a.x + b.x, a.y + b.y, a.z + b.z};
}
inline V3 operator-(const V3& a, const V3& b) {
  return {a.x - b.x, a.y - b.y, a.z - b.z};
}
inline V3 operator*(const V3& a, const V3& b) {
  return {a.x * b.x, a.y * b.y, a.z * b.z};
}
inline V3 operator*(const V3& a, F4 s) {
  return {a.x * s, a.y * s, a.z * s};
}
// As Dot(Vec3, Vec3): left to right.
inline F4 Dot(const V3& a, const V3& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}
inline F4 Splat(float v) {
  return F4{v, v, v, v};
}
// `if_true` where `m` is set, else `if_false`.
inline F4 Select(M4 m, F4 if_true, F4 if_false) {
  return m ? if_true : if_false;
}
inline V3 Select(M4 m, const V3& if_true, const V3& if_false) {
  return {m ? if_true.x : if_false.x, m ? if_true.y : if_false.y, m ? if_true.z : if_false.z};
}
inline F4 Abs(F4 v) {
  return reinterpret_cast<F4>(reinterpret_cast<M4>(v) & 0x7fffffff);
}
inline F4 Sqrt(F4 v) {
  return _mm_sqrt_ps(v);
}
inline M4 IsBlack(const V3& v) {
  return (v.x == 0) & (v.y == 0) & (v.z == 0);
}

// Four lanes built from their values, and one lane's Vec3 out of a V3. (Built in registers:
// four floats stored one by one and loaded as a vector would stall the load.)
inline F4 Gather(float a, float b, float c, float d) {
  return _mm_setr_ps(a, b, c, d);
}
inline V3 Gather(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  return {Gather(a.x, b.x, c.x, d.x), Gather(a.y, b.y, c.y, d.y), Gather(a.z, b.z, c.z, d.z)};
}
// Gather of `get` applied to each lane's element of `from` (a value or a pointer per lane).
template <typename T, typename Get>
auto GatherEach(const std::array<T, kWidth>& from, Get get) {
  return Gather(get(from[0]), get(from[1]), get(from[2]), get(from[3]));
}
inline M4 GatherMask(bool a, bool b, bool c, bool d) {
  return M4{-static_cast<int32_t>(a), -static_cast<int32_t>(b), -static_cast<int32_t>(c),
            -static_cast<int32_t>(d)};
}
inline Vec3 Get(const V3& v, int lane) {
  return {v.x[lane], v.y[lane], v.z[lane]};
}

// OffsetRayOrigin of each lane's hit (position `p`, geometric normal `ng`) along `dir`.
inline V3 OffsetRayOrigin(const V3& p, const V3& ng, const V3& dir) {
  F4 scale = Splat(1.0f);  // std::max({1, |p.x|, |p.y|, |p.z|}), first largest kept
  scale = Select(scale < Abs(p.x), Abs(p.x), scale);
  scale = Select(scale < Abs(p.y), Abs(p.y), scale);
  scale = Select(scale < Abs(p.z), Abs(p.z), scale);
  const F4 eps = Splat(1e-4f) * scale;
  return p + ng * Select(Dot(dir, ng) > 0, eps, -eps);
}

// Four diffuse vertices: what the batch knows of them, and what their scattering finds.
struct Diffuse {
  // In: the hit's position, geometric and shading normals (oriented by OrientForShading), the
  // direction the path arrived along, the albedo, the path's throughput, and whether light from
  // behind the surface counts (a mask).
  V3 p, ng, ns, d, albedo, beta;
  M4 transmissive = {0, 0, 0, 0};
  // In, for next-event estimation: the chosen quad light's corner and edges, unit emitting
  // normal, area and radiance, and the sample's two numbers.
  V3 corner, edge_u, edge_v, light_normal, radiance;
  F4 area, u_light0, u_light1;
  // In, for the BSDF sample: its two numbers.
  F4 u_bsdf0, u_bsdf1;
  // The shading frame (Frame::FromNormal(ns)) and the direction back along the path in it.
  V3 s, t, wo;
  // Out of next-event estimation: `found` lanes test a shadow ray (origin, dir, t_max) that
  // brings `contribution`, the throughput included.
  M4 found;
  V3 light_origin, light_dir, contribution;
  F4 t_max;
  // Out of the BSDF sample: `taken` lanes go on along `dir` (world space) from `origin`, their
  // throughput multiplied by `weight`, the sample's density `pdf`.
  M4 taken;
  V3 dir, origin, weight;
  F4 pdf;
};

// Frame::FromNormal(ns) and wo = frame.ToLocal(-d), as Advance computes them.
inline void ShadingFrame(Diffuse* l) {
  const V3& n = l->ns;
  const F4 sign = reinterpret_cast<F4>((reinterpret_cast<M4>(n.z) & INT32_MIN) |
                                       reinterpret_cast<M4>(Splat(1.0f)));
  const F4 a = -1.0f / (sign + n.z);
  const F4 b = n.x * n.y * a;
  l->s = {1.0f + sign * n.x * n.x * a, sign * b, -sign * n.x};
  l->t = {b, sign + n.y * n.y * a, -n.y};
  const V3 back{-l->d.x, -l->d.y, -l->d.z};
  l->wo = {Dot(back, l->s), Dot(back, l->t), Dot(back, n)};
}

// PrepareDirectLight for each lane (see the file's comment), `select_pdf` the probability of
// choosing any one light, the contribution then multiplied by the throughput as ScatterLight
// does. ShadingFrame first.
inline void EstimateDiffuseLight(float select_pdf, Diffuse* l) {
  constexpr float kInfinity = std::numeric_limits<float>::infinity();
  // SampleQuadLight.
  const V3 q = l->corner + l->edge_u * l->u_light0 + l->edge_v * l->u_light1;
  const V3 d = q - l->p;
  const F4 dist2 = Dot(d, d);
  const F4 dist = Sqrt(dist2);
  const V3 wi = d * (Splat(1.0f) / dist);
  const F4 cos_l = -Dot(wi, l->light_normal);
  const M4 no_pdf = (cos_l <= 0) | (dist2 == 0);
  const F4 pdf = Select(no_pdf, Splat(0), dist2 / (cos_l * l->area));
  M4 found = (dist2 != 0) & (pdf != 0);
  found &= ~(~l->transmissive & (Dot(wi, l->ng) <= 0));
  // The BSDF in its frame.
  const V3 wl{Dot(wi, l->s), Dot(wi, l->t), Dot(wi, l->ns)};
  const M4 same = l->wo.z * wl.z > 0;
  const V3 eval = l->albedo * Splat(kInvPi);
  const F4 cos_i = Abs(wl.z);
  const V3 f = Select(same, eval, V3{Splat(0), Splat(0), Splat(0)}) * cos_i;
  found &= ~IsBlack(f) & ~IsBlack(l->radiance);
  l->light_origin = OffsetRayOrigin(l->p, l->ng, wi);
  // Aimed at the sampled point, stopping just short of it (a finite distance); else along wi.
  const M4 finite = dist < kInfinity;
  l->light_dir = Select(finite, (l->p + wi * dist) - l->light_origin, wi);
  l->t_max = Select(finite, Splat(1 - 1e-4f), Splat(kInfinity));
  // The power heuristic over the light's pdf.
  const F4 light_pdf = Splat(select_pdf) * pdf;
  const F4 bsdf_pdf = Select(same & (cos_i > 0), cos_i * kInvPi, Splat(0));
  const F4 sum = light_pdf * light_pdf + bsdf_pdf * bsdf_pdf;
  const F4 weight_over_pdf = Select(sum > 0, light_pdf / sum, Splat(0));
  l->contribution = l->beta * ((f * l->radiance) * weight_over_pdf);
  l->found = found;
}

// DiffuseBsdf::Sample (SampleCosineHemisphere: the concentric disk map and its polynomial sine
// and cosine, flipped to wo's side) and ScatterBsdf's use of it, before the roulette, for each
// lane. ShadingFrame first.
inline void SampleDiffuseBsdf(Diffuse* l) {
  // SampleUniformDisk.
  const F4 ox = 2.0f * l->u_bsdf0 - 1.0f;
  const F4 oy = 2.0f * l->u_bsdf1 - 1.0f;
  const M4 centre = (ox == 0) & (oy == 0);
  const M4 x_major = Abs(ox) > Abs(oy);
  const F4 r = Select(x_major, ox, oy);
  const F4 phi = (kPi / 4) * (Select(x_major, oy, ox) / r);
  // SinCosWithinQuarterPi.
  const F4 x2 = phi * phi;
  const F4 sin_phi =
      phi + phi * x2 * (-1.6666654611e-1f + x2 * (8.3321608736e-3f + x2 * -1.9515295891e-4f));
  const F4 cos_phi =
      1.0f - 0.5f * x2 +
      x2 * x2 *
          (4.166664568298827e-2f + x2 * (-1.388731625493765e-3f + x2 * 2.443315711809948e-5f));
  const F4 dx = Select(centre, Splat(0), r * Select(x_major, cos_phi, sin_phi));
  const F4 dy = Select(centre, Splat(0), r * Select(x_major, sin_phi, cos_phi));
  // SampleCosineHemisphere, on wo's side.
  const F4 rest = 1.0f - dx * dx - dy * dy;
  const F4 z0 = Sqrt(Select(0 < rest, rest, Splat(0)));
  const F4 z = Select(l->wo.z < 0, -z0, z0);
  const F4 cos_i = Abs(z);
  const F4 pdf = Select(cos_i > 0, cos_i * kInvPi, Splat(0));
  const V3 f = l->albedo * Splat(kInvPi);
  M4 taken = (pdf != 0) & ~IsBlack(f);
  // Frame::ToWorld.
  const V3 wi = l->s * dx + l->t * dy + l->ns * z;
  taken &= ~(~l->transmissive & (Dot(wi, l->ng) <= 0));
  l->weight = f * (cos_i / pdf);
  l->origin = OffsetRayOrigin(l->p, l->ng, wi);
  l->dir = wi;
  l->pdf = pdf;
  l->taken = taken;
}

}  // namespace rendernode::renderer::lanes

#endif  // RENDERNODE_RENDERER_TECHNIQUES_PATH_DIFFUSE_LANES_H_
