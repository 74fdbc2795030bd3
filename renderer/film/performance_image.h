// The performance image (PI, thesis §3.1.5): what every pixel of a frame really cost, captured
// while rendering. Channels are float images of the frame's size, row-major, top row first.
#ifndef RENDERNODE_RENDERER_FILM_PERFORMANCE_IMAGE_H_
#define RENDERNODE_RENDERER_FILM_PERFORMANCE_IMAGE_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

namespace rendernode::renderer {

enum class PiChannel : int {
  kTime = 0,        // seconds spent on the pixel (all its samples and its AOV ray)
  kRays,            // rays traced (intersection and occlusion)
  kSamples,         // Monte Carlo (camera) samples
  kMaxDepth,        // deepest path of the pixel, in bounces (the thesis' "stack")
  kTextureSamples,  // texture lookups
  kTexelBytes,      // bytes of texel data those lookups read (the thesis' "memory")
  kMisses,          // rays that left the scene
};
inline constexpr int kPiChannelCount = 7;

// EXR channel name of each channel, in enum order.
std::string_view PiChannelName(PiChannel channel);

struct PerformanceImage {
  int width = 0;
  int height = 0;
  std::array<std::vector<float>, kPiChannelCount> channels;
  std::optional<std::array<int, 4>> region;  // as FrameImages::region

  void Resize(int w, int h);
  std::vector<float>& operator[](PiChannel c) { return channels[static_cast<size_t>(c)]; }
  const std::vector<float>& operator[](PiChannel c) const {
    return channels[static_cast<size_t>(c)];
  }
  bool empty() const { return width == 0 || height == 0; }
};

// Work a technique did for one pixel, accumulated over its samples: what the PI records.
struct WorkCounters {
  int64_t rays = 0;             // intersection and occlusion rays
  int64_t misses = 0;           // intersection rays that hit nothing
  int max_depth = 0;            // deepest path (bounces) of the pixel
  int64_t texture_samples = 0;  // texture lookups
  int64_t texel_bytes = 0;      // bytes of texel data those lookups read
};

// Summary statistics of one channel.
struct PiChannelStats {
  double sum = 0;
  double mean = 0;
  double min = 0;
  double max = 0;
  double p50 = 0;
  double p99 = 0;
};
PiChannelStats Summarize(const std::vector<float>& values);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FILM_PERFORMANCE_IMAGE_H_
