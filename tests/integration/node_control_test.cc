// Capacity control and checkpoints through the real daemon and CLI: report, drain (lazy and
// immediate), resume, lock/unlock, and a frame that survives kill -9 through its checkpoint.
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <regex>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/image_io.h"
#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"

namespace rendernode::testing {
namespace {

using ::testing::HasSubstr;

class NodeControlTest : public ::testing::Test {
 protected:
  void SetUp() override {
    // Passes of 2 samples, a checkpoint at least every second.
    config_ = dir_.Write("node.toml",
                         "threads = 2\n[checkpoint]\nsamples_per_pass = 2\n"
                         "interval_seconds = 1\n");
    ASSERT_TRUE(StartDaemon()) << daemon_->log();
  }
  bool StartDaemon() {
    daemon_ = std::make_unique<DaemonProcess>(dir_.File("state"),
                                              std::vector<std::string>{"--config", config_});
    return daemon_->Start();
  }
  int Cli(const std::string& args, std::string* out) {
    return RunCommand(
        std::string(RENDERNODE_CLI_PATH) + " --node " + daemon_->address() + " " + args, out);
  }
  // Submits a detached render and returns its job id.
  std::string Submit(const std::string& args) {
    std::string out;
    EXPECT_EQ(Cli("render --detach " + args, &out), 0) << out;
    std::smatch m;
    EXPECT_TRUE(std::regex_search(out, m, std::regex("submitted job ([0-9a-f]+)"))) << out;
    return m.size() > 1 ? m[1].str() : "";
  }
  // Polls `rendernode --json <command>` until its output contains `needle` (10 s at most).
  bool WaitFor(const std::string& command, const std::string& needle) {
    std::string out;
    for (int i = 0; i < 200; ++i) {
      if (Cli("--json " + command, &out) == 0 && out.find(needle) != std::string::npos) {
        return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << command << " never showed " << needle << "; last output: " << out;
    return false;
  }

  TempDir dir_;
  std::string config_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(NodeControlTest, ReportDrainResumeLockAndUnlockFromTheCli) {
  std::string out;
  ASSERT_EQ(Cli("report", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr(": up, up "));
  EXPECT_THAT(out, HasSubstr("cores   2 total, 0 locked, 0 in use"));
  ASSERT_EQ(Cli("--json report", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("\"state\": \"NODE_STATE_UP\""));
  EXPECT_THAT(out, HasSubstr("\"memoryTotalBytes\""));
  EXPECT_THAT(out, HasSubstr("\"daemonRssBytes\""));

  ASSERT_EQ(Cli("lock 1", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("2 total, 1 locked"));
  ASSERT_EQ(Cli("lock all", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("2 total, 2 locked"));
  EXPECT_EQ(Cli("lock 0", &out), 2) << out;
  EXPECT_THAT(out, HasSubstr("expected a positive number or 'all'"));
  EXPECT_EQ(Cli("unlock lots", &out), 2) << out;
  ASSERT_EQ(Cli("unlock all", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("2 total, 0 locked"));

  // Immediate drain of a running frame: it checkpoints and the node is drained.
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  const std::string job = Submit(scene + " --spp 256 --resolution 128x128");
  ASSERT_TRUE(WaitFor("report", "\"runningJobId\": \"" + job + "\""));
  ASSERT_EQ(Cli("drain --immediate", &out), 0) << out;
  ASSERT_TRUE(WaitFor("report", "NODE_STATE_DRAINED"));
  ASSERT_EQ(Cli("--json job " + job, &out), 0);
  EXPECT_THAT(out, HasSubstr("JOB_STATE_QUEUED"));
  EXPECT_THAT(daemon_->log(), HasSubstr("checkpoint at"));
  EXPECT_EQ(Cli("render --detach " + scene + " --spp 1 --resolution 8x8", &out), 3);
  EXPECT_THAT(out, HasSubstr("drained"));

  ASSERT_EQ(Cli("resume", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr(": up, up "));
  ASSERT_EQ(Cli("watch " + job, &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("succeeded"));
  EXPECT_THAT(daemon_->log(), HasSubstr("resumes from its checkpoint"));
}

TEST_F(NodeControlTest, AFrameKilledMidwayResumesFromItsCheckpointToTheSameImage) {
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  const std::string args = scene + " --spp 400 --resolution 160x160 --seed 5 --subdivision fixed";
  const std::string job = Submit(args + " --out " + dir_.File("a"));
  // Wait for the first periodic checkpoint, then kill the daemon without warning.
  const std::string checkpoint = dir_.File("state/checkpoints/" + job + ".1.ckpt");
  for (int i = 0; i < 400 && !std::filesystem::exists(checkpoint); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  ASSERT_TRUE(std::filesystem::exists(checkpoint)) << daemon_->log();
  const int status = daemon_->Stop(SIGKILL);
  ASSERT_TRUE(WIFSIGNALED(status));

  ASSERT_TRUE(StartDaemon()) << daemon_->log();
  std::string out;
  ASSERT_EQ(Cli("watch " + job, &out), 0) << out << daemon_->log();
  EXPECT_THAT(daemon_->log(), HasSubstr("resumes from its checkpoint"));
  EXPECT_FALSE(std::filesystem::exists(checkpoint));

  // The same render without interruption, on the same node.
  ASSERT_EQ(Cli("render " + args + " --out " + dir_.File("b"), &out), 0) << out;
  auto a = renderer::ReadImage(dir_.File("a/cornell-box.0001.exr"));
  auto b = renderer::ReadImage(dir_.File("b/cornell-box.0001.exr"));
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->pixels.size(), b->pixels.size());
  EXPECT_TRUE(a->pixels == b->pixels) << "the resumed frame differs from the uninterrupted one";
}

}  // namespace
}  // namespace rendernode::testing
