#include "renderer/frame/technique_mix.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>
#include <unordered_map>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "renderer/core/sampling.h"
#include "renderer/geometry/embree_scene.h"

namespace rendernode::renderer {
namespace {

// Pairs of objects examined for blend zones at most; a scene with more object pairs of
// different techniques renders without zones beyond them (each pair is a bounds test per
// frame, and per camera ray for the objects near it).
constexpr size_t kMaxZonePairs = size_t{1} << 22;

// The objects each name designates: an object's own name, and the name of the entry that made
// it ("entry" of "entry/shape" and "entry/node/primitive") for all its parts. Linear in the
// length of the names, so many overrides on a large scene stay cheap.
std::unordered_map<std::string, std::vector<size_t>> ObjectsByName(const Scene& scene) {
  std::unordered_map<std::string, std::vector<size_t>> by_name;
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const std::string& name = scene.objects[i].name;
    by_name[name].push_back(i);
    for (size_t slash = name.find('/'); slash != std::string::npos;
         slash = name.find('/', slash + 1)) {
      by_name[name.substr(0, slash)].push_back(i);
    }
  }
  return by_name;
}

// Distance between two boxes (0 when they overlap); a point is a box with lo = hi.
float BoxGap(const Bounds3& a, const Bounds3& b) {
  const float dx = std::max({b.lo.x - a.hi.x, 0.0f, a.lo.x - b.hi.x});
  const float dy = std::max({b.lo.y - a.hi.y, 0.0f, a.lo.y - b.hi.y});
  const float dz = std::max({b.lo.z - a.hi.z, 0.0f, a.lo.z - b.hi.z});
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

// Distance from `p` to the farthest corner of `b`.
float FarthestCorner(const Vec3& p, const Bounds3& b) {
  const Vec3 d(std::max(std::abs(b.lo.x - p.x), std::abs(b.hi.x - p.x)),
               std::max(std::abs(b.lo.y - p.y), std::abs(b.hi.y - p.y)),
               std::max(std::abs(b.lo.z - p.z), std::abs(b.hi.z - p.z)));
  return Length(d);
}

uint64_t NameStream(const std::string& name) {
  uint64_t h = 1469598103934665603ULL;  // FNV-1a
  for (const char c : name) {
    h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ULL;
  }
  return h;
}

}  // namespace

std::pair<std::string, std::string> SuggestTechnique(const Scene& scene,
                                                     const RenderSettings& settings,
                                                     size_t object,
                                                     const AutoContext& context) {
  const Object& o = scene.objects[object];
  const Material& m = scene.materials[static_cast<size_t>(o.material)];
  if (scene.HasMedia()) {
    return {"path", "the scene has media: the path tracer renders them"};
  }
  if (m.shader != nullptr) {
    return {"path", "a shade tree (what it computes is known only at the surface)"};
  }
  if (m.type == MaterialType::kDielectric) {
    return {"path", "glass: specular transmission needs rays"};
  }
  if (m.type == MaterialType::kConductor && m.roughness < 0.3f) {
    return {"path", "sharp metal: its reflections need rays"};
  }
  if (!context.raster_available) {
    return m.type == MaterialType::kDiffuse
               ? std::pair<std::string, std::string>{"irradiance_cache",
                                                     "diffuse, and no rasteriser here"}
               : std::pair<std::string, std::string>{"path",
                                                     "glossy metal, and no rasteriser here"};
  }
  // The share of the image the object's bounding sphere covers at the frame.
  const CameraModel camera(scene.camera, settings.width, settings.height,
                           static_cast<float>(context.frame));
  const Bounds3 b = WorldBounds(o, o.TransformAt(static_cast<float>(context.frame)));
  const Vec3 centre = (b.lo + b.hi) * 0.5f;
  const float radius = 0.5f * Length(b.hi - b.lo);
  const float distance = Length(centre - camera.pose().position);
  const float t = camera.pose().tan_half_fov_y;
  const float aspect = static_cast<float>(settings.width) / static_cast<float>(settings.height);
  const float share =
      distance <= radius
          ? 1.0f
          : std::min(1.0f, kPi * radius * radius / (distance * distance * 4 * t * t * aspect));
  constexpr float kSmall = 0.001f;
  const bool was_plain = context.previous != nullptr && object < context.previous->size() &&
                         (*context.previous)[object] == "raster";
  const float threshold = was_plain ? 1.5f * kSmall : 0.5f * kSmall;
  const std::string percent = absl::StrCat(std::round(share * 1000) / 10, "% of the image");
  if (share < threshold) {
    return {"raster", absl::StrCat("small on screen (", percent, "): rasterised, ambient light")};
  }
  return {"raster+irradiance_cache",
          absl::StrCat("opaque and ", percent, ": rasterised, indirect light from the cache")};
}

absl::StatusOr<TechniquePlan> PlanTechniques(const Scene& scene,
                                             const RenderSettings& settings,
                                             const TechniqueRegistry& registry,
                                             const AutoContext& context) {
  TechniquePlan plan;
  auto index_of = [&](const std::string& name) {
    const auto it = std::find(plan.names.begin(), plan.names.end(), name);
    if (it != plan.names.end()) {
      return static_cast<uint8_t>(it - plan.names.begin());
    }
    plan.names.push_back(name);
    plan.relative_cost.push_back(registry.Find(name)->relative_cost);
    return static_cast<uint8_t>(plan.names.size() - 1);
  };
  if (const absl::Status known =
          settings.technique == "auto" ? absl::OkStatus() : registry.CheckKnown(settings.technique);
      !known.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(scene.path, ": the frame's technique: ", known.message()));
  }
  // Index 0, for the background and lights: the frame's technique ("auto" frames: path).
  const std::string frame_technique = settings.technique == "auto" ? "path" : settings.technique;
  RN_RETURN_IF_ERROR(registry.CheckKnown(frame_technique));
  const bool media = scene.HasMedia();
  const char* const which = scene.fog ? "fog" : "an object with an interior medium";
  if (media && !registry.Find(frame_technique)->media) {
    return absl::InvalidArgumentError(
        absl::StrCat(scene.path, ": the frame's technique \"", frame_technique,
                     "\" does not render participating media, and the scene has ", which,
                     " (the background and every secondary ray may pass through it); render "
                     "the frame with \"path\" or \"vrl\""));
  }
  index_of(frame_technique);
  std::vector<std::string> chosen(scene.objects.size());
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    chosen[i] =
        scene.objects[i].technique.empty() ? settings.technique : scene.objects[i].technique;
  }
  const auto by_name = settings.technique_overrides.empty()
                           ? std::unordered_map<std::string, std::vector<size_t>>{}
                           : ObjectsByName(scene);
  for (const auto& [object, technique] : settings.technique_overrides) {
    const auto it = by_name.find(object);
    if (it == by_name.end()) {
      return absl::InvalidArgumentError(absl::StrCat("technique override \"", object, "=",
                                                     technique, "\": ", scene.path,
                                                     " has no object named \"", object, "\""));
    }
    for (const size_t i : it->second) {
      chosen[i] = technique;
    }
  }
  plan.of_object.resize(scene.objects.size());
  plan.auto_reason.resize(scene.objects.size());
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const Object& o = scene.objects[i];
    if (chosen[i] == "auto") {
      std::tie(chosen[i], plan.auto_reason[i]) = SuggestTechnique(scene, settings, i, context);
    }
    const TechniqueInfo* info = registry.Find(chosen[i]);
    if (info == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(
          scene.path, ": object \"", o.name, "\": ", registry.CheckKnown(chosen[i]).message()));
    }
    if (media && !info->media) {
      return absl::InvalidArgumentError(
          absl::StrCat(scene.path, ": object \"", o.name, "\": technique \"", chosen[i],
                       "\" does not render participating media, and the scene has ", which,
                       "; render it with \"path\" or \"vrl\""));
    }
    const Material& material = scene.materials[static_cast<size_t>(o.material)];
    if (info->cannot_render) {
      if (const std::string why = info->cannot_render(material); !why.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(scene.path, ": object \"", o.name, "\": technique \"", chosen[i],
                         "\" cannot render its material \"", material.name, "\": ", why));
      }
    }
    if (plan.names.size() == 255 &&
        std::find(plan.names.begin(), plan.names.end(), chosen[i]) == plan.names.end()) {
      return absl::InvalidArgumentError("more than 255 techniques in one frame");
    }
    plan.of_object[i] = index_of(chosen[i]);
  }
  return plan;
}

Vec3 BlendZoneColor(const Vec3& c_o, const Vec3& c_n, float t_n, float alpha) {
  const float w_o = alpha * (1 - t_n);
  const float w_n = (1 - alpha) * t_n;
  return (c_o * w_o + c_n * w_n) / (w_o + w_n);
}

float BlendZoneShare(float distance, float width) {
  if (!(width > 0) || distance >= width / 2) {
    return 0;
  }
  return 0.5f * (1 - distance / (width / 2));
}

MixedTechnique::MixedTechnique(const FrameInputs& inputs,
                               const TechniquePlan& plan,
                               std::vector<std::unique_ptr<Technique>> techniques)
    : geometry_(inputs.geometry),
      plan_(plan),
      techniques_(std::move(techniques)),
      zone_pixels_(inputs.settings.blend_zone_pixels),
      alpha_(inputs.settings.blend_alpha),
      pixel_spread_(PixelSpreadAngle(inputs.scene.camera, inputs.settings.height)) {
  for (size_t t = 0; t < plan.names.size(); ++t) {
    stream_of_technique_.push_back(NameStream(plan.names[t]));
    // More expensive first; equal costs by name, so both sides of a seam agree.
    int rank = 0;
    for (size_t u = 0; u < plan.names.size(); ++u) {
      rank += std::pair(plan.relative_cost[t], plan.names[t]) >
              std::pair(plan.relative_cost[u], plan.names[u]);
    }
    expense_rank_.push_back(rank);
  }
  if (zone_pixels_ <= 0) {
    return;
  }
  const Scene& scene = inputs.scene;
  const std::vector<Transform>& transforms = geometry_.object_transforms();
  bounds_.resize(scene.objects.size());
  float farthest = 0;  // from the camera, over every object's bounds
  const Vec3 eye = inputs.camera.pose().position;
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    bounds_[i] = WorldBounds(scene.objects[i], i < transforms.size() ? transforms[i] : Transform{});
    farthest = std::max(farthest, FarthestCorner(eye, bounds_[i]));
  }
  // The widest a zone can be anywhere in the frame bounds the pairs worth keeping.
  const float max_half_width = 0.5f * zone_pixels_ * pixel_spread_ * farthest;
  neighbours_.resize(scene.objects.size());
  size_t pairs = 0;
  for (size_t a = 0; a < scene.objects.size() && pairs < kMaxZonePairs; ++a) {
    for (size_t b = a + 1; b < scene.objects.size() && pairs < kMaxZonePairs; ++b) {
      if (plan.of_object[a] == plan.of_object[b]) {
        continue;
      }
      ++pairs;
      if (BoxGap(bounds_[a], bounds_[b]) <= max_half_width) {
        neighbours_[a].push_back(static_cast<int>(b));
        neighbours_[b].push_back(static_cast<int>(a));
      }
    }
  }
}

std::pair<int, float> MixedTechnique::NearestOther(int object,
                                                   const Vec3& p,
                                                   float max_distance) const {
  std::pair<int, float> best{-1, max_distance};
  for (const int other : neighbours_[static_cast<size_t>(object)]) {
    const float d = BoxGap(Bounds3{p, p}, bounds_[static_cast<size_t>(other)]);
    if (d < best.second) {
      best = {other, d};
    }
  }
  return best;
}

Vec3 MixedTechnique::Blend(const CameraRay& ray,
                           int own,
                           int other,
                           float distance,
                           float width,
                           Pcg32& rng,
                           WorkCounters* work) const {
  // Each technique draws from its own stream, seeded from the pixel's: the result does not
  // depend on which of the two is evaluated first.
  const uint32_t seed = rng.NextUint();
  auto estimate = [&](int t) {
    Pcg32 stream(seed, stream_of_technique_[static_cast<size_t>(t)]);
    return techniques_[static_cast<size_t>(t)]->Li(ray, stream, work);
  };
  const Vec3 c_own = estimate(own);
  const Vec3 c_other = estimate(other);
  const float other_share = BlendZoneShare(distance, width);
  const bool own_first =
      expense_rank_[static_cast<size_t>(own)] > expense_rank_[static_cast<size_t>(other)];
  return own_first ? BlendZoneColor(c_own, c_other, other_share, alpha_)
                   : BlendZoneColor(c_other, c_own, 1 - other_share, alpha_);
}

void MixedTechnique::ReportCounters(std::vector<std::pair<std::string, double>>* counters) const {
  for (const auto& t : techniques_) {
    t->ReportCounters(counters);
  }
}

Vec3 MixedTechnique::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const {
  SurfaceHit hit;
  ++work->rays;
  if (!geometry_.Intersect(ray.origin, ray.dir, std::numeric_limits<float>::infinity(), &hit,
                           ray.time) ||
      hit.object < 0) {
    return techniques_[0]->Li(ray, rng, work);  // the background and lights: the frame's own
  }
  const int own = plan_.of_object[static_cast<size_t>(hit.object)];
  if (!bounds_.empty()) {
    const float width = zone_pixels_ * pixel_spread_ * hit.t;
    const auto [near, distance] = NearestOther(hit.object, hit.p, width / 2);
    if (near >= 0) {
      const int other = plan_.of_object[static_cast<size_t>(near)];
      return Blend(ray, own, other, distance, width, rng, work);
    }
  }
  return techniques_[static_cast<size_t>(own)]->Li(ray, rng, work);
}

}  // namespace rendernode::renderer
