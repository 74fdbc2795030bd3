// Per-technique costs learned from rendered frames and kept in the node settings, and the cold
// probe render with its calibration.
#include "server/prediction/technique_costs.h"

#include <algorithm>
#include <map>

#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/prediction/probe.h"
#include "tests/test_util.h"

namespace rendernode::server {
namespace {

class MemorySettings final : public db::NodeSettingsRepository {
 public:
  absl::StatusOr<std::optional<std::string>> GetNodeSetting(const std::string& key) override {
    const auto it = values_.find(key);
    return it == values_.end() ? std::optional<std::string>() : it->second;
  }
  absl::Status SetNodeSetting(const std::string& key, const std::string& value) override {
    values_[key] = value;
    return absl::OkStatus();
  }
  std::map<std::string, std::string> values_;
};

TEST(TechniqueCostsTest, LearnsSecondsPerSampleAsARunningMean) {
  MemorySettings settings;
  TechniqueCosts costs(settings);
  EXPECT_FALSE(costs.SecondsPerSample("path"));
  // 100 pixels at 4 spp in 0.4 s: 1 ms per sample; then 3 ms: the mean of the two frames.
  ASSERT_TRUE(costs.Learn({{"path", 100, 0.4}, {"raster", 0, 0}}, 4).ok());
  ASSERT_TRUE(costs.SecondsPerSample("path"));
  EXPECT_DOUBLE_EQ(*costs.SecondsPerSample("path"), 1e-3);
  EXPECT_FALSE(costs.SecondsPerSample("raster"));  // no pixels: nothing learned
  ASSERT_TRUE(costs.Learn({{"path", 100, 1.2}}, 4).ok());
  EXPECT_NEAR(*costs.SecondsPerSample("path"), 2e-3, 1e-12);
  // After many frames new ones weigh a tenth: the node's cost can drift.
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(costs.Learn({{"path", 100, 0.4}}, 4).ok());
  }
  EXPECT_NEAR(*costs.SecondsPerSample("path"), 1e-3, 1e-4);
  // A damaged value is ignored, not trusted.
  settings.values_["technique_cost.vpl"] = "nonsense";
  EXPECT_FALSE(costs.SecondsPerSample("vpl"));
}

}  // namespace
}  // namespace rendernode::server

namespace rendernode::server {
namespace {

TEST(ProbeTest, TheMedianTakesOutOnePixelsSpikeAndKeepsASteps) {
  // 6x4: the left half costs 1, the right half 3, and one pixel of the left half 500.
  std::vector<float> v(24);
  for (int y = 0; y < 4; ++y) {
    for (int x = 0; x < 6; ++x) {
      v[static_cast<size_t>(y * 6 + x)] = x < 3 ? 1.0f : 3.0f;
    }
  }
  v[1 * 6 + 1] = 500;
  const std::vector<float> m = Median3x3(v, 6, 4);
  EXPECT_EQ(m[1 * 6 + 1], 1.0f);
  for (int y = 0; y < 4; ++y) {
    EXPECT_EQ(m[static_cast<size_t>(y * 6 + 0)], 1.0f);
    EXPECT_EQ(m[static_cast<size_t>(y * 6 + 5)], 3.0f);
  }
  EXPECT_EQ(*std::max_element(m.begin(), m.end()), 3.0f);
}

TEST(ProbeTest, ABriefRenderPredictsTheFrameAndRenderedFramesCalibrateIt) {
  renderer::ResourceManager resources;
  absl::StatusOr<renderer::Scene> scene =
      renderer::LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  renderer::RenderSettings s = scene->settings;
  s.width = s.height = 64;
  s.samples_per_pixel = 32;
  renderer::Renderer renderer(renderer::RendererOptions{});
  absl::StatusOr<ProbeResult> probe = ProbeFrame(renderer, *scene, 1, s);
  ASSERT_TRUE(probe.ok()) << probe.status();
  ASSERT_EQ(probe->cost.size(), 64u * 64u);
  // A quarter of the pixels at 1 + 4 samples, and a sixteenth at 1 sample first: 1.31 samples
  // per frame pixel, about 4% of a 32-sample frame.
  EXPECT_LT(probe->sample_fraction, 0.045);
  EXPECT_GT(probe->sample_fraction, 0.035);
  s.capture_performance = true;
  absl::StatusOr<renderer::FrameResult> frame =
      renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(frame.ok());
  double predicted = 0, measured = 0;
  for (size_t i = 0; i < probe->cost.size(); ++i) {
    predicted += probe->cost[i];
    measured += frame->performance[renderer::PiChannel::kTime][i];
  }
  // Within a factor of four before any calibration (bench/cold_probe measures it properly).
  // Both sums are clocks: alone the ratio is 0.73-1.39, with another render on the two cores
  // it fell to 0.43-0.47, and a factor of two failed in a loaded test run.
  EXPECT_GT(predicted, 0.25 * measured);
  EXPECT_LT(predicted, 4.0 * measured);
  // The calibration: a running mean of measured / predicted, kept in the node settings.
  MemorySettings settings;
  ProbeCalibration calibration(settings);
  EXPECT_EQ(calibration.Factor(), std::make_pair(1.0, 0));
  ASSERT_TRUE(calibration.Learn(2, 1).ok());
  ASSERT_TRUE(calibration.Learn(4, 1).ok());
  EXPECT_DOUBLE_EQ(calibration.Factor().first, 3);
  EXPECT_EQ(calibration.Factor().second, 2);
  ASSERT_TRUE(calibration.Learn(0, 1).ok());  // nothing measured: ignored
  EXPECT_EQ(calibration.Factor().second, 2);
}

}  // namespace
}  // namespace rendernode::server
