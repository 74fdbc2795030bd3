// Idle-time trials through the real daemon and CLI: opt-in twice, trials and decisions after a
// finished job, pre-emption by a submitted job, trials never visible as jobs, denial.
#include <chrono>
#include <regex>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"

namespace rendernode::testing {
namespace {

using ::testing::HasSubstr;

class IdleTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = dir_.Write("node.toml",
                         "threads = 2\n[idle]\nenabled = true\nmin_idle_seconds = 0\n"
                         "frames_per_choice = 2\n");
    daemon_ = std::make_unique<DaemonProcess>(dir_.File("state"),
                                              std::vector<std::string>{"--config", config_});
    ASSERT_TRUE(daemon_->Start()) << daemon_->log();
  }
  int Cli(const std::string& args, std::string* out) {
    return RunCommand(
        std::string(RENDERNODE_CLI_PATH) + " --node " + daemon_->address() + " " + args, out);
  }
  // Polls `rendernode <command>` until its output matches `pattern` (`seconds` at most).
  bool WaitFor(const std::string& command, const std::string& pattern, int seconds) {
    std::string out;
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(seconds);
    while (std::chrono::steady_clock::now() < until) {
      if (Cli(command, &out) == 0 && std::regex_search(out, std::regex(pattern))) {
        return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ADD_FAILURE() << command << " never matched " << pattern << "; last output: " << out;
    return false;
  }

  TempDir dir_;
  std::string config_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(IdleTest, FinishedFramesAreTestedInIdleTimeAndJobsPreemptTheTrials) {
  std::string out;
  const std::string scene = SourcePath("scenes/cornell-box/scene.json");
  ASSERT_EQ(Cli("idle status", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("idle tests on"));
  // A job without allow_idle_tests is never tested.
  ASSERT_EQ(Cli("render " + scene + " --spp 4 --resolution 32x32", &out), 0) << out;
  std::this_thread::sleep_for(std::chrono::seconds(3));
  ASSERT_EQ(Cli("trials", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("no trials"));

  // With it: a reference, then technique swaps and sample searches on its frames.
  ASSERT_EQ(
      Cli("render " + scene + " --spp 4 --resolution 32x32 --frames 1-2 --allow-idle-tests", &out),
      0)
      << out;
  // Trials run at SCHED_IDLE: on a machine busy with anything else they barely run, so the
  // waits are generous (they end as soon as the trials are there).
  ASSERT_TRUE(WaitFor("trials", R"(technique +floor +path -> irradiance_cache)", 300));
  ASSERT_TRUE(WaitFor("trials", R"(samples +frame 1 +4 -> [0-9]+ \(walk\))", 300));
  EXPECT_THAT(daemon_->log(), HasSubstr("reference for cornell-box frame"));
  ASSERT_EQ(Cli("trials", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("(closed_form)"));
  ASSERT_EQ(Cli("decisions " + scene, &out), 0) << out;
  EXPECT_TRUE(std::regex_search(out, std::regex(R"(floor +technique +path -> )"))) << out;
  EXPECT_TRUE(std::regex_search(out, std::regex(R"((recommended|rejected) \(tau 0.05\))"))) << out;
  EXPECT_THAT(out, HasSubstr("frames"));
  // Trials are not jobs.
  ASSERT_EQ(Cli("jobs", &out), 0) << out;
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 3) << out;  // a header and two jobs

  // A job submitted while trials run pre-empts them, and renders.
  ASSERT_EQ(Cli("render " + scene +
                    " --spp 2 --resolution 160x160 --frames 1-3 "
                    "--allow-idle-tests --detach",
                &out),
            0)
      << out;
  ASSERT_TRUE(WaitFor("idle status", "testing", 120));
  ASSERT_EQ(Cli("render " + scene + " --spp 1 --resolution 16x16", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("succeeded"));
  ASSERT_TRUE(WaitFor("idle status", R"(pre-empted [1-9][0-9]* times: latency p50)", 30));
  ASSERT_EQ(Cli("idle status", &out), 0) << out;
  std::printf("%s", out.c_str());  // the measured pre-emption latency, for the log

  // A job that cannot meet its deadline says so per frame (`rendernode job`).
  const double soon =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count() +
      0.01;
  ASSERT_EQ(Cli("render " + scene + " --spp 4 --resolution 32x32 --max-error 0.05 --deadline " +
                    std::to_string(soon),
                &out),
            0)
      << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("job ([0-9a-f]+) succeeded"))) << out;
  ASSERT_EQ(Cli("job " + m[1].str(), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("(max error 0.05)"));
  EXPECT_THAT(out, HasSubstr("deadline: cannot be met even with"));

  // Turned off, nothing runs; a denied scene's planned trials go.
  ASSERT_EQ(Cli("idle deny " + scene, &out), 0) << out;
  ASSERT_EQ(Cli("idle off", &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("idle tests off: off"));
  EXPECT_EQ(Cli("idle allow " + dir_.File("missing.json"), &out), 2) << out;
  EXPECT_THAT(out, HasSubstr("scene file not found"));
  EXPECT_EQ(Cli("idle on " + scene, &out), 2) << out;
}

}  // namespace
}  // namespace rendernode::testing
