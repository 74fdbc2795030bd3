// Parameters of one render, with defaults (a plain struct, Cycles SessionParams style).
#ifndef RENDERNODE_RENDERER_SCENE_RENDER_SETTINGS_H_
#define RENDERNODE_RENDERER_SCENE_RENDER_SETTINGS_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "renderer/core/tile.h"

namespace rendernode::renderer {

enum class PixelFilter {
  kBox,       // uniform samples over the pixel
  kGaussian,  // filter-importance-sampled Gaussian, sigma 0.5 px, truncated at 1.5 px
};

// How direct light is estimated. kMultipleImportance is the product; kBsdfOnly (emission found
// by BSDF sampling only) and kLightOnly (next-event estimation only, except after specular
// bounces) are independent, higher-variance estimators kept for verification.
enum class LightSampling { kMultipleImportance, kBsdfOnly, kLightOnly };

// How a frame is cut into tasks for the render threads (thesis §3.1.4).
enum class Subdivision {
  kFixed,         // square buckets of tile_size
  kQuadTree,      // quad-tree on the cost map: leaves of at most total / (8 * threads) cost
  kKdTree,        // kd-tree on the cost map into as many equal-cost leaves as fixed buckets
  kSortedPixels,  // single pixels, most expensive first (no spatial coherence; for comparison)
};

// In which order the dynamic queue hands tasks out.
enum class TileOrder {
  kScan,            // row by row (the classic bucket order)
  kCostDescending,  // most expensive first (LPT), by the cost map
};

std::string_view SubdivisionName(Subdivision subdivision);
// Inverse of SubdivisionName; unknown names are the fixed buckets.
Subdivision ParseSubdivision(std::string_view name);

struct RenderSettings {
  // The technique that renders the beauty, by its registry name (techniques/); "path" is the
  // unbiased reference.
  std::string technique = "path";
  // Per-object technique overrides (object name, technique), applied over the scene's choices;
  // a job's `--technique OBJECT=NAME`. Later entries win.
  std::vector<std::pair<std::string, std::string>> technique_overrides;
  // Width of the blend zone where objects of different techniques meet, in pixels on screen
  // (so in world units it grows with the distance to the camera); 0 turns blending off.
  float blend_zone_pixels = 6;
  // Control factor of the blend: the share the more expensive technique keeps at the middle of
  // a zone (0.5 = plain linear cross-fade).
  float blend_alpha = 0.5f;
  // Technique "vpl": light paths per light set, light sets (each camera sample gathers one),
  // and the clamping distance as a fraction of the scene's diagonal (the geometry term is
  // clamped at 1/d^2; the clamped energy is restored by bias compensation).
  int vpl_paths = 64;
  int vpl_sets = 4;
  float vpl_clamp = 0.05f;
  // Technique "irradiance_cache": hemisphere samples per record, the validity radius as a
  // fraction of the record's harmonic-mean distance, its clamps in pixels on screen, and when
  // motion invalidates a record.
  int ic_samples = 256;
  float ic_accuracy = 0.5f;
  float ic_min_pixels = 1.5f;
  float ic_max_pixels = 12.0f;
  // A record is recomputed when an object moving within its view covers more than about this
  // fraction of its hemisphere.
  float ic_motion_tolerance = 0.01f;
  // Technique "raster": shadow map size (texels a side), quad lights as n x n point emitters,
  // and a constant ambient radiance lighting rasterised surfaces (beyond the environment's).
  int raster_shadow_size = 512;
  int raster_area_samples = 2;
  float raster_ambient = 0;
  int width = 512;
  int height = 512;
  int samples_per_pixel = 64;
  // Adaptive sampling (frame/adaptive_sampling.h): a pixel stops before samples_per_pixel once
  // its noise estimate is below noise_threshold (0: off; 0.01 is clean, 0.1 a preview)
  // and it has at least min_spp samples (0: chosen from samples_per_pixel).
  float noise_threshold = 0;
  int min_spp = 0;
  int max_depth = 16;  // bounces; 1 = direct lighting only
  uint64_t seed = 0;
  PixelFilter filter = PixelFilter::kBox;
  LightSampling light_sampling = LightSampling::kMultipleImportance;
  int tile_size = 32;
  int frame_start = 1;
  int frame_end = 1;
  int rr_start_depth = 3;  // Russian roulette starts after this many (non-delta) bounces
  // The path technique's roulette survival is min(1, rr_survival_scale x throughput): above 1,
  // fewer paths end early (less variance on diffuse walls, more time per sample).
  float rr_survival_scale = 1;
  bool capture_performance = true;  // record the performance image
  Subdivision subdivision = Subdivision::kFixed;
  TileOrder tile_order = TileOrder::kScan;
  // Predicted (or previously measured) cost of every pixel, row-major, width * height values.
  // Required by the cost-driven subdivisions and order; ignored otherwise.
  std::shared_ptr<const std::vector<float>> cost_map;
  // Render only this rectangle of the frame (for splitting a frame over several nodes).
  std::optional<TileRect> region;
  // The pixels a render covers: the region, else the whole frame.
  TileRect RenderArea() const { return region.value_or(TileRect{0, 0, width, height}); }
  // Trace only the pixel-centre rays of the AOVs (depth, normal, albedo, id, velocity): a cheap
  // preview of a frame used to predict its cost before rendering it. Beauty stays black.
  bool aovs_only = false;
  // Samples of every pixel per pass (0: all in one pass). A frame rendered in passes can stop
  // between them and continue from its Accumulation; the image does not depend on the pass size.
  int samples_per_pass = 0;
  // With passes: grow them (from samples_per_pass, at most fourfold from one to the next) until
  // one takes about this long, so a fast frame is not cut into many short passes, each ending
  // with threads waiting for the last tile. 0: every pass has samples_per_pass samples.
  double pass_seconds = 0;
};

std::string_view PixelFilterName(PixelFilter filter);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SCENE_RENDER_SETTINGS_H_
