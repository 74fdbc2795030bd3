// Homogeneous fog for the techniques that render media: where it is (a box), how much light
// survives a stretch of it, the Henyey-Greenstein phase function, and equiangular sampling of
// a distance along a ray towards a point (Kulla & Fajardo 2012). Pure functions.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_MEDIA_H_
#define RENDERNODE_RENDERER_TECHNIQUES_MEDIA_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include "renderer/core/math.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// A scene's fog at a frame: its medium and the box it fills.
struct Fog {
  Medium medium;
  Vec3 sigma_t;
  float sigma_bar = 0;  // mean of sigma_t: distances are sampled with it
  Bounds3 box;

  static std::optional<Fog> Of(const Scene& scene, const std::vector<Transform>& object_to_world) {
    if (!scene.fog) {
      return std::nullopt;
    }
    Fog f;
    f.medium = *scene.fog;
    f.sigma_t = f.medium.sigma_t();
    f.sigma_bar = (f.sigma_t.x + f.sigma_t.y + f.sigma_t.z) / 3;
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
