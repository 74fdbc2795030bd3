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

// Russian roulette past `rr_start_depth`: false when the path ends, else `beta` reweighted.
// It plays on the throughput with the 1/eta^2 of refractions taken out (`eta_scale`, the product
// of the eta^2 crossed): radiance entering glass is compressed, not absorbed, and a path inside a
// glass ball carrying it is no weaker than one outside. Paths at or above unit throughput always
// go on (max_depth bounds them).
bool Survives(int next_bounce, int rr_start_depth, float eta_scale, Vec3* beta, Pcg32& rng) {
  if (next_bounce < rr_start_depth) {
    return true;
  }
  const float survival = MaxComponent(*beta) * eta_scale;
  if (survival >= 1) {
    return true;
  }
  if (!(survival > 0) || rng.NextFloat() >= survival) {
    return false;
  }
  *beta *= 1 / survival;
  return true;
}

}  // namespace

PathTracer::PathTracer(const FrameInputs& inputs)
    : scene_(inputs.scene),
      geometry_(inputs.geometry),
      lights_(inputs.lights),
      settings_(inputs.settings),
      pixel_spread_(PixelSpreadAngle(inputs.scene.camera, inputs.settings.height)),
      media_(inputs.scene, inputs.geometry),
      camera_stack_(media_.StackAt(inputs.camera.pose().position, inputs.camera.FrameTime())) {}

Vec3 PathTracer::InScatter(const Vec3& o,
                           const Vec3& d,
                           const HomogeneousMedium& fog,
                           float t0,
                           float t1,
                           const MediumStack& stack,
                           float time,
                           Pcg32& rng,
                           WorkCounters* work) const {
  if (lights_.empty()) {
    return Vec3(0);
  }
  const size_t index = lights_.Select(rng.NextFloat());
  const auto u = rng.Next2D();
  const float u_distance = rng.NextFloat();
  const Light& light = scene_.lights[index];
  float s = 0, pdf = 0;
  bool aimed = false;
  if (light.type != LightType::kEnvironment && light.type != LightType::kDirectional) {
    // The light's point `u` picks (as seen from the segment's middle) to aim the distance at.
    const Vec3 middle = o + d * (0.5f * (t0 + t1));
    if (const auto q = lights_.Sample(index, middle, u); q && std::isfinite(q->distance)) {
      aimed = SampleEquiangular(o, d, t0, t1, middle + q->wi * q->distance, u_distance, &s, &pdf);
    }
  }
  if (!aimed) {
    // The fog's own fall-off, truncated to the segment.
    const float mass = 1 - std::exp(-fog.sigma_bar * (t1 - t0));
    if (!(mass > 0)) {
      return Vec3(0);
    }
    s = t0 - std::log(1 - u_distance * mass) / fog.sigma_bar;
    pdf = fog.sigma_bar * std::exp(-fog.sigma_bar * (s - t0)) / mass;
  }
  const Vec3 x = o + d * s;
  const auto ls = lights_.Sample(index, x, u);
  if (!ls || !(ls->pdf > 0) || !(pdf > 0) || IsBlack(ls->radiance)) {
    return Vec3(0);
  }
  const float t_max = std::isfinite(ls->distance) ? ls->distance * (1 - 1e-4f) : kInfinity;
  ++work->rays;
  const Vec3 survived = media_.Visibility(stack, x, ls->wi, t_max, time, work);
  if (IsBlack(survived)) {
    return Vec3(0);
  }
  const float run = s - t0;
  const Vec3 to_camera(std::exp(-fog.sigma_t.x * run), std::exp(-fog.sigma_t.y * run),
                       std::exp(-fog.sigma_t.z * run));
  // The light travels along -wi and scatters into -d.
  const float phase = HenyeyGreenstein(Dot(ls->wi, d), fog.medium.g);
  return fog.medium.sigma_s * to_camera * survived * ls->radiance *
         (phase / (pdf * lights_.SelectPdf() * ls->pdf));
}

Vec3 PathTracer::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* counters) const {
  return Trace(ray.origin, ray.dir, ray.time, camera_stack_, settings_.max_depth, true, nullptr,
               rng, counters);
}

Vec3 PathTracer::LiFrom(const Vec3& origin,
                        const Vec3& dir,
                        float time,
                        const MediumStack& stack,
                        Pcg32& rng,
                        WorkCounters* counters) const {
  return Trace(origin, dir, time, stack, settings_.max_depth, true, nullptr, rng, counters);
}

Vec3 PathTracer::Reflected(const Vec3& origin,
                           const Vec3& dir,
                           float time,
                           const MediumStack& stack,
                           int max_depth,
                           float* first_hit_distance,
                           Pcg32& rng,
                           WorkCounters* counters) const {
  return Trace(origin, dir, time, stack, max_depth, false, first_hit_distance, rng, counters);
}

Vec3 PathTracer::Trace(const Vec3& origin,
                       const Vec3& dir,
                       float time,
                       const MediumStack& start,
                       int max_depth,
                       bool first_emission,
                       float* first_hit_distance,
                       Pcg32& rng,
                       WorkCounters* counters) const {
  const LightSampling mode = settings_.light_sampling;
  MediumStack stack = start;  // the interiors the path is in
  int crossings = 0;          // interface surfaces stepped through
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
  float eta_scale = 1;  // the eta^2 of the refractions crossed (Survives)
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
    if (bounces == 0 && crossings == 0 && first_hit_distance != nullptr) {
      *first_hit_distance = found ? hit.t : kInfinity;
    }
    if (const SceneMedia::Stretch stretch =
            media_.StretchOf(stack, o, d, found ? hit.t : kInfinity);
        stretch.medium != nullptr) {
      const HomogeneousMedium& fog = *stretch.medium;
      if (bounces < max_depth) {
        radiance += beta * InScatter(o, d, fog, stretch.t0, stretch.t1, stack, time, rng, counters);
      }
      if (const std::optional<float> s =
              FreeFlight(fog, stretch.t0, stretch.t1, rng.NextFloat(), &beta)) {
        if (bounces >= max_depth) {
          break;
        }
        o = o + d * *s;
        prev_p = o;
        d = SampleHenyeyGreenstein(d, fog.medium.g, rng.Next2D());
        specular = false;
        emission_scale = 0;  // what this direction reaches directly, InScatter has counted
        if (!Survives(bounces + 1, settings_.rr_start_depth, eta_scale, &beta, rng)) {
          break;
        }
        continue;
      }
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
    if (media_.IsInterface(hit.object)) {
      // An invisible boundary: the path goes on along d, into or out of the object's medium;
      // not a bounce.
      if (++crossings > SceneMedia::kMaxCrossings) {
        break;
      }
      stack.Cross(hit.object);
      path_length += hit.t;
      o = OffsetRayOrigin(hit, d);
      --bounces;
      continue;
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
      const MediumPath path{media_, stack, d};
      radiance +=
          beta * SampleDirectLight(lights_, geometry_, mode, bsdf, frame, wo, hit, transmissive,
                                   rng, counters, media_.empty() ? nullptr : &path);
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
    eta_scale *= sample->eta * sample->eta;
    specular = sample->delta;
    prev_pdf = sample->pdf;
    prev_p = hit.p;
    if (!Survives(bounces + 1, settings_.rr_start_depth, eta_scale, &beta, rng)) {
      break;
    }
    stack = media_.After(stack, hit, d, wi);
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
  info.media = true;
  info.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<PathTracer>(inputs);
  };
  return info;
}

}  // namespace rendernode::renderer
