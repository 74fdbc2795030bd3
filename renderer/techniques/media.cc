#include "renderer/techniques/media.h"

#include <algorithm>
#include <limits>
#include <utility>

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();

}  // namespace

SceneMedia::SceneMedia(const Scene& scene, const EmbreeScene& geometry)
    : geometry_(geometry),
      fog_(Fog::Of(scene, geometry.object_transforms())),
      medium_of_(scene.objects.size(), -1),
      interface_(scene.objects.size(), false) {
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const Object& o = scene.objects[i];
    interface_[i] =
        scene.materials[static_cast<size_t>(o.material)].type == MaterialType::kInterface;
    if (o.interior) {
      medium_of_[i] = static_cast<int>(interiors_.size());
      interiors_.emplace_back(*o.interior);
    }
  }
}

SceneMedia::Stretch SceneMedia::StretchOf(const MediumStack& stack,
                                          const Vec3& o,
                                          const Vec3& d,
                                          float t_hit) const {
  Stretch s;
  if (const int inside = stack.innermost(); inside >= 0) {
    s.medium = &interiors_[static_cast<size_t>(medium_of_[static_cast<size_t>(inside)])];
    s.t1 = t_hit;
  } else if (fog_ && fog_->Clip(o, d, t_hit, &s.t0, &s.t1)) {
    s.medium = &*fog_;
  }
  return s;
}

Vec3 SceneMedia::Visibility(const MediumStack& stack,
                            const Vec3& o,
                            const Vec3& d,
                            float t_max,
                            float time,
                            WorkCounters* counters) const {
  if (!has_interiors()) {
    if (geometry_.Occluded(o, d, t_max, time)) {
      return Vec3(0);
    }
    return fog_ ? fog_->Transmittance(o, d, t_max) : Vec3(1);
  }
  MediumStack at = stack;
  Vec3 from = o;
  float left = t_max;
  Vec3 survived(1);
  for (int crossing = 0; crossing <= kMaxCrossings; ++crossing) {
    if (crossing > 0) {
      ++counters->rays;
    }
    SurfaceHit hit;
    const bool found = geometry_.Intersect(from, d, left, &hit, time);
    const Stretch s = StretchOf(at, from, d, found ? hit.t : left);
    if (s.medium != nullptr) {
      survived *= s.medium->Transmittance(s.t1 - s.t0);
    }
    if (!found) {
      return survived;
    }
    if (!IsInterface(hit.object)) {
      return Vec3(0);
    }
    at.Cross(hit.object);
    from = OffsetRayOrigin(hit, d);
    left -= hit.t;
  }
  return Vec3(0);  // more interfaces than a ray may cross: taken as blocked
}

MediumStack SceneMedia::StackAt(const Vec3& p, float time) const {
  MediumStack stack;
  if (!has_interiors()) {
    return stack;
  }
  // An irrational-looking direction, so the ray rarely grazes an edge of an axis-aligned mesh.
  const Vec3 d = Normalize(Vec3(0.5377f, 0.6942f, 0.4783f));
  std::vector<std::pair<int, float>> crossed;  // (object, distance of its first crossing)
  std::vector<int> count(medium_of_.size(), 0);
  Vec3 from = p;
  float travelled = 0;
  for (int k = 0; k < 16 * kMaxCrossings; ++k) {
    SurfaceHit hit;
    if (!geometry_.Intersect(from, d, kInfinity, &hit, time)) {
      break;
    }
    travelled += hit.t;
    if (Bounds(hit.object)) {
      if (count[static_cast<size_t>(hit.object)]++ == 0) {
        crossed.emplace_back(hit.object, travelled);
      }
    }
    from = OffsetRayOrigin(hit, d);
  }
  // Outermost first: the one whose surface the ray first meets farthest away.
  std::sort(crossed.begin(), crossed.end(),
            [](const auto& a, const auto& b) { return a.second > b.second; });
  for (const auto& [object, distance] : crossed) {
    if (count[static_cast<size_t>(object)] % 2 == 1) {
      stack.Cross(object);
    }
  }
  return stack;
}

}  // namespace rendernode::renderer
