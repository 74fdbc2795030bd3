#include "renderer/path_tracer.h"

#include <cmath>
#include <limits>

#include "renderer/lights.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();

}  // namespace

PathTracer::PathTracer(const Scene& scene,
                       const EmbreeScene& geometry,
                       const RenderSettings& settings)
    : scene_(scene), geometry_(geometry), settings_(settings) {
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    if (scene.lights[i].type == LightType::kEnvironment) {
      environment_ = static_cast<int>(i);
    }
  }
  epsilon_ = 1e-4f;
}

Vec3 PathTracer::Offset(const SurfaceHit& hit, const Vec3& dir) const {
  // Proportional to the coordinates' magnitude, so float rounding at the hit point never puts
  // the new origin behind the surface.
  const float scale = std::max({1.0f, std::abs(hit.p.x), std::abs(hit.p.y), std::abs(hit.p.z)});
  const float eps = epsilon_ * scale;
  return hit.p + hit.ng * (Dot(dir, hit.ng) > 0 ? eps : -eps);
}

Vec3 PathTracer::BaseColor(const Material& material,
                           const SurfaceHit& hit,
                           PathCounters* counters) const {
  if (material.base_color_texture != nullptr) {
    if (counters != nullptr) {
      ++counters->texture_samples;
      counters->texel_bytes += 4 * static_cast<int64_t>(sizeof(Vec3));  // bilinear: 4 texels
    }
    return material.base_color_texture->Sample(hit.u, hit.v);
  }
  return material.base_color;
}

AnyBsdf PathTracer::MakeBsdf(const Material& material,
                             const SurfaceHit& hit,
                             PathCounters* counters) const {
  const Vec3 color = BaseColor(material, hit, counters);
  const float alpha = material.roughness * material.roughness;
  switch (material.type) {
    case MaterialType::kDiffuse:
      return AnyBsdf(DiffuseBsdf(color));
    case MaterialType::kConductor:
      return AnyBsdf(ConductorBsdf(color, alpha));
    case MaterialType::kDielectric:
      return AnyBsdf(DielectricBsdf(material.ior, alpha, color));
  }
  return AnyBsdf(DiffuseBsdf(color));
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
  const auto ls = SampleLight(light, hit.p, u);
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
    if (bounces >= settings_.max_depth) {
      break;
    }
    const Material& material = scene_.materials[static_cast<size_t>(
        scene_.objects[static_cast<size_t>(hit.object)].material)];
    const bool transmissive = material.type == MaterialType::kDielectric;
    if (!transmissive && Dot(hit.ng, d) > 0) {
      // Opaque surfaces are two-sided: shade the side the ray arrives from.
      hit.ng = -hit.ng;
      hit.ns = -hit.ns;
    }
    const Frame frame = Frame::FromNormal(hit.ns);
    const Vec3 wo = frame.ToLocal(-d);
    const AnyBsdf any_bsdf = MakeBsdf(material, hit, counters);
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
    primary.albedo =
        BaseColor(scene_.materials[static_cast<size_t>(object.material)], hit, nullptr);
  }
  return primary;
}

}  // namespace rendernode::renderer
