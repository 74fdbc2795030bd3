#include "server/idle/image_metrics.h"

#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>
#include <opencv2/quality/qualityssim.hpp>

namespace rendernode::server {
namespace {

constexpr double kEpsilon = 0.01;

bool Counted(const PixelMask& mask, size_t i) {
  return mask.empty() || (i < mask.size() && mask[i] != 0);
}

double Channel(const renderer::Vec3& v, int c) {
  return c == 0 ? v.x : (c == 1 ? v.y : v.z);
}

}  // namespace

double RelMse(const Image& x, const Image& reference, const PixelMask& mask) {
  double sum = 0;
  int64_t n = 0;
  for (size_t i = 0; i < x.size() && i < reference.size(); ++i) {
    if (!Counted(mask, i)) {
      continue;
    }
    for (int c = 0; c < 3; ++c) {
      const double d = Channel(x[i], c) - Channel(reference[i], c);
      const double r = Channel(reference[i], c);
      sum += d * d / (r * r + kEpsilon);
    }
    n += 3;
  }
  return n > 0 ? sum / static_cast<double>(n) : 0;
}

double RelRmse(const Image& x, const Image& reference, const PixelMask& mask) {
  return std::sqrt(RelMse(x, reference, mask));
}

double RelRmseFromHalves(const Image& a,
                         const Image& b,
                         const Image& scale,
                         const PixelMask& mask) {
  double sum = 0;
  int64_t n = 0;
  for (size_t i = 0; i < a.size() && i < b.size() && i < scale.size(); ++i) {
    if (!Counted(mask, i)) {
      continue;
    }
    for (int c = 0; c < 3; ++c) {
      // I - A = (B - A) / 2 for I = (A + B) / 2.
      const double d = 0.5 * (Channel(b[i], c) - Channel(a[i], c));
      const double r = Channel(scale[i], c);
      sum += d * d / (r * r + kEpsilon);
    }
    n += 3;
  }
  return n > 0 ? std::sqrt(sum / static_cast<double>(n)) : 0;
}

double Ssim(const Image& x, const Image& reference, int width, int height) {
  if (width <= 0 || height <= 0 || x.size() != static_cast<size_t>(width) * height ||
      reference.size() != x.size()) {
    return 0;
  }
  cv::Mat a(height, width, CV_32F), b(height, width, CV_32F);
  const auto tone = [](const renderer::Vec3& c) {
    const float y = std::max(0.0f, 0.2126f * c.x + 0.7152f * c.y + 0.0722f * c.z);
    return y / (1 + y);
  };
  for (int py = 0; py < height; ++py) {
    for (int px = 0; px < width; ++px) {
      const size_t i = static_cast<size_t>(py) * width + px;
      // OpenCV's SSIM constants assume an 8-bit range.
      a.at<float>(py, px) = 255 * tone(x[i]);
      b.at<float>(py, px) = 255 * tone(reference[i]);
    }
  }
  cv::Mat map;
  return cv::quality::QualitySSIM::compute(a, b, map)[0];
}

PixelMask ObjectMask(const std::vector<uint32_t>& ids, uint32_t id) {
  PixelMask mask(ids.size(), 0);
  for (size_t i = 0; i < ids.size(); ++i) {
    mask[i] = ids[i] == id ? 1 : 0;
  }
  return mask;
}

PixelMask RegionMask(int width, int height, int x0, int y0, int x1, int y1) {
  PixelMask mask(static_cast<size_t>(std::max(0, width)) * std::max(0, height), 0);
  for (int y = std::max(0, y0); y < std::min(height, y1); ++y) {
    for (int x = std::max(0, x0); x < std::min(width, x1); ++x) {
      mask[static_cast<size_t>(y) * width + x] = 1;
    }
  }
  return mask;
}

}  // namespace rendernode::server
