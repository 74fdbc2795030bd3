#include "renderer/lights/light_set.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "renderer/core/sampling.h"

namespace rendernode::renderer {

LightSet::LightSet(const Scene& scene, const std::vector<Transform>& object_to_world)
    : scene_(scene), select_pdf_(1.0f / static_cast<float>(scene.lights.size())) {
  light_of_object_.assign(scene.objects.size(), -1);
  emitter_of_light_.assign(scene.lights.size(), -1);
  quads_.resize(scene.lights.size());
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const Light& light = scene.lights[i];
    if (light.type == LightType::kQuad) {
      quads_[i] = QuadShapeOf(light);
    }
    if (light.type == LightType::kEnvironment) {
      environment_ = static_cast<int>(i);
    }
    if (light.type != LightType::kMesh) {
      continue;
    }
    const auto o = static_cast<size_t>(light.object);
    const Object& object = scene.objects[o];
    const Transform& xf = object_to_world[o];
    MeshEmitter e;
    e.emission = scene.materials[static_cast<size_t>(object.material)].emission;
    e.cdf.push_back(0);
    double total = 0;
    for (const auto& t : object.mesh->triangles) {
      const std::array<Vec3, 3> w = {xf.Point(object.mesh->positions[t[0]]),
                                     xf.Point(object.mesh->positions[t[1]]),
                                     xf.Point(object.mesh->positions[t[2]])};
      const Vec3 c = Cross(w[1] - w[0], w[2] - w[0]);
      const float length = Length(c);
      e.triangles.push_back(w);
      e.normals.push_back(length > 0 ? c / length : Vec3(0, 1, 0));
      total += 0.5 * length;
      e.cdf.push_back(static_cast<float>(total));
    }
    e.area = static_cast<float>(total);
    for (float& c : e.cdf) {
      c = total > 0 ? static_cast<float>(c / total) : 0;
    }
    light_of_object_[o] = static_cast<int>(i);
    emitter_of_light_[i] = static_cast<int>(emitters_.size());
    emitters_.push_back(std::move(e));
  }
}

std::pair<Vec3, Vec3> LightSet::SampleMeshPoint(const MeshEmitter& e, std::array<float, 2> u) {
  // A triangle by area (reusing u[0] within its interval), then a uniform point on it.
  const size_t n = e.triangles.size();
  const auto it = std::upper_bound(e.cdf.begin(), e.cdf.end(), u[0]);
  const size_t t =
      std::min(n - 1, static_cast<size_t>(std::max<std::ptrdiff_t>(0, (it - e.cdf.begin()) - 1)));
  const float width = e.cdf[t + 1] - e.cdf[t];
  const float u0 = width > 0 ? std::clamp((u[0] - e.cdf[t]) / width, 0.0f, 1.0f) : 0.5f;
  const float su = std::sqrt(u0);
  const float b1 = 1 - su;
  const float b2 = u[1] * su;
  const auto& tri = e.triangles[t];
  return {tri[0] * (1 - b1 - b2) + tri[1] * b1 + tri[2] * b2, e.normals[t]};
}

std::optional<LightSample> LightSet::SampleMesh(const MeshEmitter& e,
                                                const Vec3& p,
                                                std::array<float, 2> u) {
  if (!(e.area > 0)) {
    return std::nullopt;
  }
  const auto [q, normal] = SampleMeshPoint(e, u);
  Vec3 wi;
  float dist = 0;
  if (!DirectionTo(p, q, &wi, &dist)) {
    return std::nullopt;
  }
  const float cos_l = -Dot(wi, normal);
  if (cos_l <= 0) {
    return std::nullopt;  // the back of the emitter
  }
  return LightSample{wi, dist, e.emission, dist * dist / (cos_l * e.area), false};
}

std::optional<EmissionSample> LightSet::SampleEmission(size_t index,
                                                       std::array<float, 2> u_position,
                                                       std::array<float, 2> u_direction,
                                                       const Vec3& centre,
                                                       float radius) const {
  const Light& light = scene_.lights[index];
  // A cosine-weighted direction about `n`: flux L A pi for a uniform point on area A.
  auto lambertian = [&](const Vec3& p, const Vec3& n, const Vec3& radiance, float area) {
    const Vec3 dir = Frame::FromNormal(n).ToWorld(SampleCosineHemisphere(u_direction));
    return EmissionSample{p, dir, radiance * (area * kPi)};
  };
  // Light from infinity along `travel`: a parallel beam through the scene's bounding disk.
  auto beam = [&](const Vec3& travel, const Vec3& radiance_over_pdf) {
    const Frame f = Frame::FromNormal(travel);
    const auto d = SampleUniformDisk(u_position);
    const Vec3 p = centre - travel * radius + (f.ToWorld(Vec3(d[0], d[1], 0))) * radius;
    return EmissionSample{p, travel, radiance_over_pdf * (kPi * radius * radius)};
  };
  switch (light.type) {
    case LightType::kPoint: {
      if (light.cos_cone_outer > -1) {
        // Uniform in the outer cone, weighted by the soft edge.
        const float cos_t = 1 - u_direction[0] * (1 - light.cos_cone_outer);
        const float sin_t = std::sqrt(std::max(0.0f, 1 - cos_t * cos_t));
        const float phi = 2 * kPi * u_direction[1];
        const Vec3 local(sin_t * std::cos(phi), sin_t * std::sin(phi), cos_t);
        const Vec3 dir = Frame::FromNormal(light.spot_direction).ToWorld(local);
        float edge = 1;
        if (cos_t < light.cos_cone_inner) {
          const float t =
              (cos_t - light.cos_cone_outer) / (light.cos_cone_inner - light.cos_cone_outer);
          edge = t * t * (3 - 2 * t);
        }
        const float solid_angle = 2 * kPi * (1 - light.cos_cone_outer);
        return EmissionSample{light.position, dir, light.intensity * (edge * solid_angle)};
      }
      return EmissionSample{light.position, SampleUniformSphere(u_direction),
                            light.intensity * (4 * kPi)};
    }
    case LightType::kQuad: {
      const Vec3 p = light.corner + light.edge_u * u_position[0] + light.edge_v * u_position[1];
      const Vec3 c = Cross(light.edge_u, light.edge_v);
      return lambertian(p, Normalize(c), light.radiance, Length(c));
    }
    case LightType::kMesh: {
      const MeshEmitter& e = emitters_[static_cast<size_t>(emitter_of_light_[index])];
      if (!(e.area > 0)) {
        return std::nullopt;
      }
      const auto [p, n] = SampleMeshPoint(e, u_position);
      return lambertian(p, n, e.emission, e.area);
    }
    case LightType::kDirectional:
      return beam(light.direction, light.radiance);
    case LightType::kEnvironment: {
      const auto sample = SampleLight(light, centre, u_direction);
      if (!sample || !(sample->pdf > 0)) {
        return std::nullopt;
      }
      return beam(-sample->wi, sample->radiance / sample->pdf);
    }
  }
  return std::nullopt;
}

float LightSet::MeshPdf(int light, const Vec3& p, const Vec3& q, const Vec3& ng) const {
  const MeshEmitter& e =
      emitters_[static_cast<size_t>(emitter_of_light_[static_cast<size_t>(light)])];
  const Vec3 d = q - p;
  const float dist2 = Dot(d, d);
  const float cos_l = std::abs(Dot(ng, d)) / std::sqrt(dist2);
  return cos_l > 0 && e.area > 0 ? dist2 / (cos_l * e.area) : 0;
}

std::optional<EmissionSample> LightSet::StartLightPath(Pcg32& rng,
                                                       int paths,
                                                       const Vec3& centre,
                                                       float radius) const {
  if (empty()) {
    return std::nullopt;
  }
  const size_t light = Select(rng.NextFloat());
  const auto u_position = rng.Next2D();
  const auto u_direction = rng.Next2D();
  std::optional<EmissionSample> e = SampleEmission(light, u_position, u_direction, centre, radius);
  if (!e || IsBlack(e->power)) {
    return std::nullopt;
  }
  e->power = e->power / (SelectPdf() * static_cast<float>(paths));
  const float scale = std::max({1.0f, std::abs(e->p.x), std::abs(e->p.y), std::abs(e->p.z)});
  e->p = e->p + e->dir * (1e-4f * scale);
  return e;
}

}  // namespace rendernode::renderer
