// Crash robustness: kill -9 the daemon at random moments (while jobs are being queued, while
// frames render and checkpoint, while the database is being written), restart it on the same
// state directory, and check at the end that no acknowledged job was lost, no job appears
// twice, no finished frame was rendered twice, and every finished frame's files are intact.
// Bounded in time: as many kill/restart rounds as fit in the budget.
#include <signal.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <regex>
#include <set>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include "renderer/io/image_io.h"
#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"

namespace rendernode::testing {
namespace {
namespace fs = std::filesystem;

constexpr auto kBudget = std::chrono::seconds(15);

v1::SubmitJobRequest CrashJob(int n) {
  v1::SubmitJobRequest r;
  r.set_scene_path(SourcePath("scenes/animated/scene.json"));
  r.set_frame_start(1 + n % 5);
  r.set_frame_end(2 + n % 5);
  r.set_width(48);
  r.set_height(32);
  r.set_samples_per_pixel(16 + 16 * (n % 3));
  r.set_has_seed(true);
  r.set_seed(static_cast<uint64_t>(n));
  r.set_name("crash-" + std::to_string(n));
  return r;
}

TEST(CrashTest, RandomKill9NeverLosesDuplicatesOrCorruptsWork) {
  TempDir dir;
  const std::string config =
      dir.Write("c.toml",
                "[checkpoint]\nsamples_per_pass = 2\npass_seconds = 0\ninterval_seconds = 0\n"
                // Kills land mid-frame on purpose: the crash-loop breaker must not fail jobs.
                "[limits]\nmax_frame_crashes = 1000\n");
  const std::string state = dir.File("state");
  std::mt19937 rng(20261213);
  std::set<std::string> acknowledged;
  int attempts = 0;
  int rounds = 0;
  const auto deadline = std::chrono::steady_clock::now() + kBudget;
  while (std::chrono::steady_clock::now() < deadline) {
    DaemonProcess daemon(state, {"--config", config});
    ASSERT_TRUE(daemon.Start()) << "round " << rounds << ":\n" << daemon.log();
    auto stub = daemon.Stub();
    std::atomic<bool> stop{false};
    std::thread submitter([&] {
      while (!stop) {
        grpc::ClientContext context;
        context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
        v1::SubmitJobResponse response;
        const int n = attempts++;
        if (stub->SubmitJob(&context, CrashJob(n), &response).ok()) {
          acknowledged.insert(response.job().id());
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(100 + n % 150));
      }
    });
    std::this_thread::sleep_for(
        std::chrono::milliseconds(std::uniform_int_distribution<int>(50, 1200)(rng)));
    const int status = daemon.Stop(SIGKILL);
    stop = true;
    submitter.join();
    ASSERT_TRUE(WIFSIGNALED(status)) << daemon.log();
    ++rounds;
  }

  // Let the last daemon finish everything.
  DaemonProcess daemon(state, {"--config", config});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  auto stub = daemon.Stub();
  v1::ListJobsResponse listed;
  for (int wait = 0; wait < 1200; ++wait) {
    grpc::ClientContext context;
    v1::ListJobsRequest request;
    request.set_page_size(10000);
    listed.Clear();
    ASSERT_TRUE(stub->ListJobs(&context, request, &listed).ok());
    bool all_ended = true;
    for (const v1::Job& job : listed.jobs()) {
      all_ended =
          all_ended && job.state() != v1::JOB_STATE_QUEUED && job.state() != v1::JOB_STATE_RUNNING;
    }
    if (all_ended) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::printf("crash test: %d kill -9 rounds, %d submits attempted, %zu acknowledged, %d stored\n",
              rounds, attempts, acknowledged.size(), listed.jobs_size());
  EXPECT_GE(rounds, 5);
  ASSERT_GT(acknowledged.size(), 0u);

  std::set<std::string> stored;
  int frames_checked = 0;
  for (const v1::Job& job : listed.jobs()) {
    EXPECT_TRUE(stored.insert(job.id()).second) << "job " << job.id() << " listed twice";
    EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.id() << ": " << job.error();
    // Each finished frame was reported done once (never rendered again after it was recorded).
    std::map<int, int> done_lines;
    std::ifstream log(state + "/logs/" + job.id() + ".log");
    const std::regex done(R"(frame (\d+) done in)");
    for (std::string line; std::getline(log, line);) {
      std::smatch m;
      if (std::regex_search(line, m, done)) {
        ++done_lines[std::stoi(m[1].str())];
      }
    }
    // Listings carry no frames: read the job whole.
    v1::Job whole;
    {
      grpc::ClientContext context;
      v1::GetJobRequest get;
      get.set_job_id(job.id());
      ASSERT_TRUE(stub->GetJob(&context, get, &whole).ok());
    }
    for (const v1::Frame& f : whole.frames()) {
      EXPECT_EQ(f.state(), v1::FRAME_STATE_DONE) << job.id() << " frame " << f.frame();
      EXPECT_LE(done_lines[f.frame()], 1) << job.id() << " frame " << f.frame() << " done twice";
      auto beauty = renderer::ReadImage(f.beauty_exr());
      ASSERT_TRUE(beauty.ok()) << beauty.status();
      EXPECT_EQ(beauty->width, 48);
      EXPECT_TRUE(renderer::ReadImage(f.aov_exr()).ok()) << f.aov_exr();
      EXPECT_TRUE(renderer::ReadImage(f.performance_exr()).ok()) << f.performance_exr();
      EXPECT_EQ(f.samples(), int64_t{48} * 32 * job.settings().samples_per_pixel());
      ++frames_checked;
    }
  }
  for (const std::string& id : acknowledged) {
    EXPECT_TRUE(stored.contains(id)) << "acknowledged job " << id << " was lost";
  }
  // Every stored job came from a submit attempt (none invented or doubled by recovery).
  EXPECT_LE(static_cast<int>(stored.size()), attempts);
  // Nothing half-written is left: no checkpoints of finished frames, no temporary files.
  std::error_code ec;
  for (auto it = fs::recursive_directory_iterator(state, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << it->path();
    EXPECT_NE(it->path().extension(), ".ckpt") << it->path();
  }
  std::printf("crash test: %d finished frames checked\n", frames_checked);
}

// The crash-loop breaker: a frame that was running each time the daemon died is not run a
// third time (limits.max_frame_crashes = 1 here); its job fails with the reason, and the job's
// log records every crash.
TEST(CrashTest, AFrameRunningAtEveryCrashFailsItsJobInsteadOfLooping) {
  TempDir dir;
  const std::string config = dir.Write("c.toml", "[limits]\nmax_frame_crashes = 1\n");
  const std::string state = dir.File("state");
  v1::SubmitJobRequest slow;
  slow.set_scene_path(SourcePath("tests/hostile/expensive.json"));
  std::string id;
  auto state_of = [&](v1::RenderNode::Stub& stub) {
    grpc::ClientContext context;
    v1::GetJobRequest get;
    get.set_job_id(id);
    v1::Job job;
    EXPECT_TRUE(stub.GetJob(&context, get, &job).ok());
    return job;
  };
  for (int crash = 0; crash < 2; ++crash) {
    DaemonProcess daemon(state, {"--config", config});
    ASSERT_TRUE(daemon.Start()) << daemon.log();
    auto stub = daemon.Stub();
    if (id.empty()) {
      grpc::ClientContext context;
      v1::SubmitJobResponse response;
      ASSERT_TRUE(stub->SubmitJob(&context, slow, &response).ok());
      id = response.job().id();
    }
    // Kill it once the frame is rendering.
    for (int i = 0; i < 600 && state_of(*stub).state() != v1::JOB_STATE_RUNNING; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_EQ(state_of(*stub).state(), v1::JOB_STATE_RUNNING) << daemon.log();
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    ASSERT_TRUE(WIFSIGNALED(daemon.Stop(SIGKILL)));
  }
  DaemonProcess daemon(state, {"--config", config});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  auto stub = daemon.Stub();
  const v1::Job job = state_of(*stub);
  EXPECT_EQ(job.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(job.error(), ::testing::HasSubstr("the daemon died 2 times while rendering frame 1"));
  EXPECT_THAT(daemon.log(), ::testing::HasSubstr("was running when the daemon died"));
  std::ifstream log(state + "/logs/" + id + ".log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_THAT(text, ::testing::HasSubstr("runs again (crash 1 of at most 1)"));
  EXPECT_THAT(text, ::testing::HasSubstr("failed: crashed 2 times"));
  daemon.Stop(SIGTERM);
}

}  // namespace
}  // namespace rendernode::testing
