// Ray queries against one frame of a scene, on Embree 3.
//
// EmbreeDevice owns an RTCDevice and collects its errors; one device serves many frames and
// threads. EmbreeScene is the geometry of one frame (objects at their keyframed transforms plus
// quad lights as emitting geometry); it is immutable after Build and safe to query from any
// number of threads.
#ifndef RENDERNODE_RENDERER_GEOMETRY_EMBREE_SCENE_H_
#define RENDERNODE_RENDERER_GEOMETRY_EMBREE_SCENE_H_

#include <algorithm>
#include <cmath>
#include <future>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/core/math.h"
#include "renderer/scene/scene.h"

struct RTCDeviceTy;
struct RTCGeometryTy;
struct RTCSceneTy;

namespace rendernode::renderer {

class EmbreeDevice {
 public:
  EmbreeDevice();
  ~EmbreeDevice();
  EmbreeDevice(const EmbreeDevice&) = delete;
  EmbreeDevice& operator=(const EmbreeDevice&) = delete;

  // OK, or the first error Embree reported since the last call (which clears it).
  absl::Status TakeError();
  RTCDeviceTy* get() const { return device_; }
  // Called by Embree's error callback (any thread).
  void RecordError(int code, const char* message);

 private:
  RTCDeviceTy* device_ = nullptr;
  std::mutex mu_;
  std::string error_;
};

struct SurfaceHit {
  float t = 0;
  Vec3 p;
  Vec3 ng;             // geometric normal, unit, from the triangle's counter-clockwise winding
  Vec3 ns;             // shading normal, unit, on the same side as ng
  float u = 0, v = 0;  // texture coordinates
  // Texture-space length per world-space length on this triangle (sqrt of the uv area over the
  // world area; 0 without uvs), for texture footprints.
  float uv_per_world = 0;
  // World-space derivatives of the position with respect to u and v on this triangle (0 without
  // uvs or for a degenerate uv mapping): the tangent frame of normal maps.
  Vec3 dpdu{0, 0, 0}, dpdv{0, 0, 0};
  int object = -1;  // index into Scene::objects, or -1
  int light = -1;   // index into Scene::lights for emitters, or -1
  float time = 0;   // of the ray, in [0, 1] over the shutter interval
};

// The origin of a ray leaving `hit` along `dir`: off the surface on the side `dir` points to,
// by an offset proportional to the coordinates' magnitude, so float rounding at the hit point
// never puts the new origin behind the surface.
inline Vec3 OffsetRayOrigin(const SurfaceHit& hit, const Vec3& dir) {
  constexpr float kEpsilon = 1e-4f;
  const float scale = std::max({1.0f, std::abs(hit.p.x), std::abs(hit.p.y), std::abs(hit.p.z)});
  const float eps = kEpsilon * scale;
  return hit.p + hit.ng * (Dot(dir, hit.ng) > 0 ? eps : -eps);
}

// The geometry of a scene kept across frames (thesis §3.1.6: reuse the acceleration structure).
// Objects with a single keyframe and the quad lights share one world-space BVH; each animated
// rigid object has its own object-space BVH, so a frame only commits a top level of instances
// (about a tenth of a millisecond) instead of rebuilding every BVH. A deforming mesh has its own
// BVH that is refitted to each frame's vertices (scene quality LOW + geometry quality REFIT:
// Embree ignores REFIT otherwise), and rebuilt (SAH) when the refitted tree has got slow: when
// a frame's tracing throughput falls below kRefitTolerance of the throughput measured right
// after the last rebuild, in rays per CPU second of the render threads (RebuildPolicy below).
// With asynchronous rebuilds that SAH build runs on a background thread while frames keep
// refitting the old tree, and is swapped in (and refitted) at the first frame after it is done.
//
// Thread-safety: shared by any number of frames and threads, except that Deform must not run
// while any frame traces it (Renderer serialises frames of deforming scenes).
class SceneGeometry {
 public:
  ~SceneGeometry();
  SceneGeometry(const SceneGeometry&) = delete;
  SceneGeometry& operator=(const SceneGeometry&) = delete;

  // With `bake_frame`, every object is transformed into world space at that frame and built
  // into one BVH (valid for that frame only): the rebuild-every-frame policy, kept as the
  // baseline of bench/bvh_reuse.
  static absl::StatusOr<std::shared_ptr<SceneGeometry>> Build(
      const Scene& scene, EmbreeDevice& device, std::optional<float> bake_frame = std::nullopt);

  // A refitted tree is rebuilt once it traces slower than this fraction of a fresh one.
  static constexpr double kRefitTolerance = 0.85;

  double build_seconds() const { return build_seconds_; }
  // Whether this geometry can serve `scene` (same content and meshes).
  bool Matches(const Scene& scene) const;
  bool deforms() const { return deforming_parts_ > 0; }
  // Moves the deforming meshes to `frame` and refits (or, per the policy, rebuilds) their BVHs.
  // Returns whether this frame's trees are fresh (rebuilt, or swapped for a finished
  // asynchronous rebuild). Does nothing for the frame it is already at.
  absl::StatusOr<bool> Deform(const Scene& scene, float frame, EmbreeDevice& device);
  // Rebuild asynchronously: when the policy asks for a rebuild, a fresh SAH tree of the
  // current vertices is built on a background thread while frames keep refitting the old one;
  // the first Deform after it is done swaps it in (and refits it to that frame). Off: the next
  // Deform rebuilds in place, stalling its frame for the build.
  void set_async_rebuild(bool async) { async_rebuild_ = async; }
  // Whether the last fresh tree came from an asynchronous rebuild, and whether one is running.
  bool last_rebuild_async() const { return last_rebuild_async_; }
  bool rebuild_running() const { return !pending_.empty(); }
  // Waits for running background rebuilds (the next Deform swaps them in).
  void FinishRebuilds() const {
    for (const auto& [index, pending] : pending_) {
      pending.wait();
    }
  }
  // The tracing throughput (rays per CPU second) of the frame just rendered with this geometry:
  // the policy's input. Frames of fewer than kPolicyMinRays rays are too short to time and are
  // ignored.
  void ReportThroughput(double rays_per_second, int64_t rays);
  static constexpr int64_t kPolicyMinRays = 1 << 20;

 private:
  friend class EmbreeScene;
  struct Shape {
    int object = -1;
    int light = -1;
    std::vector<Vec3> positions;
    std::vector<Vec3> normals;
    std::vector<std::array<float, 2>> uvs;
    std::vector<std::array<uint32_t, 3>> triangles;
    // Shapes of the world-space part only, by triangle: the unit geometric normal and twice
    // the area, which every hit on the triangle would otherwise compute (a square root and a
    // division on the way to shading).
    struct Face {
      Vec3 normal;
      float area2 = 0;
    };
    std::vector<Face> faces;
  };
  struct Part {
    RTCSceneTy* scene = nullptr;
    std::vector<Shape> shapes;  // indexed by Embree geometry id within the part
    int object = -1;            // the animated object this part holds; -1: the world-space part
    Vec3 lo, hi;                // bounds, in the part's space
    RTCGeometryTy* deforming = nullptr;  // the refittable mesh of a deforming object
  };
  // A deforming part's refittable scene and mesh built from `positions` (background-safe).
  struct Refittable {
    RTCSceneTy* scene = nullptr;
    RTCGeometryTy* geometry = nullptr;
  };
  static Refittable BuildRefittable(RTCDeviceTy* device,
                                    std::vector<Vec3> positions,
                                    std::vector<std::array<uint32_t, 3>> triangles);
  void SwapInFinishedRebuilds();
  SceneGeometry() = default;
  // With `refit`, the geometry is kept (Part::deforming) to be refitted every frame.
  absl::Status Attach(Part& part, Shape shape, EmbreeDevice& device, bool refit = false);

  std::vector<Part> parts_;
  std::string content_hash_;
  std::vector<std::shared_ptr<const Mesh>> meshes_;  // the scene's meshes (kept alive: the key)
  double build_seconds_ = 0;
  int deforming_parts_ = 0;
  // RebuildPolicy: throughput right after the last rebuild, and whether the next Deform rebuilds.
  float deformed_frame_ = std::numeric_limits<float>::quiet_NaN();
  double fresh_rays_per_second_ = 0;
  bool measure_fresh_ = true;
  bool rebuild_next_ = false;
  bool async_rebuild_ = false;
  bool last_rebuild_async_ = false;
  std::map<size_t, std::future<Refittable>> pending_;  // part index -> background rebuild
};

// One ray of a batch: origin + t * dir for t in (0, t_max), at `time` in [0, 1] over the
// shutter interval.
struct RayQuery {
  Vec3 origin, dir;
  float t_max = 0;
  float time = 0;
};

class EmbreeScene {
 public:
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  // The scene at `frame`: instances of `geometry` (built for this frame alone when null). With
  // the camera's shutter open over an interval, animated rigid objects move over it (motion
  // blur: Embree interpolates their transforms linearly between shutter open and close).
  static absl::StatusOr<std::unique_ptr<EmbreeScene>> Build(
      const Scene& scene,
      float frame,
      EmbreeDevice& device,
      std::shared_ptr<const SceneGeometry> geometry = nullptr);

  // Closest hit along origin + t * dir for t in (0, t_max), at `time` in [0, 1] over the
  // shutter interval (ignored without motion blur).
  bool Intersect(
      const Vec3& origin, const Vec3& dir, float t_max, SurfaceHit* hit, float time = 0) const;
  // True if anything blocks origin + t * dir for t in (0, t_max).
  bool Occluded(const Vec3& origin, const Vec3& dir, float t_max, float time = 0) const;

  // Many rays traced together (an Embree ray stream): found[k] and hits[k] are what Intersect
  // gives for rays[k] (hits[k] is left alone on a miss). `coherent` when the rays start close
  // together and point alike, as a tile's camera rays do: Embree then traces them in packets.
  void IntersectBatch(std::span<const RayQuery> rays,
                      bool coherent,
                      std::span<SurfaceHit> hits,
                      std::span<uint8_t> found) const;
  // occluded[k] is what Occluded gives for rays[k].
  void OccludedBatch(std::span<const RayQuery> rays, std::span<uint8_t> occluded) const;

  // World-space transform of each object at this frame.
  const std::vector<Transform>& object_transforms() const { return transforms_; }
  // Diagonal of the world bounds, used to scale ray offsets.
  float extent() const { return extent_; }

 private:
  EmbreeScene() = default;
  // The hit of Embree's (instance, geometry, primitive, barycentric u, v) at distance t.
  void FillHit(unsigned instance,
               unsigned geometry,
               unsigned primitive,
               float b1,
               float b2,
               float t,
               float time,
               SurfaceHit* hit) const;

  RTCSceneTy* scene_ = nullptr;  // the top level: one instance per part
  // Everything is static (one world-space part): scene_ is that part's own BVH, traced without
  // an instance level (hits carry no instance id).
  bool direct_ = false;
  std::shared_ptr<const SceneGeometry> geometry_;
  std::vector<Transform> transforms_;
  std::vector<Transform> inverses_;  // of transforms_, for normals
  std::vector<bool> mirrored_;       // transforms_ with a negative determinant
  // With motion blur: each object's transform at shutter open and close.
  bool motion_ = false;
  std::vector<Transform> open_, close_;
  float extent_ = 1;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_GEOMETRY_EMBREE_SCENE_H_
