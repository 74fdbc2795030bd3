// The renderer's host interface: render one frame of a scene into images, reporting progress to
// a sink and stopping when a cancellation token fires. It never prints and knows nothing of the
// daemon or its store (Cycles session/output-driver split).
#ifndef RENDERNODE_RENDERER_FRAME_RENDERER_H_
#define RENDERNODE_RENDERER_FRAME_RENDERER_H_

#include <memory>
#include <string>

#include <absl/status/statusor.h>

#include "renderer/film/frame_images.h"
#include "renderer/frame/frame_memory.h"
#include "renderer/frame/progress.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/frame/tile_plan.h"
#include "renderer/scene/render_settings.h"
#include "renderer/scene/scene.h"
#include "renderer/techniques/raster/raster_device.h"

namespace rendernode::renderer {

class FrameSession;
class TechniqueRegistry;

struct RendererOptions {
  int threads = 0;  // 0 = all hardware threads
  // Keep the acceleration structure of the last scene across frames (static geometry built
  // once, animated rigid objects as instances). false rebuilds everything every frame.
  bool reuse_geometry = true;
  // Rebuild degraded deforming BVHs on a background thread while frames keep refitting the old
  // ones (SceneGeometry::set_async_rebuild) instead of stalling the next frame for the build.
  // Off by default: the build then competes with render threads that already use every core
  // (bench/bvh_reuse on 2 cores: no stalls, but 17% lower throughput and 14% more total time);
  // worth it where cores are left idle.
  bool async_rebuild = false;
  // Where settings' technique names are looked up (null: TechniqueRegistry::BuiltIn()). Must
  // outlive the renderer.
  const TechniqueRegistry* techniques = nullptr;
  // A directory where techniques keep state across runs (irradiance caches, by scene content
  // hash); empty: only in memory, for this renderer's lifetime.
  std::string cache_dir;
  // Makes the rasteriser of the raster techniques (MakeGlRasterDevice of renderer/glraster);
  // null: those techniques are UNAVAILABLE.
  RasterDeviceFactory raster_device;
};

// Renders frames: plans the tiles, prepares the frame's geometry in the session it keeps
// across frames, creates the settings' technique from the registry and runs the sample loop.
// One Renderer may render many frames, one at a time per call, from any thread.
class Renderer {
 public:
  explicit Renderer(RendererOptions options = {});
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // CANCELLED if `cancel` fired (partial images are discarded), INVALID_ARGUMENT for settings
  // that cannot be rendered (bad region, cost map of the wrong size), INTERNAL for Embree
  // failures, RESOURCE_EXHAUSTED on allocation failure, INVALID_ARGUMENT for an unknown
  // technique. `progress` and `cancel` may be null.
  // With a region, pixels outside it are left black (zero) in every output. ABORTED when the
  // sink stopped the render between passes. With `resume`, continues that state (which must
  // come from the same scene, frame and settings; INVALID_ARGUMENT if its size or sample count
  // cannot).
  absl::StatusOr<FrameResult> RenderFrame(const Scene& scene,
                                          int frame,
                                          const RenderSettings& settings,
                                          ProgressSink* progress,
                                          const CancellationToken* cancel,
                                          const Accumulation* resume = nullptr);

 private:
  // The frame's technique plan, "auto" resolved with this renderer's previous choices.
  absl::StatusOr<TechniquePlan> PlanFrame(const Scene& scene,
                                          int frame,
                                          const RenderSettings& settings,
                                          const TechniqueRegistry& techniques);
  RendererOptions options_;
  std::unique_ptr<FrameSession> session_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_RENDERER_H_
