// The AOVs of a frame (depth, normal, albedo, object id, screen-space velocity), from each
// pixel's centre ray at the frame's own shutter time. They are the same whichever technique
// renders the beauty, and the cost model's cheap preview of a frame is exactly them.
#ifndef RENDERNODE_RENDERER_FRAME_AOV_H_
#define RENDERNODE_RENDERER_FRAME_AOV_H_

#include <cstdint>
#include <vector>

#include "renderer/camera/camera.h"
#include "renderer/core/transform.h"
#include "renderer/film/frame_images.h"
#include "renderer/geometry/embree_scene.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// What the pixel-centre camera ray sees.
struct PrimaryHit {
  bool hit = false;
  float depth = 0;
  Vec3 normal;
  Vec3 albedo;
  uint32_t object_id = 0;
  Vec3 position;
  int object = -1;
};

// Traces AOV rays of one frame. Borrows everything; thread-safe.
class AovTracer {
 public:
  // `camera`: the frame's camera (also the previous frame's, for velocity, by its keys).
  AovTracer(const Scene& scene,
            const EmbreeScene& geometry,
            const CameraModel& camera,
            int width,
            int height,
            int frame);

  // Writes the AOVs of pixel (x, y) into `images` (sized for the frame); adds its ray to `work`.
  void TracePixel(int x, int y, FrameImages* images, WorkCounters* work) const;

 private:
  PrimaryHit TracePrimary(const Vec3& origin, const Vec3& dir) const;

  const Scene& scene_;
  const EmbreeScene& geometry_;
  const CameraModel& current_;
  CameraModel previous_;
  std::vector<Transform> world_to_object_;  // current frame, per object
  std::vector<Transform> previous_object_to_world_;
  float time_;          // the frame's own time in the shutter interval
  float pixel_spread_;  // angle a pixel subtends at the camera (texture footprint)
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_AOV_H_
