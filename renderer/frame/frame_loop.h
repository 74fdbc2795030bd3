// The sample loop of one frame: sample passes over the planned tiles, each pass a dynamic
// queue of tiles shared by the render threads, each pixel's samples drawn from its own random
// stream (so the image does not depend on threads, tile order or pass size), the performance
// image recorded per pixel, and the AOVs traced in the final pass.
#ifndef RENDERNODE_RENDERER_FRAME_FRAME_LOOP_H_
#define RENDERNODE_RENDERER_FRAME_FRAME_LOOP_H_

#include <chrono>
#include <cstdint>
#include <vector>

#include <absl/status/status.h>

#include "renderer/camera/camera.h"
#include "renderer/core/tile.h"
#include "renderer/film/frame_images.h"
#include "renderer/frame/aov.h"
#include "renderer/frame/progress.h"
#include "renderer/scene/render_settings.h"
#include "renderer/scene/scene.h"
#include "renderer/techniques/technique.h"

namespace rendernode::renderer {

// One frame's fixed inputs for the loop. All borrowed.
struct FrameLoopInputs {
  const Scene& scene;
  const RenderSettings& settings;
  int frame = 0;
  const Technique& technique;
  const CameraModel& camera;
  const AovTracer& aovs;
  const std::vector<TileRect>& tiles;
  int threads = 1;                            // unless the sink asks for another count
  ProgressSink* progress = nullptr;           // may be null
  const CancellationToken* cancel = nullptr;  // may be null; checked between samples
};

// Wall seconds since `start` (steady clock).
inline double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

struct FrameLoopTotals {
  int64_t samples_total = 0;    // camera samples of the whole frame (all passes)
  int64_t cpu_nanoseconds = 0;  // CPU time of the render threads in this call
};

// Renders the samples `acc` still misses (samples_done up to the settings' count), writing the
// AOVs into `images` (already sized) in the final pass. CANCELLED when `cancel` fired; ABORTED
// when the sink stopped between passes (`acc` is then the point to continue from).
absl::Status RunSamplePasses(const FrameLoopInputs& in,
                             Accumulation* acc,
                             FrameImages* images,
                             FrameLoopTotals* totals);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_FRAME_LOOP_H_
