#include "renderer/path_tracer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "renderer/lights.h"
#include "renderer/mip_texture.h"
#include "renderer/shade_material.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();

}  // namespace

PathTracer::PathTracer(const Scene& scene,
                       const EmbreeScene& geometry,
                       const RenderSettings& settings)
    : scene_(scene), geometry_(geometry), settings_(settings) {
  light_of_object_.assign(scene.objects.size(), -1);
  emitter_of_light_.assign(scene.lights.size(), -1);
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const Light& light = scene.lights[i];
    if (light.type == LightType::kEnvironment) {
      environment_ = static_cast<int>(i);
    }
    if (light.type != LightType::kMesh) {
      continue;
    }
    const auto o = static_cast<size_t>(light.object);
    const Object& object = scene.objects[o];
    const Transform& xf = geometry.object_transforms()[o];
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
  epsilon_ = 1e-4f;
  const float fov = scene.camera.keys.empty() ? 45 : scene.camera.keys.front().fov_y_degrees;
  pixel_spread_ = 2 * std::tan(fov * kPi / 360) / static_cast<float>(std::max(1, settings.height));
}

std::optional<LightSample> PathTracer::SampleMesh(const MeshEmitter& e,
                                                  const Vec3& p,
                                                  std::array<float, 2> u) const {
  if (!(e.area > 0)) {
    return std::nullopt;
  }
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
  const Vec3 q = tri[0] * (1 - b1 - b2) + tri[1] * b1 + tri[2] * b2;
  Vec3 wi;
  float dist = 0;
  if (!DirectionTo(p, q, &wi, &dist)) {
    return std::nullopt;
  }
  const float cos_l = -Dot(wi, e.normals[t]);
  if (cos_l <= 0) {
    return std::nullopt;  // the back of the emitter
  }
  return LightSample{wi, dist, e.emission, dist * dist / (cos_l * e.area), false};
}

float PathTracer::MeshPdf(const MeshEmitter& e, const Vec3& p, const SurfaceHit& hit) {
  const Vec3 d = hit.p - p;
  const float dist2 = Dot(d, d);
  const float cos_l = std::abs(Dot(hit.ng, d)) / std::sqrt(dist2);
  return cos_l > 0 && e.area > 0 ? dist2 / (cos_l * e.area) : 0;
}

Vec3 PathTracer::Offset(const SurfaceHit& hit, const Vec3& dir) const {
  // Proportional to the coordinates' magnitude, so float rounding at the hit point never puts
  // the new origin behind the surface.
  const float scale = std::max({1.0f, std::abs(hit.p.x), std::abs(hit.p.y), std::abs(hit.p.z)});
  const float eps = epsilon_ * scale;
  return hit.p + hit.ng * (Dot(dir, hit.ng) > 0 ? eps : -eps);
}

PathTracer::Shading PathTracer::Shade(const Material& material,
                                      const SurfaceHit& hit,
                                      const Vec3& dir,
                                      float footprint,
                                      PathCounters* counters) const {
  Shading s;
  const float uv_width = footprint * hit.uv_per_world;
  if (material.shader != nullptr) {
    ShadeInputs in;
    in.u = hit.u;
    in.v = hit.v;
    in.position = hit.p;
    in.normal = hit.ns;
    in.view = -dir;
    in.object_id = hit.object >= 0
                       ? static_cast<float>(scene_.objects[static_cast<size_t>(hit.object)].id)
                       : 0;
    in.footprint = uv_width;
    // The tangent frame: u's direction made orthogonal to the shading normal, v's on the side
    // the uv mapping puts it (mirrored uvs flip it); any frame without uvs.
    const Vec3 t = hit.dpdu - hit.ns * Dot(hit.ns, hit.dpdu);
    if (!material.shader->uses_tangent_frame()) {
      // Not read by this graph.
    } else if (Dot(t, t) > 1e-20f) {
      in.tangent = Normalize(t);
      in.bitangent = Cross(hit.ns, in.tangent);
      if (Dot(in.bitangent, hit.dpdv) < 0) {
        in.bitangent = -in.bitangent;
      }
    } else {
      const Frame frame = Frame::FromNormal(hit.ns);
      in.tangent = frame.ToWorld(Vec3(1, 0, 0));
      in.bitangent = frame.ToWorld(Vec3(0, 1, 0));
    }
    ShadeOutputs out;
    material.shader->Eval(in, &out);
    if (counters != nullptr && material.shader->texture_fetches() > 0) {
      const auto fetches = static_cast<int64_t>(material.shader->texture_fetches());
      counters->texture_samples += fetches;
      counters->texel_bytes += fetches * 8 * 6;  // trilinear: 8 half-float RGB texels
    }
    auto unit = [](float x) { return std::isfinite(x) ? std::clamp(x, 0.0f, 1.0f) : 0.0f; };
    s.color = Vec3(unit(out.base_color.x), unit(out.base_color.y), unit(out.base_color.z));
    s.roughness = unit(out.roughness);
    s.metallic = unit(out.metallic);
    s.transmission = unit(out.transmission);
    s.ior = std::isfinite(out.ior) ? std::clamp(out.ior, 1.0001f, 4.0f) : 1.5f;
    // A constant emission is the material's (a mesh light, sampled); only varying emission here.
    if (IsBlack(material.emission) && IsFinite(out.emission)) {
      s.emission = Max(out.emission, Vec3(0));
    }
    if (IsFinite(out.normal) && Dot(out.normal, out.normal) > 1e-12f) {
      s.normal = Normalize(out.normal);
    }
    return s;
  }
  s.color = material.base_color;
  if (material.base_color_texture != nullptr) {
    if (counters != nullptr) {
      ++counters->texture_samples;
      counters->texel_bytes += 8 * 6;
    }
    s.color = material.base_color_texture->Sample(hit.u, hit.v, uv_width);
  }
  s.roughness = material.roughness;
  s.ior = material.ior;
  s.metallic = material.type == MaterialType::kConductor ? 1 : 0;
  s.transmission = material.type == MaterialType::kDielectric ? 1 : 0;
  return s;
}

bool PathTracer::Transmissive(const Material& material, const Shading& s) {
  return material.shader != nullptr ? s.transmission > 0 && s.metallic < 1
                                    : material.type == MaterialType::kDielectric;
}

AnyBsdf PathTracer::MakeBsdf(const Material& material, const Shading& s) {
  const float alpha = s.roughness * s.roughness;
  if (material.shader == nullptr) {
    switch (material.type) {
      case MaterialType::kDiffuse:
        return AnyBsdf(DiffuseBsdf(s.color));
      case MaterialType::kConductor:
        return AnyBsdf(ConductorBsdf(s.color, alpha));
      case MaterialType::kDielectric:
        return AnyBsdf(DielectricBsdf(s.ior, alpha, s.color));
    }
  }
  // A shade tree: one built-in lobe when the blend is at an end, else the mixture.
  if (s.metallic >= 1) {
    return AnyBsdf(ConductorBsdf(s.color, alpha));
  }
  if (s.metallic <= 0 && s.transmission <= 0) {
    return AnyBsdf(DiffuseBsdf(s.color));
  }
  if (s.metallic <= 0 && s.transmission >= 1) {
    return AnyBsdf(DielectricBsdf(s.ior, alpha, s.color));
  }
  return AnyBsdf(MixBsdf(s.color, alpha, s.metallic, s.transmission, s.ior));
}

Vec3 PathTracer::SampleDirect(const Bsdf& bsdf,
                              const Frame& frame,
                              const Vec3& wo,
                              const SurfaceHit& hit,
                              bool transmissive,
                              Pcg32& rng,
                              PathCounters* counters) const {
  const size_t count = scene_.lights.size();
  const size_t index = std::min(count - 1, static_cast<size_t>(rng.NextFloat() * count));
  const Light& light = scene_.lights[index];
  const auto u = rng.Next2D();
  const auto ls =
      light.type == LightType::kMesh
          ? SampleMesh(emitters_[static_cast<size_t>(emitter_of_light_[index])], hit.p, u)
          : SampleLight(light, hit.p, u);
  if (!ls || (!transmissive && Dot(ls->wi, hit.ng) <= 0)) {
    return Vec3(0);
  }
  const Vec3 wi = frame.ToLocal(ls->wi);
  const Vec3 f = bsdf.Eval(wo, wi) * std::abs(wi.z);
  if (IsBlack(f) || IsBlack(ls->radiance)) {
    return Vec3(0);
  }
  const Vec3 origin = Offset(hit, ls->wi);
  Vec3 shadow_dir = ls->wi;
  float t_max = kInfinity;
  if (std::isfinite(ls->distance)) {
    // Aim from the offset origin at the sampled point and stop just short of it, so the
    // light's own geometry never counts as an occluder.
    const Vec3 to_light = (hit.p + ls->wi * ls->distance) - origin;
    const float length = Length(to_light);
    shadow_dir = to_light / length;
    t_max = length * (1 - 1e-4f);
  }
  ++counters->rays;
  if (geometry_.Occluded(origin, shadow_dir, t_max, hit.time)) {
    return Vec3(0);
  }
  const float select_pdf = LightSelectPdf();
  const float light_pdf = select_pdf * ls->pdf;
  const float weight = (ls->delta || settings_.light_sampling == LightSampling::kLightOnly)
                           ? 1.0f
                           : PowerHeuristic(light_pdf, bsdf.Pdf(wo, wi));
  return f * ls->radiance * (weight / light_pdf);
}

Vec3 PathTracer::Li(
    const Vec3& origin, const Vec3& dir, Pcg32& rng, PathCounters* counters, float time) const {
  const LightSampling mode = settings_.light_sampling;
  Vec3 radiance(0);
  Vec3 beta(1);
  Vec3 o = origin;
  Vec3 d = dir;
  bool specular = true;  // the camera ray counts as specular: emission is never MIS-weighted
  float prev_pdf = 0;
  Vec3 prev_p = origin;
  float path_length = 0;  // camera to the current vertex, for the texture footprint
  // Weight of emission reached by BSDF sampling; `light_pdf` is the density with which
  // next-event estimation at the previous vertex would have produced the same direction.
  auto hit_weight = [&](float light_pdf) {
    if (specular || mode == LightSampling::kBsdfOnly) {
      return 1.0f;
    }
    return mode == LightSampling::kLightOnly ? 0.0f : PowerHeuristic(prev_pdf, light_pdf);
  };
  for (int bounces = 0;; ++bounces) {
    ++counters->rays;
    counters->max_depth = std::max(counters->max_depth, bounces);
    SurfaceHit hit;
    if (!geometry_.Intersect(o, d, kInfinity, &hit, time)) {
      ++counters->misses;
      if (environment_ >= 0) {
        const Light& env = scene_.lights[static_cast<size_t>(environment_)];
        const float w = hit_weight(LightSelectPdf() * EnvironmentPdf(env, d));
        radiance += beta * EnvironmentRadiance(env, d) * w;
      }
      break;
    }
    if (hit.light >= 0) {
      const Light& light = scene_.lights[static_cast<size_t>(hit.light)];
      const Vec3 le = QuadEmission(light, d);
      if (!IsBlack(le)) {
        radiance += beta * le * hit_weight(LightSelectPdf() * QuadLightPdf(light, prev_p, hit.p));
      }
      break;  // emitters absorb: they have no BSDF
    }
    const Material& material = scene_.materials[static_cast<size_t>(
        scene_.objects[static_cast<size_t>(hit.object)].material)];
    path_length += hit.t;
    const Shading shading = Shade(material, hit, d, path_length * pixel_spread_, counters);
    if (!IsBlack(shading.emission) && Dot(hit.ng, d) < 0) {
      // Emission that varies over a shade-tree surface: found by BSDF sampling only.
      radiance += beta * shading.emission * hit_weight(0);
    }
    if (!IsBlack(material.emission) && Dot(hit.ng, d) < 0) {
      // A mesh light seen from its front: MIS against next-event estimation of its triangles.
      const int light = light_of_object_[static_cast<size_t>(hit.object)];
      const float pdf =
          light >= 0
              ? LightSelectPdf() * MeshPdf(emitters_[static_cast<size_t>(
                                               emitter_of_light_[static_cast<size_t>(light)])],
                                           prev_p, hit)
              : 0;
      radiance += beta * material.emission * hit_weight(pdf);
    }
    if (bounces >= settings_.max_depth) {
      break;
    }
    const bool transmissive = Transmissive(material, shading);
    if (!IsBlack(shading.normal)) {
      hit.ns = Dot(shading.normal, hit.ng) < 0 ? -shading.normal : shading.normal;
    }
    if (!transmissive && Dot(hit.ng, d) > 0) {
      // Opaque surfaces are two-sided: shade the side the ray arrives from.
      hit.ng = -hit.ng;
      hit.ns = -hit.ns;
    }
    const Frame frame = Frame::FromNormal(hit.ns);
    const Vec3 wo = frame.ToLocal(-d);
    const AnyBsdf any_bsdf = MakeBsdf(material, shading);
    const Bsdf& bsdf = any_bsdf.get();
    if (mode != LightSampling::kBsdfOnly && !bsdf.IsDelta() && !scene_.lights.empty()) {
      radiance += beta * SampleDirect(bsdf, frame, wo, hit, transmissive, rng, counters);
    }
    const float u_lobe = rng.NextFloat();
    const auto sample = bsdf.Sample(wo, u_lobe, rng.Next2D());
    if (!sample || sample->pdf == 0 || IsBlack(sample->f)) {
      break;
    }
    const Vec3 wi = frame.ToWorld(sample->wi);
    if (!transmissive && Dot(wi, hit.ng) <= 0) {
      break;  // the shading normal would let light leak through the geometric surface
    }
    beta *= sample->f * (std::abs(sample->wi.z) / sample->pdf);
    specular = sample->delta;
    prev_pdf = sample->pdf;
    prev_p = hit.p;
    if (bounces + 1 >= settings_.rr_start_depth) {
      const float q = std::max(0.05f, 1 - MaxComponent(beta));
      if (rng.NextFloat() < q) {
        break;
      }
      beta *= 1 / (1 - q);
    }
    o = Offset(hit, wi);
    d = wi;
  }
  return radiance;
}

PrimaryHit PathTracer::TracePrimary(const Vec3& origin,
                                    const Vec3& dir,
                                    const Vec3& forward,
                                    float time) const {
  PrimaryHit primary;
  SurfaceHit hit;
  if (!geometry_.Intersect(origin, dir, kInfinity, &hit, time)) {
    return primary;
  }
  primary.hit = true;
  primary.depth = hit.t * Dot(dir, forward);
  primary.normal = hit.ns;
  primary.position = hit.p;
  if (hit.object >= 0) {
    const Object& object = scene_.objects[static_cast<size_t>(hit.object)];
    primary.object = hit.object;
    primary.object_id = object.id;
    primary.albedo = Shade(scene_.materials[static_cast<size_t>(object.material)], hit, dir,
                           hit.t * pixel_spread_, nullptr)
                         .color;
  }
  return primary;
}

}  // namespace rendernode::renderer
