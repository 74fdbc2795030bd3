// An environment light from a latitude-longitude image, importance sampled by luminance
// (pbrt's InfiniteAreaLight scheme: a 2D piecewise-constant distribution over the image with
// density proportional to luminance · sin(theta), mapped to directions).
//
// Direction convention: +y is up (theta = 0 at the image's top row); across the image phi =
// atan2(x, -z) runs from -pi at the left edge to pi at the right, so the centre column looks
// along -z; `rotation_degrees` turns the map about +y. Each texel is constant over its solid
// angle (nearest lookup), so sampling and evaluation agree exactly.
#ifndef RENDERNODE_RENDERER_LIGHTS_ENVIRONMENT_MAP_H_
#define RENDERNODE_RENDERER_LIGHTS_ENVIRONMENT_MAP_H_

#include <array>
#include <memory>
#include <vector>

#include "renderer/core/math.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

class EnvironmentMap {
 public:
  // `scale` multiplies every texel (the light's radiance).
  EnvironmentMap(std::shared_ptr<const Texture> image, Vec3 scale, float rotation_degrees);

  Vec3 Radiance(const Vec3& dir) const;
  // A direction with density proportional to luminance; `pdf` is per unit solid angle (0 when
  // the map is black).
  Vec3 Sample(std::array<float, 2> u, float* pdf) const;
  float Pdf(const Vec3& dir) const;
  // ∫ luminance dΩ over the sphere (for tests and diagnostics).
  double PowerIntegral() const;

 private:
  // Texel under a direction, and the direction at image coordinates (s, t) in [0, 1)^2.
  void TexelOf(const Vec3& dir, int* col, int* row) const;
  Vec3 DirectionAt(float s, float t) const;

  std::shared_ptr<const Texture> image_;
  Vec3 scale_;
  float rotation_;  // radians about +y
  int width_, height_;
  std::vector<float> row_cdf_;   // height_ + 1 entries
  std::vector<float> col_cdfs_;  // height_ rows of width_ + 1 entries
  std::vector<float> weights_;   // luminance · sin(theta) per texel
  double total_ = 0;             // sum of weights_
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_LIGHTS_ENVIRONMENT_MAP_H_
