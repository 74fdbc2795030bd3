// The performance image: what it records agrees with the frame's own counters.
#include "renderer/film/performance_image.h"

#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/image_io.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

FrameResult RenderBundled(const std::string& name, RenderSettings* settings, int threads = 0) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/" + name + "/scene.json"), resources);
  EXPECT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.width = 40;
  s.height = 30;
  s.samples_per_pixel = 3;
  s.max_depth = 6;
  s.capture_performance = settings == nullptr || settings->capture_performance;
  if (settings != nullptr) {
    *settings = s;
  }
  Renderer renderer(RendererOptions{threads});
  absl::StatusOr<FrameResult> result = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? *std::move(result) : FrameResult{};
}

TEST(PerformanceImageTest, ChannelsAgreeWithTheFrameCounters) {
  RenderSettings s;
  const FrameResult r = RenderBundled("materials", &s, 2);
  const PerformanceImage& pi = r.performance;
  ASSERT_EQ(pi.width, 40);
  ASSERT_EQ(pi.height, 30);
  EXPECT_DOUBLE_EQ(Summarize(pi[PiChannel::kRays]).sum, static_cast<double>(r.stats.rays));
  const PiChannelStats samples = Summarize(pi[PiChannel::kSamples]);
  EXPECT_EQ(samples.min, 3);
  EXPECT_EQ(samples.max, 3);
  const PiChannelStats depth = Summarize(pi[PiChannel::kMaxDepth]);
  EXPECT_LE(depth.max, 6);
  EXPECT_GE(depth.max, 2);  // glass and metal bounce
  // The checker ground is textured; its pixels sample the texture (16 bytes... 4 texels each).
  const PiChannelStats tex = Summarize(pi[PiChannel::kTextureSamples]);
  EXPECT_GT(tex.sum, 0);
  EXPECT_DOUBLE_EQ(Summarize(pi[PiChannel::kTexelBytes]).sum, tex.sum * 4 * sizeof(Vec3));
  // Rays that escape to the sky are misses; every pixel casts at least one ray.
  EXPECT_GT(Summarize(pi[PiChannel::kMisses]).sum, 0);
  EXPECT_GE(Summarize(pi[PiChannel::kRays]).min, 3 + 1);
  // Time: positive everywhere, and no more than the frame's wall time on two threads.
  const PiChannelStats time = Summarize(pi[PiChannel::kTime]);
  EXPECT_GT(time.min, 0);
  EXPECT_LE(time.sum, 2 * r.stats.render_seconds);
}

TEST(PerformanceImageTest, UntexturedScenesTouchNoTexels) {
  const FrameResult r = RenderBundled("cornell-box", nullptr);
  EXPECT_EQ(Summarize(r.performance[PiChannel::kTextureSamples]).sum, 0);
  // The Cornell box is closed but for its open front: a few rays escape through it.
  EXPECT_GT(Summarize(r.performance[PiChannel::kMisses]).sum, 0);
}

TEST(PerformanceImageTest, CaptureCanBeTurnedOff) {
  RenderSettings s;
  s.capture_performance = false;
  const FrameResult r = RenderBundled("cornell-box", &s);
  EXPECT_TRUE(r.performance.empty());
  EXPECT_GT(r.stats.rays, 0);
}

TEST(PerformanceImageTest, RoundTripsThroughExr) {
  testing::TempDir dir;
  const FrameResult r = RenderBundled("animated", nullptr);
  const std::string path = dir.File("frame.pi.exr");
  ASSERT_TRUE(WritePerformanceImage(r.performance, path).ok());
  absl::StatusOr<PerformanceImage> back = ReadPerformanceImage(path);
  ASSERT_TRUE(back.ok()) << back.status();
  for (int c = 0; c < kPiChannelCount; ++c) {
    EXPECT_EQ(back->channels[static_cast<size_t>(c)],
              r.performance.channels[static_cast<size_t>(c)])
        << PiChannelName(static_cast<PiChannel>(c));
  }
  // A beauty EXR is not a performance image.
  const FrameOutputPaths paths = OutputPathsFor(dir.path().string(), "x", 1);
  ASSERT_TRUE(WriteFrameOutputs(r.images, paths).ok());
  EXPECT_TRUE(absl::IsInvalidArgument(ReadPerformanceImage(paths.beauty_exr).status()));
}

TEST(PerformanceImageTest, ASceneOfOnlyMissesCountsExactly) {
  // Nothing to hit: every camera sample is one ray and one miss, plus the AOV ray per pixel.
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(R"({
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_y": 50},
    "materials": [],
    "lights": [{"type": "environment", "radiance": [0.5, 0.5, 0.5]}]
  })",
                                           "misses.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s;
  s.width = 20;
  s.height = 10;
  s.samples_per_pixel = 7;
  Renderer renderer;
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  const PerformanceImage& pi = r->performance;
  for (size_t i = 0; i < 200; ++i) {
    ASSERT_EQ(pi[PiChannel::kRays][i], 7 + 1);
    ASSERT_EQ(pi[PiChannel::kMisses][i], 7);
    ASSERT_EQ(pi[PiChannel::kMaxDepth][i], 0);
    ASSERT_EQ(pi[PiChannel::kTextureSamples][i], 0);
  }
  EXPECT_EQ(r->stats.rays, 200 * 8);
  EXPECT_NEAR(r->stats.mean_rgb.x, 0.5, 1e-6);
}

TEST(PerformanceImageTest, SummaryStatistics) {
  std::vector<float> v(100);
  for (int i = 0; i < 100; ++i)
    v[static_cast<size_t>(i)] = static_cast<float>(100 - i);
  const PiChannelStats s = Summarize(v);
  EXPECT_EQ(s.sum, 5050);
  EXPECT_EQ(s.min, 1);
  EXPECT_EQ(s.max, 100);
  EXPECT_EQ(s.p50, 51);
  EXPECT_EQ(s.p99, 100);
  EXPECT_DOUBLE_EQ(s.mean, 50.5);
}

}  // namespace
}  // namespace rendernode::renderer
