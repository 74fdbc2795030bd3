#include "renderer/core/sampling.h"

#include <cmath>

namespace rendernode::renderer {

std::array<float, 2> SampleUniformDisk(std::array<float, 2> u) {
  const float ox = 2 * u[0] - 1;
  const float oy = 2 * u[1] - 1;
  if (ox == 0 && oy == 0) {
    return {0, 0};
  }
  float r, theta;
  if (std::abs(ox) > std::abs(oy)) {
    r = ox;
    theta = (kPi / 4) * (oy / ox);
  } else {
    r = oy;
    theta = kPi / 2 - (kPi / 4) * (ox / oy);
  }
  return {r * std::cos(theta), r * std::sin(theta)};
}

Vec3 SampleCosineHemisphere(std::array<float, 2> u) {
  const auto d = SampleUniformDisk(u);
  const float z = std::sqrt(std::max(0.0f, 1 - d[0] * d[0] - d[1] * d[1]));
  return {d[0], d[1], z};
}

Vec3 SampleUniformSphere(std::array<float, 2> u) {
  const float z = 1 - 2 * u[0];
  const float r = std::sqrt(std::max(0.0f, 1 - z * z));
  const float phi = 2 * kPi * u[1];
  return {r * std::cos(phi), r * std::sin(phi), z};
}

}  // namespace rendernode::renderer
