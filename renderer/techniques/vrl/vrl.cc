#include "renderer/techniques/vrl/vrl.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "renderer/core/sampling.h"
#include "renderer/materials/surface_shading.h"
#include "renderer/techniques/direct_light.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();
constexpr int64_t kVrlBytes = 64;

Vec3 Exp(const Vec3& sigma, float length) {
  return Vec3(std::exp(-sigma.x * length), std::exp(-sigma.y * length),
              std::exp(-sigma.z * length));
}

}  // namespace

VrlTechnique::VrlTechnique(const FrameInputs& inputs)
    : inputs_(inputs),
      path_(inputs),
      fog_(*Fog::Of(inputs.scene, inputs.geometry.object_transforms())) {}

absl::StatusOr<std::unique_ptr<VrlTechnique>> VrlTechnique::Create(const FrameInputs& inputs) {
  if (!inputs.scene.fog) {
    return absl::InvalidArgumentError(
        absl::StrCat(inputs.scene.path,
                     ": the vrl technique renders the light scattered by fog, and the scene has "
                     "none; render it with \"path\""));
  }
  auto technique = std::unique_ptr<VrlTechnique>(new VrlTechnique(inputs));
  technique->TraceLightPaths();
  return technique;
}

void VrlTechnique::TraceLightPaths() {
  const RenderSettings& s = inputs_.settings;
  const LightSet& lights = inputs_.lights;
  const Scene& scene = inputs_.scene;
  const int sets = s.vpl_sets, paths = s.vpl_paths;
  set_begin_.assign(1, 0);
  const BoundingSphere sphere = SceneBoundingSphere(scene, inputs_.geometry.object_transforms());
  const float time = inputs_.camera.FrameTime();
  for (int set = 0; set < sets; ++set) {
    for (int k = 0; k < paths && !lights.empty(); ++k) {
      if (inputs_.cancel != nullptr && inputs_.cancel->IsCancelled()) {
        break;
      }
      Pcg32 rng = SequenceRng(
          s.seed ^ 0x9e37, inputs_.frame,
          static_cast<uint64_t>(set) * static_cast<uint64_t>(paths) + static_cast<uint64_t>(k));
      const auto emitted = lights.StartLightPath(rng, paths, sphere.centre, sphere.radius);
      if (!emitted) {
        continue;
      }
      const Vec3 start = emitted->power;
      Vec3 beta = start;
      Vec3 o = emitted->p;
      Vec3 d = emitted->dir;
      // A VRL scattered into at v and gathered at u adds two vertices to the light's path.
      for (int depth = 0; depth + 2 <= s.max_depth; ++depth) {
        SurfaceHit hit;
        const bool found = inputs_.geometry.Intersect(o, d, kInfinity, &hit, time);
        float t0 = 0, t1 = 0;
        if (fog_.Clip(o, d, found ? hit.t : kInfinity, &t0, &t1)) {
          vrls_.push_back(Vrl{o + d * t0, d, t1 - t0, beta});
          const float f = t0 - std::log(1 - rng.NextFloat()) / fog_.sigma_bar;
          const float run = std::min(f, t1) - t0;
          const Vec3 survived = Exp(fog_.sigma_t, run);
          const float sampled = std::exp(-fog_.sigma_bar * run);
          if (f < t1) {
            beta *= survived * fog_.medium.sigma_s / (fog_.sigma_bar * sampled);
            o = o + d * f;
            d = SampleHenyeyGreenstein(d, fog_.medium.g, rng.Next2D());
            continue;
          }
          beta *= survived / sampled;
        }
        if (!found || hit.light >= 0) {
          break;
        }
        const Material& material = scene.materials[static_cast<size_t>(
            scene.objects[static_cast<size_t>(hit.object)].material)];
        const SurfaceShading shading = ShadeSurface(scene, material, hit, d, 0, nullptr);
        const bool transmissive = OrientForShading(material, shading, d, &hit);
        const Frame frame = Frame::FromNormal(hit.ns);
        const AnyBsdf bsdf = MakeBsdf(material, shading);
        const float u_lobe = rng.NextFloat();
        const auto sample = bsdf.get().Sample(frame.ToLocal(-d), u_lobe, rng.Next2D());
        if (!sample || !(sample->pdf > 0) || IsBlack(sample->f)) {
          break;
        }
        const Vec3 wi = frame.ToWorld(sample->wi);
        if (!transmissive && Dot(wi, hit.ng) <= 0) {
          break;
        }
        beta *= sample->f * (std::abs(sample->wi.z) / sample->pdf);
        if (depth + 1 >= s.rr_start_depth) {
          const float q = std::max(0.05f, 1 - MaxComponent(beta) / MaxComponent(start));
          if (rng.NextFloat() < q) {
            break;
          }
          beta *= 1 / (1 - q);
        }
        o = OffsetRayOrigin(hit, wi);
        d = wi;
      }
    }
    set_begin_.push_back(vrls_.size());
  }
}

Vec3 VrlTechnique::Gather(const Vec3& o,
                          const Vec3& d,
                          float t0,
                          float t1,
                          int set,
                          float time,
                          Pcg32& rng,
                          WorkCounters* work) const {
  const Medium& m = fog_.medium;
  Vec3 sum(0);
  for (size_t i = set_begin_[static_cast<size_t>(set)];
       i < set_begin_[static_cast<size_t>(set) + 1]; ++i) {
    const Vrl& l = vrls_[i];
    // v on the VRL: density ~ 1 / (distance to the camera ray's line), by inverse sinh.
    const Vec3 r = o - l.start;
    const float b = Dot(d, l.dir);
    const float denom = 1 - b * b;
    float tv = 0, pv = 0;
    const float uv = rng.NextFloat();
    const float sin_theta = std::sqrt(std::max(0.0f, denom));
    bool sampled = false;
    if (sin_theta > 1e-3f) {
      const float e = Dot(d, r), f = Dot(l.dir, r);
      const float s_c = (b * f - e) / denom, t_c = (f - b * e) / denom;
      const float h = Length((o + d * s_c) - (l.start + l.dir * t_c));
      if (h > 1e-6f * std::max(1.0f, l.length)) {
        const float a0 = std::asinh(-t_c * sin_theta / h);
        const float a1 = std::asinh((l.length - t_c) * sin_theta / h);
        if (a1 > a0) {
          const float x = h * std::sinh((1 - uv) * a0 + uv * a1) / sin_theta;
          tv = std::clamp(t_c + x, 0.0f, l.length);
          pv = sin_theta / ((a1 - a0) * std::sqrt(h * h + x * x * sin_theta * sin_theta));
          sampled = true;
        }
      }
    }
    if (!sampled) {  // nearly parallel, or crossing: uniform along the VRL
      tv = uv * l.length;
      pv = 1 / std::max(l.length, 1e-20f);
    }
    const Vec3 v = l.start + l.dir * tv;
    float tu = 0, pu = 0;
    if (!SampleEquiangular(o, d, t0, t1, v, rng.NextFloat(), &tu, &pu) || !(pv > 0)) {
      continue;
    }
    const Vec3 u = o + d * tu;
    const Vec3 to_u = u - v;
    const float dist2 = Dot(to_u, to_u);
    if (!(dist2 > 0)) {
      continue;
    }
    const float dist = std::sqrt(dist2);
    const Vec3 w = to_u / dist;  // from v towards u
    const float f_v = HenyeyGreenstein(Dot(l.dir, w), m.g);
    const float f_u = HenyeyGreenstein(Dot(w, -d), m.g);
    const Vec3 throughput = m.sigma_s * m.sigma_s * l.power * Exp(fog_.sigma_t, tu - t0) *
                            Exp(fog_.sigma_t, tv) * fog_.Transmittance(v, w, dist) *
                            (f_u * f_v / (dist2 * pu * pv));
    if (IsBlack(throughput)) {
      continue;
    }
    ++work->rays;
    if (!inputs_.geometry.Occluded(v, w, dist * (1 - 1e-4f), time)) {
      sum += throughput;
    }
  }
  return sum;
}

Vec3 VrlTechnique::FromSurfaces(
    const CameraRay& ray, float t0, float t1, Pcg32& rng, WorkCounters* work) const {
  const float mass = 1 - std::exp(-fog_.sigma_bar * (t1 - t0));
  if (!(mass > 0)) {
    return Vec3(0);
  }
  const float tu = t0 - std::log(1 - rng.NextFloat() * mass) / fog_.sigma_bar;
  const float pu = fog_.sigma_bar * std::exp(-fog_.sigma_bar * (tu - t0)) / mass;
  const Vec3 u = ray.origin + ray.dir * tu;
  // Light arriving along -w scatters into -ray.dir: w about ray.dir by the phase function.
  const Vec3 w = SampleHenyeyGreenstein(ray.dir, fog_.medium.g, rng.Next2D());
  SurfaceHit hit;
  ++work->rays;
  if (!inputs_.geometry.Intersect(u, w, kInfinity, &hit, ray.time) || hit.light >= 0) {
    return Vec3(0);  // the sky and the lights seen from u: InScatter's
  }
  const float step = std::max(1e-4f, 1e-4f * hit.t);
  const Vec3 near = u + w * std::max(0.0f, hit.t - step);
  // The phase function's pdf cancels its value: sigma_s T / p(u) times the reflected light.
  const Vec3 reflected =
      path_.Reflected(near, w, ray.time, inputs_.settings.max_depth - 1, nullptr, rng, work);
  return fog_.medium.sigma_s * Exp(fog_.sigma_t, tu - t0) * fog_.Transmittance(u, w, hit.t) *
         reflected / pu;
}

Vec3 VrlTechnique::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const {
  const int sets = inputs_.settings.vpl_sets;
  const int set = std::min(sets - 1, static_cast<int>(rng.NextFloat() * static_cast<float>(sets)));
  SurfaceHit hit;
  ++work->rays;
  const bool found = inputs_.geometry.Intersect(ray.origin, ray.dir, kInfinity, &hit, ray.time);
  const float t_hit = found ? hit.t : kInfinity;
  Vec3 radiance(0);
  float t0 = 0, t1 = 0;
  const bool in_fog = fog_.Clip(ray.origin, ray.dir, t_hit, &t0, &t1);
  if (in_fog) {
    // Scattered once at u on the camera ray: light straight from the lights ...
    radiance += path_.InScatter(ray.origin, ray.dir, t0, t1, ray.time, rng, work);
    // ... light the fog scattered before (the VRLs: two or more scatterings) ...
    radiance += Gather(ray.origin, ray.dir, t0, t1, set, ray.time, rng, work);
    // ... and light from surfaces: a point u by the fog's fall-off, a direction by the phase
    // function, and what the surface there reflects (path traced from just before it).
    radiance += FromSurfaces(ray, t0, t1, rng, work);
  }
  // What arrives from the end of the ray, path traced from just before it, through the fog.
  const Vec3 through = in_fog ? Exp(fog_.sigma_t, t1 - t0) : Vec3(1);
  if (!found) {
    const Light* env = inputs_.lights.environment();
    return radiance + (env != nullptr ? EnvironmentRadiance(*env, ray.dir) * through : Vec3(0));
  }
  CameraRay near = ray;
  const float step = std::max(1e-4f, 1e-4f * hit.t);
  near.origin = ray.origin + ray.dir * std::max(0.0f, hit.t - step);
  return radiance + path_.Li(near, rng, work) * through;
}

void VrlTechnique::ReportCounters(std::vector<std::pair<std::string, double>>* counters) const {
  counters->emplace_back("vrl.lights", static_cast<double>(vrls_.size()));
}

TechniqueInfo VrlInfo() {
  TechniqueInfo info;
  info.name = "vrl";
  info.summary =
      "virtual ray lights for the light fog scatters, surfaces path traced (consistent; needs "
      "fog)";
  info.unbiased = false;
  info.relative_cost = 70;
  info.media = true;
  info.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    RN_ASSIGN_OR_RETURN(std::unique_ptr<VrlTechnique> t, VrlTechnique::Create(inputs));
    return std::unique_ptr<Technique>(std::move(t));
  };
  info.memory = [](const Scene&, const RenderSettings& s) -> int64_t {
    return static_cast<int64_t>(s.vpl_paths) * s.vpl_sets * std::max(1, s.max_depth) * kVrlBytes;
  };
  return info;
}

}  // namespace rendernode::renderer
