// What a frame produces: its images (beauty and AOVs), the accumulation a frame rendered in
// sample passes keeps between them (checkpointed, so a frame can continue bit-identically),
// and its statistics. Plain value types.
#ifndef RENDERNODE_RENDERER_FILM_FRAME_IMAGES_H_
#define RENDERNODE_RENDERER_FILM_FRAME_IMAGES_H_

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "renderer/core/math.h"
#include "renderer/film/performance_image.h"

namespace rendernode::renderer {

// The state of a frame rendered in sample passes after `samples_done` samples of every pixel:
// enough to continue it so that the result is bit-identical to an uninterrupted render.
struct Accumulation {
  int width = 0;
  int height = 0;
  int frame = 0;
  int samples_done = 0;
  std::vector<Vec3> radiance_sum;   // sum of the pixel's samples so far
  std::vector<uint64_t> rng_state;  // where each pixel's random stream stands
  // Adaptive sampling only (empty otherwise; frame/adaptive_sampling.h): the sum of each
  // pixel's odd-numbered samples, how many samples it has taken, and whether it still samples.
  // An active pixel has samples_done samples; one that stopped keeps the count it stopped at.
  std::vector<Vec3> odd_sum;
  std::vector<int32_t> pixel_samples;
  std::vector<uint8_t> active;
  PerformanceImage performance;  // work so far (empty unless captured)
  int64_t rays = 0;
  int64_t nonfinite_samples = 0;
  double render_seconds = 0;  // time spent in earlier passes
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
  // Which technique renders the pixel-centre hit: an index into technique_names (the frame's
  // own technique, index 0, for the background and lights).
  std::vector<uint8_t> technique;
  std::vector<std::string> technique_names;
  // Set when only a region was rendered: x0, y0, x1, y1 (half-open); pixels outside are black.
  // The EXR outputs carry it (attribute rendernode:region) for `rendernode merge`.
  std::optional<std::array<int, 4>> region;
};

// What one technique cost in a frame.
struct TechniqueShare {
  std::string name;
  int64_t pixels = 0;  // pixels whose centre it renders
  double seconds = 0;  // render-thread seconds spent in those pixels (performance image)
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
  std::vector<TechniqueShare> techniques;  // per technique of the frame, in plan order
  // What the techniques report beyond rays, e.g. "irradiance_cache.records_computed".
  std::vector<std::pair<std::string, double>> technique_counters;
};

struct FrameResult {
  FrameImages images;
  PerformanceImage performance;  // empty unless RenderSettings::capture_performance
  FrameStats stats;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FILM_FRAME_IMAGES_H_
