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
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  s.min = *lo;
  s.max = *hi;
  for (const float v : values) {
    s.sum += v;
  }
  s.mean = s.sum / static_cast<double>(values.size());
  // The two order statistics by selection rather than a sort (a frame has a dozen channels).
  std::vector<float> order(values);
  const size_t p50 = order.size() / 2;
  const size_t p99 = std::min(order.size() - 1, order.size() * 99 / 100);
  std::nth_element(order.begin(), order.begin() + static_cast<ptrdiff_t>(p50), order.end());
  s.p50 = order[p50];
  if (p99 > p50) {
    std::nth_element(order.begin() + static_cast<ptrdiff_t>(p50) + 1,
                     order.begin() + static_cast<ptrdiff_t>(p99), order.end());
  }
  s.p99 = order[p99];
  return s;
}

}  // namespace rendernode::renderer
