// Ray queries against one frame of a scene, on Embree 3.
//
// EmbreeDevice owns an RTCDevice and collects its errors; one device serves many frames and
// threads. EmbreeScene is the geometry of one frame (objects at their keyframed transforms plus
// quad lights as emitting geometry); it is immutable after Build and safe to query from any
// number of threads.
#ifndef RENDERNODE_RENDERER_EMBREE_SCENE_H_
#define RENDERNODE_RENDERER_EMBREE_SCENE_H_

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/math.h"
#include "renderer/scene.h"

struct RTCDeviceTy;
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
  int object = -1;     // index into Scene::objects, or -1
  int light = -1;      // index into Scene::lights for emitters, or -1
};

class EmbreeScene {
 public:
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  static absl::StatusOr<std::unique_ptr<EmbreeScene>> Build(const Scene& scene,
                                                            float frame,
                                                            EmbreeDevice& device);

  // Closest hit along origin + t * dir for t in (0, t_max).
  bool Intersect(const Vec3& origin, const Vec3& dir, float t_max, SurfaceHit* hit) const;
  // True if anything blocks origin + t * dir for t in (0, t_max).
  bool Occluded(const Vec3& origin, const Vec3& dir, float t_max) const;

  // World-space transform of each object at this frame.
  const std::vector<Transform>& object_transforms() const { return transforms_; }
  // Diagonal of the world bounds, used to scale ray offsets.
  float extent() const { return extent_; }

 private:
  struct Geometry {
    int object = -1;
    int light = -1;
    std::vector<Vec3> positions;
    std::vector<Vec3> normals;
    std::vector<std::array<float, 2>> uvs;
    std::vector<std::array<uint32_t, 3>> triangles;
  };
  EmbreeScene() = default;
  absl::Status Attach(Geometry geometry, EmbreeDevice& device);

  RTCSceneTy* scene_ = nullptr;
  std::vector<Geometry> geometries_;  // indexed by Embree geometry id
  std::vector<Transform> transforms_;
  float extent_ = 1;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_EMBREE_SCENE_H_
