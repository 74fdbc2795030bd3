// Techniques mixed in one frame: which technique renders what the camera sees of each object
// (the scene's per-object choices, the job's overrides, the frame's default for the rest), and
// the technique that dispatches every camera ray to the technique of the object it hits first.
// Secondary rays of every technique see the whole scene, whoever renders it.
//
// Blend zones: where an object meets an object of another technique, the seam between the two
// estimates is spread over a zone `blend_zone_pixels` wide on screen (in world units it grows
// with the distance to the camera). A point of object A at distance d from object B inside the
// zone (d < w/2, w the zone's world width at the point's depth) is rendered by both techniques
// and the two estimates are merged: B's technique takes the share t = (1 - d / (w/2)) / 2, which
// is the overlap of two surface samples w thick, merged by the deep-compositing rule for
// co-located samples (equal optical depth: equal shares), so both sides of the seam reach 1/2
// at the contact and the image has no step. The thesis' control factor alpha (the share the
// more expensive technique keeps) is applied in normalised form,
//   c = (alpha (1 - t_n) c_o + (1 - alpha) t_n c_n) / (alpha (1 - t_n) + (1 - alpha) t_n),
// with c_o the more expensive estimate and t_n the cheaper one's share: the thesis writes it
// without the denominator, whose weights sum to 1 only at alpha = 1/2 (it would brighten or
// darken every zone). Objects of the same technique never blend: a zone between two objects of
// one technique is exactly that technique's image. Distances are to the other object's world
// bounding box (conservative: a zone can start slightly before the surface itself).
#ifndef RENDERNODE_RENDERER_FRAME_TECHNIQUE_MIX_H_
#define RENDERNODE_RENDERER_FRAME_TECHNIQUE_MIX_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/core/math.h"
#include "renderer/techniques/technique.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {

// What the node knows when it resolves "auto": the frame (where objects and the camera are),
// whether a rasteriser is at hand, and the previous frame's choices (for hysteresis).
struct AutoContext {
  int frame = 1;
  bool raster_available = true;
  const std::vector<std::string>* previous = nullptr;  // per object; null or empty: none
};

// Which technique renders each object's primary visibility.
struct TechniquePlan {
  std::vector<std::string> names;  // distinct techniques; [0] the frame's own (misses, lights)
  std::vector<int> relative_cost;  // per name, TechniqueInfo::relative_cost
  std::vector<uint8_t> of_object;  // per scene object: index into names
  // Per scene object: why "auto" chose its technique; empty for objects that chose one.
  std::vector<std::string> auto_reason;
  bool mixed() const { return names.size() > 1; }
  const std::string& of(size_t object) const { return names[of_object[object]]; }
};

// The plan of `scene` under `settings`: override (by object name, or the name of a glTF/OBJ
// entry for all its parts) > the object's own > the frame's technique. "auto" (per object, or
// as the frame's technique) is resolved by SuggestTechnique. INVALID_ARGUMENT naming the scene
// file, the object and the technique for an unknown technique, an override naming no object,
// or a technique that cannot render the object's material (and why).
absl::StatusOr<TechniquePlan> PlanTechniques(const Scene& scene,
                                             const RenderSettings& settings,
                                             const TechniqueRegistry& registry,
                                             const AutoContext& context = {});

// The technique "auto" chooses for object `object` at the frame, and why (docs/techniques.md):
// glass, shade trees and sharp metal are path traced; other surfaces are rasterised, with the
// irradiance cache for indirect light unless they cover under 0.1% of the image (then plain
// raster), with hysteresis (a choice changes only once the object's image share passes the
// threshold by half of it); without a rasteriser, irradiance_cache or path.
std::pair<std::string, std::string> SuggestTechnique(const Scene& scene,
                                                     const RenderSettings& settings,
                                                     size_t object,
                                                     const AutoContext& context);

// The merged colour of a blend zone: `c_o` the more expensive technique's estimate, `c_n` the
// cheaper one's, `t_n` the cheaper one's share in [0, 1] before the control factor `alpha`.
Vec3 BlendZoneColor(const Vec3& c_o, const Vec3& c_n, float t_n, float alpha);

// The cheaper technique's share, before alpha, at a point `distance` from an object of the
// other technique in a zone `width` wide (world units): 1/2 at contact, 0 from width/2 on.
// When the point's own technique is the cheaper one its share is 1 minus the other's.
float BlendZoneShare(float distance, float width);

// Dispatches each camera ray to the technique of the object it hits (techniques[k] renders
// plan.names[k]) and merges estimates in blend zones.
class MixedTechnique final : public Technique {
 public:
  MixedTechnique(const FrameInputs& inputs,
                 const TechniquePlan& plan,
                 std::vector<std::unique_ptr<Technique>> techniques);

  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override;
  void ReportCounters(std::vector<std::pair<std::string, double>>* counters) const override;

 private:
  // The nearest object of a technique other than `technique` to `p` within `max_distance`:
  // (object, distance), object -1 when none.
  std::pair<int, float> NearestOther(int object, const Vec3& p, float max_distance) const;
  Vec3 Blend(const CameraRay& ray,
             int own,
             int other,
             float distance,
             float width,
             Pcg32& rng,
             WorkCounters* work) const;

  const EmbreeScene& geometry_;
  const TechniquePlan& plan_;
  std::vector<std::unique_ptr<Technique>> techniques_;
  std::vector<uint64_t> stream_of_technique_;  // random stream per technique, from its name
  std::vector<int> expense_rank_;  // per technique: 0 the cheapest (by relative cost, then name)
  float zone_pixels_;
  float alpha_;
  float pixel_spread_;
  std::vector<Bounds3> bounds_;  // world bounds per object at this frame
  // Per object: the objects of other techniques that can come within a zone of it.
  std::vector<std::vector<int>> neighbours_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_TECHNIQUE_MIX_H_
