// Sampling of the built-in lights for next-event estimation.
#ifndef RENDERNODE_RENDERER_LIGHTS_LIGHTS_H_
#define RENDERNODE_RENDERER_LIGHTS_LIGHTS_H_

#include <array>
#include <cmath>
#include <optional>

#include "renderer/core/math.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

struct LightSample {
  Vec3 wi;         // unit direction from the shading point toward the light
  float distance;  // to the sampled point; infinity for the environment
  Vec3 radiance;   // incident radiance (or intensity / r^2 for point lights)
  float pdf;       // solid-angle pdf; 1 for delta lights
  bool delta;      // point lights cannot be hit by BSDF sampling
};

// Unit direction and distance from `p` to `q`; false when the points coincide.
inline bool DirectionTo(const Vec3& p, const Vec3& q, Vec3* wi, float* dist) {
  const Vec3 d = q - p;
  const float dist2 = Dot(d, d);
  if (dist2 == 0) {
    return false;
  }
  *dist = std::sqrt(dist2);
  *wi = d / *dist;
  return true;
}

// Samples a point on `light` as seen from `p`. Empty when the light is invisible from p
// (behind a one-sided quad) or has zero pdf.
std::optional<LightSample> SampleLight(const Light& light, const Vec3& p, std::array<float, 2> u);

// What sampling a quad light needs of its shape, computed once per frame by LightSet.
struct QuadShape {
  Vec3 normal;  // unit, the emitting side: edge_u x edge_v
  float area = 0;
};
QuadShape QuadShapeOf(const Light& light);

// The pdf of a quad's point seen along unit `wi` at squared distance `dist2`.
inline float QuadPdfAlong(const QuadShape& shape, const Vec3& wi, float dist2) {
  const float cos_l = -Dot(wi, shape.normal);
  if (cos_l <= 0 || dist2 == 0) {
    return 0;
  }
  return dist2 / (cos_l * shape.area);
}

// SampleLight of a quad light whose shape is known (inline: once per path vertex).
inline std::optional<LightSample> SampleQuadLight(const Light& light,
                                                  const QuadShape& shape,
                                                  const Vec3& p,
                                                  std::array<float, 2> u) {
  const Vec3 q = light.corner + light.edge_u * u[0] + light.edge_v * u[1];
  const Vec3 d = q - p;
  const float dist2 = Dot(d, d);
  if (dist2 == 0) {
    return std::nullopt;
  }
  const float dist = std::sqrt(dist2);
  const Vec3 wi = d / dist;
  const float pdf = QuadPdfAlong(shape, wi, dist2);
  if (pdf == 0) {
    return std::nullopt;
  }
  return LightSample{wi, dist, light.radiance, pdf, false};
}

// Solid-angle pdf with which SampleQuadLight would have produced a ray from `p` that hit the
// quad light at `hit_point` (for multiple importance sampling of BSDF-sampled hits).
inline float QuadLightPdf(const QuadShape& shape, const Vec3& p, const Vec3& hit_point) {
  const Vec3 d = hit_point - p;
  return QuadPdfAlong(shape, Normalize(d), Dot(d, d));
}

// Radiance arriving from the environment along `dir` (a ray leaving the scene), and the
// solid-angle pdf with which SampleLight would have chosen that direction.
Vec3 EnvironmentRadiance(const Light& light, const Vec3& dir);
float EnvironmentPdf(const Light& light, const Vec3& dir);

// Radiance a quad emits toward direction -ray_dir (zero from its back side).
inline Vec3 QuadEmission(const Light& light, const QuadShape& shape, const Vec3& ray_dir) {
  return Dot(ray_dir, shape.normal) < 0 ? light.radiance : Vec3(0);
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_LIGHTS_LIGHTS_H_
