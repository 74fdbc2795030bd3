// The idle tester's pure parts: error measures, the two sample-count searches, decisions and
// what makes them stale.
#include <cmath>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/idle/image_metrics.h"
#include "server/idle/sample_search.h"
#include "server/jobs/decisions.h"
#include "server/jobs/scene_hashes.h"
#include "tests/test_util.h"

namespace rendernode::server {
namespace {

using renderer::Vec3;

// A flat grey reference and noisy images of it: pixel noise sigma / sqrt(samples).
Image Noisy(const Image& reference, double sigma, int samples, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, sigma / std::sqrt(samples));
  Image out = reference;
  for (Vec3& v : out) {
    v = v +
        Vec3(static_cast<float>(n(rng)), static_cast<float>(n(rng)), static_cast<float>(n(rng)));
  }
  return out;
}

TEST(ImageMetricsTest, RelativeErrorsHalvesAndSsim) {
  const Image reference(64 * 64, Vec3(0.5f));
  EXPECT_DOUBLE_EQ(RelMse(reference, reference), 0);
  Image brighter = reference;
  for (Vec3& v : brighter) {
    v = Vec3(0.6f);
  }
  // (0.1)^2 / (0.25 + 0.01) on every channel.
  EXPECT_NEAR(RelMse(brighter, reference), 0.01 / 0.26, 1e-6);
  // Only the masked pixels count.
  Image half = reference;
  for (size_t i = 0; i < half.size() / 2; ++i) {
    half[i] = Vec3(0.6f);
  }
  const PixelMask top = RegionMask(64, 64, 0, 0, 64, 32);
  EXPECT_NEAR(RelMse(half, reference, top), 0.01 / 0.26, 1e-6);
  EXPECT_NEAR(RelMse(half, reference, RegionMask(64, 64, 0, 32, 64, 64)), 0, 1e-12);
  // Two independent halves of N samples estimate the error of their mean without the truth.
  const Image a = Noisy(reference, 0.4, 8, 1), b = Noisy(reference, 0.4, 8, 2);
  Image mean = a;
  for (size_t i = 0; i < mean.size(); ++i) {
    mean[i] = (a[i] + b[i]) * 0.5f;
  }
  const double truth = RelRmse(mean, reference);
  EXPECT_NEAR(RelRmseFromHalves(a, b, reference), truth, 0.05 * truth);
  // SSIM: 1 for the same image, lower for noise.
  EXPECT_NEAR(Ssim(reference, reference, 64, 64), 1.0, 1e-6);
  EXPECT_LT(Ssim(a, reference, 64, 64), 0.9);
  EXPECT_EQ(ObjectMask({0, 3, 3, 1}, 3), (PixelMask{0, 1, 1, 0}));
}

// Error of N samples: 2 / sqrt(N), as Monte Carlo gives.
absl::StatusOr<double> Model(int n) {
  return 2 / std::sqrt(static_cast<double>(n));
}

TEST(SampleSearchTest, TheClosedFormLandsInOneVerifiedRenderWhereTheWalkTakesSteps) {
  SearchLimits limits;
  limits.max_samples = 4096;
  // tau 0.1 needs N = 400. From 1024: the closed form renders 400 once (plus the first render).
  int verified = 0;
  const ErrorOf count = [&](int n) {
    ++verified;
    return Model(n);
  };
  absl::StatusOr<SearchResult> closed = ClosedFormSearch(1024, *Model(1024), 0.1, limits, count);
  ASSERT_TRUE(closed.ok());
  EXPECT_EQ(closed->samples, 400);
  EXPECT_TRUE(closed->met);
  EXPECT_EQ(verified, 1);
  EXPECT_EQ(closed->renders, 2);
  EXPECT_EQ(closed->samples_rendered, 1024 + 400);
  // The walk halves to 512 and stops (256 misses tau): three renders, and 512 > 400.
  absl::StatusOr<SearchResult> walk = HalvingWalk(1024, 0.1, limits, Model);
  ASSERT_TRUE(walk.ok());
  EXPECT_EQ(walk->samples, 512);
  EXPECT_EQ(walk->renders, 3);  // 1024, 512, 256
  EXPECT_GT(walk->samples, closed->samples);
  // From too few samples the walk doubles back until tau is met.
  absl::StatusOr<SearchResult> up = HalvingWalk(64, 0.1, limits, Model);
  ASSERT_TRUE(up.ok());
  EXPECT_EQ(up->samples, 512);
  EXPECT_TRUE(up->met);
  EXPECT_EQ(up->renders, 4);  // 64, 128, 256, 512
  // Hysteresis: within 10% of what was rendered, nothing changes and nothing is rendered.
  verified = 0;
  absl::StatusOr<SearchResult> same = ClosedFormSearch(420, *Model(420), 0.1, limits, count);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->samples, 420);
  EXPECT_EQ(verified, 0);
  // A verification that misses (the error fell slower than 1/sqrt(N)) corrects once.
  const ErrorOf slow = [](int n) -> absl::StatusOr<double> {
    return 2 / std::pow(static_cast<double>(n), 0.3);
  };
  SearchLimits wide;
  absl::StatusOr<SearchResult> corrected = ClosedFormSearch(1024, *slow(1024), 0.1, wide, slow);
  ASSERT_TRUE(corrected.ok());
  EXPECT_EQ(corrected->renders, 3);  // the first, N* = 6400, the correction
  EXPECT_GT(corrected->samples, 6400);
  EXPECT_LT(corrected->error, *slow(6400));
  // Granularity and limits.
  limits.granularity = 16;
  EXPECT_EQ(SamplesFor(1024, 0.2, 0.1, limits), 4096);
  EXPECT_EQ(SamplesFor(100, 0.1, 0.1, limits), 112);
  EXPECT_EQ(SamplesFor(100, 0.001, 0.1, limits), 16);
}

db::TrialRecord Trial(int64_t id, const std::string& job, int frame, double error, double saved) {
  db::TrialRecord t;
  t.id = id;
  t.scene_path = "/s.json";
  t.job_id = job;
  t.frame = frame;
  t.kind = "technique";
  t.target = "floor";
  t.from_choice = "path";
  t.to_choice = "irradiance_cache";
  t.tau = 0.05;
  t.target_error = error;
  t.seconds_saved = saved;
  t.frame_seconds = 10;
  return t;
}

TEST(DecisionsTest, EveryFrameMustAgreeAndSaveTime) {
  db::DecisionRecord d = Decide({Trial(1, "j", 1, 0.01, 2), Trial(2, "j", 2, 0.03, 4)}, 10);
  EXPECT_EQ(d.status, db::DecisionStatus::kRecommended);
  EXPECT_EQ(d.frames, 2);
  EXPECT_EQ(d.agreeing, 2);
  EXPECT_DOUBLE_EQ(d.confidence, 2.0 / 3);
  EXPECT_DOUBLE_EQ(d.seconds_saved, 3);
  EXPECT_DOUBLE_EQ(d.error, 0.03);
  EXPECT_EQ(d.decision, "irradiance_cache");
  // One frame over tau rejects it; a newer trial of the same frame replaces the older one.
  EXPECT_EQ(Decide({Trial(1, "j", 1, 0.01, 2), Trial(2, "j", 2, 0.09, 4)}, 10).status,
            db::DecisionStatus::kRejected);
  EXPECT_EQ(
      Decide({Trial(1, "j", 1, 0.01, 2), Trial(2, "j", 2, 0.09, 4), Trial(3, "j", 2, 0.02, 4)}, 10)
          .status,
      db::DecisionStatus::kRecommended);
  EXPECT_DOUBLE_EQ(d.saved_fraction, 0.3);
  // Safe but slower is no saving, and neither is a saving within timing noise.
  EXPECT_EQ(Decide({Trial(1, "j", 1, 0.01, -1)}, 10).status, db::DecisionStatus::kRejected);
  EXPECT_EQ(Decide({Trial(1, "j", 1, 0.01, 0.2)}, 10).status, db::DecisionStatus::kRejected);
}

TEST(DecisionsTest, ATechniqueWhoseEverySwapCostTimeIsNotTriedAgain) {
  const auto swap = [](int64_t id, const std::string& object, const std::string& to, double saved,
                       const std::string& visibility = "v1") {
    db::TrialRecord t = Trial(id, "j", 1, 0.01, saved);
    t.target = object;
    t.to_choice = to;
    t.visibility_hash = visibility;
    return t;
  };
  std::vector<db::TrialRecord> trials = {
      swap(1, "floor", "vpl", -3),    swap(2, "wall", "vpl", -1),
      swap(3, "ball", "vpl", 0.2),  // within the noise: no saving
      swap(4, "floor", "raster", -2), swap(5, "wall", "raster", 1),
      swap(6, "ball", "raster", -1)};
  // vpl lost three times out of three; raster saved 10% once.
  EXPECT_EQ(LosingTechniques(trials, "v1", 3), std::set<std::string>{"vpl"});
  // Not enough trials yet, or trials of a scene whose camera or lights have changed since.
  EXPECT_TRUE(LosingTechniques(trials, "v1", 4).empty());
  EXPECT_TRUE(LosingTechniques(trials, "v2", 3).empty());
  // Sample-count trials do not count.
  trials[0].kind = "samples";
  EXPECT_TRUE(LosingTechniques(trials, "v1", 3).empty());
}

TEST(DecisionsTest, EditingAMaterialStalesThatObjectsDecisionsOnly) {
  renderer::ResourceManager resources;
  absl::StatusOr<renderer::Scene> scene =
      renderer::LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const SceneHashes before = HashScene(*scene);
  const auto decided = [&](const std::string& kind, const std::string& target) {
    db::DecisionRecord d;
    d.kind = kind;
    d.target = target;
    const TrialDependencies deps = DependenciesOf(*scene, before, kind, target);
    d.object_hash = deps.object_hash;
    d.material_hash = deps.material_hash;
    d.visibility_hash = deps.visibility_hash;
    return d;
  };
  const db::DecisionRecord floor = decided("technique", "floor");
  const db::DecisionRecord tall = decided("technique", "tall_block");
  const db::DecisionRecord samples = decided("samples", "frame 1");
  EXPECT_FALSE(IsStale(floor, *scene, before));
  // The floor gets its own, redder material: its decision goes stale, the block's stays.
  renderer::Scene edited = *scene;
  const int floor_index = before.ObjectIndex(edited, "floor");
  ASSERT_GE(floor_index, 0);
  renderer::Material red = edited.materials[edited.objects[floor_index].material];
  red.base_color = Vec3(0.8f, 0.1f, 0.1f);
  edited.materials.push_back(red);
  edited.objects[floor_index].material = static_cast<int>(edited.materials.size() - 1);
  const SceneHashes after = HashScene(edited);
  EXPECT_TRUE(IsStale(floor, edited, after));
  EXPECT_FALSE(IsStale(tall, edited, after));
  EXPECT_TRUE(IsStale(samples, edited, after));  // a sample count depends on everything
  // Moving the camera stales everything.
  renderer::Scene moved = *scene;
  moved.camera.keys[0].position = moved.camera.keys[0].position + Vec3(0, 10, 0);
  const SceneHashes m = HashScene(moved);
  EXPECT_TRUE(IsStale(tall, moved, m));
  // A deleted object's decisions are stale.
  db::DecisionRecord ghost = floor;
  ghost.target = "ghost";
  EXPECT_TRUE(IsStale(ghost, *scene, before));
}

}  // namespace
}  // namespace rendernode::server
