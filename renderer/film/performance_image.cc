#include "renderer/film/performance_image.h"

#include <algorithm>

namespace rendernode::renderer {

std::string_view PiChannelName(PiChannel channel) {
  static constexpr std::array<std::string_view, kPiChannelCount> kNames = {
      "time", "rays", "samples", "max_depth", "texture_samples", "texel_bytes", "misses"};
  return kNames[static_cast<size_t>(channel)];
}

void PerformanceImage::Resize(int w, int h) {
  width = w;
  height = h;
  for (auto& c : channels) {
    c.assign(static_cast<size_t>(w) * static_cast<size_t>(h), 0.0f);
  }
}

PiChannelStats Summarize(const std::vector<float>& values) {
  PiChannelStats s;
  if (values.empty()) {
    return s;
  }
  std::vector<float> sorted(values);
  std::sort(sorted.begin(), sorted.end());
  for (float v : sorted) {
    s.sum += v;
  }
  s.mean = s.sum / static_cast<double>(sorted.size());
  s.min = sorted.front();
  s.max = sorted.back();
  s.p50 = sorted[sorted.size() / 2];
  s.p99 = sorted[std::min(sorted.size() - 1, sorted.size() * 99 / 100)];
  return s;
}

}  // namespace rendernode::renderer
