// The scheduler (JobManager) with a fake frame pipeline that renders nothing: which frames run,
// in which order, and what a frame's outcome does to its job, without the cost of rendering.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "db/sqlite_job_store.h"
#include "renderer/io/resource_manager.h"
#include "server/jobs/job_manager.h"
#include "tests/server/job_test_util.h"
#include "tests/test_util.h"

namespace rendernode::server {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

// Completes frames as told: DONE unless an outcome is set for the frame number. Optionally
// holds a frame until released, to look at the node while it "renders".
class FakePipeline final : public FramePipeline {
 public:
  explicit FakePipeline(db::JobStore& store) : store_(store) {}

  db::FrameRecord Run(const FrameTask& task, FrameHost& host) override {
    db::FrameRecord frame = task.frame;
    host.ReportLive(LiveFrame{frame.frame, 0, 4, 0, 16});
    {
      std::unique_lock lock(mu_);
      runs_.push_back(frame.frame);
      if (frame.frame == hold_frame_) {
        held_ = true;
        changed_.notify_all();
        changed_.wait(lock, [&] { return !held_; });
      }
      const auto it = outcomes_.find(frame.frame);
      frame.state = it == outcomes_.end() ? db::FrameState::kDone : it->second;
      if (frame.frame == pend_once_) {
        pend_once_ = -1;
        frame.state = db::FrameState::kPending;
      }
    }
    host.ReportLive(LiveFrame{frame.frame, 4, 4, 16, 16});
    frame.error = frame.state == db::FrameState::kFailed ? "the fake failed it" : "";
    frame.samples = 16;
    frame.rays = 32;
    frame.render_seconds = 0.5;
    EXPECT_TRUE(store_.UpdateFrame(frame).ok());
    host.Changed();
    return frame;
  }

  void SetOutcome(int frame, db::FrameState state) {
    std::lock_guard lock(mu_);
    outcomes_[frame] = state;
  }
  void PendOnce(int frame) {
    std::lock_guard lock(mu_);
    pend_once_ = frame;
  }
  void Hold(int frame) {
    std::lock_guard lock(mu_);
    hold_frame_ = frame;
  }
  void WaitUntilHeld() {
    std::unique_lock lock(mu_);
    changed_.wait(lock, [&] { return held_; });
  }
  void Release() {
    std::lock_guard lock(mu_);
    hold_frame_ = -1;
    held_ = false;
    changed_.notify_all();
  }
  std::vector<int> runs() {
    std::lock_guard lock(mu_);
    return runs_;
  }

 private:
  db::JobStore& store_;
  std::mutex mu_;
  std::condition_variable changed_;
  std::map<int, db::FrameState> outcomes_;
  std::vector<int> runs_;
  int pend_once_ = -1;
  int hold_frame_ = -1;
  bool held_ = false;
};

class SchedulerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    store_ = *db::SqliteJobStore::Open(dir_.File("rendernode.db"));
    config_.state_dir = dir_.File("state");
    config_.limits.max_frames_per_job = 100;
    config_.render_threads = 4;
    auto pipeline = std::make_unique<FakePipeline>(*store_);
    pipeline_ = pipeline.get();
    jobs_ = std::make_unique<JobManager>(*store_, resources_, config_, std::move(pipeline));
    ASSERT_TRUE(jobs_->Start().ok());
  }
  void TearDown() override {
    pipeline_->Release();
    jobs_.reset();
  }

  JobRequest Frames(int first, int last) {
    JobRequest r;
    r.scene_path = testing::SourcePath("scenes/cornell-box/scene.json");
    r.frame_start = first;
    r.frame_end = last;
    r.width = r.height = 16;
    r.samples_per_pixel = 1;
    return r;
  }
  std::string Submit(const JobRequest& r) {
    absl::StatusOr<JobSnapshot> s = jobs_->Submit(r);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? s->job.id : "";
  }
  JobSnapshot WaitForEnd(const std::string& id) { return testing::WaitForEnd(*jobs_, id); }
  // The worker lets go of a job just after storing its end: poll (bounded) for the node's state.
  NodeState WaitForNodeState(NodeState wanted) {
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    NodeState state = jobs_->Status().state;
    while (state != wanted && std::chrono::steady_clock::now() < give_up) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
      state = jobs_->Status().state;
    }
    return state;
  }

  testing::TempDir dir_;
  NodeConfig config_;
  std::unique_ptr<db::SqliteJobStore> store_;
  renderer::ResourceManager resources_;
  FakePipeline* pipeline_ = nullptr;
  std::unique_ptr<JobManager> jobs_;
};

TEST_F(SchedulerTest, RunsEveryFrameOnceInOrderAndCountsThem) {
  const JobSnapshot done = WaitForEnd(Submit(Frames(3, 6)));
  EXPECT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
  EXPECT_THAT(pipeline_->runs(), ElementsAre(3, 4, 5, 6));
  EXPECT_EQ(done.frames_done, 4);
  const RenderTotals totals = jobs_->Totals();
  EXPECT_EQ(totals.frames_done, 4);
  EXPECT_EQ(totals.rays, 4 * 32);
  EXPECT_EQ(totals.frames_failed, 0);
}

TEST_F(SchedulerTest, AFailedFrameFailsItsJobAndCancelsTheFramesAfterIt) {
  pipeline_->SetOutcome(2, db::FrameState::kFailed);
  const JobSnapshot done = WaitForEnd(Submit(Frames(1, 4)));
  EXPECT_EQ(done.job.state, db::JobState::kFailed);
  EXPECT_THAT(done.job.error, HasSubstr("frame 2: the fake failed it"));
  EXPECT_THAT(pipeline_->runs(), ElementsAre(1, 2));
  ASSERT_EQ(done.frames.size(), 4u);
  EXPECT_EQ(done.frames[0].state, db::FrameState::kDone);
  EXPECT_EQ(done.frames[2].state, db::FrameState::kCancelled);
  EXPECT_EQ(done.frames[3].state, db::FrameState::kCancelled);
  EXPECT_EQ(jobs_->Totals().frames_failed, 1);
}

TEST_F(SchedulerTest, AFrameStoppedAtAPassRunsAgainWithoutRepeatingFinishedFrames) {
  pipeline_->PendOnce(2);
  const JobSnapshot done = WaitForEnd(Submit(Frames(1, 3)));
  EXPECT_EQ(done.job.state, db::JobState::kSucceeded) << done.job.error;
  // Frame 2 stopped (as for a drain) and its job went back to the queue; frame 1 was not
  // rendered twice.
  EXPECT_THAT(pipeline_->runs(), ElementsAre(1, 2, 2, 3));
}

TEST_F(SchedulerTest, JobsRunByPriorityAndADrainHoldsTheQueue) {
  pipeline_->Hold(1);
  const std::string first = Submit(Frames(1, 1));
  pipeline_->WaitUntilHeld();
  JobRequest low = Frames(10, 10);
  low.priority = -5;
  JobRequest high = Frames(20, 20);
  high.priority = 5;
  const std::string low_id = Submit(low);
  const std::string high_id = Submit(high);
  const NodeSnapshot draining = jobs_->Drain(DrainMode::kLazy);
  EXPECT_EQ(draining.state, NodeState::kDraining);
  EXPECT_EQ(draining.running_job_id, first);
  pipeline_->Release();
  EXPECT_EQ(WaitForEnd(first).job.state, db::JobState::kSucceeded);
  // Drained: the queue waits, in the store, for Resume.
  EXPECT_EQ(WaitForNodeState(NodeState::kDrained), NodeState::kDrained);
  EXPECT_EQ(jobs_->Get(high_id)->job.state, db::JobState::kQueued);
  jobs_->Resume();
  EXPECT_EQ(WaitForEnd(high_id).job.state, db::JobState::kSucceeded);
  EXPECT_EQ(WaitForEnd(low_id).job.state, db::JobState::kSucceeded);
  EXPECT_THAT(pipeline_->runs(), ElementsAre(1, 20, 10));
}

TEST_F(SchedulerTest, LiveProgressAndCoresReachTheNodeStatus) {
  pipeline_->Hold(7);
  const std::string id = Submit(Frames(7, 7));
  pipeline_->WaitUntilHeld();
  const absl::StatusOr<JobSnapshot> running = jobs_->Get(id);
  ASSERT_TRUE(running.ok());
  ASSERT_TRUE(running->live.has_value());
  EXPECT_EQ(running->live->frame, 7);
  EXPECT_EQ(running->live->tiles_total, 4);
  ASSERT_TRUE(jobs_->LockCores(3).ok());
  const NodeSnapshot status = jobs_->Status();
  EXPECT_EQ(status.cores_total, 4);
  EXPECT_EQ(status.cores_locked, 3);
  EXPECT_EQ(status.running_job_id, id);
  pipeline_->Release();
  EXPECT_EQ(WaitForEnd(id).job.state, db::JobState::kSucceeded);
}

}  // namespace
}  // namespace rendernode::server
