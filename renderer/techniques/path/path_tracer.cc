#include "renderer/techniques/path/path_tracer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <type_traits>
#include <vector>

#include "renderer/core/sampling.h"
#include "renderer/materials/surface_shading.h"
#include "renderer/techniques/path/diffuse_lanes.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();

// Russian roulette's survival is doubled for a path once it has met a refractive surface. Such a
// path goes on to light next-event estimation cannot aim at (the caustics behind and inside
// glass, which shadow rays do not cross): what it finds is rare and bright, and the roulette's
// 1/q multiplies the square of it. Measured on the Cornell box with a smooth and a rough glass
// cube (48 seeds, 4x4 regions): without it one region kept 1.25x Mitsuba's MSE at equal
// samples; with it none is above Mitsuba's beyond its noise, for 10% more time there. Paths
// that never meet glass are untouched (docs/performance.md, "Roulette after glass").
constexpr float kRefractedSurvivalScale = 2;

// `v` if `keep`, else zero, by mask: whether a shadow ray is blocked is as good as a coin toss
// to the branch predictor. (Adding the zero leaves a sum as it was.)
Vec3 KeptIf(bool keep, const Vec3& v) {
  return {SelectByMask(keep, v.x, 0), SelectByMask(keep, v.y, 0), SelectByMask(keep, v.z, 0)};
}

}  // namespace

PathTracer::PathTracer(const FrameInputs& inputs)
    : scene_(inputs.scene),
      geometry_(inputs.geometry),
      lights_(inputs.lights),
      settings_(inputs.settings),
      glass_survival_scale_(inputs.settings.rr_survival_scale * kRefractedSurvivalScale),
      pixel_spread_(PixelSpreadAngle(inputs.scene.camera, inputs.settings.height)),
      media_(inputs.scene, inputs.geometry),
      camera_stack_(media_.StackAt(inputs.camera.pose().position, inputs.camera.FrameTime())) {
  diffuse_lanes_ = settings_.light_sampling == LightSampling::kMultipleImportance &&
                   media_.empty() && lights_.AnyQuad();
}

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
  return Trace({.origin = ray.origin,
                .dir = ray.dir,
                .time = ray.time,
                .stack = &camera_stack_,
                .max_depth = settings_.max_depth},
               rng, counters);
}

Vec3 PathTracer::LiFrom(const Vec3& origin,
                        const Vec3& dir,
                        float time,
                        const MediumStack& stack,
                        Pcg32& rng,
                        WorkCounters* counters) const {
  return Trace({.origin = origin,
                .dir = dir,
                .time = time,
                .stack = &stack,
                .max_depth = settings_.max_depth},
               rng, counters);
}

Vec3 PathTracer::Reflected(const Vec3& origin,
                           const Vec3& dir,
                           float time,
                           const MediumStack& stack,
                           int max_depth,
                           float* first_hit_distance,
                           Pcg32& rng,
                           WorkCounters* counters) const {
  return Trace({.origin = origin,
                .dir = dir,
                .time = time,
                .stack = &stack,
                .max_depth = max_depth,
                .first_emission = false,
                .first_hit_distance = first_hit_distance},
               rng, counters);
}

void PathTracer::Start(const PathStart& start, PathState* path) const {
  // Field by field, in place, once per camera sample: assigning a PathState{} would copy a
  // temporary from stores just made (which the processor cannot forward) and clear the unused
  // shadow query too. Every field but `shadow` (unread while has_shadow is false) is set.
  PathState& p = *path;
  p.stack = *start.stack;
  p.crossings = 0;
  p.bounces = 0;
  p.scatterings = 0;
  p.max_depth = start.max_depth;
  p.radiance = Vec3(0);
  p.beta = Vec3(1);
  p.o = start.origin;
  p.d = start.dir;
  p.time = start.time;
  p.specular = true;
  p.prev_pdf = 0;
  p.prev_p = start.origin;
  p.path_length = 0;
  p.emission_scale = start.first_emission ? 1.0f : 0.0f;
  p.eta_scale = 1;
  p.survival_scale = settings_.rr_survival_scale;
  p.first_hit_distance = start.first_hit_distance;
  p.done = false;
  p.has_shadow = false;
}

float PathTracer::HitWeight(const PathState& path, float light_pdf) const {
  const LightSampling mode = settings_.light_sampling;
  if (path.specular || mode == LightSampling::kBsdfOnly) {
    return path.emission_scale;
  }
  return path.emission_scale *
         (mode == LightSampling::kLightOnly ? 0.0f : PowerHeuristic(path.prev_pdf, light_pdf));
}

// Russian roulette once the path has scattered `scatterings` times (delta bounces not counted)
// and that is at least `rr_start_depth`: false when the path ends, else `beta` reweighted.
// It plays on the throughput times the product of the eta^2 crossed, which takes the 1/eta^2 of
// refractions back out (radiance entering glass is compressed, not absorbed, and a path inside
// a glass ball carrying it is no weaker than one outside), times the path's survival scale (the
// scene's rr_survival_scale, doubled by kRefractedSurvivalScale once the path has met glass).
// Paths whose scaled throughput is at least 1 always go on (max_depth bounds them).
bool PathTracer::Survives(PathState& s, Pcg32& rng) const {
  if (s.scatterings < settings_.rr_start_depth) {
    return true;
  }
  const float survival = MaxComponent(s.beta) * (s.eta_scale * s.survival_scale);
  if (survival >= 1) {
    return true;
  }
  if (!(survival > 0) || rng.NextFloat() >= survival) {
    return false;
  }
  s.beta *= 1 / survival;
  return true;
}

bool PathTracer::Advance(PathState& s,
                         bool found,
                         SurfaceHit& hit,
                         Pcg32& rng,
                         WorkCounters* counters,
                         DiffusePoint* diffuse) const {
  if (s.bounces == 0 && s.crossings == 0 && s.first_hit_distance != nullptr) {
    *s.first_hit_distance = found ? hit.t : kInfinity;
  }
  if (const SceneMedia::Stretch stretch =
          media_.empty() ? SceneMedia::Stretch{}
                         : media_.StretchOf(s.stack, s.o, s.d, found ? hit.t : kInfinity);
      stretch.medium != nullptr) {
    const HomogeneousMedium& fog = *stretch.medium;
    if (s.bounces < s.max_depth) {
      s.radiance +=
          s.beta * InScatter(s.o, s.d, fog, stretch.t0, stretch.t1, s.stack, s.time, rng, counters);
    }
    if (const std::optional<float> t =
            FreeFlight(fog, stretch.t0, stretch.t1, rng.NextFloat(), &s.beta)) {
      if (s.bounces >= s.max_depth) {
        s.done = true;
        return false;
      }
      s.o = s.o + s.d * *t;
      s.prev_p = s.o;
      s.d = SampleHenyeyGreenstein(s.d, fog.medium.g, rng.Next2D());
      s.specular = false;
      s.emission_scale = 0;  // what this direction reaches directly, InScatter has counted
      ++s.scatterings;
      s.done = !Survives(s, rng);
      ++s.bounces;
      return false;
    }
  }
  if (!found) {
    ++counters->misses;
    if (const Light* env = lights_.environment()) {
      const float w = HitWeight(s, lights_.SelectPdf() * EnvironmentPdf(*env, s.d));
      s.radiance += s.beta * EnvironmentRadiance(*env, s.d) * w;
    }
    s.done = true;
    return false;
  }
  if (hit.light >= 0) {
    const auto light = static_cast<size_t>(hit.light);
    const Vec3 le = lights_.QuadEmission(light, s.d);
    if (!IsBlack(le)) {
      s.radiance +=
          s.beta * le * HitWeight(s, lights_.SelectPdf() * lights_.QuadPdf(light, s.prev_p, hit.p));
    }
    s.done = true;  // emitters absorb: they have no BSDF
    return false;
  }
  if (media_.IsInterface(hit.object)) {
    // An invisible boundary: the path goes on along d, into or out of the object's medium;
    // not a bounce.
    if (++s.crossings > SceneMedia::kMaxCrossings) {
      s.done = true;
      return false;
    }
    s.stack.Cross(hit.object);
    s.path_length += hit.t;
    s.o = OffsetRayOrigin(hit, s.d);
    return false;
  }
  const Material& material =
      scene_
          .materials[static_cast<size_t>(scene_.objects[static_cast<size_t>(hit.object)].material)];
  s.path_length += hit.t;
  const SurfaceShading shading =
      ShadeSurface(scene_, material, hit, s.d, s.path_length * pixel_spread_, counters);
  if (!IsBlack(shading.emission) && Dot(hit.ng, s.d) < 0) {
    // Emission that varies over a shade-tree surface: found by BSDF sampling only.
    s.radiance += s.beta * shading.emission * HitWeight(s, 0);
  }
  if (!IsBlack(material.emission) && Dot(hit.ng, s.d) < 0) {
    // A mesh light seen from its front: MIS against next-event estimation of its triangles.
    const int light = lights_.MeshLightOf(hit.object);
    const float pdf =
        light >= 0 ? lights_.SelectPdf() * lights_.MeshPdf(light, s.prev_p, hit.p, hit.ng) : 0;
    s.radiance += s.beta * material.emission * HitWeight(s, pdf);
  }
  if (s.bounces >= s.max_depth) {
    s.done = true;
    return false;
  }
  const bool transmissive = OrientForShading(material, shading, s.d, &hit);
  return MakeBsdf(material, shading).Visit([&](const auto& bsdf) {
    if constexpr (std::is_same_v<std::decay_t<decltype(bsdf)>, DiffuseBsdf>) {
      if (diffuse != nullptr) {
        diffuse->albedo = bsdf.albedo();  // field by field: a struct copied whole stalls
        diffuse->transmissive = transmissive;
        return true;
      }
    }
    const Frame frame = Frame::FromNormal(hit.ns);
    const Vec3 wo = frame.ToLocal(-s.d);
    Scatter(s, ScatterPoint{bsdf, frame, wo, hit, transmissive}, rng, counters);
    return false;
  });
}

template <typename B>
void PathTracer::Scatter(PathState& s,
                         const ScatterPoint<B>& at,
                         Pcg32& rng,
                         WorkCounters* counters) const {
  ScatterLight(s, at, rng, counters);
  ScatterBsdf(s, at, rng);
}

template <typename B>
void PathTracer::ScatterLight(PathState& s,
                              const ScatterPoint<B>& at,
                              Pcg32& rng,
                              WorkCounters* counters) const {
  const LightSampling mode = settings_.light_sampling;
  if (mode != LightSampling::kBsdfOnly && !at.bsdf.IsDelta() && !lights_.empty()) {
    const MediumPath path{media_, s.stack, s.d};
    s.has_shadow = PrepareDirectLight(lights_, mode, at, rng, counters, &s.shadow,
                                      media_.empty() ? nullptr : &path);
    if (s.has_shadow) {
      s.shadow.contribution = s.beta * s.shadow.contribution;
    }
  }
}

template <typename B>
void PathTracer::ScatterBsdf(PathState& s, const ScatterPoint<B>& at, Pcg32& rng) const {
  const SurfaceHit& hit = at.hit;
  const float u_lobe = rng.NextFloat();
  const auto sample = at.bsdf.Sample(at.wo, u_lobe, rng.Next2D());
  if (!sample || sample->pdf == 0 || IsBlack(sample->f)) {
    s.done = true;
    return;
  }
  const Vec3 wi = at.frame.ToWorld(sample->wi);
  if (!at.transmissive && Dot(wi, hit.ng) <= 0) {
    s.done = true;  // the shading normal would let light leak through the geometric surface
    return;
  }
  Continue(s, hit, at.transmissive,
           {.dir = wi,
            .origin = OffsetRayOrigin(hit, wi),
            .weight = sample->f * (std::abs(sample->wi.z) / sample->pdf),
            .pdf = sample->pdf,
            .eta = sample->eta,
            .delta = sample->delta},
           rng);
}

void PathTracer::Continue(PathState& s,
                          const SurfaceHit& hit,
                          bool transmissive,
                          const Continuation& next,
                          Pcg32& rng) const {
  s.beta *= next.weight;
  s.eta_scale *= next.eta * next.eta;
  if (transmissive) {
    s.survival_scale = glass_survival_scale_;
  }
  s.specular = next.delta;
  s.prev_pdf = next.pdf;
  s.prev_p = hit.p;
  s.scatterings += next.delta ? 0 : 1;
  if (!Survives(s, rng)) {
    s.done = true;
    return;
  }
  if (media_.has_interiors()) {  // else the stack stays empty (and a copy of it would stall)
    s.stack = media_.After(s.stack, hit, s.d, next.dir);
  }
  s.o = next.origin;
  s.d = next.dir;
  s.emission_scale = 1;
  ++s.bounces;
}

PathTracer::Lanes PathTracer::LanesOf(std::span<const DiffuseVertex> vertices) {
  static_assert(std::tuple_size_v<Lanes> == lanes::kWidth);
  Lanes v{};
  for (size_t lane = 0; lane < v.size(); ++lane) {
    v[lane] = &vertices[std::min(lane, vertices.size() - 1)];
  }
  return v;
}

void PathTracer::ScatterDiffuseLanes(std::span<const DiffuseVertex> vertices) const {
  const Lanes v = LanesOf(vertices);
  // The numbers each path draws, in Scatter's order: the light's (one to choose it, two for
  // its point), then the BSDF's (the lobe's, which one lobe does not use, and two).
  std::array<std::array<float, 2>, lanes::kWidth> u_light{}, u_bsdf{};
  std::array<const Light*, lanes::kWidth> light{};
  std::array<const QuadShape*, lanes::kWidth> quad{};
  // Lanes whose light is a quad estimate it in the lanes; the others (a sky, a spot, a mesh)
  // by the scalar code, with the numbers drawn here.
  std::array<bool, lanes::kWidth> in_lanes{};
  std::array<size_t, lanes::kWidth> index{};
  int quad_lane = -1;
  for (size_t lane = 0; lane < vertices.size(); ++lane) {
    const DiffuseVertex& x = *v[lane];
    index[lane] = lights_.Select(x.rng->NextFloat());
    u_light[lane] = x.rng->Next2D();
    in_lanes[lane] = scene_.lights[index[lane]].type == LightType::kQuad;
    if (in_lanes[lane]) {
      light[lane] = &scene_.lights[index[lane]];
      quad[lane] = &lights_.Quad(index[lane]);
      quad_lane = static_cast<int>(lane);
    }
    (void)x.rng->NextFloat();
    u_bsdf[lane] = x.rng->Next2D();
  }
  // Lanes without a vertex or a quad of their own compute another's quad; theirs is dropped.
  std::array<std::array<float, 2>, lanes::kWidth> u_quad = u_light;
  for (size_t lane = 0; lane < v.size(); ++lane) {
    if (lane >= vertices.size()) {
      u_bsdf[lane] = u_bsdf[lane - 1];
    }
    if (!in_lanes[lane] && quad_lane >= 0) {
      u_quad[lane] = u_light[static_cast<size_t>(quad_lane)];
      light[lane] = light[static_cast<size_t>(quad_lane)];
      quad[lane] = quad[static_cast<size_t>(quad_lane)];
    }
  }
  lanes::Diffuse l = GatherLanes(v);
  const auto first = [](const std::array<float, 2>& u) { return u[0]; };
  const auto second = [](const std::array<float, 2>& u) { return u[1]; };
  l.u_bsdf0 = lanes::GatherEach(u_bsdf, first);
  l.u_bsdf1 = lanes::GatherEach(u_bsdf, second);
  lanes::ShadingFrame(&l);
  for (size_t lane = 0; lane < vertices.size(); ++lane) {
    if (!in_lanes[lane]) {
      LightLaneByScalar(l, static_cast<int>(lane), *v[lane], index[lane], u_light[lane]);
    }
  }
  if (quad_lane >= 0) {
    l.corner = lanes::GatherEach(light, [](const Light* x) { return x->corner; });
    l.edge_u = lanes::GatherEach(light, [](const Light* x) { return x->edge_u; });
    l.edge_v = lanes::GatherEach(light, [](const Light* x) { return x->edge_v; });
    l.radiance = lanes::GatherEach(light, [](const Light* x) { return x->radiance; });
    l.light_normal = lanes::GatherEach(quad, [](const QuadShape* x) { return x->normal; });
    l.area = lanes::GatherEach(quad, [](const QuadShape* x) { return x->area; });
    l.u_light0 = lanes::GatherEach(u_quad, first);
    l.u_light1 = lanes::GatherEach(u_quad, second);
    lanes::EstimateDiffuseLight(lights_.SelectPdf(), &l);
  }
  lanes::SampleDiffuseBsdf(&l);
  for (size_t k = 0; k < vertices.size(); ++k) {
    const DiffuseVertex& x = vertices[k];
    const int lane = static_cast<int>(k);
    if (in_lanes[k]) {
      TakeLightLane(l, lane, x);
    }
    if (l.taken[lane] == 0) {
      x.path->done = true;
      continue;
    }
    Continue(*x.path, *x.hit, x.point->transmissive,
             {.dir = lanes::Get(l.dir, lane),
              .origin = lanes::Get(l.origin, lane),
              .weight = lanes::Get(l.weight, lane),
              .pdf = l.pdf[lane]},
             *x.rng);
  }
}

void PathTracer::LightLaneByScalar(const lanes::Diffuse& l,
                                   int lane,
                                   const DiffuseVertex& x,
                                   size_t index,
                                   std::array<float, 2> u) const {
  const Frame frame{lanes::Get(l.s, lane), lanes::Get(l.t, lane), lanes::Get(l.ns, lane)};
  const DiffuseBsdf bsdf(x.point->albedo);
  PathState& s = *x.path;
  s.has_shadow = PrepareDirectLightFrom(
      lights_, settings_.light_sampling,
      ScatterPoint{bsdf, frame, lanes::Get(l.wo, lane), *x.hit, x.point->transmissive}, index, u,
      x.work, &s.shadow);
  if (s.has_shadow) {
    s.shadow.contribution = s.beta * s.shadow.contribution;
  }
}

lanes::Diffuse PathTracer::GatherLanes(const Lanes& v) {
  using X = const DiffuseVertex*;
  lanes::Diffuse l;
  l.p = lanes::GatherEach(v, [](X x) { return x->hit->p; });
  l.ng = lanes::GatherEach(v, [](X x) { return x->hit->ng; });
  l.ns = lanes::GatherEach(v, [](X x) { return x->hit->ns; });
  l.d = lanes::GatherEach(v, [](X x) { return x->path->d; });
  l.albedo = lanes::GatherEach(v, [](X x) { return x->point->albedo; });
  l.beta = lanes::GatherEach(v, [](X x) { return x->path->beta; });
  l.transmissive = lanes::GatherMask(v[0]->point->transmissive, v[1]->point->transmissive,
                                     v[2]->point->transmissive, v[3]->point->transmissive);
  return l;
}

void PathTracer::TakeLightLane(const lanes::Diffuse& l, int lane, const DiffuseVertex& x) {
  PathState& s = *x.path;
  s.has_shadow = l.found[lane] != 0;
  if (!s.has_shadow) {
    return;
  }
  s.shadow.origin = lanes::Get(l.light_origin, lane);
  s.shadow.dir = lanes::Get(l.light_dir, lane);
  s.shadow.t_max = l.t_max[lane];
  s.shadow.time = x.hit->time;
  s.shadow.needs_test = true;
  s.shadow.contribution = lanes::Get(l.contribution, lane);
  ++x.work->rays;
}

Vec3 PathTracer::Trace(const PathStart& start, Pcg32& rng, WorkCounters* counters) const {
  PathState path;
  Start(start, &path);
  while (!path.done) {
    ++counters->rays;
    counters->max_depth = std::max(counters->max_depth, path.bounces);
    SurfaceHit hit;
    const bool found = geometry_.Intersect(path.o, path.d, kInfinity, &hit, path.time);
    Advance(path, found, hit, rng, counters);
    if (path.has_shadow) {
      const ShadowQuery& q = path.shadow;
      if (!q.needs_test || !geometry_.Occluded(q.origin, q.dir, q.t_max, q.time)) {
        path.radiance += q.contribution;
      }
      path.has_shadow = false;
    }
  }
  return path.radiance;
}

namespace {

// What LiBatch keeps between bounces, one per thread (no allocation per batch).
template <typename Path, typename Point>
struct BatchScratch {
  std::vector<Path> paths;
  std::vector<size_t> active;  // paths still going, by index into the batch
  std::vector<RayQuery> rays;
  std::vector<SurfaceHit> hits;
  std::vector<uint8_t> found;
  std::vector<size_t> shadowed;  // paths whose shadow ray is being traced
  std::vector<RayQuery> shadow_rays;
  std::vector<uint8_t> occluded;
  // The batch's paths at diffuse surfaces this bounce, scattered together after the others
  // have advanced, four at a time in SIMD lanes.
  std::vector<size_t> diffuse;        // by index into active
  std::vector<Point> diffuse_points;  // by index into active
};
}  // namespace

void PathTracer::LiBatch(std::span<const CameraRay> camera_rays,
                         std::span<Pcg32* const> rngs,
                         std::span<WorkCounters* const> work,
                         std::span<Vec3> out) const {
  thread_local BatchScratch<PathState, DiffusePoint> b;
  std::vector<PathState>& paths = b.paths;
  if (paths.size() < camera_rays.size()) {
    paths.resize(camera_rays.size());  // grown once, never shrunk
  }
  b.active.clear();
  for (size_t k = 0; k < camera_rays.size(); ++k) {
    const CameraRay& ray = camera_rays[k];
    Start({.origin = ray.origin,
           .dir = ray.dir,
           .time = ray.time,
           .stack = &camera_stack_,
           .max_depth = settings_.max_depth},
          &paths[k]);
    b.active.push_back(k);
  }
  for (bool camera = true; !b.active.empty(); camera = false) {
    b.rays.clear();
    for (const size_t k : b.active) {
      PathState& path = paths[k];
      ++work[k]->rays;
      work[k]->max_depth = std::max(work[k]->max_depth, path.bounces);
      b.rays.push_back(RayQuery{path.o, path.d, kInfinity, path.time});
    }
    // Grown once, never shrunk: a SurfaceHit is large, and growing value-initialises.
    const size_t n = b.rays.size();
    if (b.hits.size() < n) {
      b.hits.resize(n);
      b.found.resize(n);
    }
    geometry_.IntersectBatch(b.rays, camera, std::span(b.hits).first(n),
                             std::span(b.found).first(n));
    b.shadowed.clear();
    b.shadow_rays.clear();
    b.diffuse.clear();
    if (b.diffuse_points.size() < n) {
      b.diffuse_points.resize(n);
    }
    // A path's shadow ray into the batch's stream, or its light added when there is no test.
    const auto queue_shadow = [&](size_t k) {
      PathState& path = paths[k];
      if (!path.has_shadow) {
        return;
      }
      if (path.shadow.needs_test) {
        b.shadowed.push_back(k);
        b.shadow_rays.push_back(
            RayQuery{path.shadow.origin, path.shadow.dir, path.shadow.t_max, path.shadow.time});
      } else {
        path.radiance += path.shadow.contribution;
        path.has_shadow = false;
      }
    };
    for (size_t i = 0; i < n; ++i) {
      const size_t k = b.active[i];
      // Diffuse vertices wait for the lanes only where next-event estimation can run in them
      // too: without a quad light the lanes' BSDF sample alone does not pay for the wait
      // (hotspot's sky alone in the lanes: 1.5% more instructions).
      DiffusePoint* wait = diffuse_lanes_ ? &b.diffuse_points[i] : nullptr;
      if (Advance(paths[k], b.found[i] != 0, b.hits[i], *rngs[k], work[k], wait)) {
        b.diffuse.push_back(i);
      } else {
        queue_shadow(k);
      }
    }
    // The diffuse vertices four at a time.
    for (size_t j = 0; j < b.diffuse.size(); j += lanes::kWidth) {
      std::array<DiffuseVertex, lanes::kWidth> v;
      const size_t m = std::min<size_t>(lanes::kWidth, b.diffuse.size() - j);
      for (size_t t = 0; t < m; ++t) {
        const size_t i = b.diffuse[j + t];
        const size_t k = b.active[i];
        v[t] = {&paths[k], &b.diffuse_points[i], &b.hits[i], rngs[k], work[k]};
      }
      ScatterDiffuseLanes(std::span(v).first(m));
      for (size_t t = 0; t < m; ++t) {
        queue_shadow(b.active[b.diffuse[j + t]]);
      }
    }
    if (b.occluded.size() < b.shadow_rays.size()) {
      b.occluded.resize(b.shadow_rays.size());
    }
    geometry_.OccludedBatch(b.shadow_rays, std::span(b.occluded).first(b.shadow_rays.size()));
    for (size_t i = 0; i < b.shadowed.size(); ++i) {
      PathState& path = paths[b.shadowed[i]];
      path.radiance += KeptIf(b.occluded[i] == 0, path.shadow.contribution);
      path.has_shadow = false;
    }
    // Kept or dropped by arithmetic, not a branch: which paths end is a coin toss (roulette).
    size_t kept = 0;
    for (const size_t k : b.active) {
      b.active[kept] = k;
      kept += paths[k].done ? 0 : 1;
    }
    b.active.resize(kept);
  }
  for (size_t k = 0; k < camera_rays.size(); ++k) {
    out[k] = paths[k].radiance;
  }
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
