// Next-event estimation of quad lights: the points sampled lie on the light, their density is
// the pdf the light reports (chi-square over a grid of cells on the light), and the irradiance
// they estimate is the analytic one.
#include "renderer/lights/lights.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include <gtest/gtest.h>

#include "renderer/core/sampling.h"
#include "tests/renderer/chi2.h"

namespace rendernode::renderer {
namespace {

Light Quad(const Vec3& corner, const Vec3& edge_u, const Vec3& edge_v) {
  Light light;
  light.type = LightType::kQuad;
  light.corner = corner;
  light.edge_u = edge_u;
  light.edge_v = edge_v;
  light.radiance = Vec3(1);
  return light;
}

// Where the ray p + t w meets the quad's front, if it does.
std::optional<Vec3> HitQuad(const Light& light, const Vec3& p, const Vec3& w) {
  const Vec3 n = Cross(light.edge_u, light.edge_v);
  const float denom = Dot(w, n);
  if (denom >= 0) {
    return std::nullopt;  // parallel, or towards its back
  }
  const float t = Dot(light.corner - p, n) / denom;
  if (t <= 0) {
    return std::nullopt;
  }
  const Vec3 q = p + w * t;
  const Vec3 r = q - light.corner;
  // Coordinates along the edges (they need not be orthogonal).
  const float uu = Dot(light.edge_u, light.edge_u), uv = Dot(light.edge_u, light.edge_v);
  const float vv = Dot(light.edge_v, light.edge_v);
  const float ru = Dot(r, light.edge_u), rv = Dot(r, light.edge_v);
  const float det = uu * vv - uv * uv;
  const float a = (ru * vv - rv * uv) / det, b = (rv * uu - ru * uv) / det;
  constexpr float kSlack = 1e-4f;  // float rounding of points on the edges
  if (a < -kSlack || a > 1 + kSlack || b < -kSlack || b > 1 + kSlack) {
    return std::nullopt;
  }
  return q;
}

struct Case {
  const char* name;
  Light light;
  Vec3 p;
};

class QuadSamplingTest : public ::testing::TestWithParam<Case> {};

// Edge coordinates (a, b) in [0, 1]^2 of a point q on the quad's plane.
std::array<double, 2> EdgeCoordinates(const Light& light, const Vec3& q) {
  const Vec3 r = q - light.corner;
  const double uu = Dot(light.edge_u, light.edge_u), uv = Dot(light.edge_u, light.edge_v);
  const double vv = Dot(light.edge_v, light.edge_v);
  const double ru = Dot(r, light.edge_u), rv = Dot(r, light.edge_v);
  const double det = uu * vv - uv * uv;
  return {(ru * vv - rv * uv) / det, (rv * uu - ru * uv) / det};
}

// Pearson's chi-square over a grid of cells on the light itself: samples counted by the cell
// their point falls in, against the pdf turned into an area density (pdf cos / r^2) integrated
// over the cell. On the light the density is smooth, so the cells need no pooling.
TEST_P(QuadSamplingTest, SamplingMatchesPdfByChiSquare) {
  const Case& c = GetParam();
  const QuadShape shape = QuadShapeOf(c.light);
  constexpr int kCells = 16, kSub = 8, kSamples = 400000;
  std::vector<double> observed(kCells * kCells, 0), expected(kCells * kCells, 0);
  Pcg32 rng(12345, 678);
  for (int i = 0; i < kSamples; ++i) {
    const auto s = SampleQuadLight(c.light, shape, c.p, rng.Next2D());
    ASSERT_TRUE(s.has_value());
    const auto [a, b] = EdgeCoordinates(c.light, c.p + s->wi * s->distance);
    const int ia = std::clamp(static_cast<int>(a * kCells), 0, kCells - 1);
    const int ib = std::clamp(static_cast<int>(b * kCells), 0, kCells - 1);
    observed[static_cast<size_t>(ia * kCells + ib)] += 1;
  }
  const double cell_area = shape.area / (kCells * kCells * kSub * kSub);
  double total = 0;
  for (int ia = 0; ia < kCells; ++ia) {
    for (int ib = 0; ib < kCells; ++ib) {
      double integral = 0;
      for (int sa = 0; sa < kSub; ++sa) {
        for (int sb = 0; sb < kSub; ++sb) {
          const float a = (ia + (sa + 0.5f) / kSub) / kCells;
          const float b = (ib + (sb + 0.5f) / kSub) / kCells;
          const Vec3 q = c.light.corner + c.light.edge_u * a + c.light.edge_v * b;
          const Vec3 d = q - c.p;
          const double r2 = Dot(d, d);
          const double cos_l = -Dot(Normalize(d), shape.normal);
          integral += QuadLightPdf(shape, c.p, q) * cos_l / r2 * cell_area;
        }
      }
      expected[static_cast<size_t>(ia * kCells + ib)] = integral * kSamples;
      total += integral;
    }
  }
  EXPECT_NEAR(total, 1.0, 2e-3) << "the pdf integrates to one over the light";
  double chi2 = 0;
  for (size_t i = 0; i < observed.size(); ++i) {
    ASSERT_GT(expected[i], 5);
    chi2 += (observed[i] - expected[i]) * (observed[i] - expected[i]) / expected[i];
  }
  const int dof = kCells * kCells - 1;
  EXPECT_GT(testing::GammaQ(dof / 2.0, chi2 / 2.0), 1e-3) << "chi2 " << chi2 << " dof " << dof;
}

TEST_P(QuadSamplingTest, EverySampleLiesOnTheLightWithThePdfOfItsPoint) {
  const Case& c = GetParam();
  const QuadShape shape = QuadShapeOf(c.light);
  Pcg32 rng(7, 3);
  for (int i = 0; i < 20000; ++i) {
    const auto s = SampleQuadLight(c.light, shape, c.p, rng.Next2D());
    ASSERT_TRUE(s.has_value());
    const Vec3 q = c.p + s->wi * s->distance;
    const std::optional<Vec3> hit = HitQuad(c.light, c.p, s->wi);
    ASSERT_TRUE(hit.has_value()) << "sample " << i << " misses the light";
    EXPECT_LT(Length(*hit - q), 1e-3f * (1 + s->distance));
    EXPECT_NEAR(s->pdf, QuadLightPdf(shape, c.p, q), 1e-3f * s->pdf);
  }
}

// Irradiance at the origin of a surface facing +y from the rectangle, estimated with its samples,
// against the analytic value: the corner form factor of a rectangle parallel to the surface.
TEST(QuadSamplingTest, RectangleIrradianceEstimateIsAnalytic) {
  // A 2 x 1 rectangle at height 0.5 facing down, the point under one of its corners: the
  // solid angle is large and lopsided.
  const Light light = Quad({0, 0.5f, 0}, {2, 0, 0}, {0, 0, 1});
  const QuadShape shape = QuadShapeOf(light);
  const double h = 0.5, X = 2 / h, Y = 1 / h;
  const double sx = std::sqrt(1 + X * X), sy = std::sqrt(1 + Y * Y);
  const double expected =
      kPi * (X / sx * std::atan(Y / sx) + Y / sy * std::atan(X / sy)) / (2 * kPi);
  Pcg32 rng(11, 5);
  constexpr int kSamples = 200000;
  double sum = 0, sum2 = 0;
  for (int i = 0; i < kSamples; ++i) {
    const auto s = SampleQuadLight(light, shape, Vec3(0), rng.Next2D());
    ASSERT_TRUE(s.has_value());
    const double e = s->wi.y / s->pdf;
    sum += e;
    sum2 += e * e;
  }
  const double mean = sum / kSamples;
  const double sd = std::sqrt((sum2 / kSamples - mean * mean) / kSamples);
  EXPECT_NEAR(mean, expected, 4 * sd + 1e-4);
}

// The light faces down (edge_u x edge_v = -y) in every case.
INSTANTIATE_TEST_SUITE_P(
    Lights,
    QuadSamplingTest,
    ::testing::Values(
        Case{"rectangle_close", Quad({-1, 0.3f, -0.5f}, {2, 0, 0}, {0, 0, 1}), {0, 0, 0}},
        Case{"rectangle_oblique", Quad({1, 1, -0.5f}, {1.5f, 0, 0}, {0, 0, 1}), {0, 0, 0}},
        Case{"rectangle_tilted", Quad({-1, 1, 0}, {2, 0, 0}, {0, 1, 1}), {0.3f, 0, 0.2f}},
        Case{"parallelogram", Quad({-1, 0.5f, -0.5f}, {2, 0, 0.5f}, {0, 0, 1}), {0, 0, 0}}),
    [](const ::testing::TestParamInfo<Case>& info) { return std::string(info.param.name); });

}  // namespace
}  // namespace rendernode::renderer
