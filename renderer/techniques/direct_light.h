// Direct light at a surface point by next-event estimation, shared by the techniques that
// shade surfaces with the scene's lights (path, vpl, irradiance_cache), and the ray offset
// they leave surfaces with. Inline: both run once per path vertex.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_DIRECT_LIGHT_H_
#define RENDERNODE_RENDERER_TECHNIQUES_DIRECT_LIGHT_H_

#include <algorithm>
#include <cmath>
#include <limits>

#include "renderer/core/sampling.h"
#include "renderer/film/performance_image.h"
#include "renderer/geometry/embree_scene.h"
#include "renderer/lights/light_set.h"
#include "renderer/materials/bsdf.h"
#include "renderer/scene/render_settings.h"
#include "renderer/techniques/media.h"

namespace rendernode::renderer {

// A path's media at a surface: the scene's media, the interiors the path is in and the
// direction it arrived along (which side of the surface it is on).
struct MediumPath {
  const SceneMedia& media;
  const MediumStack& stack;
  const Vec3& arrival;
};

// One light chosen uniformly, sampled from `hit` and tested for visibility (and attenuated by
// the media along the shadow ray when `media` is given); with
// kMultipleImportance weighted by the power heuristic against sampling `bsdf` (the caller then
// adds emission found by BSDF sampling with the matching weight), else unweighted.
inline Vec3 SampleDirectLight(const LightSet& lights,
                              const EmbreeScene& geometry,
                              LightSampling mode,
                              const Bsdf& bsdf,
                              const Frame& frame,
                              const Vec3& wo,
                              const SurfaceHit& hit,
                              bool transmissive,
                              Pcg32& rng,
                              WorkCounters* counters,
                              const MediumPath* media = nullptr) {
  const size_t index = lights.Select(rng.NextFloat());
  const auto u = rng.Next2D();
  const auto ls = lights.Sample(index, hit.p, u);
  if (!ls || (!transmissive && Dot(ls->wi, hit.ng) <= 0)) {
    return Vec3(0);
  }
  const Vec3 wi = frame.ToLocal(ls->wi);
  const Vec3 f = bsdf.Eval(wo, wi) * std::abs(wi.z);
  if (IsBlack(f) || IsBlack(ls->radiance)) {
    return Vec3(0);
  }
  const Vec3 origin = OffsetRayOrigin(hit, ls->wi);
  Vec3 shadow_dir = ls->wi;
  float t_max = std::numeric_limits<float>::infinity();
  if (std::isfinite(ls->distance)) {
    // Aim from the offset origin at the sampled point and stop just short of it, so the
    // light's own geometry never counts as an occluder.
    const Vec3 to_light = (hit.p + ls->wi * ls->distance) - origin;
    const float length = Length(to_light);
    shadow_dir = to_light / length;
    t_max = length * (1 - 1e-4f);
  }
  ++counters->rays;
  Vec3 survived(1);
  if (media == nullptr) {
    if (geometry.Occluded(origin, shadow_dir, t_max, hit.time)) {
      return Vec3(0);
    }
  } else {
    survived =
        media->media.Visibility(media->media.After(media->stack, hit, media->arrival, ls->wi),
                                origin, shadow_dir, t_max, hit.time, counters);
    if (IsBlack(survived)) {
      return Vec3(0);
    }
  }
  const float select_pdf = lights.SelectPdf();
  const float light_pdf = select_pdf * ls->pdf;
  const float weight = (ls->delta || mode != LightSampling::kMultipleImportance)
                           ? 1.0f
                           : PowerHeuristic(light_pdf, bsdf.Pdf(wo, wi));
  const Vec3 direct = f * ls->radiance * (weight / light_pdf);
  return media == nullptr ? direct : direct * survived;
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_DIRECT_LIGHT_H_
