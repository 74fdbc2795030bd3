// Technique "path": unidirectional path tracing, the renderer's reference technique.
//
// For users: unbiased. Every camera sample follows one path through the scene; at each
// surface the direct light is estimated by next-event estimation (one light, chosen
// uniformly) combined with BSDF sampling by multiple importance sampling (power heuristic),
// and the path continues by sampling the BSDF. Russian roulette ends paths after
// `rr_start_depth` scattering bounces (mirror and smooth-glass bounces do not count: a path seen
// through a glass object is as long past it as one seen directly) with survival
// min(1, max(beta) x eta_scale x s), where eta_scale takes the 1/eta^2 of every refraction
// back out of the throughput and s is rr_survival_scale (1 by default), doubled once the path
// has met a refractive surface, unbiased by reweighting; `max_depth` bounds the path length,
// which is the estimator's only truncation. Settings used: max_depth, rr_start_depth,
// rr_survival_scale, light_sampling (kMultipleImportance; kBsdfOnly and kLightOnly are the two
// single-strategy estimators, kept to verify the combination).
//
// Fog (a homogeneous medium filling the scene's box): the camera ray and every path segment
// add light scattered once towards them, sampled equiangularly towards a point on a light
// (Kulla & Fajardo 2012; distances by the fog's mean extinction for lights at infinity), and
// paths scatter in the fog at free-flight distances (mean extinction, reweighted per channel)
// into Henyey-Greenstein directions; emission a path reaches from a scattering point is left to
// that in-scattering estimate. Shadow rays carry the fog's transmittance. A scattering event
// counts as a bounce.
//
// Emission is found three ways: quad and environment lights (MIS-weighted against next-event
// estimation), mesh lights (an emitting material: MIS against sampling its triangles by area),
// and varying shade-tree emission (BSDF sampling only). Opaque surfaces are two-sided.
//
// Camera samples come in batches (LiBatch): the paths of a batch advance together, a bounce at a
// time, their rays and shadow rays traced as Embree ray streams (the camera rays as a coherent
// one, which Embree traces in packets). In scenes with a quad light and no fog, the batch's paths
// at diffuse surfaces scatter four at a time in SIMD lanes once the others have advanced
// (diffuse_lanes.h: the BSDF sample, and next-event estimation of the paths that chose a quad).
// Each path draws from its own generator in the same order as alone, and each lane computes what
// the scalar code computes, so a batch gives exactly the estimates Li gives ray by ray.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_PATH_PATH_TRACER_H_
#define RENDERNODE_RENDERER_TECHNIQUES_PATH_PATH_TRACER_H_

#include <array>
#include <optional>
#include <span>

#include "renderer/geometry/embree_scene.h"
#include "renderer/lights/light_set.h"
#include "renderer/materials/bsdf.h"
#include "renderer/techniques/direct_light.h"
#include "renderer/techniques/media.h"
#include "renderer/techniques/technique.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {
namespace lanes {
struct Diffuse;  // diffuse_lanes.h
}  // namespace lanes

class PathTracer final : public Technique {
 public:
  explicit PathTracer(const FrameInputs& inputs);

  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override;
  void LiBatch(std::span<const CameraRay> rays,
               std::span<Pcg32* const> rngs,
               std::span<WorkCounters* const> work,
               std::span<Vec3> out) const override;
  bool batches() const override { return true; }

  // Radiance arriving at `origin` along `dir` for a path starting in the interiors `stack`,
  // as Li (emission and the sky included).
  Vec3 LiFrom(const Vec3& origin,
              const Vec3& dir,
              float time,
              const MediumStack& stack,
              Pcg32& rng,
              WorkCounters* work) const;

  // Radiance arriving at `origin` (in the interiors `stack`) along `dir` that the first surface
  // hit reflects: its own emission and the sky seen directly are left out (for techniques that
  // add direct light themselves), paths at most `max_depth` bounces long.
  // `first_hit_distance` (may be null) receives the distance to that surface, +inf on a miss.
  Vec3 Reflected(const Vec3& origin,
                 const Vec3& dir,
                 float time,
                 const MediumStack& stack,
                 int max_depth,
                 float* first_hit_distance,
                 Pcg32& rng,
                 WorkCounters* work) const;

  // Light from the scene's lights scattered once towards the ray's origin from [t0, t1] of
  // o + t d, in `medium` for a path in `stack`: one light, one distance (equiangular towards
  // the light's sampled point; exponential for lights at infinity), one shadow ray.
  Vec3 InScatter(const Vec3& o,
                 const Vec3& d,
                 const HomogeneousMedium& medium,
                 float t0,
                 float t1,
                 const MediumStack& stack,
                 float time,
                 Pcg32& rng,
                 WorkCounters* work) const;

  const SceneMedia& media() const { return media_; }
  // The interiors the camera is in.
  const MediumStack& camera_stack() const { return camera_stack_; }

 private:
  // One path in flight: its next ray, what it carries, and the shadow ray its last vertex asks
  // for (traced by the caller before the path goes on). Start sets every field: a field added
  // here is added there.
  struct PathState {
    MediumStack stack;  // the interiors the path is in
    int crossings = 0;  // interface surfaces stepped through
    int bounces = 0;
    int scatterings = 0;  // bounces that were not delta (mirror, smooth glass): the roulette's
    int max_depth = 0;
    Vec3 radiance{0};
    Vec3 beta{1};
    Vec3 o, d;  // the next ray
    float time = 0;
    bool specular = true;  // the camera ray counts as specular: emission is never MIS-weighted
    float prev_pdf = 0;
    Vec3 prev_p;
    float path_length = 0;  // camera to the current vertex, for the texture footprint
    // Weight of emission reached by BSDF sampling; 0 while at the first vertex when its emission
    // (and the sky behind it) is not wanted.
    float emission_scale = 1;
    float eta_scale = 1;       // the eta^2 of the refractions crossed (Russian roulette)
    float survival_scale = 1;  // the roulette's, larger once the path has met glass
    float* first_hit_distance = nullptr;
    bool done = false;
    bool has_shadow = false;  // `shadow` is next-event estimation's, weighted by the throughput
    ShadowQuery shadow;
  };
  // Where a path begins: its first ray, the interiors it starts in, its length bound, whether
  // the emission (and sky) its first ray reaches counts, and where the distance to its first
  // surface goes (may be null).
  struct PathStart {
    Vec3 origin, dir;
    float time = 0;
    const MediumStack* stack = nullptr;
    int max_depth = 0;
    bool first_emission = true;
    float* first_hit_distance = nullptr;
  };
  // A diffuse surface a path scatters at, kept while the batch's other paths advance: its
  // albedo and whether light from behind it counts (the hit, oriented for shading, stays in the
  // batch's hits; the shading frame is computed again from it).
  struct DiffusePoint {
    Vec3 albedo;
    bool transmissive = false;
  };
  // A diffuse vertex of a batch: its path, point, hit, generator and counters. (No default
  // values: the batch's arrays of them are filled as far as they are used, not cleared.)
  struct DiffuseVertex {
    PathState* path;
    const DiffusePoint* point;
    const SurfaceHit* hit;
    Pcg32* rng;
    WorkCounters* work;
  };
  // Scatter at up to four diffuse vertices at once, in SIMD lanes (diffuse_lanes_ must be set;
  // next-event estimation of a quad light in the lanes too): the same draws and the same
  // results, bit for bit.
  void ScatterDiffuseLanes(std::span<const DiffuseVertex> vertices) const;
  // The vertex of each lane: lanes past the last vertex repeat it (nothing is drawn for them,
  // and their results are dropped).
  using Lanes = std::array<const DiffuseVertex*, 4>;
  static Lanes LanesOf(std::span<const DiffuseVertex> vertices);
  // The lanes' hits, arrival directions, albedos and throughputs.
  static lanes::Diffuse GatherLanes(const Lanes& v);
  // Next-event estimation at `x` by the scalar code, in the shading frame lane `lane` of `l`
  // computed, for a lane whose light (`index`, the point's numbers `u`) is not a quad.
  void LightLaneByScalar(const lanes::Diffuse& l,
                         int lane,
                         const DiffuseVertex& x,
                         size_t index,
                         std::array<float, 2> u) const;
  // Next-event estimation's result in `lane` into its path's shadow query.
  static void TakeLightLane(const lanes::Diffuse& l, int lane, const DiffuseVertex& x);
  // A BSDF sample a path takes: its world direction, the next ray's origin, the factor on the
  // throughput (f |cos| / pdf), the pdf, the eta crossed and whether the lobe was a delta.
  struct Continuation {
    Vec3 dir, origin, weight;
    float pdf = 0;
    float eta = 1;
    bool delta = false;
  };
  // The path past a BSDF sample at `hit`: the roulette, then its next ray. Always inlined: at
  // its calls the sample's fields are still in registers.
  [[gnu::always_inline]] inline void Continue(PathState& path,
                                              const SurfaceHit& hit,
                                              bool transmissive,
                                              const Continuation& next,
                                              Pcg32& rng) const;
  // Sets `path` to `start` and the frame's roulette (in place: a PathState is large).
  void Start(const PathStart& start, PathState* path) const;
  // Moves `path` past what its ray found (`hit` when `found`): adds the light seen there and
  // either ends the path or sets its next ray, leaving next-event estimation's shadow ray in
  // path.shadow (path.has_shadow).
  // With `diffuse` set, a diffuse surface's scattering is left to the caller: Advance writes
  // the point there and returns true (the caller finishes it with ScatterDiffuseLanes);
  // otherwise it returns false.
  bool Advance(PathState& path,
               bool found,
               SurfaceHit& hit,
               Pcg32& rng,
               WorkCounters* work,
               DiffusePoint* diffuse = nullptr) const;
  // Advance's end at a surface that scatters: ScatterLight, then ScatterBsdf. The BSDF at `at`
  // is of its own type, so its calls bind statically.
  template <typename B>
  void Scatter(PathState& path, const ScatterPoint<B>& at, Pcg32& rng, WorkCounters* work) const;
  // Next-event estimation's shadow ray from `at` (path.has_shadow).
  template <typename B>
  void ScatterLight(PathState& path,
                    const ScatterPoint<B>& at,
                    Pcg32& rng,
                    WorkCounters* work) const;
  // The next direction, sampled from the BSDF at `at`, and the roulette: ends the path or sets
  // its next ray.
  template <typename B>
  void ScatterBsdf(PathState& path, const ScatterPoint<B>& at, Pcg32& rng) const;
  // Russian roulette for `path` at its current scattering count: false when it ends, else its
  // throughput reweighted.
  bool Survives(PathState& path, Pcg32& rng) const;
  // MIS weight of emission the path's last BSDF sample reached, which next-event estimation
  // would have found with density `light_pdf`.
  float HitWeight(const PathState& path, float light_pdf) const;
  // One path from `start`, ray by ray: its estimate.
  Vec3 Trace(const PathStart& start, Pcg32& rng, WorkCounters* work) const;

  const Scene& scene_;
  const EmbreeScene& geometry_;
  const LightSet& lights_;
  const RenderSettings& settings_;
  // A path's roulette survival scale once it has met glass: rr_survival_scale, doubled.
  float glass_survival_scale_ = 1;
  float pixel_spread_ = 0;  // angle a pixel subtends at the camera (radians)
  // Whether diffuse vertices scatter in SIMD lanes: MIS, a quad light, no media.
  bool diffuse_lanes_ = false;
  SceneMedia media_;
  MediumStack camera_stack_;
};

// The registry entry of the path tracer.
TechniqueInfo PathTracerInfo();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_PATH_PATH_TRACER_H_
