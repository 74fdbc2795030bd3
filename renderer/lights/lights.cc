#include "renderer/lights/lights.h"

#include <cmath>
#include <limits>

#include "renderer/core/sampling.h"
#include "renderer/lights/environment_map.h"

namespace rendernode::renderer {

QuadShape QuadShapeOf(const Light& light) {
  const Vec3 c = Cross(light.edge_u, light.edge_v);
  return QuadShape{Normalize(c), Length(c)};
}

std::optional<LightSample> SampleLight(const Light& light, const Vec3& p, std::array<float, 2> u) {
  switch (light.type) {
    case LightType::kPoint: {
      const Vec3 d = light.position - p;
      const float dist2 = Dot(d, d);
      if (dist2 == 0) {
        return std::nullopt;
      }
      const float dist = std::sqrt(dist2);
      Vec3 li =
          light.falloff == Falloff::kInverseSquare ? light.intensity / dist2 : light.intensity;
      if (light.cos_cone_outer > -1) {
        const float c = -Dot(d / dist, light.spot_direction);
        if (c <= light.cos_cone_outer) {
          return std::nullopt;
        }
        if (c < light.cos_cone_inner) {
          const float t =
              (c - light.cos_cone_outer) / (light.cos_cone_inner - light.cos_cone_outer);
          li = li * (t * t * (3 - 2 * t));  // smoothstep across the soft edge
        }
      }
      return LightSample{d / dist, dist, li, 1, true};
    }
    case LightType::kQuad:
      return SampleQuadLight(light, QuadShapeOf(light), p, u);
    case LightType::kMesh:
      return std::nullopt;  // sampled by the path tracer, which has the frame's triangles
    case LightType::kDirectional:
      return LightSample{-light.direction, std::numeric_limits<float>::infinity(), light.radiance,
                         1, true};
    case LightType::kEnvironment: {
      if (light.environment_map != nullptr) {
        float pdf = 0;
        const Vec3 wi = light.environment_map->Sample(u, &pdf);
        if (!(pdf > 0)) {
          return std::nullopt;
        }
        return LightSample{wi, std::numeric_limits<float>::infinity(),
                           light.environment_map->Radiance(wi), pdf, false};
      }
      const Vec3 wi = SampleUniformSphere(u);
      return LightSample{wi, std::numeric_limits<float>::infinity(), light.radiance,
                         kUniformSpherePdf, false};
    }
  }
  return std::nullopt;
}

Vec3 EnvironmentRadiance(const Light& light, const Vec3& dir) {
  return light.environment_map != nullptr ? light.environment_map->Radiance(dir) : light.radiance;
}

float EnvironmentPdf(const Light& light, const Vec3& dir) {
  return light.environment_map != nullptr ? light.environment_map->Pdf(dir) : kUniformSpherePdf;
}

}  // namespace rendernode::renderer
