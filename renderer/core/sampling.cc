#include "renderer/core/sampling.h"

#include <cmath>

namespace rendernode::renderer {

Vec3 SampleUniformSphere(std::array<float, 2> u) {
  const float z = 1 - 2 * u[0];
  const float r = std::sqrt(std::max(0.0f, 1 - z * z));
  const float phi = 2 * kPi * u[1];
  return {r * std::cos(phi), r * std::sin(phi), z};
}

}  // namespace rendernode::renderer
