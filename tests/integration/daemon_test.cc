// The real daemon on a loopback port, driven through the generated gRPC client.
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <set>

#include <gmock/gmock.h>
#include <google/protobuf/descriptor.pb.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "renderer/io/image_io.h"
#include "rendernode/v1/render_node.grpc.pb.h"
#include "tests/integration/daemon_process.h"
#include "tests/test_util.h"

namespace rendernode::testing {
namespace {

using ::testing::HasSubstr;

v1::SubmitJobRequest SmallJob(const std::string& scene, int size = 24, int spp = 2) {
  v1::SubmitJobRequest r;
  r.set_scene_path(SourcePath(scene));
  r.set_width(size);
  r.set_height(size);
  r.set_samples_per_pixel(spp);
  return r;
}

class DaemonTest : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_TRUE(StartDaemon()) << daemon_->log(); }

  bool StartDaemon() {
    daemon_ = std::make_unique<DaemonProcess>(state_.File("state"));
    if (!daemon_->Start()) {
      return false;
    }
    stub_ = daemon_->Stub();
    return true;
  }

  absl::StatusCode Submit(const v1::SubmitJobRequest& request,
                          v1::Job* job,
                          std::string* message = nullptr) {
    grpc::ClientContext context;
    v1::SubmitJobResponse response;
    const grpc::Status status = stub_->SubmitJob(&context, request, &response);
    *job = response.job();
    if (message != nullptr) {
      *message = status.error_message();
    }
    return static_cast<absl::StatusCode>(status.error_code());
  }

  v1::Job Get(const std::string& id) { return GetJob(*stub_, id); }

  // Reads the WatchJob stream to its end (or until `until` returns true).
  std::vector<v1::JobEvent> Watch(const std::string& id,
                                  const std::function<bool(const v1::JobEvent&)>& until = nullptr) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    v1::WatchJobRequest request;
    request.set_job_id(id);
    auto reader = stub_->WatchJob(&context, request);
    std::vector<v1::JobEvent> events;
    v1::JobEvent e;
    while (reader->Read(&e)) {
      events.push_back(e);
      if (until && until(e)) {
        context.TryCancel();
        break;
      }
    }
    reader->Finish();
    return events;
  }

  TempDir state_;
  std::unique_ptr<DaemonProcess> daemon_;
  std::unique_ptr<v1::RenderNode::Stub> stub_;
};

TEST_F(DaemonTest, ServesHealthAndReflection) {
  using grpc::health::v1::HealthCheckResponse;
  auto channel = grpc::CreateChannel(daemon_->address(), grpc::InsecureChannelCredentials());
  auto health = grpc::health::v1::Health::NewStub(channel);
  const auto check = [&](const std::string& service, HealthCheckResponse::ServingStatus* status) {
    grpc::ClientContext context;
    grpc::health::v1::HealthCheckRequest request;
    request.set_service(service);
    HealthCheckResponse response;
    const grpc::Status s = health->Check(&context, request, &response);
    *status = response.status();
    return s.error_code();
  };
  HealthCheckResponse::ServingStatus status{};
  EXPECT_EQ(check("", &status), grpc::StatusCode::OK);
  EXPECT_EQ(status, HealthCheckResponse::SERVING);
  EXPECT_EQ(check("rendernode.v1.RenderNode", &status), grpc::StatusCode::OK);
  EXPECT_EQ(status, HealthCheckResponse::SERVING);
  EXPECT_EQ(check("no.such.Service", &status), grpc::StatusCode::NOT_FOUND);

  // A watcher sees the drain as it happens; a drained node is NOT_SERVING, and SERVING again
  // once it resumes.
  grpc::ClientContext watch_context;
  grpc::health::v1::HealthCheckRequest watch_request;
  watch_request.set_service("rendernode.v1.RenderNode");
  auto watch = health->Watch(&watch_context, watch_request);
  HealthCheckResponse seen;
  ASSERT_TRUE(watch->Read(&seen));
  EXPECT_EQ(seen.status(), HealthCheckResponse::SERVING);
  {
    grpc::ClientContext context;
    v1::DrainNodeRequest drain;
    drain.set_mode(v1::DrainNodeRequest::MODE_LAZY);
    v1::NodeReport report;
    ASSERT_TRUE(stub_->DrainNode(&context, drain, &report).ok());
  }
  ASSERT_TRUE(watch->Read(&seen));
  EXPECT_EQ(seen.status(), HealthCheckResponse::NOT_SERVING);
  EXPECT_EQ(check("", &status), grpc::StatusCode::OK);
  EXPECT_EQ(status, HealthCheckResponse::NOT_SERVING);
  {
    grpc::ClientContext context;
    v1::NodeReport report;
    ASSERT_TRUE(stub_->ResumeNode(&context, v1::ResumeNodeRequest(), &report).ok());
  }
  ASSERT_TRUE(watch->Read(&seen));
  EXPECT_EQ(seen.status(), HealthCheckResponse::SERVING);
  watch_context.TryCancel();
  watch->Finish();

  auto reflection = grpc::reflection::v1alpha::ServerReflection::NewStub(channel);
  grpc::ClientContext rcontext;
  auto stream = reflection->ServerReflectionInfo(&rcontext);
  grpc::reflection::v1alpha::ServerReflectionRequest request;
  request.set_list_services("");
  ASSERT_TRUE(stream->Write(request));
  grpc::reflection::v1alpha::ServerReflectionResponse reply;
  ASSERT_TRUE(stream->Read(&reply));
  std::set<std::string> names;
  for (const auto& s : reply.list_services_response().service()) {
    names.insert(s.name());
  }
  EXPECT_TRUE(names.contains("rendernode.v1.RenderNode"));
  EXPECT_TRUE(names.contains("grpc.health.v1.Health"));
  // Reflection describes the health service too, as grpcurl needs to call it.
  grpc::reflection::v1alpha::ServerReflectionRequest describe;
  describe.set_file_containing_symbol("grpc.health.v1.Health");
  ASSERT_TRUE(stream->Write(describe));
  ASSERT_TRUE(stream->Read(&reply));
  EXPECT_FALSE(reply.has_error_response()) << reply.error_response().error_message();
  ASSERT_GT(reply.file_descriptor_response().file_descriptor_proto_size(), 0);
  google::protobuf::FileDescriptorProto file;
  ASSERT_TRUE(file.ParseFromString(reply.file_descriptor_response().file_descriptor_proto(0)));
  EXPECT_EQ(file.package(), "grpc.health.v1");
  stream->WritesDone();
  stream->Finish();
}

TEST_F(DaemonTest, RendersTheBundledScenesEndToEnd) {
  std::vector<std::string> ids;
  for (const char* scene : {"scenes/cornell-box/scene.json", "scenes/materials/scene.json"}) {
    v1::Job job;
    ASSERT_EQ(Submit(SmallJob(scene), &job), absl::StatusCode::kOk);
    ids.push_back(job.id());
  }
  v1::SubmitJobRequest animated = SmallJob("scenes/animated/scene.json", 32, 2);
  animated.set_frame_start(10);
  animated.set_frame_end(12);
  v1::Job job;
  ASSERT_EQ(Submit(animated, &job), absl::StatusCode::kOk);
  EXPECT_EQ(job.state(), v1::JOB_STATE_QUEUED);
  EXPECT_EQ(job.frames_total(), 3);
  ids.push_back(job.id());

  for (const std::string& id : ids) {
    const std::vector<v1::JobEvent> events = Watch(id);
    ASSERT_FALSE(events.empty());
    EXPECT_EQ(events.front().kind(), v1::JobEvent::KIND_SNAPSHOT);
    EXPECT_EQ(events.back().job().state(), v1::JOB_STATE_SUCCEEDED) << events.back().job().error();
    // Frames finished before the stream began are in its snapshot; the rest have events.
    std::set<int> frames_done;
    for (const v1::Frame& f : events.front().job().frames()) {
      if (f.state() == v1::FRAME_STATE_DONE)
        frames_done.insert(f.frame());
    }
    for (const auto& e : events) {
      if (e.kind() == v1::JobEvent::KIND_FRAME_DONE)
        frames_done.insert(e.frame());
    }
    const v1::Job done = Get(id);
    EXPECT_EQ(frames_done.size(), static_cast<size_t>(done.frames_total()));
    EXPECT_DOUBLE_EQ(done.progress(), 1.0);
    for (const v1::Frame& f : done.frames()) {
      EXPECT_EQ(f.state(), v1::FRAME_STATE_DONE);
      for (const std::string& path : {f.beauty_exr(), f.beauty_png(), f.aov_exr()}) {
        absl::StatusOr<renderer::DecodedImage> image = renderer::ReadImage(path);
        ASSERT_TRUE(image.ok()) << image.status();
        EXPECT_EQ(image->width, done.settings().width());
      }
      EXPECT_GT(f.rays(), f.samples());
    }
  }
  // Tile progress was streamed for the animated job.
  grpc::ClientContext context;
  v1::ListJobsRequest list;
  v1::ListJobsResponse listed;
  ASSERT_TRUE(stub_->ListJobs(&context, list, &listed).ok());
  EXPECT_EQ(listed.jobs_size(), 3);
  EXPECT_EQ(listed.jobs(0).id(), ids.back());
  // Consecutive frames of a job reuse the scene's BVHs.
  EXPECT_THAT(daemon_->log(), HasSubstr("frame 11: BVH reused"));
}

TEST_F(DaemonTest, RendersTheSpectralScene) {
  v1::Job job;
  ASSERT_EQ(Submit(SmallJob("scenes/spectral/scene.json", 48, 4), &job), absl::StatusCode::kOk);
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job done = Get(job.id());
  ASSERT_EQ(done.frames_size(), 1);
  // Lit by a 3000 K blackbody, the white room comes out warm.
  EXPECT_GT(done.frames(0).mean_r(), 1.3 * done.frames(0).mean_b());
  EXPECT_TRUE(renderer::ReadImage(done.frames(0).beauty_exr()).ok());
}

TEST_F(DaemonTest, RendersTheShadeTreeScene) {
  v1::Job job;
  ASSERT_EQ(Submit(SmallJob("scenes/shaded/scene.json", 48, 4), &job), absl::StatusCode::kOk);
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job done = Get(job.id());
  ASSERT_EQ(done.frames_size(), 1);
  EXPECT_GT(done.frames(0).mean_g(), 0.05);
  // The wood texture was converted once into the node's texture cache, and the material that
  // asks for the native backend was compiled into its shader cache (or fell back, saying so).
  const std::filesystem::path cache = std::filesystem::path(state_.File("state")) / "cache";
  int textures = 0, shaders = 0;
  for (const auto& e : std::filesystem::directory_iterator(cache / "textures")) {
    textures += e.path().extension() == ".exr";
  }
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(cache / "shaders", ec)) {
    shaders += e.path().extension() == ".so";
  }
  EXPECT_EQ(textures, 1);
  if (shaders == 0) {
    EXPECT_THAT(daemon_->log(), HasSubstr("native backend unavailable"));
  } else {
    EXPECT_EQ(shaders, 1);
  }
}

TEST_F(DaemonTest, RendersTheGltfSceneAndAGltfFileAsAScene) {
  v1::SubmitJobRequest courtyard = SmallJob("scenes/gltf/scene.json", 48, 4);
  courtyard.set_frame_start(12);
  courtyard.set_frame_end(13);
  v1::Job job;
  ASSERT_EQ(Submit(courtyard, &job), absl::StatusCode::kOk);
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job done = Get(job.id());
  ASSERT_EQ(done.frames_size(), 2);
  // The turntable turns: consecutive frames differ.
  EXPECT_NE(done.frames(0).mean_r(), done.frames(1).mean_r());
  EXPECT_GT(done.frames(0).mean_g(), 0.05);
  // The .gltf itself, with its camera, lights and animation length.
  v1::SubmitJobRequest gltf = SmallJob("scenes/gltf/courtyard.gltf", 32, 2);
  gltf.set_frame_start(1);
  gltf.set_frame_end(1);
  v1::Job direct;
  ASSERT_EQ(Submit(gltf, &direct), absl::StatusCode::kOk);
  EXPECT_EQ(Watch(direct.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_GT(Get(direct.id()).frames(0).mean_g(), 0.02);
}

TEST_F(DaemonTest, RendersADeformingSceneRefittingItsBvhEveryFrame) {
  v1::SubmitJobRequest wave = SmallJob("scenes/wave/scene.json", 48, 2);
  wave.set_frame_start(1);
  wave.set_frame_end(3);
  v1::Job job;
  ASSERT_EQ(Submit(wave, &job), absl::StatusCode::kOk);
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job done = Get(job.id());
  ASSERT_EQ(done.frames_size(), 3);
  // The pond ripples: consecutive frames differ.
  EXPECT_NE(done.frames(0).mean_b(), done.frames(1).mean_b());
  const std::string log = daemon_->log();
  EXPECT_THAT(log, HasSubstr("frame 1: BVH built"));
  EXPECT_THAT(log, HasSubstr("frame 2: BVH refitted"));
  EXPECT_THAT(log, HasSubstr("frame 3: BVH refitted"));
}

TEST_F(DaemonTest, ServesTheRecordedPerformanceImage) {
  v1::Job job;
  ASSERT_EQ(Submit(SmallJob("scenes/materials/scene.json", 32, 4), &job), absl::StatusCode::kOk);
  ASSERT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job done = Get(job.id());
  grpc::ClientContext context;
  v1::GetPerformanceImageRequest request;
  request.set_job_id(job.id());
  request.set_frame(1);
  request.set_include_exr(true);
  v1::PerformanceImage pi;
  ASSERT_TRUE(stub_->GetPerformanceImage(&context, request, &pi).ok());
  EXPECT_EQ(pi.width(), 32);
  EXPECT_EQ(pi.path(), done.frames(0).performance_exr());
  std::map<std::string, v1::PerformanceChannel> channels;
  for (const auto& c : pi.channels())
    channels[c.name()] = c;
  ASSERT_EQ(channels.size(), 7u);
  EXPECT_DOUBLE_EQ(channels["rays"].sum(), static_cast<double>(done.frames(0).rays()));
  EXPECT_DOUBLE_EQ(channels["samples"].sum(), static_cast<double>(done.frames(0).samples()));
  EXPECT_GT(channels["time"].sum(), 0);
  // The inline EXR is the file on disk.
  const std::string copy = state_.Write("copy.pi.exr", pi.exr());
  absl::StatusOr<renderer::PerformanceImage> decoded = renderer::ReadPerformanceImage(copy);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->width, 32);

  request.set_frame(7);
  grpc::ClientContext missing;
  EXPECT_EQ(stub_->GetPerformanceImage(&missing, request, &pi).error_code(),
            grpc::StatusCode::NOT_FOUND);
  // A frame not rendered yet has no performance image.
  v1::Job queued;
  ASSERT_EQ(Submit(SmallJob("scenes/cornell-box/scene.json", 256, 512), &queued),
            absl::StatusCode::kOk);
  v1::Job waiting;
  ASSERT_EQ(Submit(SmallJob("scenes/cornell-box/scene.json"), &waiting), absl::StatusCode::kOk);
  request.set_job_id(waiting.id());
  request.set_frame(1);
  grpc::ClientContext not_yet;
  EXPECT_EQ(stub_->GetPerformanceImage(&not_yet, request, &pi).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(DaemonTest, PredictsFramesFromPerformanceImagesAndSplitsThemForNodes) {
  v1::EstimateFrameRequest estimate;
  estimate.set_scene_path(SourcePath("scenes/animated/scene.json"));
  estimate.set_frame(3);
  estimate.set_width(48);
  estimate.set_height(27);
  estimate.set_samples_per_pixel(4);
  estimate.set_split(4);
  v1::FrameEstimate predicted;
  {
    // Nothing rendered yet: a probe render answers, not calibrated by any frame yet.
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->EstimateFrame(&context, estimate, &predicted).ok());
    EXPECT_THAT(predicted.source(), HasSubstr("cold: a probe render"));
    EXPECT_THAT(predicted.source(), HasSubstr("not calibrated yet"));
    EXPECT_GT(predicted.predicted_seconds(), 0);
    EXPECT_EQ(predicted.regions_size(), 4);
  }
  // Render frames 1-2 with the cost-driven subdivision: frame 1 is ordered by the cold model,
  // frame 2 by frame 1's performance image.
  v1::SubmitJobRequest request = SmallJob("scenes/animated/scene.json", 48, 4);
  request.set_height(27);
  request.set_frame_start(1);
  request.set_frame_end(2);
  request.set_subdivision(v1::SUBDIVISION_QUAD_TREE);
  v1::Job job;
  ASSERT_EQ(Submit(request, &job), absl::StatusCode::kOk);
  EXPECT_EQ(job.settings().subdivision(), v1::SUBDIVISION_QUAD_TREE);
  ASSERT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_THAT(daemon_->log(), HasSubstr("frame 1: quadtree tiles by cost from the cold model"));
  EXPECT_THAT(daemon_->log(), HasSubstr("frame 2: quadtree tiles by cost"));

  // Every rendered frame refits the constants of the scene and of the machine.
  v1::GetCostConstantsRequest get;
  get.set_scene_path(SourcePath("scenes/animated/scene.json"));
  v1::CostConstants constants;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->GetCostConstants(&context, get, &constants).ok());
  }
  EXPECT_EQ(constants.source(), "fit");
  EXPECT_EQ(constants.job_id(), job.id());
  EXPECT_EQ(constants.frame(), 2);
  EXPECT_GE(constants.history_size(), 2);
  EXPECT_GT(constants.t_t() + constants.t_a() + constants.k_mat() + constants.t_sample(), 0);
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->EstimateFrame(&context, estimate, &predicted).ok());
  }
  EXPECT_GT(predicted.predicted_seconds(), 0);
  EXPECT_THAT(predicted.source(), HasSubstr("frame 2 warped over 1 frame"));
  EXPECT_THAT(predicted.source(), HasSubstr("and of job " + job.id() + " frame 1 warped over 2"));
  // Frame 2 measured how well frame 1's warped PI predicted it: k_img is fitted, not default.
  EXPECT_THAT(predicted.source(), HasSubstr("k_img"));
  EXPECT_THAT(predicted.source(), ::testing::Not(HasSubstr("k_img 0.1)")));
  EXPECT_GT(predicted.valid_fraction(), 0.8);
  ASSERT_EQ(predicted.regions_size(), 4);
  double sum = 0;
  long long area = 0;
  for (const auto& r : predicted.regions()) {
    sum += r.predicted_seconds();
    area += static_cast<long long>(r.region().x1() - r.region().x0()) *
            (r.region().y1() - r.region().y0());
    EXPECT_NEAR(r.predicted_seconds(), predicted.predicted_seconds() / 4,
                0.15 * predicted.predicted_seconds());
  }
  EXPECT_NEAR(sum, predicted.predicted_seconds(), 1e-6 * sum);
  EXPECT_EQ(area, 48 * 27);

  // Render one of the regions, as one node of four would.
  v1::SubmitJobRequest part = request;
  part.set_frame_start(3);
  part.set_frame_end(3);
  *part.mutable_region() = predicted.regions(1).region();
  ASSERT_EQ(Submit(part, &job), absl::StatusCode::kOk);
  ASSERT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job done = Get(job.id());
  absl::StatusOr<renderer::DecodedImage> beauty = renderer::ReadImage(done.frames(0).beauty_exr());
  ASSERT_TRUE(beauty.ok());
  const v1::Region& g = predicted.regions(1).region();
  for (int y = 0; y < 27; ++y) {
    for (int x = 0; x < 48; ++x) {
      const bool inside = x >= g.x0() && x < g.x1() && y >= g.y0() && y < g.y1();
      const float r = beauty->pixels[static_cast<size_t>(4 * (y * 48 + x))];
      if (!inside) {
        ASSERT_EQ(r, 0.0f) << x << "," << y;
      }
    }
  }
  EXPECT_EQ(done.frames(0).samples(),
            static_cast<long long>(g.x1() - g.x0()) * (g.y1() - g.y0()) * 4);

  v1::SubmitJobRequest outside = request;
  outside.mutable_region()->set_x1(500);
  outside.mutable_region()->set_y1(10);
  std::string message;
  EXPECT_EQ(Submit(outside, &job, &message), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(message, HasSubstr("region"));
}

TEST_F(DaemonTest, AManagerCanReadAndOverrideTheCostConstants) {
  v1::SetCostConstantsRequest set;
  set.mutable_constants()->set_t_t(2e-6);
  set.mutable_constants()->set_t_a(3e-6);
  set.mutable_constants()->set_k_geo(1);
  set.mutable_constants()->set_k_mat(4e-9);
  set.mutable_constants()->set_t_sample(5e-7);
  v1::CostConstants now;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->SetCostConstants(&context, set, &now).ok());
  }
  EXPECT_EQ(now.source(), "manager");
  EXPECT_DOUBLE_EQ(now.t_t(), 2e-6);
  {
    grpc::ClientContext context;
    v1::CostConstants got;
    ASSERT_TRUE(stub_->GetCostConstants(&context, v1::GetCostConstantsRequest(), &got).ok());
    EXPECT_DOUBLE_EQ(got.t_sample(), 5e-7);
    EXPECT_EQ(got.source(), "manager");
  }
  set.mutable_constants()->set_k_mat(-1);
  grpc::ClientContext bad;
  EXPECT_EQ(stub_->SetCostConstants(&bad, set, &now).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(DaemonTest, BadInputGetsAClearStatusAndChangesNothing) {
  const std::string typo = state_.Write(
      "typo.json", R"({"camera": {"position": [0,0,1], "look_at": [0,0,0], "fov_y": 40},
      "materials": [{"name": "m", "type": "diffuse", "colour": [1,0,0]}],
      "objects": [{"name": "o", "primitive": {"type": "sphere"}, "material": "m"}]})");
  const std::string malformed = state_.Write("malformed.json", "{ not json");
  const std::string no_asset = state_.Write(
      "noasset.json", R"({"camera": {"position": [0,0,1], "look_at": [0,0,0], "fov_y": 40},
      "materials": [{"name": "m", "type": "diffuse"}],
      "objects": [{"name": "o", "mesh": "missing.obj", "material": "m"}]})");
  struct Case {
    v1::SubmitJobRequest request;
    absl::StatusCode code;
    std::string fragment;
  };
  std::vector<Case> cases;
  auto add = [&](std::function<void(v1::SubmitJobRequest&)> change, absl::StatusCode code,
                 std::string fragment) {
    v1::SubmitJobRequest r = SmallJob("scenes/cornell-box/scene.json");
    change(r);
    cases.push_back({r, code, fragment});
  };
  add([](auto& r) { r.set_scene_path("/nowhere/scene.json"); }, absl::StatusCode::kNotFound,
      "/nowhere/scene.json");
  add([&](auto& r) { r.set_scene_path(typo); }, absl::StatusCode::kInvalidArgument,
      "materials[0].colour: unknown key");
  add([&](auto& r) { r.set_scene_path(malformed); }, absl::StatusCode::kInvalidArgument,
      "malformed JSON");
  add([&](auto& r) { r.set_scene_path(no_asset); }, absl::StatusCode::kNotFound, "missing.obj");
  add([](auto& r) { r.set_samples_per_pixel(100000); }, absl::StatusCode::kResourceExhausted,
      "samples_per_pixel");
  add([](auto& r) { r.set_width(20000); }, absl::StatusCode::kResourceExhausted, "resolution");
  add([](auto& r) { r.set_width(-3); }, absl::StatusCode::kInvalidArgument, "negative");
  add(
      [](auto& r) {
        r.set_frame_start(1);
        r.set_frame_end(20000);
      },
      absl::StatusCode::kResourceExhausted, "frames");
  add(
      [](auto& r) {
        r.set_frame_start(4);
        r.set_frame_end(2);
      },
      absl::StatusCode::kInvalidArgument, "frame range");
  for (const Case& c : cases) {
    v1::Job job;
    std::string message;
    EXPECT_EQ(Submit(c.request, &job, &message), c.code) << c.fragment << ": " << message;
    EXPECT_THAT(message, HasSubstr(c.fragment));
  }
  grpc::ClientContext context;
  v1::ListJobsResponse listed;
  ASSERT_TRUE(stub_->ListJobs(&context, v1::ListJobsRequest(), &listed).ok());
  EXPECT_EQ(listed.jobs_size(), 0);
  // Unknown ids.
  grpc::ClientContext get_context;
  v1::GetJobRequest get;
  get.set_job_id("nope");
  v1::Job job;
  EXPECT_EQ(stub_->GetJob(&get_context, get, &job).error_code(), grpc::StatusCode::NOT_FOUND);
  // The daemon still renders.
  ASSERT_EQ(Submit(SmallJob("scenes/cornell-box/scene.json"), &job), absl::StatusCode::kOk);
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
}

TEST_F(DaemonTest, CancelsARunningJob) {
  v1::Job job;
  ASSERT_EQ(Submit(SmallJob("scenes/cornell-box/scene.json", 256, 512), &job),
            absl::StatusCode::kOk);
  Watch(job.id(), [](const v1::JobEvent& e) { return e.kind() == v1::JobEvent::KIND_TILE_DONE; });
  grpc::ClientContext context;
  v1::CancelJobRequest cancel;
  cancel.set_job_id(job.id());
  v1::Job cancelled;
  ASSERT_TRUE(stub_->CancelJob(&context, cancel, &cancelled).ok());
  EXPECT_EQ(cancelled.state(), v1::JOB_STATE_CANCELLED);
  EXPECT_EQ(cancelled.frames(0).state(), v1::FRAME_STATE_CANCELLED);
  grpc::ClientContext again;
  EXPECT_EQ(stub_->CancelJob(&again, cancel, &cancelled).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
  grpc::ClientContext status_context;
  v1::NodeStatus status;
  ASSERT_TRUE(stub_->GetNodeStatus(&status_context, v1::GetNodeStatusRequest(), &status).ok());
  EXPECT_TRUE(status.running_job_id().empty());
  EXPECT_GT(status.cores(), 0);
  EXPECT_GT(status.memory_total_bytes(), 0);
}

TEST_F(DaemonTest, ResumesAfterKill9WithoutRenderingAFinishedFrameTwice) {
  v1::SubmitJobRequest request = SmallJob("scenes/animated/scene.json", 96, 24);
  request.set_frame_start(1);
  request.set_frame_end(4);
  v1::Job job;
  ASSERT_EQ(Submit(request, &job), absl::StatusCode::kOk);
  v1::Job queued;
  ASSERT_EQ(Submit(SmallJob("scenes/cornell-box/scene.json"), &queued), absl::StatusCode::kOk);
  // Kill the daemon as soon as the first frame is finished and the second is rendering.
  Watch(job.id(), [](const v1::JobEvent& e) {
    return e.job().frames_done() >= 1 && e.kind() == v1::JobEvent::KIND_TILE_DONE;
  });
  const v1::Job before = Get(job.id());
  ASSERT_EQ(before.state(), v1::JOB_STATE_RUNNING);
  const int status = daemon_->Stop(SIGKILL);
  ASSERT_TRUE(WIFSIGNALED(status));
  std::map<int, double> finished;
  for (const v1::Frame& f : before.frames()) {
    if (f.state() == v1::FRAME_STATE_DONE)
      finished[f.frame()] = f.finished_at();
  }
  ASSERT_FALSE(finished.empty());

  ASSERT_TRUE(StartDaemon()) << daemon_->log();
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  EXPECT_EQ(Watch(queued.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
  const v1::Job after = Get(job.id());
  for (const v1::Frame& f : after.frames()) {
    EXPECT_EQ(f.state(), v1::FRAME_STATE_DONE);
    if (finished.contains(f.frame())) {
      EXPECT_DOUBLE_EQ(f.finished_at(), finished[f.frame()])
          << "frame " << f.frame() << " rendered twice";
    }
    EXPECT_TRUE(renderer::ReadImage(f.beauty_exr()).ok());
  }
  EXPECT_THAT(daemon_->log(), HasSubstr("requeued 1 job"));
}

TEST_F(DaemonTest, SigtermFinishesTheFrameExitsZeroAndTheJobResumes) {
  v1::SubmitJobRequest request = SmallJob("scenes/animated/scene.json", 64, 8);
  request.set_frame_start(1);
  request.set_frame_end(6);
  v1::Job job;
  ASSERT_EQ(Submit(request, &job), absl::StatusCode::kOk);
  Watch(job.id(), [](const v1::JobEvent& e) { return e.kind() == v1::JobEvent::KIND_TILE_DONE; });
  const int status = daemon_->Stop(SIGTERM);
  ASSERT_TRUE(WIFEXITED(status)) << daemon_->log();
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_THAT(daemon_->log(), HasSubstr("draining"));
  ASSERT_TRUE(StartDaemon());
  const v1::Job requeued = Get(job.id());
  EXPECT_NE(requeued.state(), v1::JOB_STATE_FAILED);
  EXPECT_GE(requeued.frames_done(), 1);  // the frame in flight at SIGTERM was finished
  EXPECT_EQ(Watch(job.id()).back().job().state(), v1::JOB_STATE_SUCCEEDED);
}

TEST(DaemonConfigTest, TheConfigurationFileSetsTheLimits) {
  TempDir dir;
  const std::string config =
      dir.Write("node.toml", "threads = 1\n[limits]\nmax_samples_per_pixel = 8\n");
  DaemonProcess daemon(dir.File("state"), {"--config", config});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  auto stub = daemon.Stub();
  v1::SubmitJobRequest request = SmallJob("scenes/cornell-box/scene.json", 16, 16);
  grpc::ClientContext context;
  v1::SubmitJobResponse response;
  const grpc::Status status = stub->SubmitJob(&context, request, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("limit of 8"));
  // A typo in the file stops the daemon with a message naming the key.
  const std::string bad = dir.Write("bad.toml", "[limits]\nmax_spp = 8\n");
  DaemonProcess refused(dir.File("state2"), {"--config", bad});
  EXPECT_FALSE(refused.Start());
  EXPECT_THAT(refused.log(), HasSubstr("limits.max_spp: unknown key"));
}

TEST(DaemonAuthTest, TokensAreRequiredWhenConfiguredAndBeyondLoopback) {
  TempDir dir;
  const std::string config =
      dir.Write("node.toml", "[security]\ntokens = [\"correct-horse-battery-staple\"]\n");
  DaemonProcess daemon(dir.File("state"), {"--config", config});
  ASSERT_TRUE(daemon.Start()) << daemon.log();
  auto stub = daemon.Stub();
  auto submit = [&](const std::string& token) {
    grpc::ClientContext context;
    if (!token.empty())
      context.AddMetadata("authorization", "Bearer " + token);
    v1::SubmitJobResponse response;
    return stub->SubmitJob(&context, SmallJob("scenes/cornell-box/scene.json"), &response);
  };
  EXPECT_EQ(submit("").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(submit("wrong-horse-battery-staple").error_code(), grpc::StatusCode::UNAUTHENTICATED);
  {
    // Refused calls changed nothing.
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer correct-horse-battery-staple");
    v1::ListJobsResponse listed;
    ASSERT_TRUE(stub->ListJobs(&context, v1::ListJobsRequest(), &listed).ok());
    EXPECT_EQ(listed.jobs_size(), 0);
  }
  EXPECT_TRUE(submit("correct-horse-battery-staple").ok());
  {
    // The scheme is case-insensitive (RFC 7235); the token is not.
    for (const char* header :
         {"bearer correct-horse-battery-staple", "BEARER  correct-horse-battery-staple"}) {
      grpc::ClientContext context;
      context.AddMetadata("authorization", header);
      v1::NodeStatus status;
      EXPECT_TRUE(stub->GetNodeStatus(&context, v1::GetNodeStatusRequest(), &status).ok())
          << header;
    }
    grpc::ClientContext context;
    context.AddMetadata("authorization", "bearer CORRECT-HORSE-BATTERY-STAPLE");
    v1::NodeStatus status;
    EXPECT_EQ(stub->GetNodeStatus(&context, v1::GetNodeStatusRequest(), &status).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  std::string out;
  // Capacity control and uploads are guarded too; a refused drain or lock changes nothing.
  const std::string cli = std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() + " ";
  for (const char* command : {"drain --immediate", "lock all", "report",
                              "upload " RENDERNODE_SOURCE_DIR "/scenes/materials"}) {
    EXPECT_EQ(RunCommand(cli + command, &out), 2) << command << ": " << out;
    EXPECT_THAT(out, HasSubstr("unauthenticated")) << command;
  }
  ASSERT_EQ(RunCommand(cli + "--token correct-horse-battery-staple --json report", &out), 0);
  EXPECT_THAT(out, HasSubstr("NODE_STATE_UP"));
  EXPECT_THAT(out, HasSubstr("\"coresLocked\": 0"));
  EXPECT_EQ(RunCommand(std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() + " status",
                       &out),
            2);
  EXPECT_THAT(out, HasSubstr("unauthenticated"));
  EXPECT_EQ(RunCommand(std::string(RENDERNODE_CLI_PATH) + " --node " + daemon.address() +
                           " --token correct-horse-battery-staple status",
                       &out),
            0)
      << out;
  // Beyond loopback without tokens the daemon refuses to start.
  DaemonProcess open_node(dir.File("state2"), {"--listen", "0.0.0.0:0"});
  EXPECT_FALSE(open_node.Start());
  EXPECT_THAT(open_node.log(), HasSubstr("requires [security] tokens"));
}

TEST_F(DaemonTest, ASecondDaemonCannotShareTheStateDirectory) {
  DaemonProcess second(state_.File("state"));
  EXPECT_FALSE(second.Start());
  EXPECT_THAT(second.log(), HasSubstr("in use by another rendernoded"));
}

}  // namespace
}  // namespace rendernode::testing
