// A rendering technique: how the radiance arriving along a camera ray is estimated. Every
// technique implements this interface and lives in its own folder under techniques/ (path/ is
// the path tracer, the reference every other technique is tested against); the registry
// (technique_registry.h) creates them by name.
//
// Lifetime: a technique is created for one frame from that frame's inputs (which outlive it)
// and destroyed when the frame is done; state kept across frames (caches) belongs to the frame
// session, not here. Li is called for every camera sample from many threads at once and must
// be thread-safe; randomness comes only from the pixel's generator, so a frame rendered twice
// (or resumed from a checkpoint) is bit-identical.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_H_
#define RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_H_

#include "renderer/camera/camera.h"
#include "renderer/core/cancellation.h"
#include "renderer/core/math.h"
#include "renderer/film/performance_image.h"
#include "renderer/scene/render_settings.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

class EmbreeScene;
class LightSet;
class Pcg32;

// What a technique sees of the frame it renders. All borrowed.
struct FrameInputs {
  const Scene& scene;
  const EmbreeScene& geometry;  // the whole scene at this frame (secondary rays see it all)
  const LightSet& lights;
  const RenderSettings& settings;
  const CameraModel& camera;
  int frame = 0;
  // Fired when the frame is cancelled: a technique's preparation (light paths, cache priming)
  // checks it and stops early; the frame is then discarded. May be null.
  const CancellationToken* cancel = nullptr;
};

class Technique {
 public:
  virtual ~Technique() = default;

  // Radiance (before the camera's exposure) arriving at the camera along `ray`; `work` adds
  // what it took (rays, depth, texture traffic) for the performance image.
  virtual Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const = 0;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_H_
