// What a renderer keeps across the frames it renders: the Embree device and the acceleration
// structure of the last scene (static geometry built once, rigid objects as instances,
// deforming meshes refitted or rebuilt by the rebuild policy), and the state techniques share
// between adjacent frames (caches). Thread-safe.
#ifndef RENDERNODE_RENDERER_FRAME_FRAME_SESSION_H_
#define RENDERNODE_RENDERER_FRAME_FRAME_SESSION_H_

#include <memory>
#include <mutex>

#include <absl/status/statusor.h>

#include "renderer/geometry/embree_scene.h"
#include "renderer/scene/scene.h"
#include "renderer/techniques/technique.h"

namespace rendernode::renderer {

// The geometry of one frame, ready to trace. Holding it keeps other frames of a deforming
// scene waiting (its meshes are moved to this frame in place).
struct FrameGeometry {
  std::shared_ptr<SceneGeometry> shared;  // kept across frames
  std::unique_ptr<EmbreeScene> scene;     // this frame's top level
  std::unique_lock<std::mutex> deform_lock;
  bool built = false;     // the scene's BVHs were built for this frame
  bool refitted = false;  // deforming meshes were refitted (not rebuilt)
  bool swapped = false;   // a tree rebuilt in the background was swapped in
};

class FrameSession {
 public:
  // `reuse_geometry` false rebuilds everything every frame; `async_rebuild` rebuilds degraded
  // deforming BVHs on a background thread (SceneGeometry::set_async_rebuild).
  FrameSession(bool reuse_geometry,
               bool async_rebuild,
               std::string cache_dir = "",
               RasterDeviceFactory raster_device = nullptr);
  ~FrameSession();
  FrameSession(const FrameSession&) = delete;
  FrameSession& operator=(const FrameSession&) = delete;

  // The geometry of `scene` at `frame`. INTERNAL for Embree failures.
  absl::StatusOr<FrameGeometry> GeometryAt(const Scene& scene, int frame);
  // What techniques keep across frames.
  TechniqueStates& technique_states() { return technique_states_; }

 private:
  // The geometry of the last scene rendered, or a fresh one when the scene changed.
  absl::StatusOr<std::shared_ptr<SceneGeometry>> SharedFor(const Scene& scene,
                                                           float frame,
                                                           bool* built);

  const bool reuse_geometry_;
  const bool async_rebuild_;
  std::unique_ptr<EmbreeDevice> device_;
  std::mutex geometry_mu_;
  std::shared_ptr<SceneGeometry> geometry_;
  std::mutex deform_mu_;  // frames of a deforming scene run one at a time
  TechniqueStates technique_states_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_FRAME_SESSION_H_
