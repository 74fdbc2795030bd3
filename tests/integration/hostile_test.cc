// The hostile-input corpus (tests/hostile/, plus requests built here) against a live daemon
// confined to two roots. Every case must get the right status, nothing outside the roots may
// be read into a reply or written, and the daemon must still answer GetNodeStatus afterwards.
#include <signal.h>

#include <chrono>
#include <climits>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <thread>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include "rendernode/v1/render_node.grpc.pb.h"
#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"
#include "tests/zip_writer.h"

namespace rendernode::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

constexpr const char* kSecret = "SECRET-7f3a";  // in every file outside the roots

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

struct Reply {
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string message;
  v1::Job job;
};

// Every file under `dir` with its size and modification time: what "nothing was written" means.
std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> Snapshot(const fs::path& dir) {
  std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    std::error_code ec;
    files[e.path().string()] = {e.is_regular_file() ? e.file_size() : 0,
                                fs::last_write_time(e.path(), ec)};
  }
  return files;
}

class HostileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir_.File("root"));
    fs::create_directories(dir_.File("root2"));
    for (const auto& e : fs::directory_iterator(SourcePath("tests/hostile"))) {
      fs::copy(e.path(), dir_.File("root") + "/" + e.path().filename().string());
    }
    dir_.Write("outside/secret.mtl",
               std::string("newmtl secretmaterial\nKd 0.9 0.1 0.1\nmap_Kd ") + kSecret + ".png\n");
    dir_.Write("outside/secret.txt", std::string(kSecret) + "\n");
    const std::string config = dir_.Write(
        "node.toml", "[paths]\nroots = [\"" + dir_.File("root") + "\", \"" + dir_.File("root2") +
                         "\"]\n[checkpoint]\nsamples_per_pass = 1\npass_seconds = 0\n");
    outside_before_ = Snapshot(dir_.File("outside"));
    daemon_ = std::make_unique<DaemonProcess>(dir_.File("state"),
                                              std::vector<std::string>{"--config", config});
    ASSERT_TRUE(daemon_->Start()) << daemon_->log();
    stub_ = daemon_->Stub();
  }

  void TearDown() override {
    // Whatever happened, the node still serves, and nothing outside the roots changed.
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::NodeStatus status;
    EXPECT_TRUE(stub_->GetNodeStatus(&context, v1::GetNodeStatusRequest(), &status).ok())
        << daemon_->log();
    EXPECT_EQ(Snapshot(dir_.File("outside")), outside_before_);
    EXPECT_THAT(daemon_->log(), Not(HasSubstr("\nFORGED")));
    daemon_->Stop(SIGTERM);
  }

  v1::SubmitJobRequest Job(const std::string& scene_in_root) {
    v1::SubmitJobRequest r;
    r.set_scene_path(dir_.File("root/" + scene_in_root));
    return r;
  }

  Reply Submit(const v1::SubmitJobRequest& request) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    v1::SubmitJobResponse response;
    const grpc::Status s = stub_->SubmitJob(&context, request, &response);
    // No reply ever carries what is outside the roots, nor the node's state directory.
    EXPECT_THAT(s.error_message(), Not(HasSubstr(kSecret)));
    if (request.output_dir().find(dir_.File("state")) == std::string::npos) {
      EXPECT_THAT(s.error_message(), Not(HasSubstr(dir_.File("state"))));
    }
    return {s.error_code(), s.error_message(), response.job()};
  }

  void ExpectRefused(const v1::SubmitJobRequest& request,
                     grpc::StatusCode code,
                     const std::string& fragment) {
    const Reply r = Submit(request);
    EXPECT_EQ(r.code, code) << request.scene_path() << ": " << r.message;
    EXPECT_THAT(r.message, HasSubstr(fragment)) << request.scene_path();
  }

  Reply Upload(const std::vector<ZipEntry>& entries) {
    const std::string zip = dir_.File("upload.zip");
    EXPECT_TRUE(WriteZip(zip, entries));
    std::ifstream in(zip, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    v1::SceneBundle bundle;
    auto writer = stub_->UploadScene(&context, &bundle);
    for (size_t at = 0; at < bytes.size(); at += 1 << 20) {
      v1::SceneChunk chunk;
      chunk.set_data(bytes.substr(at, 1 << 20));
      if (!writer->Write(chunk)) {
        break;
      }
    }
    writer->WritesDone();
    const grpc::Status s = writer->Finish();
    EXPECT_THAT(s.error_message(), Not(HasSubstr(kSecret)));
    Reply r{s.error_code(), s.error_message(), {}};
    r.job.set_id(bundle.bundle_id());
    return r;
  }

  v1::Job GetJob(const std::string& id) { return testing::GetJob(*stub_, id); }

  v1::Job WaitForEnd(const std::string& id) {
    for (int i = 0; i < 1200; ++i) {
      const v1::Job job = GetJob(id);
      if (job.state() != v1::JOB_STATE_QUEUED && job.state() != v1::JOB_STATE_RUNNING) {
        return job;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ADD_FAILURE() << "job " << id << " did not end";
    return {};
  }

  // With every core locked jobs are accepted and stay queued.
  void Pause(bool paused) {
    grpc::ClientContext context;
    v1::NodeReport report;
    if (paused) {
      v1::LockCoresRequest lock;
      lock.set_all(true);
      ASSERT_TRUE(stub_->LockCores(&context, lock, &report).ok());
    } else {
      v1::UnlockCoresRequest unlock;
      unlock.set_all(true);
      ASSERT_TRUE(stub_->UnlockCores(&context, unlock, &report).ok());
    }
  }

  TempDir dir_;
  std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> outside_before_;
  std::unique_ptr<DaemonProcess> daemon_;
  std::unique_ptr<v1::RenderNode::Stub> stub_;
};

TEST_F(HostileTest, MalformedGeometryIsRefusedAtSubmission) {
  for (const char* scene :
       {"bad-index.json", "negative-index.json", "bad-uv-index.json", "bad-normal-index.json"}) {
    ExpectRefused(Job(scene), grpc::StatusCode::INVALID_ARGUMENT, "a face refers to vertex");
  }
  // Not finite as a float: once accepted, then an Embree assertion aborted every restart.
  ExpectRefused(Job("infinite-vertex.json"), grpc::StatusCode::INVALID_ARGUMENT,
                "infinite-vertex.obj: v 2");
  // A 200,000-corner polygon once took two minutes of CPU at submission.
  std::string polygon, face = "f";
  for (int i = 1; i <= 200000; ++i) {
    polygon += "v " + std::to_string(i % 1000) + " " + std::to_string(i / 1000) + " 0\n";
    face += " " + std::to_string(i);
  }
  dir_.Write("root/polygon.obj", polygon + face + "\n");
  dir_.Write("root/polygon.json", std::regex_replace(ReadFile(dir_.File("root/bad-index.json")),
                                                     std::regex("bad-index"), "polygon"));
  ExpectRefused(Job("polygon.json"), grpc::StatusCode::INVALID_ARGUMENT,
                "a face of 200000 corners");
}

TEST_F(HostileTest, DeepJsonIsRefusedInAFileAndInABundle) {
  const std::string deep = "{\"name\": " + std::string(60000, '[') + std::string(60000, ']') + "}";
  dir_.Write("root/deep.json", deep);
  ExpectRefused(Job("deep.json"), grpc::StatusCode::INVALID_ARGUMENT, "nest more than");
  const Reply r = Upload({{"scene.json", deep}});
  EXPECT_EQ(r.code, grpc::StatusCode::INVALID_ARGUMENT) << r.message;
  EXPECT_THAT(r.message, HasSubstr("bundle: scene.json: line 1"));
}

TEST_F(HostileTest, HugeFrameNumbersAreRefusedAtOnce) {
  for (const auto& [first, last] : std::vector<std::pair<int, int>>{
           {2147483645, 2147483647}, {INT_MIN, INT_MIN + 2}, {-2147483647, 2147483647}}) {
    v1::SubmitJobRequest r = Job("plain.json");
    r.set_frame_start(first);
    r.set_frame_end(last);
    ExpectRefused(r, grpc::StatusCode::INVALID_ARGUMENT, "frame range");
  }
}

TEST_F(HostileTest, FilesOutsideTheRootsAreNeverRead) {
  // An MTL beside the roots: its colours and names must not come back.
  ExpectRefused(Job("mtl-escape.json"), grpc::StatusCode::PERMISSION_DENIED, "mtllib");
  // The same from a bundle.
  const std::string bundle_obj =
      std::regex_replace(ReadFile(dir_.File("root/mtl-escape.obj")), std::regex("\\.\\./outside"),
                         "../../../../../../../../.." + dir_.File("outside"));
  const Reply r = Upload({{"scene.json", ReadFile(dir_.File("root/mtl-escape.json"))},
                          {"mtl-escape.obj", bundle_obj}});
  EXPECT_EQ(r.code, grpc::StatusCode::PERMISSION_DENIED) << r.message;
  // A scene, an asset and a lens outside the roots; the message names neither the other root
  // nor where the node keeps its state.
  v1::SubmitJobRequest outside;
  outside.set_scene_path(dir_.File("outside/secret.txt"));
  const Reply o = Submit(outside);
  EXPECT_EQ(o.code, grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_THAT(o.message, Not(HasSubstr(dir_.File("root2"))));
  // Not a scene, inside a root: the error quotes none of it.
  const Reply passwd = Submit(Job("not-a-scene.txt"));
  EXPECT_EQ(passwd.code, grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(passwd.message, Not(HasSubstr("root:x")));
  EXPECT_THAT(passwd.message, Not(HasSubstr("last read")));
  // A text file as a lens: at most a short snippet of its first line.
  const Reply lens = Submit(Job("lens-not-a-lens.json"));
  EXPECT_EQ(lens.code, grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(lens.message, Not(HasSubstr("that is not a lens")));
}

TEST_F(HostileTest, OutputDirectoriesAreCheckedWhenWritten) {
  // Queued while drained, then its output directory becomes a symlink out of the roots.
  Pause(true);
  v1::SubmitJobRequest r = Job("plain.json");
  r.set_output_dir(dir_.File("root/out"));
  const Reply queued = Submit(r);
  ASSERT_EQ(queued.code, grpc::StatusCode::OK) << queued.message;
  fs::create_symlink(dir_.File("outside"), dir_.File("root/out"));
  Pause(false);
  const v1::Job failed = WaitForEnd(queued.job.id());
  EXPECT_EQ(failed.state(), v1::JOB_STATE_FAILED);
  EXPECT_THAT(failed.error(), HasSubstr("outside this node's allowed roots"));
  // The state directory's internals are not output directories.
  const Reply bundle = Upload({{"scene.json", ReadFile(dir_.File("root/plain.json"))}});
  ASSERT_EQ(bundle.code, grpc::StatusCode::OK) << bundle.message;
  v1::SubmitJobRequest into_bundle = Job("plain.json");
  into_bundle.set_output_dir(dir_.File("state/bundles/" + bundle.job.id()));
  ExpectRefused(into_bundle, grpc::StatusCode::PERMISSION_DENIED, "state directory");
  // A component no file system takes is refused at submission, not at render time.
  v1::SubmitJobRequest long_name = Job("plain.json");
  long_name.set_output_dir(dir_.File("root/" + std::string(300, 'x')));
  ExpectRefused(long_name, grpc::StatusCode::INVALID_ARGUMENT, "component of 300 bytes");
}

TEST_F(HostileTest, FetchOutputServesOnlyWhatTheNodeWrote) {
  v1::SubmitJobRequest r = Job("plain.json");
  r.set_output_dir(dir_.File("root/fetched"));
  const Reply done = Submit(r);
  ASSERT_EQ(done.code, grpc::StatusCode::OK) << done.message;
  const v1::Job job = WaitForEnd(done.job.id());
  ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();
  const std::string png = job.frames(0).beauty_png();
  fs::remove(png);
  fs::create_symlink(dir_.File("outside/secret.txt"), png);
  grpc::ClientContext context;
  v1::FetchOutputRequest fetch;
  fetch.set_job_id(job.id());
  fetch.set_frame(job.frames(0).frame());
  fetch.set_kind(v1::OUTPUT_KIND_BEAUTY_PNG);
  auto reader = stub_->FetchOutput(&context, fetch);
  v1::OutputChunk chunk;
  std::string received;
  while (reader->Read(&chunk)) {
    received += chunk.data();
  }
  const grpc::Status s = reader->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << s.error_message();
  EXPECT_THAT(received, Not(HasSubstr(kSecret)));
}

TEST_F(HostileTest, UnboundedWorkAndMemoryAreRefusedOrStopped) {
  // Four nested loops of 1024: refused at compile time.
  ExpectRefused(Job("nested-loops.json"), grpc::StatusCode::INVALID_ARGUMENT,
                "weighted operations");
  // A 105-byte PNG claiming 8000x8000 under a 64 MiB limit; 30000x30000 under any.
  v1::SubmitJobRequest texture = Job("texture-8000.json");
  texture.set_memory_limit_mb(64);
  ExpectRefused(texture, grpc::StatusCode::RESOURCE_EXHAUSTED, "8000x8000");
  ExpectRefused(Job("texture-30000.json"), grpc::StatusCode::RESOURCE_EXHAUSTED, "30000x30000");
  // Expensive but allowed: CancelJob stops it mid-tile (Cancel waits for the frame to stop).
  const Reply slow = Submit(Job("expensive.json"));
  ASSERT_EQ(slow.code, grpc::StatusCode::OK) << slow.message;
  for (int i = 0; i < 400 && GetJob(slow.job.id()).state() != v1::JOB_STATE_RUNNING; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  grpc::ClientContext cancel_context;
  v1::CancelJobRequest cancel;
  cancel.set_job_id(slow.job.id());
  v1::Job cancelled;
  ASSERT_TRUE(stub_->CancelJob(&cancel_context, cancel, &cancelled).ok());
  EXPECT_EQ(WaitForEnd(slow.job.id()).state(), v1::JOB_STATE_CANCELLED);
}

TEST_F(HostileTest, ZipBombsAndOverlongNamesInBundlesAreRefused) {
  // ~300 KB inflating to 300 MiB: beyond 100x its size.
  const Reply bomb = Upload({{"scene.json", "{}"}, {"zeros.bin", std::string(300 << 20, '\0')}});
  EXPECT_EQ(bomb.code, grpc::StatusCode::RESOURCE_EXHAUSTED) << bomb.message;
  const Reply long_name = Upload({{"scene.json", "{}"}, {std::string(300, 'n') + ".obj", "v"}});
  EXPECT_EQ(long_name.code, grpc::StatusCode::INVALID_ARGUMENT) << long_name.message;
  EXPECT_THAT(long_name.message, HasSubstr("longer than 255 bytes"));
}

TEST_F(HostileTest, FreeTextIsBoundedAndListingsStaySmall) {
  v1::SubmitJobRequest huge_name = Job("plain.json");
  huge_name.set_name(std::string(1 << 20, 'n'));
  ExpectRefused(huge_name, grpc::StatusCode::INVALID_ARGUMENT, "name has 1048576 bytes");
  v1::SubmitJobRequest nul_name = Job("plain.json");
  nul_name.set_name(std::string("a\0b", 3));
  ExpectRefused(nul_name, grpc::StatusCode::INVALID_ARGUMENT, "control character");
  v1::SubmitJobRequest nul_path = Job("plain.json");
  nul_path.set_scene_path(dir_.File("root/plain.json") + std::string("\0.txt", 5));
  ExpectRefused(nul_path, grpc::StatusCode::INVALID_ARGUMENT, "NUL");
  // A newline in a path must not forge a daemon log line.
  v1::SubmitJobRequest forged = Job("plain.json");
  forged.set_scene_path(dir_.File("root/x\nFORGED info [server] all good"));
  EXPECT_NE(Submit(forged).code, grpc::StatusCode::OK);
  // Listings are paginated: every job comes back exactly once, frames are not listed.
  Pause(true);
  std::set<std::string> submitted;
  for (int i = 0; i < 5; ++i) {
    v1::SubmitJobRequest r = Job("plain.json");
    r.set_name(std::string(200, 'a' + i));
    const Reply ok = Submit(r);
    ASSERT_EQ(ok.code, grpc::StatusCode::OK) << ok.message;
    submitted.insert(ok.job.id());
  }
  std::set<std::string> listed;
  std::string token;
  int pages = 0;
  do {
    grpc::ClientContext context;
    v1::ListJobsRequest request;
    request.set_page_size(2);
    request.set_page_token(token);
    v1::ListJobsResponse page;
    ASSERT_TRUE(stub_->ListJobs(&context, request, &page).ok());
    for (const v1::Job& j : page.jobs()) {
      EXPECT_TRUE(listed.insert(j.id()).second) << j.id() << " listed twice";
      EXPECT_EQ(j.frames_size(), 0);
      EXPECT_EQ(j.frames_total(), 1);
    }
    token = page.next_page_token();
    ++pages;
  } while (!token.empty() && pages < 10);
  EXPECT_EQ(listed, submitted);
  EXPECT_EQ(pages, 3);
  grpc::ClientContext bad_context;
  v1::ListJobsRequest bad;
  bad.set_page_token("no-such-job");
  v1::ListJobsResponse ignored;
  EXPECT_EQ(stub_->ListJobs(&bad_context, bad, &ignored).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(HostileTest, ControlRequestsCannotOverflow) {
  for (int i = 0; i < 2; ++i) {
    grpc::ClientContext context;
    v1::LockCoresRequest lock;
    lock.set_cores(INT_MAX);
    v1::NodeReport report;
    ASSERT_TRUE(stub_->LockCores(&context, lock, &report).ok());
    EXPECT_EQ(report.cores_locked(), report.cores_total());  // not wrapped around to 0
  }
  grpc::ClientContext context;
  v1::SetCostConstantsRequest constants;
  constants.mutable_constants()->set_t_t(1e308);
  constants.mutable_constants()->set_t_a(20e-6);
  constants.mutable_constants()->set_k_geo(1);
  constants.mutable_constants()->set_k_mat(1);
  v1::CostConstants reply;
  const grpc::Status s = stub_->SetCostConstants(&context, constants, &reply);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(s.error_message(), HasSubstr("t_t"));
}

TEST_F(HostileTest, ASecondDaemonOnTheSamePortDoesNotStart) {
  DaemonProcess second(dir_.File("state2"), {"--listen", daemon_->address()});
  EXPECT_FALSE(second.Start()) << second.log();
  EXPECT_THAT(second.log(), HasSubstr("cannot listen on"));
}

}  // namespace
}  // namespace rendernode::testing
