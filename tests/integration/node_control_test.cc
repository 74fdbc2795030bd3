// Capacity control and checkpoints through the real daemon and CLI: report, drain (lazy and
// immediate), resume, lock/unlock, and a frame that survives kill -9 through its checkpoint.
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <regex>
#include <thread>

#include <arpa/inet.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include "renderer/io/image_io.h"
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
                         "threads = 2\n[checkpoint]\nsamples_per_pass = 2\npass_seconds = 0\n"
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

// One HTTP/1.1 request to 127.0.0.1:port; returns the whole response.
std::string HttpRequest(int port, const std::string& request) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string response;
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
    send(fd, request.data(), request.size(), MSG_NOSIGNAL);
    char buffer[4096];
    for (ssize_t n; (n = recv(fd, buffer, sizeof(buffer), 0)) > 0;) {
      response.append(buffer, static_cast<size_t>(n));
    }
  }
  close(fd);
  return response;
}

TEST(MetricsTest, ServesPrometheusTextWithRenderAndRpcCounters) {
  TempDir dir;
  const std::string config = dir.Write("m.toml", "[metrics]\nlisten = \"127.0.0.1:0\"\n");
  DaemonProcess daemon(dir.File("state"), {"--config", config});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  std::smatch m;
  const std::string log = daemon.log();
  ASSERT_TRUE(std::regex_search(log, m, std::regex("metrics served on port (\\d+)"))) << log;
  const int port = std::stoi(m[1].str());
  std::string out;
  ASSERT_EQ(
      RunCommand(std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() + " render " +
                     SourcePath("scenes/cornell-box/scene.json") + " --spp 2 --resolution 32x32",
                 &out),
      0)
      << out;
  EXPECT_EQ(RunCommand(std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() +
                           " job nonexistent",
                       &out),
            2);

  const std::string metrics =
      HttpRequest(port, "GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n");
  EXPECT_THAT(metrics, HasSubstr("HTTP/1.1 200 OK"));
  EXPECT_THAT(metrics, HasSubstr("Content-Type: text/plain"));
  EXPECT_THAT(metrics, HasSubstr("# TYPE rendernode_frames_total counter"));
  EXPECT_THAT(metrics, HasSubstr("rendernode_frames_total{result=\"done\"} 1\n"));
  EXPECT_THAT(metrics, HasSubstr("rendernode_jobs{state=\"succeeded\"} 1\n"));
  EXPECT_THAT(metrics, HasSubstr("rendernode_queue_length 0\n"));
  EXPECT_THAT(metrics, HasSubstr("rendernode_samples_total 2048\n"));  // 32 x 32 x 2
  EXPECT_THAT(metrics, HasSubstr("rendernode_node_state{state=\"up\"} 1\n"));
  EXPECT_THAT(metrics,
              HasSubstr("rendernode_rpc_requests_total{method=\"SubmitJob\",code=\"OK\"} 1\n"));
  EXPECT_THAT(metrics,
              HasSubstr("rendernode_rpc_requests_total{method=\"GetJob\",code=\"NOT_FOUND\"} 1\n"));
  EXPECT_THAT(
      metrics,
      HasSubstr("rendernode_rpc_duration_seconds_bucket{method=\"SubmitJob\",le=\"+Inf\"} 1"));
  EXPECT_THAT(metrics, HasSubstr("rendernode_last_frame_seconds{kind=\"predicted\"}"));
  std::regex rays("rendernode_rays_total ([0-9.e+]+)\n");
  ASSERT_TRUE(std::regex_search(metrics, m, rays));
  EXPECT_GT(std::stod(m[1].str()), 2048);

  EXPECT_THAT(HttpRequest(port, "GET /other HTTP/1.1\r\nConnection: close\r\n\r\n"),
              HasSubstr("404"));

  // A client sending a byte every 300 ms holds one connection; scrapes are served meanwhile
  // (the hand-written server it replaced served one connection at a time, so a client like
  // this one blocked it as long as it kept sending).
  std::atomic<bool> slow_done{false};
  std::thread slow([&] {
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(static_cast<uint16_t>(port));
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
      for (const char c : std::string("GET /metrics HTTP/1.1")) {
        if (send(fd, &c, 1, MSG_NOSIGNAL) != 1) {
          break;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
      }
    }
    close(fd);
    slow_done = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  for (int i = 0; i < 3; ++i) {
    EXPECT_THAT(HttpRequest(port, "GET /metrics HTTP/1.1\r\nConnection: close\r\n\r\n"),
                HasSubstr("rendernode_up 1"));
  }
  EXPECT_FALSE(slow_done) << "the scrapes waited for the slow client";
  slow.join();
}

}  // namespace
}  // namespace rendernode::testing
