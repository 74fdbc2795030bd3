// The job manager against a real store and renderer (in-process, no RPC).
#include "server/jobs/job_manager.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/temp_file.h"
#include "db/sqlite_job_store.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/image_io.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/jobs/decisions.h"
#include "server/jobs/scene_hashes.h"
#include "server/node/host_info.h"
#include "server/prediction/technique_costs.h"
#include "tests/server/job_test_util.h"
#include "tests/test_util.h"

namespace rendernode::server {
namespace {

using ::testing::HasSubstr;

class JobManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    store_ = *db::SqliteJobStore::Open(dir_.File("rendernode.db"));
    config_.state_dir = dir_.File("state");
    config_.limits.max_samples_per_pixel = 256;
    config_.limits.max_frames_per_job = 10;
    config_.limits.max_width = 512;
    config_.limits.max_height = 512;
    config_.limits.max_queue_length = 3;
    config_.render_threads = 2;
    Restart();
  }

  // A new manager on the same store and state directory, as after a daemon restart.
  void Restart() {
    jobs_.reset();
    jobs_ = std::make_unique<JobManager>(*store_, resources_, config_);
    ASSERT_TRUE(jobs_->Start().ok());
  }

  // Blocks until the running frame of job `id` has finished some tiles.
  void WaitForTiles(const std::string& id) {
    ASSERT_TRUE(jobs_
                    ->Watch(
                        id,
                        [](const JobSnapshot& s) { return !(s.live && s.live->tiles_done > 0); },
                        [] { return false; })
                    .ok());
  }

  JobRequest Small(const std::string& scene = "scenes/cornell-box/scene.json") {
    JobRequest r;
    r.scene_path = testing::SourcePath(scene);
    r.width = 24;
    r.height = 24;
    r.samples_per_pixel = 2;
    return r;
  }

  // A job that keeps the worker busy for a while (cancel it when done with it).
  JobRequest Big() {
    JobRequest r = Small();
    r.width = r.height = 256;
    r.samples_per_pixel = 256;
    return r;
  }

  JobSnapshot WaitForEnd(const std::string& id) { return testing::WaitForEnd(*jobs_, id); }

  testing::TempDir dir_;
  NodeConfig config_;
  std::unique_ptr<db::SqliteJobStore> store_;
  renderer::ResourceManager resources_;
  std::unique_ptr<JobManager> jobs_;
};

TEST_F(JobManagerTest, RendersEveryFrameAndRecordsIt) {
  JobRequest r = Small("scenes/animated/scene.json");
  r.frame_start = 3;
  r.frame_end = 5;
  absl::StatusOr<JobSnapshot> submitted = jobs_->Submit(r);
  ASSERT_TRUE(submitted.ok()) << submitted.status();
  EXPECT_EQ(submitted->job.state, db::JobState::kQueued);
  EXPECT_EQ(submitted->job.max_depth, 8);  // the scene's value
  const JobSnapshot done = WaitForEnd(submitted->job.id);
  ASSERT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
  EXPECT_DOUBLE_EQ(done.progress, 1.0);
  ASSERT_EQ(done.frames.size(), 3u);
  for (const db::FrameRecord& f : done.frames) {
    EXPECT_EQ(f.state, db::FrameState::kDone);
    EXPECT_TRUE(std::filesystem::exists(f.beauty_exr)) << f.beauty_exr;
    EXPECT_TRUE(std::filesystem::exists(f.beauty_png));
    EXPECT_TRUE(std::filesystem::exists(f.aov_exr));
    EXPECT_EQ(f.samples, 24 * 24 * 2);
    EXPECT_GT(f.rays, f.samples);
    EXPECT_GT(f.mean_r, 0);
  }
  EXPECT_THAT(done.frames[0].beauty_exr, HasSubstr("animated.0003.exr"));
  // The cost model recorded each frame: features, its prediction and the compressed c0 map.
  auto complexity = store_->GetFrameComplexity(done.job.id, 4);
  ASSERT_TRUE(complexity.ok() && complexity->has_value());
  EXPECT_GT((*complexity)->triangles, 0);
  EXPECT_GT((*complexity)->leaves, 0);
  EXPECT_GT((*complexity)->predicted_seconds, 0);
  EXPECT_GT((*complexity)->measured_seconds, 0);
  absl::StatusOr<std::vector<float>> map =
      CostEstimator::DecompressMap((*complexity)->cost_map, 24 * 24);
  ASSERT_TRUE(map.ok()) << map.status();
  double sum = 0;
  for (float v : *map)
    sum += v;
  EXPECT_NEAR(sum, (*complexity)->predicted_seconds, 1e-6 + 1e-4 * sum);
  EXPECT_FALSE(CostEstimator::DecompressMap("garbage", 10).ok());
  EXPECT_THAT(done.frames[0].beauty_exr,
              HasSubstr(dir_.path().string() + "/state/outputs/" + done.job.id));
}

TEST_F(JobManagerTest, AFramesColdFeaturesAreComputedOnceForItsPredictionAndItsLearning) {
  // Two jobs to record the learning of their frame 1 against.
  std::vector<std::string> jobs;
  for (int i = 0; i < 2; ++i) {
    const JobSnapshot done = WaitForEnd(jobs_->Submit(Small())->job.id);
    ASSERT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
    jobs.push_back(done.job.id);
  }
  renderer::Renderer renderer(renderer::RendererOptions{});
  CostEstimator estimator(*store_, renderer);
  absl::StatusOr<renderer::Scene> scene =
      renderer::LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources_);
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_FALSE(scene->content_hash.empty());
  renderer::RenderSettings s = scene->settings;
  s.width = s.height = 24;
  s.samples_per_pixel = 2;
  absl::StatusOr<CostPrediction> cold = estimator.PredictCold(*scene, 1, s);
  ASSERT_TRUE(cold.ok()) << cold.status();
  EXPECT_EQ(estimator.features_computed(), 1);
  const std::vector<float> measured(24 * 24, 1e-5f);
  for (const std::string& job : jobs) {
    const absl::Status learned = estimator.Learn(*scene, 1, s, measured, job);
    ASSERT_TRUE(learned.ok()) << learned;
  }
  EXPECT_EQ(estimator.features_computed(), 1);  // the prediction's, twice more
  // Both records hold the features the prediction used (the constants did not change it: the
  // first learning records the prediction made before it, under the same constants).
  auto first = store_->GetFrameComplexity(jobs[0], 1);
  ASSERT_TRUE(first.ok() && first->has_value());
  absl::StatusOr<std::vector<float>> map =
      CostEstimator::DecompressMap((*first)->cost_map, 24 * 24);
  ASSERT_TRUE(map.ok()) << map.status();
  for (size_t i = 0; i < map->size(); ++i) {
    ASSERT_NEAR((*map)[i], (*cold->cost_map)[i], 1e-6f * (*cold->cost_map)[i]) << "pixel " << i;
  }
  auto second = store_->GetFrameComplexity(jobs[1], 1);
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_EQ((*second)->triangles, (*first)->triangles);
  EXPECT_EQ((*second)->leaves, (*first)->leaves);
  EXPECT_DOUBLE_EQ((*second)->mean_n_t, (*first)->mean_n_t);
  // Anything the features depend on is another frame: the frame, the size, the samples.
  renderer::RenderSettings bigger = s;
  bigger.width = 32;
  ASSERT_TRUE(estimator.PredictCold(*scene, 1, bigger).ok());
  EXPECT_EQ(estimator.features_computed(), 2);
  renderer::RenderSettings more = s;
  more.samples_per_pixel = 4;
  ASSERT_TRUE(estimator.PredictCold(*scene, 1, more).ok());
  ASSERT_TRUE(estimator.PredictCold(*scene, 2, s).ok());
  EXPECT_EQ(estimator.features_computed(), 4);
  // A region of the frame has the frame's features.
  renderer::RenderSettings region = s;
  region.region = renderer::TileRect{0, 0, 12, 12};
  ASSERT_TRUE(estimator.PredictCold(*scene, 1, region).ok());
  EXPECT_EQ(estimator.features_computed(), 4);
}

TEST_F(JobManagerTest, WarmPredictionsFollowAChangeOfTechnique) {
  const JobSnapshot done = WaitForEnd(jobs_->Submit(Small())->job.id);  // path traced
  ASSERT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
  // This node has measured vpl at three times the path tracer's cost per sample.
  TechniqueCosts costs(*store_);
  ASSERT_TRUE(costs.SecondsPerSample("path"));
  ASSERT_TRUE(costs.Learn({{"vpl", 100, *costs.SecondsPerSample("path") * 100 * 2 * 3}}, 2).ok());
  renderer::Renderer renderer(renderer::RendererOptions{});
  CostEstimator estimator(*store_, renderer, [&costs](const std::string& technique) {
    return costs.SecondsPerSample(technique);
  });
  absl::StatusOr<renderer::Scene> scene =
      renderer::LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources_);
  ASSERT_TRUE(scene.ok()) << scene.status();
  renderer::RenderSettings s = scene->settings;
  s.width = s.height = 24;
  s.samples_per_pixel = 2;
  absl::StatusOr<CostPrediction> same =
      estimator.PredictFrame(*scene, 1, s, PredictionUse::kTileOrder);
  ASSERT_TRUE(same.ok()) << same.status();
  EXPECT_THAT(same->source, ::testing::Not(HasSubstr("rescaled")));
  s.technique_overrides = {{"floor", "vpl"}};
  absl::StatusOr<CostPrediction> swapped =
      estimator.PredictFrame(*scene, 1, s, PredictionUse::kTileOrder);
  ASSERT_TRUE(swapped.ok()) << swapped.status();
  EXPECT_THAT(swapped->source,
              HasSubstr("of its pixels rescaled to other techniques' measured costs"));
  // The floor's pixels (by the reference's id AOV) cost three times as much; the rest the same.
  absl::StatusOr<renderer::DecodedImage> aovs = renderer::ReadImage(done.frames[0].aov_exr);
  ASSERT_TRUE(aovs.ok()) << aovs.status();
  const size_t id =
      static_cast<size_t>(std::find(aovs->channel_names.begin(), aovs->channel_names.end(), "id") -
                          aovs->channel_names.begin());
  uint32_t floor_id = 0;
  for (const renderer::Object& o : scene->objects) {
    floor_id = o.name == "floor" ? o.id : floor_id;
  }
  int floor_pixels = 0;
  for (size_t i = 0; i < 24 * 24; ++i) {
    const bool floor =
        static_cast<uint32_t>(aovs->pixels[i * aovs->channel_names.size() + id]) == floor_id;
    floor_pixels += floor;
    EXPECT_NEAR((*swapped->cost_map)[i], (*same->cost_map)[i] * (floor ? 3 : 1),
                1e-4 * (*same->cost_map)[i])
        << "pixel " << i;
  }
  EXPECT_GT(floor_pixels, 24 * 24 / 20);
}

TEST_F(JobManagerTest, DeadlineJobsApplyRecommendedDecisionsThatStillHold) {
  const JobSnapshot first = WaitForEnd(jobs_->Submit(Small())->job.id);
  ASSERT_EQ(first.job.state, db::JobState::kSucceeded) << first.job.error;
  absl::StatusOr<renderer::Scene> scene =
      renderer::LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources_);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const SceneHashes hashes = HashScene(*scene);
  const auto save = [&](const std::string& kind, const std::string& target, const std::string& from,
                        const std::string& to, double fraction) {
    db::DecisionRecord d;
    d.scene_path = first.job.scene_path;
    d.kind = kind;
    d.target = target;
    d.from_choice = from;
    d.decision = to;
    d.tau = 0.05;
    d.error = 0.01;
    d.saved_fraction = fraction;
    d.frames = d.agreeing = 2;
    d.status = db::DecisionStatus::kRecommended;
    const TrialDependencies deps = DependenciesOf(*scene, hashes, kind, target);
    d.object_hash = deps.object_hash;
    d.material_hash = deps.material_hash;
    d.visibility_hash = deps.visibility_hash;
    return d;
  };
  ASSERT_TRUE(store_->SaveDecision(save("samples", "frame 1", "2", "1", 0.5)).ok());
  ASSERT_TRUE(
      store_->SaveDecision(save("technique", "floor", "path", "irradiance_cache", 0.9)).ok());
  db::DecisionRecord stale = save("technique", "ceiling", "path", "vpl", 0.2);
  stale.material_hash = "from an older material";
  ASSERT_TRUE(store_->SaveDecision(stale).ok());
  // A deadline nothing can meet: the swap comes closer than half the samples (they are not
  // combined), the stale decision is left out, and the frame says so.
  JobRequest r = Small();
  r.deadline =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count() +
      1e-3;
  const JobSnapshot done = WaitForEnd(jobs_->Submit(r)->job.id);
  ASSERT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
  ASSERT_EQ(done.frames.size(), 1u);
  const db::FrameRecord& f = done.frames[0];
  EXPECT_EQ(f.samples, 24 * 24 * 2);
  EXPECT_THAT(f.decisions, HasSubstr("technique\tfloor\tpath\tirradiance_cache"));
  EXPECT_THAT(f.decisions, ::testing::Not(HasSubstr("samples")));
  EXPECT_THAT(f.decisions, ::testing::Not(HasSubstr("ceiling")));  // stale: its material changed
  EXPECT_THAT(f.decisions, HasSubstr("deadline: cannot be met even with 1 decision(s)"));
  EXPECT_THAT(f.techniques, HasSubstr("irradiance_cache"));
  // Without a swap to apply, fewer samples: 2 -> 1.
  db::DecisionRecord gone = save("technique", "floor", "path", "irradiance_cache", 0.9);
  gone.status = db::DecisionStatus::kRejected;
  ASSERT_TRUE(store_->SaveDecision(gone).ok());
  const JobSnapshot fewer = WaitForEnd(jobs_->Submit(r)->job.id);
  ASSERT_EQ(fewer.job.state, db::JobState::kSucceeded) << fewer.job.error;
  EXPECT_EQ(fewer.frames[0].samples, 24 * 24 * 1);
  EXPECT_THAT(fewer.frames[0].decisions, HasSubstr("samples\tframe 1\t2\t1"));
  // Without a deadline nothing is applied.
  const JobSnapshot plain = WaitForEnd(jobs_->Submit(Small())->job.id);
  EXPECT_EQ(plain.frames[0].samples, 24 * 24 * 2);
  EXPECT_EQ(plain.frames[0].decisions, "");
}

TEST_F(JobManagerTest, HalfWrittenCacheFilesAreSweptAtStart) {
  namespace fs = std::filesystem;
  const fs::path cache = dir_.path() / "state" / "cache";
  for (const char* sub : {"textures", "shaders", "gltf-images"}) {
    fs::create_directories(cache / sub);
  }
  // The current scheme (common/temp_file.h) and the one caches used before it.
  const std::vector<fs::path> stale = {
      TemporaryPathFor((cache / "textures" / "ef56-auto.exr").string()),
      TemporaryPathFor((cache / "shaders" / "n.so").string()),
      TemporaryPathFor((cache / "gltf-images" / "ab78.png").string()),
      cache / "textures" / "ab12-auto.exr.tmp-77-0.exr",
      cache / "shaders" / "m.tmp-77-0.so",
      cache / "gltf-images" / "cd34.png.tmp-77"};
  const fs::path kept = cache / "textures" / "ab12-auto.exr";
  for (const fs::path& p : stale) {
    std::ofstream(p) << "half";
  }
  std::ofstream(kept) << "whole";
  Restart();
  for (const fs::path& p : stale) {
    EXPECT_FALSE(fs::exists(p)) << p;
  }
  EXPECT_TRUE(fs::exists(kept));
}

TEST_F(JobManagerTest, BadRequestsAreRejectedAndStoreNothing) {
  struct Bad {
    std::function<void(JobRequest&)> change;
    absl::StatusCode code;
    std::string fragment;
  };
  const std::vector<Bad> cases = {
      {[](JobRequest& r) { r.scene_path = ""; }, absl::StatusCode::kInvalidArgument, "scene_path"},
      {[](JobRequest& r) { r.scene_path = "/nonexistent/scene.json"; }, absl::StatusCode::kNotFound,
       "/nonexistent/scene.json"},
      {[](JobRequest& r) { r.samples_per_pixel = 1000; }, absl::StatusCode::kResourceExhausted,
       "samples_per_pixel 1000"},
      {[](JobRequest& r) { r.width = 4096; }, absl::StatusCode::kResourceExhausted, "4096x24"},
      {[](JobRequest& r) {
         r.frame_start = 1;
         r.frame_end = 50;
       },
       absl::StatusCode::kResourceExhausted, "50 frames"},
      {[](JobRequest& r) {
         r.frame_start = 5;
         r.frame_end = 2;
       },
       absl::StatusCode::kInvalidArgument, "frame range 5-2"},
  };
  dir_.Write("a-file", "x");
  for (const Bad& bad : cases) {
    JobRequest r = Small();
    bad.change(r);
    absl::StatusOr<JobSnapshot> result = jobs_->Submit(r);
    ASSERT_FALSE(result.ok()) << bad.fragment;
    EXPECT_EQ(result.status().code(), bad.code) << result.status();
    EXPECT_THAT(std::string(result.status().message()), HasSubstr(bad.fragment));
  }
  JobRequest under_file = Small();
  under_file.output_dir = dir_.File("a-file/frames");
  EXPECT_THAT(std::string(jobs_->Submit(under_file).status().message()),
              HasSubstr("is not a writable directory"));
  // A scene with an unknown field and one with a missing asset.
  const std::string typo =
      dir_.Write("typo/scene.json",
                 R"({"camera": {"position": [0,0,1], "look_at": [0,0,0], "fov_y": 40, "zoom": 2},
      "materials": [{"name": "m", "type": "diffuse"}], "objects": [{"name": "o", "primitive": {"type": "sphere"}, "material": "m"}]})");
  JobRequest r = Small();
  r.scene_path = typo;
  EXPECT_THAT(std::string(jobs_->Submit(r).status().message()),
              HasSubstr("camera.zoom: unknown key"));
  const std::string missing = dir_.Write(
      "missing/scene.json", R"({"camera": {"position": [0,0,1], "look_at": [0,0,0], "fov_y": 40},
      "materials": [{"name": "m", "type": "diffuse"}], "objects": [{"name": "o", "mesh": "gone.obj", "material": "m"}]})");
  r.scene_path = missing;
  EXPECT_TRUE(absl::IsNotFound(jobs_->Submit(r).status()));
  EXPECT_TRUE(store_->ListJobs(100, std::nullopt)->empty());
}

TEST_F(JobManagerTest, AScenesOwnNameIsBoundedLikeARequestedOne) {
  JobRequest r = Small();
  r.scene_path =
      dir_.Write("named/scene.json",
                 R"({"name": ")" + std::string(4 << 20, 'n') +
                     R"(", "camera": {"position": [0,0,3], "look_at": [0,0,0], "fov_y": 40},
      "materials": [{"name": "m", "type": "diffuse"}],
      "objects": [{"name": "o", "primitive": {"type": "sphere"}, "material": "m"}]})");
  const absl::StatusOr<JobSnapshot> refused = jobs_->Submit(r);
  EXPECT_TRUE(absl::IsInvalidArgument(refused.status())) << refused.status();
  EXPECT_THAT(std::string(refused.status().message()),
              HasSubstr("the scene's name has 4194304 bytes"));
  r.name = "shot 12";  // a requested name replaces it
  EXPECT_TRUE(jobs_->Submit(r).ok());
}

TEST_F(JobManagerTest, AJobWhoseClientGaveUpDuringValidationIsNotStored) {
  const absl::StatusOr<JobSnapshot> r = jobs_->Submit(Small(), [] { return true; });
  EXPECT_TRUE(absl::IsCancelled(r.status())) << r.status();
  EXPECT_TRUE(store_->ListJobs(100, std::nullopt)->empty());
  EXPECT_TRUE(jobs_->Submit(Small(), [] { return false; }).ok());
}

TEST_F(JobManagerTest, AFailingFrameFailsTheJobAndTheManagerKeepsServing) {
  // Keep the worker busy, queue a job, then make its output directory unusable.
  auto blocker = jobs_->Submit(Big());
  JobRequest r = Small();
  r.output_dir = dir_.File("out");
  auto doomed = jobs_->Submit(r);
  ASSERT_TRUE(blocker.ok() && doomed.ok());
  dir_.Write("out", "now a file, not a directory");
  ASSERT_TRUE(jobs_->Cancel(blocker->job.id).ok());
  const JobSnapshot failed = WaitForEnd(doomed->job.id);
  EXPECT_EQ(failed.job.state, db::JobState::kFailed);
  EXPECT_THAT(failed.job.error, HasSubstr("frame 1: "));
  EXPECT_EQ(failed.frames[0].state, db::FrameState::kFailed);
  auto next = jobs_->Submit(Small());
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(WaitForEnd(next->job.id).job.state, db::JobState::kSucceeded);
}

TEST_F(JobManagerTest, ShutdownStopsAFrameInALongPassAfterTheGracePeriod) {
  // One pass of every sample of a slow scene: no pass boundary to stop at for hours.
  config_.checkpoint.samples_per_pass = 1 << 20;
  config_.shutdown_grace_seconds = 1;
  config_.limits.max_samples_per_pixel = 1 << 20;
  Restart();
  JobRequest r = Small("tests/hostile/expensive.json");
  r.width = r.height = 64;
  r.samples_per_pixel = 1 << 16;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok()) << job.status();
  // Rendering (no tile of it finishes for hours).
  ASSERT_TRUE(jobs_
                  ->Watch(
                      job->job.id, [](const JobSnapshot& s) { return !s.live.has_value(); },
                      [] { return false; })
                  .ok());
  jobs_->Shutdown();  // returns once the frame has stopped
  auto stopped = jobs_->Get(job->job.id);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->job.state, db::JobState::kQueued);  // requeued, not cancelled
  EXPECT_EQ(stopped->frames[0].state, db::FrameState::kPending);
}

TEST_F(JobManagerTest, CancelsQueuedAndRunningJobs) {
  auto running = jobs_->Submit(Big());
  auto queued = jobs_->Submit(Small());
  ASSERT_TRUE(running.ok() && queued.ok());
  auto cancelled_queued = jobs_->Cancel(queued->job.id);
  ASSERT_TRUE(cancelled_queued.ok()) << cancelled_queued.status();
  EXPECT_EQ(cancelled_queued->job.state, db::JobState::kCancelled);
  EXPECT_EQ(cancelled_queued->frames[0].state, db::FrameState::kCancelled);
  // Wait until the big job renders, then cancel it mid-frame.
  ASSERT_TRUE(jobs_
                  ->Watch(
                      running->job.id,
                      [](const JobSnapshot& s) { return !(s.live && s.live->tiles_done > 0); },
                      [] { return false; })
                  .ok());
  auto cancelled = jobs_->Cancel(running->job.id);
  ASSERT_TRUE(cancelled.ok());
  EXPECT_EQ(cancelled->job.state, db::JobState::kCancelled);
  EXPECT_EQ(cancelled->frames[0].state, db::FrameState::kCancelled);
  EXPECT_TRUE(absl::IsFailedPrecondition(jobs_->Cancel(running->job.id).status()));
  EXPECT_TRUE(absl::IsNotFound(jobs_->Cancel("nope").status()));
  // The node still renders.
  auto next = jobs_->Submit(Small());
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(WaitForEnd(next->job.id).job.state, db::JobState::kSucceeded);
}

TEST_F(JobManagerTest, ShutdownFinishesASinglePassFrameAndRequeuesTheRest) {
  JobRequest r = Small("scenes/animated/scene.json");
  r.width = r.height = 96;
  r.samples_per_pixel = 16;
  r.frame_start = 1;
  r.frame_end = 6;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok());
  ASSERT_TRUE(
      jobs_
          ->Watch(
              job->job.id, [](const JobSnapshot& s) { return !s.live; }, [] { return false; })
          .ok());
  jobs_->Shutdown();
  EXPECT_TRUE(absl::IsUnavailable(jobs_->Submit(Small()).status()));
  auto after = jobs_->Get(job->job.id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->job.state, db::JobState::kQueued);
  int done = 0;
  for (const auto& f : after->frames) {
    EXPECT_NE(f.state, db::FrameState::kRunning);
    done += f.state == db::FrameState::kDone;
  }
  EXPECT_GE(done, 1);  // the frame in flight was finished, not dropped
  EXPECT_LT(done, 6);
}

TEST_F(JobManagerTest, HigherPriorityRunsFirstAndTheQueueIsBounded) {
  auto blocker = jobs_->Submit(Big());
  ASSERT_TRUE(blocker.ok());
  ASSERT_TRUE(
      jobs_
          ->Watch(
              blocker->job.id, [](const JobSnapshot& s) { return !s.live; }, [] { return false; })
          .ok());
  JobRequest low = Small();
  low.priority = -5;
  JobRequest high = Small();
  high.priority = 7;
  high.deadline = 2e9;
  auto first = jobs_->Submit(low);
  auto second = jobs_->Submit(high);
  auto third = jobs_->Submit(Small());
  ASSERT_TRUE(first.ok() && second.ok() && third.ok());
  EXPECT_EQ(second->job.deadline, 2e9);
  // Three waiting: the fourth is refused and nothing is stored.
  const absl::StatusOr<JobSnapshot> refused = jobs_->Submit(Small());
  EXPECT_TRUE(absl::IsResourceExhausted(refused.status())) << refused.status();
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("queue is full"));
  EXPECT_EQ(store_->ListJobs(100, std::nullopt)->size(), 4u);
  JobRequest bad = Small();
  bad.priority = 5000;
  EXPECT_TRUE(absl::IsInvalidArgument(jobs_->Submit(bad).status()));
  const std::vector<db::JobRecord> order = *store_->QueuedJobs();
  ASSERT_EQ(order.size(), 3u);
  EXPECT_EQ(order[0].id, second->job.id);  // priority 7
  EXPECT_EQ(order[1].id, third->job.id);   // priority 0
  EXPECT_EQ(order[2].id, first->job.id);   // priority -5
  ASSERT_TRUE(jobs_->Cancel(blocker->job.id).ok());
  const JobSnapshot high_done = WaitForEnd(second->job.id);
  const JobSnapshot low_done = WaitForEnd(first->job.id);
  EXPECT_LT(high_done.job.finished_at, low_done.job.started_at);
}

TEST_F(JobManagerTest, StatusReportsQueueAndRunningJob) {
  auto first = jobs_->Submit(Big());
  auto second = jobs_->Submit(Small());
  ASSERT_TRUE(first.ok() && second.ok());
  ASSERT_TRUE(
      jobs_
          ->Watch(
              first->job.id, [](const JobSnapshot& s) { return !s.live; }, [] { return false; })
          .ok());
  const NodeSnapshot status = jobs_->Status();
  EXPECT_EQ(status.running_job_id, first->job.id);
  EXPECT_EQ(status.queue_length, 1);
  EXPECT_FALSE(status.draining);
  auto snap = jobs_->Get(first->job.id);
  ASSERT_TRUE(snap.ok());
  EXPECT_EQ(snap->job.state, db::JobState::kRunning);
  ASSERT_TRUE(jobs_->Cancel(first->job.id).ok());
  EXPECT_EQ(WaitForEnd(second->job.id).job.state, db::JobState::kSucceeded);
}

// Pixels of a finished frame's beauty EXR.
std::vector<float> BeautyPixels(const db::FrameRecord& frame) {
  absl::StatusOr<renderer::DecodedImage> image = renderer::ReadImage(frame.beauty_exr);
  EXPECT_TRUE(image.ok()) << image.status();
  return image.ok() ? image->pixels : std::vector<float>{};
}

TEST_F(JobManagerTest, ARestartContinuesTheFrameFromItsCheckpointToTheSameImage) {
  config_.checkpoint.samples_per_pass = 2;
  config_.checkpoint.pass_seconds = 0;  // every pass 2 samples
  Restart();
  JobRequest r = Small();
  r.width = r.height = 128;
  r.samples_per_pixel = 48;
  r.seed = 11;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok()) << job.status();
  WaitForTiles(job->job.id);
  jobs_->Shutdown();  // checkpoints at the next pass
  const std::string checkpoint = dir_.File("state/checkpoints/" + job->job.id + "." +
                                           std::to_string(job->job.frame_start) + ".ckpt");
  ASSERT_TRUE(std::filesystem::exists(checkpoint));
  auto stopped = jobs_->Get(job->job.id);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->job.state, db::JobState::kQueued);
  EXPECT_EQ(stopped->frames[0].state, db::FrameState::kPending);

  Restart();
  const JobSnapshot resumed = WaitForEnd(job->job.id);
  ASSERT_EQ(resumed.job.state, db::JobState::kSucceeded) << resumed.job.error;
  EXPECT_FALSE(std::filesystem::exists(checkpoint));  // removed once the frame is done
  EXPECT_EQ(resumed.frames[0].samples, 128 * 128 * 48);

  // The same job rendered without interruption gives the same pixels, bit for bit.
  auto again = jobs_->Submit(r);
  ASSERT_TRUE(again.ok());
  const JobSnapshot whole = WaitForEnd(again->job.id);
  ASSERT_EQ(whole.job.state, db::JobState::kSucceeded);
  const std::vector<float> a = BeautyPixels(resumed.frames[0]);
  const std::vector<float> b = BeautyPixels(whole.frames[0]);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_FALSE(a.empty());
  EXPECT_TRUE(a == b) << "resumed frame differs from the uninterrupted one";
}

TEST_F(JobManagerTest, ACorruptCheckpointIsIgnoredAndTheFrameStartsOver) {
  JobRequest r = Small();
  r.seed = 3;
  // A drained node refuses work; one with every core locked queues it without running it, so
  // its checkpoint can be damaged before it starts.
  jobs_->Drain(DrainMode::kLazy);
  EXPECT_TRUE(absl::IsUnavailable(jobs_->Submit(r).status()));
  jobs_->Resume();
  ASSERT_TRUE(jobs_->LockCores(-1).ok());
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok());
  dir_.Write("state/checkpoints/" + job->job.id + ".1.ckpt", "RNCKPT01 torn");
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(jobs_->Get(job->job.id)->job.state, db::JobState::kQueued);
  ASSERT_TRUE(jobs_->UnlockCores(-1).ok());
  const JobSnapshot done = WaitForEnd(job->job.id);
  ASSERT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
  EXPECT_FALSE(std::filesystem::exists(dir_.File("state/checkpoints/" + job->job.id + ".1.ckpt")));
}

TEST_F(JobManagerTest, ImmediateDrainCheckpointsAndResumeFinishes) {
  config_.checkpoint.samples_per_pass = 2;
  config_.checkpoint.pass_seconds = 0;
  Restart();
  JobRequest r = Small();
  r.width = r.height = 128;
  r.samples_per_pixel = 64;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok());
  WaitForTiles(job->job.id);
  NodeSnapshot node = jobs_->Drain(DrainMode::kImmediate);
  EXPECT_TRUE(node.draining);
  EXPECT_TRUE(absl::IsUnavailable(jobs_->Submit(Small()).status()));
  // The frame stops at its next pass: the node becomes drained with the job requeued.
  for (int i = 0; i < 500 && jobs_->Status().state != NodeState::kDrained; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  node = jobs_->Status();
  EXPECT_EQ(node.state, NodeState::kDrained);
  EXPECT_TRUE(node.running_job_id.empty());
  auto parked = jobs_->Get(job->job.id);
  ASSERT_TRUE(parked.ok());
  EXPECT_EQ(parked->job.state, db::JobState::kQueued);
  EXPECT_EQ(parked->frames[0].state, db::FrameState::kPending);

  // The drain survives a restart.
  Restart();
  EXPECT_EQ(jobs_->Status().state, NodeState::kDrained);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(jobs_->Get(job->job.id)->job.state, db::JobState::kQueued);

  EXPECT_EQ(jobs_->Resume().state, NodeState::kUp);
  const JobSnapshot done = WaitForEnd(job->job.id);
  EXPECT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
}

TEST_F(JobManagerTest, LazyDrainFinishesTheRunningFrame) {
  JobRequest r = Small("scenes/animated/scene.json");
  r.width = r.height = 64;
  r.samples_per_pixel = 32;
  r.frame_start = 1;
  r.frame_end = 4;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok());
  WaitForTiles(job->job.id);
  EXPECT_EQ(jobs_->Drain(DrainMode::kLazy).state, NodeState::kDraining);
  for (int i = 0; i < 1000 && jobs_->Status().state != NodeState::kDrained; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(jobs_->Status().state, NodeState::kDrained);
  auto parked = jobs_->Get(job->job.id);
  ASSERT_TRUE(parked.ok());
  EXPECT_EQ(parked->job.state, db::JobState::kQueued);
  int done = 0;
  for (const auto& f : parked->frames) {
    EXPECT_TRUE(f.state == db::FrameState::kDone || f.state == db::FrameState::kPending);
    done += f.state == db::FrameState::kDone;
  }
  EXPECT_GE(done, 1);  // the frame in flight was finished
  EXPECT_LT(done, 4);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("state/checkpoints")) &&
               !std::filesystem::is_empty(dir_.File("state/checkpoints")));
  jobs_->Resume();
  EXPECT_EQ(WaitForEnd(job->job.id).job.state, db::JobState::kSucceeded);
}

TEST_F(JobManagerTest, LockedCoresAreCountedPersistedAndAllLockedPausesWork) {
  EXPECT_EQ(jobs_->Status().cores_total, 2);
  EXPECT_TRUE(absl::IsInvalidArgument(jobs_->LockCores(0).status()));
  EXPECT_TRUE(absl::IsInvalidArgument(jobs_->UnlockCores(0).status()));
  auto one = jobs_->LockCores(1);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->cores_locked, 1);
  EXPECT_EQ(jobs_->LockCores(5)->cores_locked, 2);  // clamped to the cores there are
  EXPECT_EQ(jobs_->UnlockCores(1)->cores_locked, 1);
  Restart();
  EXPECT_EQ(jobs_->Status().cores_locked, 1);  // survives a restart

  // One free core: a frame renders on one thread.
  JobRequest r = Small();
  r.width = r.height = 128;
  r.samples_per_pixel = 64;
  auto job = jobs_->Submit(r);
  ASSERT_TRUE(job.ok());
  WaitForTiles(job->job.id);
  EXPECT_EQ(jobs_->Status().cores_in_use, 1);
  // Every core locked: the running frame stops at its next pass and nothing starts.
  EXPECT_EQ(jobs_->LockCores(-1)->cores_locked, 2);
  for (int i = 0; i < 1000 && !jobs_->Status().running_job_id.empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(jobs_->Status().running_job_id.empty());
  EXPECT_EQ(jobs_->Get(job->job.id)->job.state, db::JobState::kQueued);
  EXPECT_TRUE(jobs_->Submit(Small()).ok());  // locked cores still accept work
  EXPECT_EQ(jobs_->UnlockCores(-1)->cores_locked, 0);
  EXPECT_EQ(WaitForEnd(job->job.id).job.state, db::JobState::kSucceeded);
}

TEST_F(JobManagerTest, JobsBeyondTheirMemoryLimitAreRefused) {
  config_.limits.max_job_memory_mb = 64;
  Restart();
  JobRequest r = Small();
  r.width = r.height = 512;  // 512x512 x ~100 B/pixel + overhead: under 64 MiB
  EXPECT_TRUE(jobs_->Submit(r).ok());
  r.memory_limit_bytes = int64_t{24} << 20;  // the job's own limit, below the estimate
  absl::Status low = jobs_->Submit(r).status();
  EXPECT_TRUE(absl::IsResourceExhausted(low)) << low;
  EXPECT_THAT(std::string(low.message()), HasSubstr("512x512"));
  EXPECT_THAT(std::string(low.message()), HasSubstr("limit is 24 MiB"));
  r.memory_limit_bytes = int64_t{100} << 20;  // above the node's limit
  absl::Status high = jobs_->Submit(r).status();
  EXPECT_TRUE(absl::IsResourceExhausted(high)) << high;
  EXPECT_THAT(std::string(high.message()), HasSubstr("64 MiB"));
  r.memory_limit_bytes = -1;
  EXPECT_TRUE(absl::IsInvalidArgument(jobs_->Submit(r).status()));
}

TEST(MemoryWatchdogTest, TripsOnGrowthBeyondTheLimitAndRemembersThePeak) {
  int64_t rss = 1000;
  MemoryWatchdog watchdog(
      500, [&] { return rss; }, std::chrono::microseconds(0));
  EXPECT_FALSE(watchdog.Check());
  rss = 1400;  // +400
  EXPECT_FALSE(watchdog.Check());
  EXPECT_EQ(watchdog.peak_growth(), 400);
  rss = 1600;  // +600 > 500
  EXPECT_TRUE(watchdog.Check());
  rss = 1000;
  EXPECT_TRUE(watchdog.Check());  // stays tripped
  EXPECT_EQ(watchdog.peak_growth(), 600);
  MemoryWatchdog unlimited(
      0, [&] { return rss * 1000; }, std::chrono::microseconds(0));
  EXPECT_FALSE(unlimited.Check());
}

TEST_F(JobManagerTest, AFullDiskFailsTheFrameCleanlyAndTheNodeKeepsServing) {
  JobRequest r = Small();
  r.width = r.height = 512;  // a beauty EXR of several MiB
  r.samples_per_pixel = 1;
  r.output_dir = dir_.File("full");
  JobSnapshot failed;
  {
    testing::ScopedFileSizeLimit limit(int64_t{1} << 20);  // writes beyond 1 MiB fail (EFBIG)
    auto job = jobs_->Submit(r);
    ASSERT_TRUE(job.ok()) << job.status();
    failed = WaitForEnd(job->job.id);
  }
  EXPECT_EQ(failed.job.state, db::JobState::kFailed);
  EXPECT_THAT(failed.job.error, HasSubstr("frame 1"));
  // Nothing half-written under a final name, no temporaries left.
  for (const auto& e : std::filesystem::directory_iterator(dir_.File("full"))) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << name;
    EXPECT_TRUE(renderer::ReadImage(e.path().string()).ok()) << name << " is corrupt";
  }
  // With space again the node renders.
  r.width = r.height = 24;
  auto next = jobs_->Submit(r);
  ASSERT_TRUE(next.ok()) << next.status();
  EXPECT_EQ(WaitForEnd(next->job.id).job.state, db::JobState::kSucceeded);
}

}  // namespace
}  // namespace rendernode::server
