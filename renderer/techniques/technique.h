// A rendering technique: how the radiance arriving along a camera ray is estimated. Every
// technique implements this interface and lives in its own folder under techniques/ (path/ is
// the path tracer, the reference every other technique is tested against); the registry
// (technique_registry.h) creates them by name.
//
// Lifetime: a technique is created for one frame from that frame's inputs (which outlive it)
// and destroyed when the frame is done; state kept across frames (caches) lives in the frame
// session's TechniqueStates, not here. Li is called for every camera sample from many threads at
// once and must be thread-safe; randomness comes only from the pixel's generator, so a frame
// rendered twice (or resumed from a checkpoint) is bit-identical.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_H_
#define RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_H_

#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "renderer/camera/camera.h"
#include "renderer/core/cancellation.h"
#include "renderer/core/math.h"
#include "renderer/film/performance_image.h"
#include "renderer/scene/render_settings.h"
#include "renderer/scene/scene.h"
#include "renderer/techniques/raster/raster_device.h"

namespace rendernode::renderer {

class EmbreeScene;
class LightSet;
class Pcg32;

// State techniques keep across the frames of one renderer (an irradiance cache), owned by the
// frame session. Thread-safe.
class TechniqueStates {
 public:
  explicit TechniqueStates(std::string cache_dir, RasterDeviceFactory raster_device = nullptr)
      : cache_dir_(std::move(cache_dir)), raster_device_(std::move(raster_device)) {}

  // The state kept under `name`, made by `make` the first time it is asked for.
  template <typename T, typename Make>
  std::shared_ptr<T> Get(const std::string& name, Make make) {
    std::lock_guard lock(mu_);
    std::shared_ptr<void>& slot = states_[name];
    if (slot == nullptr) {
      slot = make();
    }
    return std::static_pointer_cast<T>(slot);
  }
  // A directory techniques may keep files in across runs of the node; empty: nowhere.
  const std::string& cache_dir() const { return cache_dir_; }
  // Makes the host's rasteriser; null when the host has none.
  const RasterDeviceFactory& raster_device() const { return raster_device_; }

 private:
  const std::string cache_dir_;
  const RasterDeviceFactory raster_device_;
  std::mutex mu_;
  std::map<std::string, std::shared_ptr<void>> states_;
};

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
  // Kept across frames by the renderer. May be null: nothing is kept.
  TechniqueStates* states = nullptr;
};

class Technique {
 public:
  virtual ~Technique() = default;

  // Radiance (before the camera's exposure) arriving at the camera along `ray`; `work` adds
  // what it took (rays, depth, texture traffic) for the performance image.
  virtual Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const = 0;

  // Li of many camera rays at once: out[k] is Li(rays[k], *rngs[k], work[k]). A technique that
  // traces rays faster together overrides it and says so with batches(); the frame loop then
  // hands it one sample of each of a tile's pixels at a time. The estimates are the same.
  virtual void LiBatch(std::span<const CameraRay> rays,
                       std::span<Pcg32* const> rngs,
                       std::span<WorkCounters* const> work,
                       std::span<Vec3> out) const {
    for (size_t k = 0; k < rays.size(); ++k) {
      out[k] = Li(rays[k], *rngs[k], work[k]);
    }
  }
  virtual bool batches() const { return false; }

  // What the technique did for the frame beyond rays (records computed, reused), as named
  // counters for the frame's statistics.
  virtual void ReportCounters(std::vector<std::pair<std::string, double>>* counters) const {}
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_H_
