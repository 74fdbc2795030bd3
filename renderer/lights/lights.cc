#include "renderer/lights/lights.h"

#include <cmath>
#include <limits>

#include "renderer/core/sampling.h"
#include "renderer/lights/environment_map.h"

namespace rendernode::renderer {
namespace {

Vec3 QuadNormal(const Light& light) {
  return Normalize(Cross(light.edge_u, light.edge_v));
}
float QuadArea(const Light& light) {
  return Length(Cross(light.edge_u, light.edge_v));
}

}  // namespace

Vec3 QuadEmission(const Light& light, const Vec3& ray_dir) {
  return Dot(ray_dir, QuadNormal(light)) < 0 ? light.radiance : Vec3(0);
}

float QuadLightPdf(const Light& light, const Vec3& p, const Vec3& hit_point) {
  const Vec3 d = hit_point - p;
  const float dist2 = Dot(d, d);
  const float cos_l = -Dot(Normalize(d), QuadNormal(light));
  if (cos_l <= 0 || dist2 == 0) {
    return 0;
  }
  return dist2 / (cos_l * QuadArea(light));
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
    case LightType::kQuad: {
      const Vec3 q = light.corner + light.edge_u * u[0] + light.edge_v * u[1];
      Vec3 wi;
      float dist = 0;
      if (!DirectionTo(p, q, &wi, &dist)) {
        return std::nullopt;
      }
      const float pdf = QuadLightPdf(light, p, q);
      if (pdf == 0) {
        return std::nullopt;
      }
      return LightSample{wi, dist, light.radiance, pdf, false};
    }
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
