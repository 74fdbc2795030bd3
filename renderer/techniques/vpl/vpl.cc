#include "renderer/techniques/vpl/vpl.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "renderer/core/sampling.h"
#include "renderer/materials/surface_shading.h"
#include "renderer/techniques/direct_light.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();
// Size of one stored VPL, for the memory estimate (the struct with its BSDF, rounded up).
constexpr int64_t kVplBytes = 256;

}  // namespace

VplTechnique::VplTechnique(const FrameInputs& inputs)
    : scene_(inputs.scene),
      geometry_(inputs.geometry),
      lights_(inputs.lights),
      settings_(inputs.settings),
      frame_(inputs.frame),
      cancel_(inputs.cancel),
      pixel_spread_(PixelSpreadAngle(inputs.scene.camera, inputs.settings.height)),
      frame_time_(inputs.camera.FrameTime()) {
  clamp_distance_ = std::max(1e-6f, settings_.vpl_clamp * geometry_.extent());
  g_limit_ = 1 / (clamp_distance_ * clamp_distance_);
  TraceLightPaths();
}

bool VplTechnique::Shade(SurfaceHit* hit,
                         const Vec3& dir,
                         float footprint,
                         WorkCounters* work,
                         ShadingPoint* out,
                         Vec3* emission) const {
  *emission = Vec3(0);
  if (hit->light >= 0) {
    *emission = lights_.QuadEmission(static_cast<size_t>(hit->light), dir);
    return false;  // emitters absorb
  }
  const Material& material = scene_.materials[static_cast<size_t>(
      scene_.objects[static_cast<size_t>(hit->object)].material)];
  const SurfaceShading shading = ShadeSurface(scene_, material, *hit, dir, footprint, work);
  if (Dot(hit->ng, dir) < 0) {
    *emission = shading.emission + material.emission;
  }
  out->transmissive = OrientForShading(material, shading, dir, hit);
  out->hit = *hit;
  out->frame = Frame::FromNormal(hit->ns);
  out->wo = out->frame.ToLocal(-dir);
  out->bsdf = MakeBsdf(material, shading);
  return true;
}

bool VplTechnique::Continue(const ShadingPoint& x, Pcg32& rng, Vec3* beta, Vec3* o, Vec3* d) {
  const float u_lobe = rng.NextFloat();
  const auto sample = x.bsdf.get().Sample(x.wo, u_lobe, rng.Next2D());
  if (!sample || sample->pdf == 0 || IsBlack(sample->f)) {
    return false;
  }
  const Vec3 wi = x.frame.ToWorld(sample->wi);
  if (!x.transmissive && Dot(wi, x.hit.ng) <= 0) {
    return false;  // the shading normal would let light leak through the geometric surface
  }
  *beta *= sample->f * (std::abs(sample->wi.z) / sample->pdf);
  *o = OffsetRayOrigin(x.hit, wi);
  *d = wi;
  return true;
}

void VplTechnique::TraceLightPaths() {
  const int sets = settings_.vpl_sets;
  const int paths = settings_.vpl_paths;
  set_begin_.assign(1, 0);
  if (lights_.empty()) {
    set_begin_.resize(static_cast<size_t>(sets) + 1, 0);
    return;
  }
  // The scene's bounding sphere, where light from infinity enters.
  const BoundingSphere sphere = SceneBoundingSphere(scene_, geometry_.object_transforms());
  const Vec3 centre = sphere.centre;
  const float radius = sphere.radius;
  const float time = frame_time_;  // the frame itself, as the AOVs see it
  WorkCounters unused;
  for (int s = 0; s < sets; ++s) {
    for (int k = 0; k < paths; ++k) {
      if (cancel_ != nullptr && cancel_->IsCancelled()) {
        set_begin_.resize(static_cast<size_t>(sets) + 1, vpls_.size());
        return;  // the frame is discarded
      }
      Pcg32 rng = SequenceRng(
          settings_.seed, frame_,
          static_cast<uint64_t>(s) * static_cast<uint64_t>(paths) + static_cast<uint64_t>(k));
      const auto emitted = lights_.StartLightPath(rng, paths, centre, radius);
      if (!emitted) {
        continue;
      }
      const Vec3 start = emitted->power;
      Vec3 beta = start;
      Vec3 o = emitted->p;
      Vec3 d = emitted->dir;
      for (int depth = 1; depth < settings_.max_depth; ++depth) {
        SurfaceHit hit;
        if (!geometry_.Intersect(o, d, kInfinity, &hit, time)) {
          break;
        }
        ShadingPoint x;
        Vec3 emission;
        if (!Shade(&hit, d, 0, &unused, &x, &emission)) {
          break;
        }
        const Bsdf& bsdf = x.bsdf.get();
        if (!bsdf.IsDelta()) {
          vpls_.push_back(
              Vpl{x.hit.p, x.hit.ns, x.hit.ng, x.frame, x.wo, x.bsdf, beta, depth, time});
        }
        if (!Continue(x, rng, &beta, &o, &d)) {
          break;
        }
        if (depth >= settings_.rr_start_depth) {
          const float q = std::max(0.05f, 1 - MaxComponent(beta) / MaxComponent(start));
          if (rng.NextFloat() < q) {
            break;
          }
          beta *= 1 / (1 - q);
        }
      }
    }
    set_begin_.push_back(vpls_.size());
  }
}

Vec3 VplTechnique::Gather(const ShadingPoint& x, int vertex, int set, WorkCounters* work) const {
  // A VPL on the `depth`-th surface of its light path, gathered at the camera path's
  // (vertex + 1)-th, makes a path of vertex + 1 + depth surfaces.
  const int max_vpl_depth = settings_.max_depth - vertex - 1;
  Vec3 sum(0);
  if (max_vpl_depth < 1) {
    return sum;
  }
  const Bsdf& bsdf = x.bsdf.get();
  const size_t end = set_begin_[static_cast<size_t>(set) + 1];
  for (size_t i = set_begin_[static_cast<size_t>(set)]; i < end; ++i) {
    const Vpl& v = vpls_[i];
    if (v.depth > max_vpl_depth) {
      continue;
    }
    const Vec3 to = v.p - x.hit.p;
    const float dist2 = Dot(to, to);
    if (!(dist2 > 0)) {
      continue;
    }
    const float dist = std::sqrt(dist2);
    const Vec3 wi = to / dist;
    if ((!x.transmissive && Dot(wi, x.hit.ng) <= 0) || Dot(wi, v.ng) >= 0) {
      continue;  // behind the gathering surface, or the VPL's back is turned
    }
    const float cos_v = -Dot(wi, v.n);
    const Vec3 wi_local = x.frame.ToLocal(wi);
    if (cos_v <= 0) {
      continue;
    }
    const Vec3 f = bsdf.Eval(x.wo, wi_local);
    const Vec3 fv = v.bsdf.get().Eval(v.wo, v.frame.ToLocal(-wi));
    const float g = std::min(std::abs(wi_local.z) * cos_v / dist2, g_limit_);
    const Vec3 contribution = f * fv * v.power * g;
    if (IsBlack(contribution)) {
      continue;
    }
    const Vec3 origin = OffsetRayOrigin(x.hit, wi);
    ++work->rays;
    if (!geometry_.Occluded(origin, wi, Length(v.p - origin) * (1 - 1e-3f), x.hit.time)) {
      sum += contribution;
    }
  }
  return sum;
}

Vec3 VplTechnique::Compensate(
    const ShadingPoint& x, int vertex, int set, Pcg32& rng, WorkCounters* work) const {
  if (vertex + 1 >= settings_.max_depth) {
    return Vec3(0);  // the surface found would be beyond the path length
  }
  const Bsdf& bsdf = x.bsdf.get();
  const float u_lobe = rng.NextFloat();
  const auto sample = bsdf.Sample(x.wo, u_lobe, rng.Next2D());
  if (!sample || sample->delta || !(sample->pdf > 0) || IsBlack(sample->f)) {
    return Vec3(0);
  }
  const Vec3 wi = x.frame.ToWorld(sample->wi);
  if (!x.transmissive && Dot(wi, x.hit.ng) <= 0) {
    return Vec3(0);
  }
  const float cos_x = std::abs(sample->wi.z);
  // G = cos_x cos_y / d^2 exceeds the clamp only closer than this.
  const float max_distance = std::sqrt(cos_x / g_limit_);
  SurfaceHit hit;
  ++work->rays;
  if (!geometry_.Intersect(OffsetRayOrigin(x.hit, wi), wi, max_distance, &hit, x.hit.time)) {
    return Vec3(0);
  }
  ShadingPoint y;
  Vec3 emission;
  if (!Shade(&hit, wi, 0, work, &y, &emission) || y.bsdf.get().IsDelta()) {
    return Vec3(0);  // emission is the direct light's; specular surfaces keep no VPLs
  }
  const float cos_y = std::abs(Dot(wi, y.hit.ns));
  const float g = cos_x * cos_y / (hit.t * hit.t);
  if (g <= g_limit_) {
    return Vec3(0);
  }
  const Vec3 ly = Reflected(y, vertex + 1, set, rng, work);
  return sample->f * ly * (cos_x / sample->pdf * (1 - g_limit_ / g));
}

Vec3 VplTechnique::Reflected(
    const ShadingPoint& x, int vertex, int set, Pcg32& rng, WorkCounters* work) const {
  Vec3 l(0);
  if (!lights_.empty()) {
    l += SampleDirectLight(lights_, geometry_, LightSampling::kLightOnly,
                           ScatterPoint<Bsdf>{x.bsdf.get(), x.frame, x.wo, x.hit, x.transmissive},
                           rng, work);
  }
  l += Gather(x, vertex, set, work);
  l += Compensate(x, vertex, set, rng, work);
  return l;
}

Vec3 VplTechnique::IndirectAt(const SurfaceHit& hit,
                              const Vec3& dir,
                              const AnyBsdf& bsdf,
                              bool transmissive,
                              Pcg32& rng,
                              WorkCounters* work) const {
  const int set =
      std::min(settings_.vpl_sets - 1,
               static_cast<int>(rng.NextFloat() * static_cast<float>(settings_.vpl_sets)));
  ShadingPoint x;
  x.hit = hit;
  x.frame = Frame::FromNormal(hit.ns);
  x.wo = x.frame.ToLocal(-dir);
  x.bsdf = bsdf;
  x.transmissive = transmissive;
  return Gather(x, 0, set, work) + Compensate(x, 0, set, rng, work);
}

Vec3 VplTechnique::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const {
  const int set =
      std::min(settings_.vpl_sets - 1,
               static_cast<int>(rng.NextFloat() * static_cast<float>(settings_.vpl_sets)));
  Vec3 radiance(0);
  Vec3 beta(1);
  Vec3 o = ray.origin;
  Vec3 d = ray.dir;
  float path_length = 0;
  // Camera rays and specular bounces: emission counts in full (nothing else can find it).
  for (int vertex = 0;; ++vertex) {
    ++work->rays;
    work->max_depth = std::max(work->max_depth, vertex);
    SurfaceHit hit;
    if (!geometry_.Intersect(o, d, kInfinity, &hit, ray.time)) {
      ++work->misses;
      if (const Light* env = lights_.environment()) {
        radiance += beta * EnvironmentRadiance(*env, d);
      }
      break;
    }
    path_length += hit.t;
    ShadingPoint x;
    Vec3 emission;
    const bool surface = Shade(&hit, d, path_length * pixel_spread_, work, &x, &emission);
    radiance += beta * emission;
    if (!surface || vertex >= settings_.max_depth) {
      break;
    }
    const Bsdf& bsdf = x.bsdf.get();
    if (!bsdf.IsDelta()) {
      radiance += beta * Reflected(x, vertex, set, rng, work);
      break;
    }
    if (!Continue(x, rng, &beta, &o, &d)) {
      break;
    }
  }
  return radiance;
}

TechniqueInfo VplInfo() {
  TechniqueInfo info;
  info.name = "vpl";
  info.summary =
      "instant radiosity: virtual point lights with a clamped geometry term and bias "
      "compensation (consistent; no directly seen caustics)";
  info.unbiased = false;
  info.relative_cost = 60;
  info.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<VplTechnique>(inputs);
  };
  info.cannot_render = [](const Material& m) -> std::string {
    if (m.shader == nullptr && m.type == MaterialType::kDielectric && m.roughness > 0) {
      return "rough glass scatters light through the surface, and virtual point lights gather "
             "on one side of it; render it with \"path\"";
    }
    return "";
  };
  info.memory = [](const Scene&, const RenderSettings& s) -> int64_t {
    return static_cast<int64_t>(s.vpl_paths) * s.vpl_sets * std::max(1, s.max_depth - 1) *
           kVplBytes;
  };
  return info;
}

}  // namespace rendernode::renderer
