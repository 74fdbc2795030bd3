// Homogeneous participating media for the techniques that render them: the fog (a box around
// the objects) and objects' interior media (bounded by their closed meshes), which interiors a
// path is in, how much light survives a stretch of them (crossing interface surfaces on the
// way), the Henyey-Greenstein phase function, and equiangular sampling of a distance along a
// ray towards a point (Kulla & Fajardo 2012).
#ifndef RENDERNODE_RENDERER_TECHNIQUES_MEDIA_H_
#define RENDERNODE_RENDERER_TECHNIQUES_MEDIA_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include "renderer/core/math.h"
#include "renderer/film/performance_image.h"
#include "renderer/geometry/embree_scene.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// A homogeneous medium with what sampling it needs.
struct HomogeneousMedium {
  Medium medium;
  Vec3 sigma_t;
  float sigma_bar = 0;  // mean of sigma_t: distances are sampled with it

  HomogeneousMedium() = default;
  explicit HomogeneousMedium(const Medium& m)
      : medium(m), sigma_t(m.sigma_t()), sigma_bar((sigma_t.x + sigma_t.y + sigma_t.z) / 3) {}
  // Light surviving `length` of it.
  Vec3 Transmittance(float length) const {
    return Vec3(std::exp(-sigma_t.x * length), std::exp(-sigma_t.y * length),
                std::exp(-sigma_t.z * length));
  }
};

// A scene's fog at a frame: its medium and the box it fills.
struct Fog : HomogeneousMedium {
  Bounds3 box;

  static std::optional<Fog> Of(const Scene& scene, const std::vector<Transform>& object_to_world) {
    if (!scene.fog) {
      return std::nullopt;
    }
    Fog f;
    static_cast<HomogeneousMedium&>(f) = HomogeneousMedium(*scene.fog);
    for (size_t i = 0; i < scene.objects.size() && i < object_to_world.size(); ++i) {
      const Bounds3 b = WorldBounds(scene.objects[i], object_to_world[i]);
      if (!b.empty()) {
        f.box.Extend(b.lo);
        f.box.Extend(b.hi);
      }
    }
    if (f.box.empty()) {
      f.box = Bounds3{Vec3(-1), Vec3(1)};
    }
    const Vec3 pad = (f.box.hi - f.box.lo) * 1e-3f + Vec3(1e-4f);
    f.box.lo = f.box.lo - pad;
    f.box.hi = f.box.hi + pad;
    return f;
  }

  // The part [t0, t1] of o + t d, t in [0, t_max], inside the box; false if none.
  bool Clip(const Vec3& o, const Vec3& d, float t_max, float* t0, float* t1) const {
    float lo = 0, hi = t_max;
    for (int a = 0; a < 3; ++a) {
      const float oa = a == 0 ? o.x : (a == 1 ? o.y : o.z);
      const float da = a == 0 ? d.x : (a == 1 ? d.y : d.z);
      const float bl = a == 0 ? box.lo.x : (a == 1 ? box.lo.y : box.lo.z);
      const float bh = a == 0 ? box.hi.x : (a == 1 ? box.hi.y : box.hi.z);
      if (std::abs(da) < 1e-20f) {
        if (oa < bl || oa > bh) {
          return false;
        }
        continue;
      }
      float ta = (bl - oa) / da, tb = (bh - oa) / da;
      if (ta > tb) {
        std::swap(ta, tb);
      }
      lo = std::max(lo, ta);
      hi = std::min(hi, tb);
    }
    *t0 = lo;
    *t1 = hi;
    return lo < hi;
  }

  // Light surviving o + t d for t in [0, t_max] (the part inside the box).
  Vec3 Transmittance(const Vec3& o, const Vec3& d, float t_max) const {
    float t0 = 0, t1 = 0;
    if (!Clip(o, d, t_max, &t0, &t1)) {
      return Vec3(1);
    }
    const float len = t1 - t0;
    return Vec3(std::exp(-sigma_t.x * len), std::exp(-sigma_t.y * len), std::exp(-sigma_t.z * len));
  }
};

// The objects with an interior medium a path is inside, innermost last. Crossing such an
// object's surface enters it, or leaves it when the path is already inside (so a mesh's
// winding does not matter). Nesting deeper than kDepth ignores the innermost objects.
struct MediumStack {
  static constexpr int kDepth = 4;
  std::array<int, kDepth> objects{};
  int size = 0;

  void Cross(int object) {
    for (int i = 0; i < size; ++i) {
      if (objects[static_cast<size_t>(i)] == object) {
        std::copy(objects.begin() + i + 1, objects.begin() + size, objects.begin() + i);
        --size;
        return;
      }
    }
    if (size < kDepth) {
      objects[static_cast<size_t>(size++)] = object;
    }
  }
  int innermost() const { return size > 0 ? objects[static_cast<size_t>(size - 1)] : -1; }
};

// The media of one frame: the fog and every object's interior. A path outside every interior
// is in the fog inside the fog's box and in vacuum elsewhere; inside interiors it is in the
// innermost one's medium. Interface surfaces (MaterialType::kInterface) are invisible: paths
// and shadow rays step through them, at most kMaxCrossings times per ray.
class SceneMedia {
 public:
  static constexpr int kMaxCrossings = 64;

  SceneMedia(const Scene& scene, const EmbreeScene& geometry);

  bool empty() const { return !fog_ && interiors_.empty(); }
  bool has_interiors() const { return !interiors_.empty(); }
  const std::optional<Fog>& fog() const { return fog_; }
  // Whether crossing a surface of `object` changes the medium.
  bool Bounds(int object) const {
    return object >= 0 && medium_of_[static_cast<size_t>(object)] >= 0;
  }
  // Whether `object`'s surface is an invisible interface.
  bool IsInterface(int object) const {
    return object >= 0 && interface_[static_cast<size_t>(object)];
  }

  // The stretch [t0, t1] of o + t d, t in [0, t_hit], spent in a medium by a path in `stack`;
  // `medium` null: none (vacuum, or outside the fog's box).
  struct Stretch {
    const HomogeneousMedium* medium = nullptr;
    float t0 = 0, t1 = 0;
  };
  Stretch StretchOf(const MediumStack& stack, const Vec3& o, const Vec3& d, float t_hit) const;

  // The stack of light leaving `hit` along `dir` for a path in `stack` that arrived along
  // `arrival`: crossed when `dir` goes through the surface of an object with an interior.
  MediumStack After(const MediumStack& stack,
                    const SurfaceHit& hit,
                    const Vec3& arrival,
                    const Vec3& dir) const {
    MediumStack after = stack;
    if (Bounds(hit.object) && (Dot(dir, hit.ng) > 0) == (Dot(arrival, hit.ng) > 0)) {
      after.Cross(hit.object);
    }
    return after;
  }

  // The light surviving o + t d for t in (0, t_max) from a path in `stack`: zero when a
  // surface other than an interface is in the way, else the media's transmittance. Counts the
  // rays past the first in `counters`. Without interiors one occlusion ray and the fog's
  // closed form.
  Vec3 Visibility(const MediumStack& stack,
                  const Vec3& o,
                  const Vec3& d,
                  float t_max,
                  float time,
                  WorkCounters* counters) const;

  // The interiors `p` is inside (surface crossings of each interior's mesh along a fixed ray,
  // an odd number: inside; the farther the first crossing, the further out).
  MediumStack StackAt(const Vec3& p, float time) const;

 private:
  const EmbreeScene& geometry_;
  std::optional<Fog> fog_;
  std::vector<HomogeneousMedium> interiors_;
  std::vector<int> medium_of_;   // per object: index into interiors_, or -1
  std::vector<bool> interface_;  // per object: its material is an interface
};

// A free flight through `m` over [t0, t1] of a ray, sampled by the mean extinction (the
// per-channel weight corrects for it): the distance at which the path scatters, or nullopt when
// it passes through; `beta` takes the weight either way. One random number.
inline std::optional<float> FreeFlight(
    const HomogeneousMedium& m, float t0, float t1, float u, Vec3* beta) {
  const float s = t0 - std::log(1 - u) / m.sigma_bar;
  const float run = std::min(s, t1) - t0;
  const Vec3 survived(std::exp(-m.sigma_t.x * run), std::exp(-m.sigma_t.y * run),
                      std::exp(-m.sigma_t.z * run));
  const float sampled = std::exp(-m.sigma_bar * run);
  if (s < t1) {
    *beta *= survived * m.medium.sigma_s / (m.sigma_bar * sampled);
    return s;
  }
  *beta *= survived / sampled;
  return std::nullopt;
}

// Henyey-Greenstein phase function of cos(angle between the light's travel before and after).
inline float HenyeyGreenstein(float cos_theta, float g) {
  const float denom = 1 + g * g - 2 * g * cos_theta;
  return (1 - g * g) / (4 * kPi * denom * std::sqrt(std::max(denom, 1e-12f)));
}

// A direction scattered from travel direction `d` by HG(g); its pdf is the phase function.
inline Vec3 SampleHenyeyGreenstein(const Vec3& d, float g, std::array<float, 2> u) {
  float cos_theta;
  if (std::abs(g) < 1e-3f) {
    cos_theta = 1 - 2 * u[0];
  } else {
    const float s = (1 - g * g) / (1 - g + 2 * g * u[0]);
    cos_theta = (1 + g * g - s * s) / (2 * g);
  }
  cos_theta = std::clamp(cos_theta, -1.0f, 1.0f);
  const float sin_theta = std::sqrt(std::max(0.0f, 1 - cos_theta * cos_theta));
  const float phi = 2 * kPi * u[1];
  return Frame::FromNormal(d).ToWorld(
      Vec3(sin_theta * std::cos(phi), sin_theta * std::sin(phi), cos_theta));
}

// A distance in [a, b] along o + t d with density proportional to 1 / |x(t) - q|^2; false when
// q lies on the ray's line (the caller samples another way).
inline bool SampleEquiangular(
    const Vec3& o, const Vec3& d, float a, float b, const Vec3& q, float u, float* t, float* pdf) {
  const float delta = Dot(q - o, d);
  const float h = Length(q - (o + d * delta));
  if (!(h > 1e-7f * std::max(1.0f, std::abs(delta)))) {
    return false;
  }
  const float theta_a = std::atan((a - delta) / h);
  const float theta_b = std::atan((b - delta) / h);
  if (!(theta_b > theta_a)) {
    return false;
  }
  const float x = h * std::tan(theta_a + u * (theta_b - theta_a));
  *t = std::clamp(delta + x, a, b);
  *pdf = h / ((theta_b - theta_a) * (h * h + x * x));
  return true;
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_MEDIA_H_
