#include "renderer/frame/cost_partition.h"

#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

std::vector<float> RandomCosts(int w, int h, uint32_t seed) {
  std::mt19937 gen(seed);
  std::lognormal_distribution<float> dist(0, 1);
  std::vector<float> c(static_cast<size_t>(w) * h);
  for (float& v : c)
    v = dist(gen);
  return c;
}

double BruteSum(const std::vector<float>& c, int w, const TileRect& r) {
  double s = 0;
  for (int y = r.y0; y < r.y1; ++y)
    for (int x = r.x0; x < r.x1; ++x)
      s += c[static_cast<size_t>(y) * w + x];
  return s;
}

// Every pixel of `region` is covered by exactly one tile.
void ExpectExactCover(const std::vector<TileRect>& tiles, const TileRect& region, int w, int h) {
  std::vector<int> count(static_cast<size_t>(w) * h, 0);
  for (const TileRect& t : tiles) {
    ASSERT_FALSE(t.empty());
    for (int y = t.y0; y < t.y1; ++y)
      for (int x = t.x0; x < t.x1; ++x)
        ++count[static_cast<size_t>(y) * w + x];
  }
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const bool inside = x >= region.x0 && x < region.x1 && y >= region.y0 && y < region.y1;
      ASSERT_EQ(count[static_cast<size_t>(y) * w + x], inside ? 1 : 0) << x << "," << y;
    }
  }
}

TEST(SummedAreaTableTest, AnyRectangleInConstantTime) {
  const int w = 37, h = 23;
  const std::vector<float> c = RandomCosts(w, h, 1);
  const SummedAreaTable sat(w, h, c);
  std::mt19937 gen(2);
  for (int i = 0; i < 200; ++i) {
    int x0 = static_cast<int>(gen() % w), x1 = static_cast<int>(gen() % (w + 1));
    int y0 = static_cast<int>(gen() % h), y1 = static_cast<int>(gen() % (h + 1));
    if (x0 > x1)
      std::swap(x0, x1);
    if (y0 > y1)
      std::swap(y0, y1);
    const TileRect r{x0, y0, x1, y1};
    EXPECT_NEAR(sat.Sum(r), BruteSum(c, w, r), 1e-6 * (1 + BruteSum(c, w, r)));
  }
  EXPECT_NEAR(sat.Total(), std::accumulate(c.begin(), c.end(), 0.0), 1e-6 * sat.Total());
}

TEST(PartitionTest, QuadTreeCoversTheRegionAndBoundsLeafCost) {
  const int w = 200, h = 120;
  std::vector<float> c(static_cast<size_t>(w) * h, 1.0f);
  for (int y = 10; y < 30; ++y)
    for (int x = 150; x < 180; ++x)
      c[static_cast<size_t>(y) * w + x] = 500;  // a hotspot
  const SummedAreaTable sat(w, h, c);
  const TileRect frame{0, 0, w, h};
  const double max_leaf = sat.Total() / 64;
  const std::vector<TileRect> leaves = QuadTreePartition(sat, frame, max_leaf, 4);
  ExpectExactCover(leaves, frame, w, h);
  for (const TileRect& l : leaves) {
    const bool splittable = l.width() >= 8 && l.height() >= 8;
    if (splittable) {
      EXPECT_LE(sat.Sum(l), max_leaf);
    }
  }
  // Subdivision is adaptive: leaves are small at the hotspot and large elsewhere.
  long long smallest_area = w * h, largest_area = 0;
  for (const TileRect& l : leaves) {
    smallest_area = std::min(smallest_area, l.area());
    largest_area = std::max(largest_area, l.area());
  }
  EXPECT_GE(largest_area, 32 * smallest_area);
}

TEST(PartitionTest, KdTreeGivesExactlyKEqualCostRegions) {
  const int w = 160, h = 90;
  const std::vector<float> c = RandomCosts(w, h, 3);
  const SummedAreaTable sat(w, h, c);
  const TileRect region{10, 5, 150, 85};
  for (int k : {1, 2, 3, 4, 7, 16}) {
    const std::vector<TileRect> parts = KdTreePartition(sat, region, k);
    ASSERT_EQ(parts.size(), static_cast<size_t>(k));
    ExpectExactCover(parts, region, w, h);
    const double share = sat.Sum(region) / k;
    for (const TileRect& p : parts) {
      // Equal up to the granularity of one row or column of pixels.
      EXPECT_NEAR(sat.Sum(p), share, 0.08 * share) << "k=" << k;
    }
  }
}

TEST(PartitionTest, FixedTilesAndLptOrder) {
  const int w = 70, h = 40;
  const std::vector<TileRect> tiles = FixedTiles({0, 0, w, h}, 32);
  ASSERT_EQ(tiles.size(), 6u);
  EXPECT_EQ(tiles[2], (TileRect{64, 0, 70, 32}));
  ExpectExactCover(tiles, {0, 0, w, h}, w, h);
  const std::vector<float> c = RandomCosts(w, h, 4);
  const SummedAreaTable sat(w, h, c);
  std::vector<TileRect> sorted = tiles;
  SortByDescendingCost(sat, &sorted);
  for (size_t i = 1; i < sorted.size(); ++i) {
    EXPECT_GE(sat.Sum(sorted[i - 1]), sat.Sum(sorted[i]));
  }
}

TEST(ScheduleTest, MakespansOfKnownSchedules) {
  // Two workers, tasks 3,3,2,2,2 in order: worker A 3+2+2, B 3+2 -> 7.
  EXPECT_DOUBLE_EQ(DynamicQueueMakespan({3, 3, 2, 2, 2}, 2), 7);
  // Scan order with the big task last: 1,1,1,1,4 -> A 1+1+4=6.
  EXPECT_DOUBLE_EQ(DynamicQueueMakespan({1, 1, 1, 1, 4}, 2), 6);
  // LPT of the same tasks: 4 | 1,1,1,1 -> 4.
  EXPECT_DOUBLE_EQ(DynamicQueueMakespan({4, 1, 1, 1, 1}, 2), 4);
  EXPECT_DOUBLE_EQ(StaticMakespan({4, 1, 1, 1, 1}, 2), 6);  // 4+1+1 on worker 0
  EXPECT_DOUBLE_EQ(SortedPixelsMakespan({1, 4, 1, 1, 1}, 2), 4);
  EXPECT_DOUBLE_EQ(Efficiency(8, 2, 4), 1.0);
  EXPECT_DOUBLE_EQ(Efficiency(8, 2, 8), 0.5);
}

class CostDrivenRenderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<Scene> scene =
        LoadScene(testing::SourcePath("scenes/materials/scene.json"), resources_);
    ASSERT_TRUE(scene.ok());
    scene_ = *std::move(scene);
    settings_ = scene_.settings;
    settings_.width = 64;
    settings_.height = 36;
    settings_.samples_per_pixel = 2;
    settings_.tile_size = 8;
  }
  FrameResult Render(const RenderSettings& s) {
    Renderer renderer(RendererOptions{2});
    absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene_, 1, s, nullptr, nullptr);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *std::move(r) : FrameResult{};
  }
  ResourceManager resources_;
  Scene scene_;
  RenderSettings settings_;
};

TEST_F(CostDrivenRenderTest, EverySubdivisionAndOrderGivesTheSameImage) {
  const FrameResult reference = Render(settings_);
  auto costs = std::make_shared<std::vector<float>>(reference.performance[PiChannel::kTime]);
  for (Subdivision sub : {Subdivision::kFixed, Subdivision::kQuadTree, Subdivision::kKdTree,
                          Subdivision::kSortedPixels}) {
    for (TileOrder order : {TileOrder::kScan, TileOrder::kCostDescending}) {
      RenderSettings s = settings_;
      s.subdivision = sub;
      s.tile_order = order;
      s.cost_map = costs;
      const FrameResult r = Render(s);
      ASSERT_EQ(r.images.beauty.size(), reference.images.beauty.size());
      for (size_t i = 0; i < r.images.beauty.size(); ++i) {
        ASSERT_EQ(r.images.beauty[i].x, reference.images.beauty[i].x) << SubdivisionName(sub);
      }
    }
  }
}

TEST_F(CostDrivenRenderTest, ARegionRendersOnlyItsPixelsAndMatchesTheFullFrame) {
  const FrameResult full = Render(settings_);
  RenderSettings s = settings_;
  s.region = TileRect{10, 5, 41, 30};
  const FrameResult part = Render(s);
  int64_t samples = 0;
  for (int y = 0; y < s.height; ++y) {
    for (int x = 0; x < s.width; ++x) {
      const size_t i = static_cast<size_t>(y * s.width + x);
      const bool inside = x >= 10 && x < 41 && y >= 5 && y < 30;
      if (inside) {
        ASSERT_EQ(part.images.beauty[i].y, full.images.beauty[i].y);
        samples += static_cast<int64_t>(part.performance[PiChannel::kSamples][i]);
      } else {
        ASSERT_EQ(part.images.beauty[i].y, 0.0f);
        ASSERT_EQ(part.performance[PiChannel::kRays][i], 0.0f);
      }
    }
  }
  EXPECT_EQ(part.stats.samples, 31 * 25 * 2);
  EXPECT_EQ(samples, part.stats.samples);
}

TEST_F(CostDrivenRenderTest, RejectsBadRegionsAndMissingCostMaps) {
  Renderer renderer;
  RenderSettings s = settings_;
  s.region = TileRect{0, 0, 65, 10};
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene_, 1, s, nullptr, nullptr).status()));
  s.region = TileRect{5, 5, 5, 10};
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene_, 1, s, nullptr, nullptr).status()));
  s.region.reset();
  s.subdivision = Subdivision::kQuadTree;
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene_, 1, s, nullptr, nullptr).status()));
  s.cost_map = std::make_shared<std::vector<float>>(10, 1.0f);
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene_, 1, s, nullptr, nullptr).status()));
}

TEST(PlanTilesTest, QuadTreeLeavesAreSmallerWhereCostIsHigh) {
  RenderSettings s;
  s.width = 128;
  s.height = 128;
  auto costs = std::make_shared<std::vector<float>>(128 * 128, 1.0f);
  for (int y = 0; y < 16; ++y)
    for (int x = 0; x < 16; ++x)
      (*costs)[static_cast<size_t>(y * 128 + x)] = 1000;
  s.cost_map = costs;
  s.subdivision = Subdivision::kQuadTree;
  s.tile_order = TileOrder::kCostDescending;
  absl::StatusOr<std::vector<TileRect>> tiles = PlanTiles(s, 2);
  ASSERT_TRUE(tiles.ok());
  // The most expensive leaf comes first and lies in the hot corner.
  EXPECT_LT(tiles->front().x0, 16);
  EXPECT_LT(tiles->front().y0, 16);
  EXPECT_LE(tiles->front().area(), 16 * 16);
}

}  // namespace
}  // namespace rendernode::renderer
