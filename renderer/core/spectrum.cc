#include "renderer/core/spectrum.h"

#include <algorithm>
#include <cmath>

namespace rendernode::renderer {
namespace {

// A Gaussian with different widths left and right of its mean.
double Lobe(double x, double mean, double left, double right) {
  const double t = (x - mean) / (x < mean ? left : right);
  return std::exp(-0.5 * t * t);
}

}  // namespace

Vec3 IntegrateXyz(const std::function<double(double)>& spd) {
  double x = 0, y = 0, z = 0;
  for (int nm = 360; nm <= 830; ++nm) {
    const double p = spd(nm);
    const Vec3 m = CieXyzMatching(static_cast<float>(nm));
    x += p * m.x;
    y += p * m.y;
    z += p * m.z;
  }
  return Vec3(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
}

Vec3 CieXyzMatching(float nm) {
  const double l = nm;
  const double x = 1.056 * Lobe(l, 599.8, 37.9, 31.0) + 0.362 * Lobe(l, 442.0, 16.0, 26.7) -
                   0.065 * Lobe(l, 501.1, 20.4, 26.2);
  const double y = 0.821 * Lobe(l, 568.8, 46.9, 40.5) + 0.286 * Lobe(l, 530.9, 16.3, 31.1);
  const double z = 1.217 * Lobe(l, 437.0, 11.8, 36.0) + 0.681 * Lobe(l, 459.0, 26.0, 13.8);
  return Vec3(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
}

Vec3 XyzToLinearSrgb(const Vec3& c) {
  return Vec3(3.2404542f * c.x - 1.5371385f * c.y - 0.4985314f * c.z,
              -0.9692660f * c.x + 1.8760108f * c.y + 0.0415560f * c.z,
              0.0556434f * c.x - 0.2040259f * c.y + 1.0572252f * c.z);
}

Vec3 SpectrumToRgb(const std::function<double(double nm)>& spd) {
  const Vec3 xyz = IntegrateXyz(spd);
  if (!(xyz.y > 0)) {
    return Vec3(0);
  }
  Vec3 rgb = XyzToLinearSrgb(xyz / xyz.y);
  // Outside the sRGB gamut (saturated spectra): clip negative components, keep Y = 1.
  rgb = Vec3(std::max(0.0f, rgb.x), std::max(0.0f, rgb.y), std::max(0.0f, rgb.z));
  const float y = Luminance(rgb);
  return y > 0 ? rgb / y : Vec3(0);
}

Vec3 BlackbodyRgb(double kelvin) {
  constexpr double h = 6.62607015e-34, c = 2.99792458e8, k = 1.380649e-23;
  return SpectrumToRgb([&](double nm) {
    const double l = nm * 1e-9;
    return 2 * h * c * c / (std::pow(l, 5) * (std::exp(h * c / (l * k * kelvin)) - 1));
  });
}

double Evaluate(const SampledSpectrum& s, double nm) {
  if (s.empty() || nm < s.front().first || nm > s.back().first) {
    return 0;
  }
  size_t hi = 1;
  while (hi < s.size() - 1 && s[hi].first < nm) {
    ++hi;
  }
  const auto& [l0, v0] = s[hi - 1];
  const auto& [l1, v1] = s[hi];
  const double t = l1 > l0 ? (nm - l0) / (l1 - l0) : 0;
  return v0 + t * (v1 - v0);
}

}  // namespace rendernode::renderer
