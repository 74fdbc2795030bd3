#include "renderer/lights/environment_map.h"

#include <algorithm>
#include <cmath>

namespace rendernode::renderer {
namespace {

// Index i with cdf[i] <= u < cdf[i + 1] (cdf increasing, cdf.front() = 0, cdf.back() = 1).
size_t FindInterval(const float* cdf, size_t n, float u) {
  const float* it = std::upper_bound(cdf, cdf + n + 1, u);
  const auto i = static_cast<size_t>(std::max<std::ptrdiff_t>(0, (it - cdf) - 1));
  return std::min(i, n - 1);
}

}  // namespace

EnvironmentMap::EnvironmentMap(std::shared_ptr<const Texture> image,
                               Vec3 scale,
                               float rotation_degrees)
    : image_(std::move(image)),
      scale_(scale),
      rotation_(rotation_degrees * kPi / 180),
      width_(image_->width),
      height_(image_->height) {
  const auto w = static_cast<size_t>(width_);
  const auto h = static_cast<size_t>(height_);
  weights_.resize(w * h);
  col_cdfs_.resize(h * (w + 1));
  row_cdf_.resize(h + 1);
  std::vector<double> row_sums(h, 0);
  for (size_t r = 0; r < h; ++r) {
    const double sin_theta = std::sin(kPi * (static_cast<double>(r) + 0.5) / height_);
    double sum = 0;
    float* cdf = &col_cdfs_[r * (w + 1)];
    cdf[0] = 0;
    for (size_t c = 0; c < w; ++c) {
      const float weight =
          static_cast<float>(Luminance(image_->texels[r * w + c] * scale_) * sin_theta);
      weights_[r * w + c] = std::max(0.0f, weight);
      sum += weights_[r * w + c];
      cdf[c + 1] = static_cast<float>(sum);
    }
    for (size_t c = 1; c <= w; ++c) {
      cdf[c] = sum > 0 ? static_cast<float>(cdf[c] / sum) : static_cast<float>(c) / w;
    }
    row_sums[r] = sum;
    total_ += sum;
  }
  double running = 0;
  row_cdf_[0] = 0;
  for (size_t r = 0; r < h; ++r) {
    running += row_sums[r];
    row_cdf_[r + 1] = total_ > 0 ? static_cast<float>(running / total_)
                                 : static_cast<float>(r + 1) / static_cast<float>(h);
  }
}

void EnvironmentMap::TexelOf(const Vec3& dir, int* col, int* row) const {
  const float theta = std::acos(std::clamp(dir.y, -1.0f, 1.0f));
  float phi = std::atan2(dir.x, -dir.z) - rotation_;  // (-pi, pi], 0 along -z
  phi -= 2 * kPi * std::floor((phi + kPi) / (2 * kPi));
  const float s = (phi + kPi) / (2 * kPi);
  const float t = theta / kPi;
  *col = std::clamp(static_cast<int>(s * static_cast<float>(width_)), 0, width_ - 1);
  *row = std::clamp(static_cast<int>(t * static_cast<float>(height_)), 0, height_ - 1);
}

Vec3 EnvironmentMap::DirectionAt(float s, float t) const {
  const float phi = s * 2 * kPi - kPi + rotation_;
  const float theta = t * kPi;
  const float sin_theta = std::sin(theta);
  return Vec3(sin_theta * std::sin(phi), std::cos(theta), -sin_theta * std::cos(phi));
}

Vec3 EnvironmentMap::Radiance(const Vec3& dir) const {
  int col = 0, row = 0;
  TexelOf(dir, &col, &row);
  return image_->texels[static_cast<size_t>(row) * static_cast<size_t>(width_) +
                        static_cast<size_t>(col)] *
         scale_;
}

Vec3 EnvironmentMap::Sample(std::array<float, 2> u, float* pdf) const {
  const auto w = static_cast<size_t>(width_);
  const auto h = static_cast<size_t>(height_);
  const size_t row = FindInterval(row_cdf_.data(), h, u[1]);
  const float* cdf = &col_cdfs_[row * (w + 1)];
  const size_t col = FindInterval(cdf, w, u[0]);
  // Uniform within the texel (remap the random numbers inside the chosen intervals).
  const float row_width = row_cdf_[row + 1] - row_cdf_[row];
  const float col_width = cdf[col + 1] - cdf[col];
  const float fy = row_width > 0 ? (u[1] - row_cdf_[row]) / row_width : 0.5f;
  const float fx = col_width > 0 ? (u[0] - cdf[col]) / col_width : 0.5f;
  // Kept off the texel borders (and so off the poles, where the Jacobian vanishes).
  const float s = (static_cast<float>(col) + std::clamp(fx, 1e-4f, 0.9999f)) / width_;
  const float t = (static_cast<float>(row) + std::clamp(fy, 1e-4f, 0.9999f)) / height_;
  const Vec3 dir = DirectionAt(s, t);
  *pdf = Pdf(dir);
  return dir;
}

float EnvironmentMap::Pdf(const Vec3& dir) const {
  if (!(total_ > 0)) {
    return 0;
  }
  int col = 0, row = 0;
  TexelOf(dir, &col, &row);
  // The direction's own sin(theta): within a texel the image density is uniform, so the
  // solid-angle density varies with the Jacobian at the direction itself.
  const float sin_theta = std::sqrt(dir.x * dir.x + dir.z * dir.z);  // accurate at the poles
  if (sin_theta <= 1e-7f) {
    return 0;
  }
  // Image-space density (texel weight over the total, times the texel count) over the
  // Jacobian of the lat-long mapping, 2 pi^2 sin(theta).
  const double image_pdf =
      weights_[static_cast<size_t>(row) * static_cast<size_t>(width_) + static_cast<size_t>(col)] /
      total_ * width_ * height_;
  return static_cast<float>(image_pdf / (2 * kPi * kPi * sin_theta));
}

double EnvironmentMap::PowerIntegral() const {
  // Each texel covers (2 pi / W) (pi / H) sin(theta) steradians; weights_ already hold
  // luminance · sin(theta).
  return total_ * (2 * kPi / width_) * (kPi / height_);
}

}  // namespace rendernode::renderer
