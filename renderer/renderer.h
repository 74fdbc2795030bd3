// The renderer's host interface: render one frame of a scene into images, reporting progress to
// a sink and stopping when a cancellation token fires. It never prints and knows nothing of the
// daemon or its store (Cycles session/output-driver split).
#ifndef RENDERNODE_RENDERER_RENDERER_H_
#define RENDERNODE_RENDERER_RENDERER_H_

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/math.h"
#include "renderer/performance_image.h"
#include "renderer/render_settings.h"
#include "renderer/scene.h"
#include "renderer/tile.h"

namespace rendernode::renderer {

class EmbreeDevice;
class SceneGeometry;

// Cancellation flag shared between the host and a render. Thread-safe.
class CancellationToken {
 public:
  void Cancel() { cancelled_.store(true, std::memory_order_relaxed); }
  bool IsCancelled() const { return cancelled_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> cancelled_{false};
};

struct TileProgress {
  int frame = 0;
  TileRect tile;
  int tiles_done = 0;
  int tiles_total = 0;
  int64_t samples_done = 0;
  int64_t samples_total = 0;
};

// The state of a frame rendered in sample passes after `samples_done` samples of every pixel:
// enough to continue it so that the result is bit-identical to an uninterrupted render.
struct Accumulation {
  int width = 0;
  int height = 0;
  int frame = 0;
  int samples_done = 0;
  std::vector<Vec3> radiance_sum;   // sum of the pixel's samples so far
  std::vector<uint64_t> rng_state;  // where each pixel's random stream stands
  PerformanceImage performance;     // work so far (empty unless captured)
  int64_t rays = 0;
  int64_t nonfinite_samples = 0;
  double render_seconds = 0;  // time spent in earlier passes
};

// Receives progress from render threads. Implementations must be thread-safe and fast: they
// are called from the worker threads between tiles.
class ProgressSink {
 public:
  virtual ~ProgressSink() = default;
  virtual void OnFrameStarted(int frame, int tiles_total, int64_t samples_total) {}
  virtual void OnTileDone(const TileProgress& progress) {}
  // After every sample pass but the last, from the thread that called RenderFrame, with no
  // render thread running. Return false to stop: RenderFrame then returns ABORTED and `state`
  // (valid during the call only) is the point to continue from.
  virtual bool OnPassDone(const Accumulation& state) { return true; }
  // Render threads for the next pass (0: the renderer's own count); polled before every pass.
  virtual int PassThreads() { return 0; }
};

// The images of one frame, row-major, top row first.
struct FrameImages {
  int width = 0;
  int height = 0;
  std::vector<Vec3> beauty;  // linear RGB, mean of the pixel's samples
  std::vector<float> depth;  // camera-space z distance of the pixel-centre hit; +inf on a miss
  std::vector<Vec3> normal;  // world-space shading normal at the pixel-centre hit; 0 on a miss
  std::vector<Vec3> albedo;  // base colour at the pixel-centre hit
  std::vector<uint32_t> object_id;  // Object::id at the pixel centre; 0 = background or light
  // Screen-space motion in pixels: position in this frame minus position in the previous frame.
  std::vector<std::array<float, 2>> velocity;
};

struct FrameStats {
  int64_t samples = 0;            // camera samples
  int64_t rays = 0;               // all rays traced (camera, bounce, shadow, AOV)
  int64_t nonfinite_samples = 0;  // discarded NaN/inf sample values
  double render_seconds = 0;
  double bvh_seconds = 0;     // acceleration structures for this frame
  bool bvh_rebuilt = false;   // the scene's BVHs were built (not reused from a frame before)
  bool bvh_refitted = false;  // deforming meshes were refitted (not rebuilt) to this frame
  bool bvh_swapped = false;   // a tree rebuilt in the background was swapped in at this frame
  int tiles = 0;
  Vec3 mean_rgb;
};

struct FrameResult {
  FrameImages images;
  PerformanceImage performance;  // empty unless RenderSettings::capture_performance
  FrameStats stats;
};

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
};

// The tiles of a frame in the order a dynamic queue hands them to threads (see
// RenderSettings::subdivision and ::tile_order). Exposed for tests and benchmarks.
absl::StatusOr<std::vector<TileRect>> PlanTiles(const RenderSettings& settings, int threads);

// Bytes a frame of `scene` at `settings` needs beyond what the loaded scene already holds:
// frame buffers, accumulation and performance image, the per-frame world-space geometry and
// its BVH. An upper estimate used to refuse jobs that would exceed a memory limit.
int64_t EstimateFrameMemory(const Scene& scene, const RenderSettings& settings);
// Bytes the loaded scene itself holds (meshes and textures, each counted once).
int64_t SceneMemory(const Scene& scene);

// Renders frames. Owns the Embree device; one Renderer may render many frames, one at a time
// per call, from any thread.
class Renderer {
 public:
  explicit Renderer(RendererOptions options = {});
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // CANCELLED if `cancel` fired (partial images are discarded), INVALID_ARGUMENT for settings
  // that cannot be rendered (bad region, cost map of the wrong size), INTERNAL for Embree
  // failures, RESOURCE_EXHAUSTED on allocation failure. `progress` and `cancel` may be null.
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
  // The geometry of the last scene rendered, or a fresh one when the scene changed.
  absl::StatusOr<std::shared_ptr<SceneGeometry>> GeometryFor(const Scene& scene,
                                                             float frame,
                                                             bool* built);

  RendererOptions options_;
  std::unique_ptr<EmbreeDevice> device_;
  std::mutex geometry_mu_;
  std::shared_ptr<SceneGeometry> geometry_;
  std::mutex deform_mu_;  // frames of a deforming scene run one at a time
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_RENDERER_H_
