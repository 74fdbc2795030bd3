// Parameters of one render, with defaults (a plain struct, Cycles SessionParams style).
#ifndef RENDERNODE_RENDERER_RENDER_SETTINGS_H_
#define RENDERNODE_RENDERER_RENDER_SETTINGS_H_

#include <cstdint>
#include <string_view>

namespace rendernode::renderer {

enum class PixelFilter {
  kBox,       // uniform samples over the pixel
  kGaussian,  // filter-importance-sampled Gaussian, sigma 0.5 px, truncated at 1.5 px
};

// How direct light is estimated. kMultipleImportance is the product; kBsdfOnly (emission found
// by BSDF sampling only) and kLightOnly (next-event estimation only, except after specular
// bounces) are independent, higher-variance estimators kept for verification.
enum class LightSampling { kMultipleImportance, kBsdfOnly, kLightOnly };

struct RenderSettings {
  int width = 512;
  int height = 512;
  int samples_per_pixel = 64;
  int max_depth = 16;  // bounces; 1 = direct lighting only
  uint64_t seed = 0;
  PixelFilter filter = PixelFilter::kBox;
  LightSampling light_sampling = LightSampling::kMultipleImportance;
  int tile_size = 32;
  int frame_start = 1;
  int frame_end = 1;
  int rr_start_depth = 3;           // Russian roulette starts after this many bounces
  bool capture_performance = true;  // record the performance image
};

std::string_view PixelFilterName(PixelFilter filter);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_RENDER_SETTINGS_H_
