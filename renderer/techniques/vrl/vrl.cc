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

}  // namespace

VrlTechnique::VrlTechnique(const FrameInputs& inputs)
    : inputs_(inputs), path_(inputs), media_(path_.media()) {}

absl::StatusOr<std::unique_ptr<VrlTechnique>> VrlTechnique::Create(const FrameInputs& inputs) {
  if (!inputs.scene.HasMedia()) {
    return absl::InvalidArgumentError(
        absl::StrCat(inputs.scene.path,
                     ": the vrl technique renders the light scattered by participating media, "
                     "and the scene has none (no fog, no object with an interior); render it "
                     "with \"path\""));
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
      MediumStack stack = media_.StackAt(o, time);
      int crossings = 0;
      // A VRL scattered into at v and gathered at u adds two vertices to the light's path.
      for (int depth = 0; depth + 2 <= s.max_depth; ++depth) {
        SurfaceHit hit;
        const bool found = inputs_.geometry.Intersect(o, d, kInfinity, &hit, time);
        const SceneMedia::Stretch st = media_.StretchOf(stack, o, d, found ? hit.t : kInfinity);
        if (st.medium != nullptr && st.t1 > st.t0) {
          const HomogeneousMedium& m = *st.medium;
          if (std::isfinite(st.t1)) {
            vrls_.push_back(Vrl{o + d * st.t0, d, st.t1 - st.t0, beta, &m, stack});
          }
          if (const std::optional<float> f = FreeFlight(m, st.t0, st.t1, rng.NextFloat(), &beta)) {
            o = o + d * *f;
            d = SampleHenyeyGreenstein(d, m.medium.g, rng.Next2D());
            continue;
          }
        }
        if (!found || hit.light >= 0) {
          break;
        }
        if (media_.IsInterface(hit.object)) {
          if (++crossings > SceneMedia::kMaxCrossings) {
            break;
          }
          stack.Cross(hit.object);
          o = OffsetRayOrigin(hit, d);
          --depth;  // stepping through an interface is not a bounce
          continue;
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
        stack = media_.After(stack, hit, d, wi);
        o = OffsetRayOrigin(hit, wi);
        d = wi;
      }
    }
    set_begin_.push_back(vrls_.size());
  }
}

Vec3 VrlTechnique::Gather(const CameraStretch& c, int set, Pcg32& rng, WorkCounters* work) const {
  const Vec3& o = c.o;
  const Vec3& d = c.d;
  const HomogeneousMedium& mu = *c.medium;
  Vec3 sum(0);
  for (size_t i = set_begin_[static_cast<size_t>(set)];
       i < set_begin_[static_cast<size_t>(set) + 1]; ++i) {
    const Vrl& l = vrls_[i];
    const HomogeneousMedium& mv = *l.medium;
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
    if (!SampleEquiangular(o, d, c.t0, c.t1, v, rng.NextFloat(), &tu, &pu) || !(pv > 0)) {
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
    const float f_v = HenyeyGreenstein(Dot(l.dir, w), mv.medium.g);
    const float f_u = HenyeyGreenstein(Dot(w, -d), mu.medium.g);
    const Vec3 throughput = mu.medium.sigma_s * mv.medium.sigma_s * l.power *
                            mu.Transmittance(tu - c.t0) * mv.Transmittance(tv) *
                            (f_u * f_v / (dist2 * pu * pv));
    if (IsBlack(throughput)) {
      continue;
    }
    ++work->rays;
    sum += throughput * media_.Visibility(l.stack, v, w, dist * (1 - 1e-4f), c.time, work);
  }
  return sum;
}

Vec3 VrlTechnique::FromSurfaces(const CameraStretch& c, Pcg32& rng, WorkCounters* work) const {
  const HomogeneousMedium& m = *c.medium;
  const float mass = 1 - std::exp(-m.sigma_bar * (c.t1 - c.t0));
  if (!(mass > 0)) {
    return Vec3(0);
  }
  const float tu = c.t0 - std::log(1 - rng.NextFloat() * mass) / m.sigma_bar;
  const float pu = m.sigma_bar * std::exp(-m.sigma_bar * (tu - c.t0)) / mass;
  Vec3 o = c.o + c.d * tu;
  // Light arriving along -w scatters into -d: w about d by the phase function.
  const Vec3 w = SampleHenyeyGreenstein(c.d, m.medium.g, rng.Next2D());
  // To the first surface that is not an interface, through the media on the way.
  MediumStack stack = c.stack;
  Vec3 survived(1);
  SurfaceHit hit;
  for (int crossing = 0;; ++crossing) {
    ++work->rays;
    if (!inputs_.geometry.Intersect(o, w, kInfinity, &hit, c.time) || hit.light >= 0 ||
        crossing > SceneMedia::kMaxCrossings) {
      return Vec3(0);  // the sky and the lights seen from u: InScatter's
    }
    if (const SceneMedia::Stretch st = media_.StretchOf(stack, o, w, hit.t); st.medium) {
      survived *= st.medium->Transmittance(st.t1 - st.t0);
    }
    if (!media_.IsInterface(hit.object)) {
      break;
    }
    stack.Cross(hit.object);
    o = OffsetRayOrigin(hit, w);
  }
  const float step = std::max(1e-4f, 1e-4f * hit.t);
  const Vec3 near = o + w * std::max(0.0f, hit.t - step);
  // The phase function's pdf cancels its value: sigma_s T / p(u) times the reflected light.
  const Vec3 reflected =
      path_.Reflected(near, w, c.time, stack, inputs_.settings.max_depth - 1, nullptr, rng, work);
  return m.medium.sigma_s * m.Transmittance(tu - c.t0) * survived * reflected / pu;
}

Vec3 VrlTechnique::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const {
  const int sets = inputs_.settings.vpl_sets;
  const int set = std::min(sets - 1, static_cast<int>(rng.NextFloat() * static_cast<float>(sets)));
  CameraStretch c;
  c.o = ray.origin;
  c.d = ray.dir;
  c.time = ray.time;
  c.stack = path_.camera_stack();
  Vec3 radiance(0);
  Vec3 through(1);  // what the media so far let through
  for (int crossing = 0;; ++crossing) {
    SurfaceHit hit;
    ++work->rays;
    const bool found = inputs_.geometry.Intersect(c.o, c.d, kInfinity, &hit, ray.time);
    const float t_hit = found ? hit.t : kInfinity;
    if (const SceneMedia::Stretch st = media_.StretchOf(c.stack, c.o, c.d, t_hit);
        st.medium != nullptr && std::isfinite(st.t1)) {
      c.medium = st.medium;
      c.t0 = st.t0;
      c.t1 = st.t1;
      // Scattered once at u: light straight from the lights, light the media scattered before
      // (the VRLs), and light from surfaces.
      // (in this order: each draws from rng).
      Vec3 scattered =
          path_.InScatter(c.o, c.d, *st.medium, st.t0, st.t1, c.stack, ray.time, rng, work);
      scattered += Gather(c, set, rng, work);
      scattered += FromSurfaces(c, rng, work);
      radiance += through * scattered;
      through *= st.medium->Transmittance(st.t1 - st.t0);
    }
    if (!found) {
      const Light* env = inputs_.lights.environment();
      return radiance + (env != nullptr ? EnvironmentRadiance(*env, ray.dir) * through : Vec3(0));
    }
    if (!media_.IsInterface(hit.object) || crossing >= SceneMedia::kMaxCrossings) {
      // What the end of the ray sends back, path traced from just before it.
      const float step = std::max(1e-4f, 1e-4f * hit.t);
      const Vec3 near = c.o + c.d * std::max(0.0f, hit.t - step);
      return radiance + path_.LiFrom(near, c.d, ray.time, c.stack, rng, work) * through;
    }
    c.stack.Cross(hit.object);
    c.o = OffsetRayOrigin(hit, c.d);
  }
}

void VrlTechnique::ReportCounters(std::vector<std::pair<std::string, double>>* counters) const {
  counters->emplace_back("vrl.lights", static_cast<double>(vrls_.size()));
}

TechniqueInfo VrlInfo() {
  TechniqueInfo info;
  info.name = "vrl";
  info.summary =
      "virtual ray lights for the light media scatter, surfaces path traced (consistent; "
      "needs fog or an interior medium)";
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
