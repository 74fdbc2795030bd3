// Direct light at a surface point by next-event estimation, shared by the techniques that
// shade surfaces with the scene's lights (path, vpl, irradiance_cache), and the ray offset
// they leave surfaces with. Inline: both run once per path vertex.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_DIRECT_LIGHT_H_
#define RENDERNODE_RENDERER_TECHNIQUES_DIRECT_LIGHT_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <optional>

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

// A shadow ray next-event estimation asks for, and what it adds when nothing blocks it. `dir`
// need not be unit length: t_max is in its units (an occlusion test has no use for distances).
struct ShadowQuery {
  Vec3 origin, dir;
  float t_max = 0;
  float time = 0;
  Vec3 contribution;       // weighted light arriving, if unblocked
  bool needs_test = true;  // false: visibility is already in `contribution` (media)
};

// A surface point a path scatters at, as next-event estimation sees it: the BSDF there in its
// shading frame (`B` is Bsdf, or a BSDF's own type when the caller knows it: its calls then bind
// statically), the direction back along the path in that frame, the hit, and whether light from
// behind the surface counts. Built at the call; it refers to the caller's objects.
template <typename B>
struct ScatterPoint {
  const B& bsdf;
  const Frame& frame;
  const Vec3& wo;
  const SurfaceHit& hit;
  bool transmissive = false;
};

// Light `index` (as LightSet::Select chose it) sampled from `at.hit` at the numbers `u`: the
// shadow ray to test and the light it brings, written to `q` (in place: the query is read back
// at once, and a copy of a struct just written stalls); false, and `q` unspecified, when the
// sample brings none. With
// kMultipleImportance the light is weighted by the power heuristic against sampling the BSDF
// (the caller then adds emission found by BSDF sampling with the matching weight), else
// unweighted. Without `media`, tracing the query is left to the caller (a path tracer tests many
// at once); with it, the media's transmittance along the shadow ray is traced here and folded
// into the contribution (no test left to do).
template <typename B>
bool PrepareDirectLightFrom(const LightSet& lights,
                            LightSampling mode,
                            const ScatterPoint<B>& at,
                            size_t index,
                            std::array<float, 2> u,
                            WorkCounters* counters,
                            ShadowQuery* q,
                            const MediumPath* media = nullptr) {
  const SurfaceHit& hit = at.hit;
  const Vec3& wo = at.wo;
  const auto ls = lights.Sample(index, hit.p, u);
  if (!ls || (!at.transmissive && Dot(ls->wi, hit.ng) <= 0)) {
    return false;
  }
  const Vec3 wi = at.frame.ToLocal(ls->wi);
  const Vec3 f = at.bsdf.Eval(wo, wi) * std::abs(wi.z);
  if (IsBlack(f) || IsBlack(ls->radiance)) {
    return false;
  }
  q->origin = OffsetRayOrigin(hit, ls->wi);
  q->dir = ls->wi;
  q->t_max = std::numeric_limits<float>::infinity();
  q->time = hit.time;
  q->needs_test = true;
  if (std::isfinite(ls->distance)) {
    // Aim from the offset origin at the sampled point and stop just short of it, so the
    // light's own geometry never counts as an occluder. The media's transmittance needs
    // distances along a unit direction; a bare occlusion test takes the segment as it is (no
    // square root and division on the way to the ray).
    const Vec3 to_light = (hit.p + ls->wi * ls->distance) - q->origin;
    if (media == nullptr) {
      q->dir = to_light;
      q->t_max = 1 - 1e-4f;
    } else {
      const float length = Length(to_light);
      q->dir = to_light / length;
      q->t_max = length * (1 - 1e-4f);
    }
  }
  ++counters->rays;
  Vec3 survived(1);
  if (media != nullptr) {
    survived =
        media->media.Visibility(media->media.After(media->stack, hit, media->arrival, ls->wi),
                                q->origin, q->dir, q->t_max, hit.time, counters);
    if (IsBlack(survived)) {
      return false;
    }
    q->needs_test = false;
  }
  const float light_pdf = lights.SelectPdf() * ls->pdf;
  const float weight_over_pdf = (ls->delta || mode != LightSampling::kMultipleImportance)
                                    ? 1 / light_pdf
                                    : PowerHeuristicOverPdf(light_pdf, at.bsdf.Pdf(wo, wi));
  const Vec3 direct = f * ls->radiance * weight_over_pdf;
  q->contribution = media == nullptr ? direct : direct * survived;
  return true;
}

// PrepareDirectLightFrom of one light chosen uniformly, its numbers drawn from `rng`.
template <typename B>
bool PrepareDirectLight(const LightSet& lights,
                        LightSampling mode,
                        const ScatterPoint<B>& at,
                        Pcg32& rng,
                        WorkCounters* counters,
                        ShadowQuery* q,
                        const MediumPath* media = nullptr) {
  const size_t index = lights.Select(rng.NextFloat());
  const auto u = rng.Next2D();
  return PrepareDirectLightFrom(lights, mode, at, index, u, counters, q, media);
}

// PrepareDirectLight with its shadow ray traced: the light arriving.
inline Vec3 SampleDirectLight(const LightSet& lights,
                              const EmbreeScene& geometry,
                              LightSampling mode,
                              const ScatterPoint<Bsdf>& at,
                              Pcg32& rng,
                              WorkCounters* counters,
                              const MediumPath* media = nullptr) {
  ShadowQuery q;
  if (!PrepareDirectLight(lights, mode, at, rng, counters, &q, media) ||
      (q.needs_test && geometry.Occluded(q.origin, q.dir, q.t_max, q.time))) {
    return Vec3(0);
  }
  return q.contribution;
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_DIRECT_LIGHT_H_
