// Image error measures for idle-time trials, on linear RGB images of one size:
//   - relMSE: the mean over pixels and channels of (x - r)^2 / (r^2 + 0.01), with r the
//     reference; rel_rmse is its root, the unit thresholds (tau) are given in. The 0.01 keeps
//     dark pixels from dominating; it is the constant used throughout (trials, bench).
//   - SSIM (OpenCV's quality module) of the tone-mapped luminance y / (1 + y).
//   - the error of an N-sample image from two independent N/2-sample halves without a
//     reference: E[(I - A)^2] = MSE(I) for I = (A + B) / 2.
// A mask restricts a measure to some pixels (an object's, a region's).
#ifndef RENDERNODE_SERVER_IDLE_IMAGE_METRICS_H_
#define RENDERNODE_SERVER_IDLE_IMAGE_METRICS_H_

#include <cstdint>
#include <vector>

#include "renderer/core/math.h"

namespace rendernode::server {

using Image = std::vector<renderer::Vec3>;

// Pixels to measure: empty means all.
using PixelMask = std::vector<uint8_t>;

// relMSE of `x` against `reference` over the masked pixels (0 when none).
double RelMse(const Image& x, const Image& reference, const PixelMask& mask = {});
double RelRmse(const Image& x, const Image& reference, const PixelMask& mask = {});

// rel_rmse of (a + b) / 2, from two independent halves of its samples: the relative
// denominators use `scale` (the reference, or the mean itself where there is none).
double RelRmseFromHalves(const Image& a,
                         const Image& b,
                         const Image& scale,
                         const PixelMask& mask = {});

// Mean SSIM of the tone-mapped luminance (OpenCV QualitySSIM, Gaussian 11x11 windows).
double Ssim(const Image& x, const Image& reference, int width, int height);

// Pixels whose object id is `id`.
PixelMask ObjectMask(const std::vector<uint32_t>& ids, uint32_t id);
// Pixels inside [x0, x1) x [y0, y1).
PixelMask RegionMask(int width, int height, int x0, int y0, int x1, int y1);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_IDLE_IMAGE_METRICS_H_
