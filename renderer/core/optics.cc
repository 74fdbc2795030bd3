#include "renderer/core/optics.h"

#include <algorithm>
#include <cmath>

namespace rendernode::renderer {

float FresnelDielectric(float cos_theta_i, float eta) {
  cos_theta_i = std::clamp(cos_theta_i, -1.0f, 1.0f);
  if (cos_theta_i < 0) {
    eta = 1 / eta;
    cos_theta_i = -cos_theta_i;
  }
  const float sin2_i = 1 - cos_theta_i * cos_theta_i;
  const float sin2_t = sin2_i / (eta * eta);
  if (sin2_t >= 1) {
    return 1;
  }
  const float cos_t = std::sqrt(std::max(0.0f, 1 - sin2_t));
  const float r_parl = (eta * cos_theta_i - cos_t) / (eta * cos_theta_i + cos_t);
  const float r_perp = (cos_theta_i - eta * cos_t) / (cos_theta_i + eta * cos_t);
  return (r_parl * r_parl + r_perp * r_perp) / 2;
}

bool Refract(const Vec3& wi, Vec3 n, float eta, float* etap, Vec3* wt) {
  float cos_i = Dot(n, wi);
  if (cos_i < 0) {
    eta = 1 / eta;
    cos_i = -cos_i;
    n = -n;
  }
  const float sin2_i = std::max(0.0f, 1 - cos_i * cos_i);
  const float sin2_t = sin2_i / (eta * eta);
  if (sin2_t >= 1) {
    return false;
  }
  const float cos_t = std::sqrt(1 - sin2_t);
  *wt = -wi / eta + (cos_i / eta - cos_t) * n;
  *etap = eta;
  return true;
}

}  // namespace rendernode::renderer
