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

float PixelVariance(const Vec3& sum, const Vec3& odd_sum, int samples) {
  if (samples < 2) {
    return std::numeric_limits<float>::infinity();
  }
  const float n = static_cast<float>(samples);
  const Vec3 d = sum / n - odd_sum / static_cast<float>(samples / 2);
  // With n samples of variance s^2, floor(n / 2) of them odd, the difference's variance is
  // s^2 / n for even n and s^2 (n + 1) / (n (n - 1)) for odd n.
  const float scale = (samples & 1) != 0 ? n * (n - 1) / (n + 1) : n;
  return (d.x * d.x + d.y * d.y + d.z * d.z) * scale;
}

float PixelNoise(float variance, int samples) {
  if (samples <= 0 || !(variance < std::numeric_limits<float>::infinity())) {
    return std::numeric_limits<float>::infinity();
  }
  return std::sqrt(variance * static_cast<float>(kNoiseReferenceSamples)) /
         static_cast<float>(samples);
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

namespace {

// f(x, y) for every cell of a w x h grid, row by row.
template <typename F>
void ForEachCell(int w, int h, F&& f) {
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      f(x, y);
    }
  }
}

// g(index) for the cells of (x, y)'s 3x3 neighbourhood inside a w x h grid, row by row.
template <typename G>
void ForNeighbourhood(int x, int y, int w, int h, G&& g) {
  for (int v = std::max(0, y - 1); v <= std::min(h - 1, y + 1); ++v) {
    for (int u = std::max(0, x - 1); u <= std::min(w - 1, x + 1); ++u) {
      g(static_cast<size_t>(v) * static_cast<size_t>(w) + static_cast<size_t>(u));
    }
  }
}

}  // namespace

int64_t UpdateActivePixels(const AdaptivePlan& plan, const TileRect& area, Accumulation* acc) {
  const int w = area.width(), h = area.height();
  if (w <= 0 || h <= 0) {
    return 0;
  }
  // (x, y) relative to the area: its index in the frame's buffers and in the area's.
  const auto at = [&](int x, int y) {
    return static_cast<size_t>(area.y0 + y) * static_cast<size_t>(acc->width) +
           static_cast<size_t>(area.x0 + x);
  };
  const auto local = [w](int x, int y) {
    return static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x);
  };
  // Each pixel's variance; the unconverged pixels, judged on its mean over their 3x3
  // neighbourhood; then their 3x3 dilation.
  std::vector<float> variance(static_cast<size_t>(w) * static_cast<size_t>(h));
  ForEachCell(w, h, [&](int x, int y) {
    const size_t i = at(x, y);
    variance[local(x, y)] =
        PixelVariance(acc->radiance_sum[i], acc->odd_sum[i], acc->pixel_samples[i]);
  });
  std::vector<uint8_t> open(variance.size());
  ForEachCell(w, h, [&](int x, int y) {
    float sum = 0;
    int count = 0;
    ForNeighbourhood(x, y, w, h, [&](size_t k) {
      sum += variance[k];
      ++count;
    });
    const int n = acc->pixel_samples[at(x, y)];
    open[local(x, y)] =
        n < plan.min_samples || !(PixelNoise(sum / static_cast<float>(count), n) < plan.threshold);
  });
  int64_t active = 0;
  ForEachCell(w, h, [&](int x, int y) {
    uint8_t a = 0;
    ForNeighbourhood(x, y, w, h, [&](size_t k) { a |= open[k]; });
    acc->active[at(x, y)] = a;
    active += a;
  });
  return active;
}

}  // namespace rendernode::renderer
