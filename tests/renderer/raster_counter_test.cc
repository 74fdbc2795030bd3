#include "renderer/cost/raster_counter.h"

#include <algorithm>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "renderer/camera/camera.h"

namespace rendernode::renderer {
namespace {

constexpr int kW = 96, kH = 64;

Mat4 Camera() {
  return ViewProjection(Vec3(0, 0, 5), Vec3(0, 0, -1), Vec3(0, 1, 0), std::tan(25 * kPi / 180),
                        static_cast<float>(kW) / kH, 0.01f, 100.0f);
}

std::vector<Vec3> RandomTriangles(int n, uint32_t seed) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<float> u(-2, 2);
  std::vector<Vec3> points;
  for (int i = 0; i < n; ++i) {
    const Vec3 c(u(gen), u(gen), u(gen) - 1);
    for (int k = 0; k < 3; ++k)
      points.push_back(c + Vec3(u(gen), u(gen), u(gen)) * 0.3f);
  }
  return points;
}

class RasterCounterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto counter = RasterCounter::Create(kW, kH);
    ASSERT_TRUE(counter.ok()) << counter.status();
    counter_ = *std::move(counter);
  }
  std::unique_ptr<RasterCounter> counter_;
};

TEST_F(RasterCounterTest, DepthComplexityDoesNotDependOnDrawOrder) {
  std::vector<Vec3> points = RandomTriangles(400, 1);
  auto forward = counter_->CountTriangles(points, {}, Camera());
  ASSERT_TRUE(forward.ok()) << forward.status();
  // Reverse the triangle order.
  std::vector<Vec3> reversed;
  for (size_t t = points.size() / 3; t-- > 0;) {
    reversed.insert(reversed.end(), points.begin() + 3 * t, points.begin() + 3 * t + 3);
  }
  auto backward = counter_->CountTriangles(reversed, {}, Camera());
  ASSERT_TRUE(backward.ok());
  EXPECT_EQ(forward->per_pixel, backward->per_pixel);
  EXPECT_GT(*std::max_element(forward->per_pixel.begin(), forward->per_pixel.end()), 2.0f);
}

TEST_F(RasterCounterTest, BlendedCountEqualsSamplesPassed) {
  auto result = counter_->CountTriangles(RandomTriangles(300, 2), {}, Camera());
  ASSERT_TRUE(result.ok());
  const double sum = std::accumulate(result->per_pixel.begin(), result->per_pixel.end(), 0.0);
  EXPECT_GT(result->samples_passed, 1000u);
  EXPECT_EQ(sum, static_cast<double>(result->samples_passed));
}

TEST_F(RasterCounterTest, ATriangleBehindTheCameraCountsNothing) {
  const std::vector<Vec3> behind = {{-1, -1, 8}, {1, -1, 8}, {0, 1, 8}};
  auto result = counter_->CountTriangles(behind, {}, Camera());
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(result->samples_passed, 0u);
}

TEST_F(RasterCounterTest, ImageRowsRunTopToBottom) {
  // A triangle in the upper half of the view lands in the first rows.
  const std::vector<Vec3> top = {{-1, 0.5f, 0}, {1, 0.5f, 0}, {0, 1.5f, 0}};
  auto result = counter_->CountTriangles(top, {}, Camera());
  ASSERT_TRUE(result.ok());
  double upper = 0, lower = 0;
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x)
      (y < kH / 2 ? upper : lower) += result->per_pixel[static_cast<size_t>(y * kW + x)];
  EXPECT_GT(upper, 0);
  EXPECT_EQ(lower, 0);
}

TEST_F(RasterCounterTest, EachBoxCountsEveryCoveredPixelOnce) {
  std::mt19937 gen(3);
  std::uniform_real_distribution<float> u(-1.5f, 1.5f);
  std::vector<Aabb> boxes;
  for (int i = 0; i < 20; ++i) {
    const Vec3 c(u(gen), u(gen), u(gen));
    boxes.push_back({c - Vec3(0.3f, 0.2f, 0.4f), c + Vec3(0.3f, 0.2f, 0.4f)});
  }
  std::vector<uint32_t> footprints;
  for (size_t i = 0; i < boxes.size(); ++i) {
    std::vector<uint32_t> one;
    auto alone = counter_->CountBoxes({boxes[i]}, {}, Camera(), Vec3(0, 0, 5), &one);
    ASSERT_TRUE(alone.ok()) << alone.status();
    const float max = *std::max_element(alone->per_pixel.begin(), alone->per_pixel.end());
    EXPECT_EQ(max, 1.0f) << "box " << i;  // front faces only: one fragment per covered pixel
    const auto covered = std::count(alone->per_pixel.begin(), alone->per_pixel.end(), 1.0f);
    EXPECT_EQ(one[0], static_cast<uint32_t>(covered));
  }
  // All boxes at once, weighted: every pixel sums the weights of the boxes over it.
  std::vector<float> weights(boxes.size(), 0.5f);
  auto all = counter_->CountBoxes(boxes, weights, Camera(), Vec3(0, 0, 5), &footprints);
  ASSERT_TRUE(all.ok());
  const double sum = std::accumulate(all->per_pixel.begin(), all->per_pixel.end(), 0.0);
  const double expected = 0.5 * std::accumulate(footprints.begin(), footprints.end(), 0.0);
  EXPECT_DOUBLE_EQ(sum, expected);
}

TEST_F(RasterCounterTest, ABoxAroundTheEyeCoversTheWholeImage) {
  std::vector<uint32_t> footprints;
  auto result = counter_->CountBoxes({{Vec3(-1, -1, 4), Vec3(1, 1, 6)}}, {2.0f}, Camera(),
                                     Vec3(0, 0, 5), &footprints);
  ASSERT_TRUE(result.ok());
  EXPECT_EQ(footprints[0], static_cast<uint32_t>(kW * kH));
  for (float v : result->per_pixel)
    ASSERT_EQ(v, 2.0f);
}

}  // namespace
}  // namespace rendernode::renderer
