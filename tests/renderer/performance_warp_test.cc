#include "renderer/cost/performance_warp.h"

#include <cmath>

#include <gtest/gtest.h>

#include "renderer/cost/optical_flow.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

FrameImages Aovs(int w, int h, float vx, float vy, uint32_t id) {
  FrameImages f;
  f.width = w;
  f.height = h;
  const size_t n = static_cast<size_t>(w) * h;
  f.velocity.assign(n, {vx, vy});
  f.object_id.assign(n, id);
  return f;
}

TEST(PerformanceWarpTest, AKnownTranslationIsUndoneExactly) {
  const int w = 20, h = 12;
  std::vector<float> previous(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      previous[static_cast<size_t>(y * w + x)] = static_cast<float>(100 * y + x);
  const std::vector<uint32_t> ids(previous.size(), 1);
  // Everything moved 3 px right and 2 px up since the previous frame.
  const WarpedChannel warped = WarpBackward(previous, ids, Aovs(w, h, 3, -2, 1));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y * w + x);
      const bool inside = x - 3 >= 0 && y + 2 < h;
      ASSERT_EQ(warped.valid[i], inside ? 1 : 0) << x << "," << y;
      if (inside) {
        ASSERT_FLOAT_EQ(warped.values[i], 100 * (y + 2) + (x - 3));
      }
    }
  }
  EXPECT_NEAR(warped.valid_fraction, (w - 3.0) * (h - 2.0) / (w * h), 1e-9);
}

TEST(PerformanceWarpTest, SubPixelMotionInterpolates) {
  const int w = 8, h = 1;
  std::vector<float> previous = {0, 10, 20, 30, 40, 50, 60, 70};
  const std::vector<uint32_t> ids(8, 4);
  const WarpedChannel warped = WarpBackward(previous, ids, Aovs(w, h, 0.5f, 0, 4));
  EXPECT_FLOAT_EQ(warped.values[3], 25);  // halfway between pixels 2 and 3
}

TEST(PerformanceWarpTest, DisocclusionsAreRejected) {
  const int w = 10, h = 1;
  const std::vector<float> previous(10, 5.0f);
  std::vector<uint32_t> previous_ids(10, 1);
  previous_ids[4] = 2;  // another object covered pixel 4
  const WarpedChannel warped = WarpBackward(previous, previous_ids, Aovs(w, h, 0, 0, 1));
  EXPECT_EQ(warped.valid[4], 0);
  EXPECT_EQ(warped.valid[3], 1);
  EXPECT_EQ(warped.valid[5], 1);
}

TEST(OpticalFlowTest, RecoversAKnownTranslationAndWarpsWithIt) {
  // A smooth random texture, shifted 3 px right and 2 px down between the frames.
  const int w = 96, h = 64;
  auto texture = [](float x, float y) {
    return 0.5f + 0.2f * std::sin(0.37f * x) * std::cos(0.23f * y) +
           0.15f * std::sin(0.11f * x + 0.29f * y) + 0.1f * std::cos(0.53f * y - 0.17f * x);
  };
  std::vector<float> previous(static_cast<size_t>(w) * h), current(previous.size());
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      previous[static_cast<size_t>(y * w + x)] =
          texture(static_cast<float>(x), static_cast<float>(y));
      current[static_cast<size_t>(y * w + x)] =
          texture(static_cast<float>(x - 3), static_cast<float>(y - 2));
    }
  }
  absl::StatusOr<DenseFlow> flow = LucasKanadeFlow(previous, current, w, h);
  ASSERT_TRUE(flow.ok()) << flow.status();
  EXPECT_GT(flow->tracked_features, 20);
  // Away from the borders, the field is the known motion.
  for (int y = 16; y < h - 16; y += 8) {
    for (int x = 16; x < w - 16; x += 8) {
      const auto v = flow->velocity[static_cast<size_t>(y * w + x)];
      EXPECT_NEAR(v[0], 3, 0.3) << x << "," << y;
      EXPECT_NEAR(v[1], 2, 0.3) << x << "," << y;
    }
  }
  // Warping the previous image with it reproduces the current one.
  FrameImages aovs;
  aovs.width = w;
  aovs.height = h;
  aovs.velocity = flow->velocity;
  aovs.object_id.assign(previous.size(), 0);
  const WarpedChannel warped =
      WarpBackward(previous, std::vector<uint32_t>(previous.size(), 0), aovs);
  double err = 0;
  int n = 0;
  for (int y = 16; y < h - 16; ++y) {
    for (int x = 16; x < w - 16; ++x) {
      err += std::abs(warped.values[static_cast<size_t>(y * w + x)] -
                      current[static_cast<size_t>(y * w + x)]);
      ++n;
    }
  }
  EXPECT_LT(err / n, 0.02);
  EXPECT_FALSE(
      LucasKanadeFlow(std::vector<float>(w * h, 0.5f), std::vector<float>(w * h, 0.5f), w, h).ok());
}

TEST(PerformanceWarpTest, AnAovPreviewMatchesTheFullRendersAovs) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/animated/scene.json"), resources);
  ASSERT_TRUE(scene.ok());
  RenderSettings s = scene->settings;
  s.width = 48;
  s.height = 27;
  s.samples_per_pixel = 2;
  Renderer renderer;
  absl::StatusOr<FrameResult> full = renderer.RenderFrame(*scene, 5, s, nullptr, nullptr);
  s.aovs_only = true;
  absl::StatusOr<FrameResult> preview = renderer.RenderFrame(*scene, 5, s, nullptr, nullptr);
  ASSERT_TRUE(full.ok() && preview.ok());
  EXPECT_EQ(preview->images.object_id, full->images.object_id);
  EXPECT_EQ(preview->images.depth, full->images.depth);
  EXPECT_EQ(preview->stats.samples, 0);
  EXPECT_EQ(preview->stats.rays, 48 * 27);  // one ray per pixel
  EXPECT_EQ(preview->stats.mean_rgb.x, 0);
}

}  // namespace
}  // namespace rendernode::renderer
