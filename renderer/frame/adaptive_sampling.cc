#include "renderer/frame/adaptive_sampling.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <limits>
#include <vector>

namespace rendernode::renderer {

int AdaptivePlan::NextCheckAfter(int samples) const {
  if (!enabled()) {
    return max_samples;
  }
  int64_t check = min_samples;
  while (check <= samples && check < max_samples) {
    check += std::max<int64_t>(step, check / 4);
  }
  return static_cast<int>(std::min<int64_t>(check, max_samples));
}

bool AdaptivePlan::ChecksAt(int samples) const {
  return enabled() && samples >= min_samples && samples < max_samples &&
         (samples == min_samples || NextCheckAfter(samples - 1) == samples);
}

AdaptivePlan AdaptivePlanFor(const RenderSettings& settings) {
  AdaptivePlan plan;
  plan.max_samples = settings.samples_per_pixel;
  if (!(settings.noise_threshold > 0) || settings.aovs_only) {
    return plan;
  }
  plan.threshold = settings.noise_threshold;
  const int automatic = std::clamp(settings.samples_per_pixel / 16, 16, 64);
  plan.min_samples = std::clamp(settings.min_spp > 0 ? settings.min_spp : automatic, 2,
                                settings.samples_per_pixel);
  plan.step = 4;
  return plan;
}

float PixelNoise(const Vec3& sum, const Vec3& odd_sum, int samples) {
  if (samples < 2) {
    return std::numeric_limits<float>::infinity();
  }
  const Vec3 mean = sum / static_cast<float>(samples);
  const Vec3 odd_mean = odd_sum / static_cast<float>(samples / 2);
  const float difference = std::fabs(mean.x - odd_mean.x) + std::fabs(mean.y - odd_mean.y) +
                           std::fabs(mean.z - odd_mean.z);
  const float brightness = std::max(0.0f, mean.x + mean.y + mean.z);
  const float scale = brightness < 1 ? std::sqrt(brightness) : brightness;
  return difference / (1e-4f + scale);
}

namespace {

// f(index) for every pixel of `area`, row by row.
template <typename F>
void ForEachPixel(const TileRect& area, int width, F&& f) {
  for (int y = area.y0; y < area.y1; ++y) {
    for (int x = area.x0; x < area.x1; ++x) {
      f(static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x));
    }
  }
}

}  // namespace

int64_t SamplesTaken(const Accumulation& acc, const TileRect& area) {
  if (acc.pixel_samples.empty()) {
    return area.area() * acc.samples_done;
  }
  int64_t n = 0;
  ForEachPixel(area, acc.width, [&](size_t i) { n += acc.pixel_samples[i]; });
  return n;
}

int64_t CountActive(const Accumulation& acc, const TileRect& area) {
  int64_t n = 0;
  ForEachPixel(area, acc.width, [&](size_t i) { n += acc.active[i]; });
  return n;
}

void StartAdaptive(size_t pixels, Accumulation* acc) {
  acc->odd_sum.assign(pixels, Vec3(0));
  acc->pixel_samples.assign(pixels, 0);
  acc->active.assign(pixels, 1);
}

int64_t UpdateActivePixels(const AdaptivePlan& plan, const TileRect& area, Accumulation* acc) {
  const int w = area.width(), h = area.height();
  if (w <= 0 || h <= 0) {
    return 0;
  }
  const auto at = [&](int x, int y) {
    return static_cast<size_t>(y) * static_cast<size_t>(acc->width) + static_cast<size_t>(x);
  };
  // Unconverged pixels of the area, then their dilation: a horizontal then a vertical 3-wide max.
  std::vector<uint8_t> open(static_cast<size_t>(w) * static_cast<size_t>(h));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = at(area.x0 + x, area.y0 + y);
      const int n = acc->pixel_samples[i];
      open[static_cast<size_t>(y) * w + x] =
          n < plan.min_samples ||
          !(PixelNoise(acc->radiance_sum[i], acc->odd_sum[i], n) < plan.threshold);
    }
  }
  std::vector<uint8_t> wide(open.size());
  for (int y = 0; y < h; ++y) {
    const uint8_t* row = &open[static_cast<size_t>(y) * w];
    for (int x = 0; x < w; ++x) {
      wide[static_cast<size_t>(y) * w + x] =
          row[x] | (x > 0 ? row[x - 1] : 0) | (x + 1 < w ? row[x + 1] : 0);
    }
  }
  int64_t active = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t k = static_cast<size_t>(y) * w + x;
      const uint8_t a = wide[k] | (y > 0 ? wide[k - w] : 0) | (y + 1 < h ? wide[k + w] : 0);
      acc->active[at(area.x0 + x, area.y0 + y)] = a;
      active += a;
    }
  }
  return active;
}

}  // namespace rendernode::renderer
