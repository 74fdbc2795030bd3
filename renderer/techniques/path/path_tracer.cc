#include "renderer/techniques/path/path_tracer.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "renderer/core/sampling.h"
#include "renderer/materials/surface_shading.h"
#include "renderer/techniques/direct_light.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();

}  // namespace

PathTracer::PathTracer(const FrameInputs& inputs)
    : scene_(inputs.scene),
      geometry_(inputs.geometry),
      lights_(inputs.lights),
      settings_(inputs.settings),
      pixel_spread_(PixelSpreadAngle(inputs.scene.camera, inputs.settings.height)) {}

Vec3 PathTracer::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* counters) const {
  return Trace(ray.origin, ray.dir, ray.time, settings_.max_depth, true, nullptr, rng, counters);
}

Vec3 PathTracer::Reflected(const Vec3& origin,
                           const Vec3& dir,
                           float time,
                           int max_depth,
                           float* first_hit_distance,
                           Pcg32& rng,
                           WorkCounters* counters) const {
  return Trace(origin, dir, time, max_depth, false, first_hit_distance, rng, counters);
}

Vec3 PathTracer::Trace(const Vec3& origin,
                       const Vec3& dir,
                       float time,
                       int max_depth,
                       bool first_emission,
                       float* first_hit_distance,
                       Pcg32& rng,
                       WorkCounters* counters) const {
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
  // 0 while at the first vertex when its emission (and the sky behind it) is not wanted.
  float emission_scale = first_emission ? 1.0f : 0.0f;
  auto hit_weight = [&](float light_pdf) {
    if (specular || mode == LightSampling::kBsdfOnly) {
      return emission_scale;
    }
    return emission_scale *
           (mode == LightSampling::kLightOnly ? 0.0f : PowerHeuristic(prev_pdf, light_pdf));
  };
  for (int bounces = 0;; ++bounces) {
    ++counters->rays;
    counters->max_depth = std::max(counters->max_depth, bounces);
    SurfaceHit hit;
    const bool found = geometry_.Intersect(o, d, kInfinity, &hit, time);
    if (bounces == 0 && first_hit_distance != nullptr) {
      *first_hit_distance = found ? hit.t : kInfinity;
    }
    if (!found) {
      ++counters->misses;
      if (const Light* env = lights_.environment()) {
        const float w = hit_weight(lights_.SelectPdf() * EnvironmentPdf(*env, d));
        radiance += beta * EnvironmentRadiance(*env, d) * w;
      }
      break;
    }
    if (hit.light >= 0) {
      const Light& light = scene_.lights[static_cast<size_t>(hit.light)];
      const Vec3 le = QuadEmission(light, d);
      if (!IsBlack(le)) {
        radiance +=
            beta * le * hit_weight(lights_.SelectPdf() * QuadLightPdf(light, prev_p, hit.p));
      }
      break;  // emitters absorb: they have no BSDF
    }
    const Material& material = scene_.materials[static_cast<size_t>(
        scene_.objects[static_cast<size_t>(hit.object)].material)];
    path_length += hit.t;
    const SurfaceShading shading =
        ShadeSurface(scene_, material, hit, d, path_length * pixel_spread_, counters);
    if (!IsBlack(shading.emission) && Dot(hit.ng, d) < 0) {
      // Emission that varies over a shade-tree surface: found by BSDF sampling only.
      radiance += beta * shading.emission * hit_weight(0);
    }
    if (!IsBlack(material.emission) && Dot(hit.ng, d) < 0) {
      // A mesh light seen from its front: MIS against next-event estimation of its triangles.
      const int light = lights_.MeshLightOf(hit.object);
      const float pdf =
          light >= 0 ? lights_.SelectPdf() * lights_.MeshPdf(light, prev_p, hit.p, hit.ng) : 0;
      radiance += beta * material.emission * hit_weight(pdf);
    }
    if (bounces >= max_depth) {
      break;
    }
    const bool transmissive = OrientForShading(material, shading, d, &hit);
    const Frame frame = Frame::FromNormal(hit.ns);
    const Vec3 wo = frame.ToLocal(-d);
    const AnyBsdf any_bsdf = MakeBsdf(material, shading);
    const Bsdf& bsdf = any_bsdf.get();
    if (mode != LightSampling::kBsdfOnly && !bsdf.IsDelta() && !lights_.empty()) {
      radiance += beta * SampleDirectLight(lights_, geometry_, mode, bsdf, frame, wo, hit,
                                           transmissive, rng, counters);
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
    o = OffsetRayOrigin(hit, wi);
    d = wi;
    emission_scale = 1;
  }
  return radiance;
}

TechniqueInfo PathTracerInfo() {
  TechniqueInfo info;
  info.name = "path";
  info.summary =
      "unidirectional path tracing with next-event estimation and MIS (unbiased; the reference)";
  info.unbiased = true;
  info.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<PathTracer>(inputs);
  };
  return info;
}

}  // namespace rendernode::renderer
