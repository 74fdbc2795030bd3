#include "renderer/film/pixel_filter.h"

#include <cmath>

#include "renderer/core/math.h"

namespace rendernode::renderer {

std::array<float, 2> PixelOffset(PixelFilter filter, Pcg32& rng) {
  if (filter == PixelFilter::kBox) {
    return rng.Next2D();
  }
  constexpr float kSigma = 0.5f;
  constexpr float kRadius = 1.5f;
  for (int attempt = 0; attempt < 64; ++attempt) {
    const float r = kSigma * std::sqrt(-2 * std::log(1 - rng.NextFloat()));
    const float phi = 2 * kPi * rng.NextFloat();
    const float dx = r * std::cos(phi);
    const float dy = r * std::sin(phi);
    if (std::abs(dx) <= kRadius && std::abs(dy) <= kRadius) {
      return {0.5f + dx, 0.5f + dy};
    }
  }
  return {0.5f, 0.5f};
}

}  // namespace rendernode::renderer
