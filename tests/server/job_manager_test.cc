// The job manager against a real store and renderer (in-process, no RPC).
#include "server/job_manager.h"

#include <filesystem>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "db/sqlite_job_store.h"
#include "renderer/resource_manager.h"
#include "tests/test_util.h"

namespace rendernode::server {
namespace {

using ::testing::HasSubstr;

class JobManagerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    store_ = *db::SqliteJobStore::Open(dir_.File("rendernode.db"));
    NodeConfig config;
    config.state_dir = dir_.path().string();
    config.limits.max_samples_per_pixel = 256;
    config.limits.max_frames_per_job = 10;
    config.limits.max_width = 512;
    config.limits.max_height = 512;
    config.limits.max_queue_length = 3;
    jobs_ = std::make_unique<JobManager>(*store_, resources_, config);
    ASSERT_TRUE(jobs_->Start().ok());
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

  // Follows the job to its end through Watch and returns its last snapshot.
  JobSnapshot WaitForEnd(const std::string& id) {
    JobSnapshot last;
    const absl::Status s = jobs_->Watch(
        id,
        [&](const JobSnapshot& snap) {
          last = snap;
          return true;
        },
        [] { return false; });
    EXPECT_TRUE(s.ok()) << s;
    return last;
  }

  testing::TempDir dir_;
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
              HasSubstr(dir_.path().string() + "/outputs/" + done.job.id));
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

TEST_F(JobManagerTest, DrainFinishesTheRunningFrameAndRequeuesTheRest) {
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
  jobs_->Drain();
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

}  // namespace
}  // namespace rendernode::server
