#include "renderer/cost/performance_warp.h"

#include <cmath>

namespace rendernode::renderer {

WarpedChannel WarpBackward(const std::vector<float>& previous,
                           const std::vector<uint32_t>& previous_ids,
                           const FrameImages& current) {
  const int w = current.width;
  const int h = current.height;
  WarpedChannel out;
  out.values = previous;
  out.valid.assign(previous.size(), 0);
  size_t valid = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      // Pixel centres: the previous position of this pixel's surface point.
      const float px = static_cast<float>(x) + 0.5f - current.velocity[i][0];
      const float py = static_cast<float>(y) + 0.5f - current.velocity[i][1];
      const int nx = static_cast<int>(std::floor(px));
      const int ny = static_cast<int>(std::floor(py));
      if (nx < 0 || ny < 0 || nx >= w || ny >= h) {
        continue;  // came from outside the previous frame
      }
      if (previous_ids[static_cast<size_t>(ny) * w + nx] != current.object_id[i]) {
        continue;  // disoccluded: a different object was there
      }
      // Bilinear between neighbouring centres that saw the same object.
      const float fx = px - 0.5f, fy = py - 0.5f;
      const int x0 = static_cast<int>(std::floor(fx)), y0 = static_cast<int>(std::floor(fy));
      const float tx = fx - static_cast<float>(x0), ty = fy - static_cast<float>(y0);
      double sum = 0, weight = 0;
      for (int dy = 0; dy <= 1; ++dy) {
        for (int dx = 0; dx <= 1; ++dx) {
          const int sx = x0 + dx, sy = y0 + dy;
          if (sx < 0 || sy < 0 || sx >= w || sy >= h)
            continue;
          const size_t j = static_cast<size_t>(sy) * w + sx;
          if (previous_ids[j] != current.object_id[i])
            continue;
          const double wgt = (dx ? tx : 1 - tx) * (dy ? ty : 1 - ty);
          sum += wgt * previous[j];
          weight += wgt;
        }
      }
      out.values[i] = weight > 0 ? static_cast<float>(sum / weight)
                                 : previous[static_cast<size_t>(ny) * w + nx];
      out.valid[i] = 1;
      ++valid;
    }
  }
  out.valid_fraction = previous.empty() ? 0 : static_cast<double>(valid) / previous.size();
  return out;
}

}  // namespace rendernode::renderer
