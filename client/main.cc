// rendernode: command-line client of rendernoded.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <regex>

#include <CLI/CLI.hpp>

#include "client/bundle_upload.h"
#include "client/cli.h"
#include "client/local_render.h"

namespace rc = rendernode::client;
namespace v1 = rendernode::v1;
namespace fs = std::filesystem;

namespace {

constexpr const char* kExitCodes =
    "Exit codes: 0 success, 1 job failed or cancelled, 2 bad usage or request rejected by the "
    "node, 3 node unreachable or not taking work (drained, shutting down).";

std::optional<std::pair<int, int>> ParsePair(const std::string& text, const std::regex& re) {
  std::smatch m;
  if (!std::regex_match(text, m, re)) {
    return std::nullopt;
  }
  const int a = std::stoi(m[1].str());
  const int b = m[2].matched ? std::stoi(m[2].str()) : a;
  return std::make_pair(a, b);
}

int Submit(const rc::RenderOptions& o, const rc::GlobalOptions& g) {
  v1::SubmitJobRequest request;
  std::error_code ec;
  if (!o.bundle_id.empty()) {
    request.set_bundle_id(o.bundle_id);
  } else {
    request.set_scene_path(fs::absolute(o.scene, ec).lexically_normal().string());
  }
  if (o.frames) {
    request.set_frame_start(o.frames->first);
    request.set_frame_end(o.frames->second);
  }
  if (o.resolution) {
    request.set_width(o.resolution->first);
    request.set_height(o.resolution->second);
  }
  request.set_samples_per_pixel(o.spp);
  request.set_max_depth(o.max_depth);
  if (o.seed) {
    request.set_has_seed(true);
    request.set_seed(*o.seed);
  }
  if (!o.out.empty()) {
    request.set_output_dir(fs::absolute(o.out, ec).lexically_normal().string());
  }
  request.set_priority(o.priority);
  request.set_deadline(o.deadline);
  request.set_memory_limit_mb(o.memory_limit_mb);
  if (o.region) {
    v1::Region* region = request.mutable_region();
    region->set_x0((*o.region)[0]);
    region->set_y0((*o.region)[1]);
    region->set_x1((*o.region)[2]);
    region->set_y1((*o.region)[3]);
  }
  if (o.subdivision == "quadtree") {
    request.set_subdivision(v1::SUBDIVISION_QUAD_TREE);
  } else if (o.subdivision == "kdtree") {
    request.set_subdivision(v1::SUBDIVISION_KD_TREE);
  } else if (o.subdivision == "pixels") {
    request.set_subdivision(v1::SUBDIVISION_SORTED_PIXELS);
  } else if (o.subdivision == "fixed") {
    request.set_subdivision(v1::SUBDIVISION_FIXED);
  }
  if (o.filter == "box") {
    request.set_filter(v1::PIXEL_FILTER_BOX);
  } else if (o.filter == "gaussian") {
    request.set_filter(v1::PIXEL_FILTER_GAUSSIAN);
  }
  auto stub = rc::Connect(g);
  grpc::ClientContext context;
  rc::Authorize(&context, g);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  v1::SubmitJobResponse response;
  const grpc::Status status = stub->SubmitJob(&context, request, &response);
  if (!status.ok()) {
    return rc::ReportRpcError("submit " + o.scene, status, g);
  }
  const v1::Job& job = response.job();
  if (!g.json) {
    std::printf("submitted job %s: %s frames %d-%d, %dx%d, %d spp -> %s\n", job.id().c_str(),
                job.settings().scene_path().c_str(), job.settings().frame_start(),
                job.settings().frame_end(), job.settings().width(), job.settings().height(),
                job.settings().samples_per_pixel(), job.settings().output_dir().c_str());
    std::fflush(stdout);
  }
  if (o.detach) {
    if (g.json) {
      std::printf("%s\n", rc::ToJson(job).c_str());
    }
    return rc::kExitOk;
  }
  return rc::FollowJob(*stub, job.id(), g);
}

template <typename Request, typename Response, typename Call>
int Unary(const rc::GlobalOptions& g,
          const std::string& what,
          const Request& request,
          Response* response,
          Call call) {
  auto stub = rc::Connect(g);
  grpc::ClientContext context;
  rc::Authorize(&context, g);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  const grpc::Status status = ((*stub).*call)(&context, request, response);
  if (!status.ok()) {
    return rc::ReportRpcError(what, status, g);
  }
  return rc::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  rc::GlobalOptions global;
  if (const char* node = std::getenv("RENDERNODE_NODE"); node != nullptr && *node != '\0') {
    global.node = node;
  }
  CLI::App app{"rendernode: submit and follow render jobs on a rendernoded node"};
  app.footer(kExitCodes);
  app.require_subcommand(1);
  app.add_option("--node", global.node, "Node address host:port (env RENDERNODE_NODE)")
      ->capture_default_str();
  app.add_flag("--json", global.json, "Machine-readable JSON output");
  if (const char* token = std::getenv("RENDERNODE_TOKEN"); token != nullptr) {
    global.token = token;
  }
  app.add_option("--token", global.token,
                 "Bearer token for nodes that require one (env RENDERNODE_TOKEN)");
  for (auto [env, target] : {std::pair{"RENDERNODE_CA", &global.ca_file},
                             std::pair{"RENDERNODE_CERT", &global.cert_file},
                             std::pair{"RENDERNODE_KEY", &global.key_file}}) {
    if (const char* v = std::getenv(env); v != nullptr) {
      *target = v;
    }
  }
  app.add_flag("--tls", global.tls, "Connect with TLS, trusting the system's CAs");
  app.add_option("--ca", global.ca_file,
                 "Connect with TLS, trusting this CA's PEM certificate (env RENDERNODE_CA)");
  app.add_option("--cert", global.cert_file,
                 "Client certificate for mutual TLS, PEM (env RENDERNODE_CERT)");
  app.add_option("--key", global.key_file, "Private key of --cert, PEM (env RENDERNODE_KEY)");

  rc::RenderOptions render;
  std::string frames, resolution;
  bool local = false;
  auto* render_cmd = app.add_subcommand("render", "Render a scene and follow its progress");
  render_cmd->footer(kExitCodes);
  auto* scene_option =
      render_cmd->add_option("scene", render.scene, "Scene JSON file")->check(CLI::ExistingFile);
  render_cmd
      ->add_option("--bundle", render.bundle_id,
                   "Render a bundle uploaded with 'rendernode upload' instead of a scene file")
      ->excludes(scene_option);
  render_cmd->add_option("--frames", frames,
                         "Frame range A-B, or one frame N (default: the scene's)");
  render_cmd->add_option("--spp", render.spp, "Samples per pixel (default: the scene's)")
      ->check(CLI::Range(1, 1 << 24));
  render_cmd->add_option("--resolution", resolution, "Image size WxH (default: the scene's)");
  render_cmd
      ->add_option("--max-depth", render.max_depth,
                   "Maximum path depth (default: the scene's, else 16)")
      ->check(CLI::Range(1, 1 << 16));
  render_cmd->add_option("--seed", render.seed, "Random seed (same seed, same image)");
  render_cmd->add_option("--out", render.out,
                         "Output directory (default: node's state dir; ./renders with --local)");
  render_cmd->add_option("--filter", render.filter, "Pixel filter")
      ->check(CLI::IsMember({"box", "gaussian"}));
  render_cmd->add_flag("--local", local, "Render in this process, without a daemon");
  render_cmd->add_option("--threads", render.threads, "Threads for --local (0 = all)")
      ->check(CLI::Range(0, 1024));
  render_cmd->add_flag("--detach", render.detach, "Submit and return without following");
  render_cmd->add_option("--priority", render.priority, "Higher runs first (-1000..1000)")
      ->check(CLI::Range(-1000, 1000));
  render_cmd
      ->add_option("--deadline", render.deadline, "When the job should be done (Unix seconds)")
      ->check(CLI::NonNegativeNumber);
  render_cmd
      ->add_option("--memory-limit", render.memory_limit_mb,
                   "Memory one frame may use, MiB (default: the node's limit)")
      ->check(CLI::NonNegativeNumber);
  std::string region_text;
  render_cmd->add_option("--region", region_text, "Render only pixels x0,y0,x1,y1 (half-open)");
  render_cmd
      ->add_option(
          "--subdivision", render.subdivision,
          "Tasks: quadtree (default) / kdtree by predicted cost, or fixed buckets in scan order")
      ->check(CLI::IsMember({"fixed", "quadtree", "kdtree", "pixels"}));

  std::string estimate_scene, estimate_resolution;
  int estimate_frame = 0, estimate_spp = 0, estimate_split = 0;
  auto* estimate_cmd =
      app.add_subcommand("estimate", "Predict a frame's cost; split it for K nodes");
  estimate_cmd->add_option("scene", estimate_scene, "Scene JSON file")
      ->required()
      ->check(CLI::ExistingFile);
  estimate_cmd->add_option("--frame", estimate_frame, "Frame (default: the scene's first)");
  estimate_cmd->add_option("--resolution", estimate_resolution,
                           "Image size WxH (default: the scene's)");
  estimate_cmd->add_option("--spp", estimate_spp, "Samples per pixel (default: the scene's)")
      ->check(CLI::Range(1, 1 << 24));
  estimate_cmd->add_option("--split", estimate_split, "Also split into K equal-cost regions")
      ->check(CLI::Range(0, 4096));

  std::string state_filter;
  int limit = 20;
  auto* jobs_cmd = app.add_subcommand("jobs", "List jobs, newest first");
  jobs_cmd->add_option("--state", state_filter, "Only jobs in this state")
      ->check(CLI::IsMember({"queued", "running", "succeeded", "failed", "cancelled"}));
  jobs_cmd->add_option("--limit", limit, "At most this many")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();

  std::string job_id;
  auto* job_cmd = app.add_subcommand("job", "Show a job with its frames, outputs and statistics");
  job_cmd->add_option("id", job_id, "Job id")->required();
  auto* watch_cmd = app.add_subcommand("watch", "Follow a job's progress until it ends");
  watch_cmd->add_option("id", job_id, "Job id")->required();
  auto* cancel_cmd = app.add_subcommand("cancel", "Cancel a queued or running job");
  cancel_cmd->add_option("id", job_id, "Job id")->required();
  auto* status_cmd = app.add_subcommand("status", "Show the node's capacity and activity");
  bool follow = false;
  std::string upload_path;
  auto* upload_cmd = app.add_subcommand(
      "upload", "Send a scene bundle (.zip or a directory with scene.json) to the node");
  upload_cmd->add_option("path", upload_path, "Bundle .zip, or a scene directory")
      ->required()
      ->check(CLI::ExistingPath);
  auto* report_cmd = app.add_subcommand(
      "report", "Show the node's full report: cores, memory, load, state, running frame");
  bool drain_immediate = false;
  auto* drain_cmd = app.add_subcommand(
      "drain", "Stop taking work: finish the running frame (or checkpoint it with --immediate)");
  drain_cmd->add_flag("--immediate", drain_immediate,
                      "Checkpoint the running frame at its next sample pass and stop");
  auto* resume_cmd = app.add_subcommand("resume", "Take work again after a drain");
  std::string lock_count, unlock_count;
  auto* lock_cmd = app.add_subcommand("lock", "Make cores unavailable to jobs");
  lock_cmd->add_option("cores", lock_count, "How many cores, or 'all'")->required();
  auto* unlock_cmd = app.add_subcommand("unlock", "Give locked cores back to jobs");
  unlock_cmd->add_option("cores", unlock_count, "How many cores, or 'all'")->required();
  auto* logs_cmd = app.add_subcommand("logs", "Print a job's log");
  logs_cmd->add_option("id", job_id, "Job id")->required();
  logs_cmd->add_flag("-f,--follow", follow, "Keep printing until the job ends");
  int fetch_frame = 0;
  bool fetch_frame_set = false;
  std::string fetch_kind = "beauty", fetch_out;
  auto* fetch_cmd = app.add_subcommand("fetch", "Download an output file of a finished frame");
  fetch_cmd->add_option("id", job_id, "Job id")->required();
  fetch_cmd->add_option("--frame", fetch_frame, "Frame (default: the job's first)")
      ->each([&](const std::string&) { fetch_frame_set = true; });
  fetch_cmd->add_option("--kind", fetch_kind, "Which file")
      ->check(CLI::IsMember({"beauty", "png", "aovs", "pi"}))
      ->capture_default_str();
  fetch_cmd->add_option("--out", fetch_out, "Where to write it (default: its name, here)");
  std::string constants_scene;
  std::vector<std::string> constants_set;
  auto* constants_cmd =
      app.add_subcommand("constants", "Show (or override) the node's cost-model constants");
  constants_cmd->add_option("scene", constants_scene, "Scene JSON (default: the node's default)")
      ->check(CLI::ExistingFile);
  constants_cmd->add_option("--set", constants_set,
                            "Override: NAME=VALUE for t_t, t_a, k_geo, k_mat, t_sample (seconds)");
  int pi_frame = 0;
  bool pi_frame_set = false;
  std::string pi_save;
  auto* pi_cmd =
      app.add_subcommand("pi", "Show where a frame's render time went (performance image)");
  pi_cmd->add_option("id", job_id, "Job id")->required();
  pi_cmd->add_option("--frame", pi_frame, "Frame (default: the job's first)")
      ->each([&](const std::string&) { pi_frame_set = true; });
  pi_cmd->add_option("--save", pi_save, "Also save the multi-channel EXR to this file");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? rc::kExitOk : rc::kExitUsage;
  }
  if (!rc::LoadTlsFiles(&global)) {
    return rc::kExitUsage;
  }

  if (render_cmd->parsed()) {
    if (render.scene.empty() == render.bundle_id.empty()) {
      std::cerr << "error: give a scene file or --bundle ID\n";
      return rc::kExitUsage;
    }
    if (local && !render.bundle_id.empty()) {
      std::cerr << "error: --bundle renders on a node; it is not available with --local\n";
      return rc::kExitUsage;
    }
    if (!frames.empty()) {
      render.frames = ParsePair(frames, std::regex(R"((-?\d+)(?:-(-?\d+))?)"));
      if (!render.frames || render.frames->second < render.frames->first) {
        std::cerr << "error: --frames: expected A-B with A <= B, or N; got \"" << frames << "\"\n";
        return rc::kExitUsage;
      }
    }
    if (!resolution.empty()) {
      render.resolution = ParsePair(resolution, std::regex(R"((\d+)x(\d+))"));
      if (!render.resolution || render.resolution->first < 1 || render.resolution->second < 1) {
        std::cerr << "error: --resolution: expected WxH, got \"" << resolution << "\"\n";
        return rc::kExitUsage;
      }
    }
    if (!region_text.empty()) {
      std::smatch m;
      if (!std::regex_match(region_text, m, std::regex(R"((\d+),(\d+),(\d+),(\d+))"))) {
        std::cerr << "error: --region: expected x0,y0,x1,y1, got \"" << region_text << "\"\n";
        return rc::kExitUsage;
      }
      render.region = {std::stoi(m[1]), std::stoi(m[2]), std::stoi(m[3]), std::stoi(m[4])};
    }
    if (local && !render.subdivision.empty() && render.subdivision != "fixed") {
      std::cerr << "error: --subdivision " << render.subdivision
                << " needs the node's performance images; it is not available with --local\n";
      return rc::kExitUsage;
    }
    return local ? rc::RenderLocally(render) : Submit(render, global);
  }
  if (estimate_cmd->parsed()) {
    v1::EstimateFrameRequest request;
    std::error_code ec;
    request.set_scene_path(fs::absolute(estimate_scene, ec).lexically_normal().string());
    request.set_frame(estimate_frame);
    request.set_samples_per_pixel(estimate_spp);
    request.set_split(estimate_split);
    if (!estimate_resolution.empty()) {
      const auto wh = ParsePair(estimate_resolution, std::regex(R"((\d+)x(\d+))"));
      if (!wh) {
        std::cerr << "error: --resolution: expected WxH, got \"" << estimate_resolution << "\"\n";
        return rc::kExitUsage;
      }
      request.set_width(wh->first);
      request.set_height(wh->second);
    }
    v1::FrameEstimate response;
    if (int rc = Unary(global, "estimate " + estimate_scene, request, &response,
                       &v1::RenderNode::Stub::EstimateFrame)) {
      return rc;
    }
    if (global.json) {
      std::printf("%s\n", rc::ToJson(response).c_str());
      return rc::kExitOk;
    }
    std::printf("predicted %.3f CPU seconds (mean %.3g s/pixel, p99 %.3g, max %.3g)\n",
                response.predicted_seconds(), response.mean_pixel_seconds(),
                response.p99_pixel_seconds(), response.max_pixel_seconds());
    std::printf("  from the %s; %.1f%% of pixels tracked\n", response.source().c_str(),
                100 * response.valid_fraction());
    for (int i = 0; i < response.regions_size(); ++i) {
      const v1::PredictedRegion& r = response.regions(i);
      std::printf("  region %d: --region %d,%d,%d,%d  predicted %.3f s\n", i, r.region().x0(),
                  r.region().y0(), r.region().x1(), r.region().y1(), r.predicted_seconds());
    }
    return rc::kExitOk;
  }
  if (jobs_cmd->parsed()) {
    v1::ListJobsRequest request;
    request.set_page_size(limit);
    const std::map<std::string, v1::JobState> states = {{"queued", v1::JOB_STATE_QUEUED},
                                                        {"running", v1::JOB_STATE_RUNNING},
                                                        {"succeeded", v1::JOB_STATE_SUCCEEDED},
                                                        {"failed", v1::JOB_STATE_FAILED},
                                                        {"cancelled", v1::JOB_STATE_CANCELLED}};
    if (!state_filter.empty()) {
      request.set_state(states.at(state_filter));
    }
    v1::ListJobsResponse response;
    if (int rc = Unary(global, "list jobs", request, &response, &v1::RenderNode::Stub::ListJobs)) {
      return rc;
    }
    if (global.json) {
      std::printf("%s\n", rc::ToJson(response).c_str());
      return rc::kExitOk;
    }
    std::printf("%-14s %-10s %-9s %-7s %s\n", "ID", "STATE", "FRAMES", "DONE", "SCENE");
    for (const v1::Job& j : response.jobs()) {
      std::printf("%-14s %-10s %4d-%-4d %3d/%-3d %s\n", j.id().c_str(),
                  rc::JobStateName(j.state()).c_str(), j.settings().frame_start(),
                  j.settings().frame_end(), j.frames_done(), j.frames_total(),
                  j.settings().scene_path().c_str());
    }
    return rc::kExitOk;
  }
  if (job_cmd->parsed() || cancel_cmd->parsed()) {
    v1::Job response;
    int rc;
    if (job_cmd->parsed()) {
      v1::GetJobRequest request;
      request.set_job_id(job_id);
      rc = Unary(global, "get job " + job_id, request, &response, &v1::RenderNode::Stub::GetJob);
    } else {
      v1::CancelJobRequest request;
      request.set_job_id(job_id);
      rc = Unary(global, "cancel job " + job_id, request, &response,
                 &v1::RenderNode::Stub::CancelJob);
    }
    if (rc != rc::kExitOk) {
      return rc;
    }
    if (global.json) {
      std::printf("%s\n", rc::ToJson(response).c_str());
    } else {
      rc::PrintJob(response, true);
    }
    return rc::kExitOk;
  }
  if (watch_cmd->parsed()) {
    auto stub = rc::Connect(global);
    return rc::FollowJob(*stub, job_id, global);
  }
  if (pi_cmd->parsed()) {
    if (!pi_frame_set) {
      v1::GetJobRequest get;
      get.set_job_id(job_id);
      v1::Job job;
      if (int rc = Unary(global, "get job " + job_id, get, &job, &v1::RenderNode::Stub::GetJob)) {
        return rc;
      }
      pi_frame = job.settings().frame_start();
    }
    v1::GetPerformanceImageRequest request;
    request.set_job_id(job_id);
    request.set_frame(pi_frame);
    request.set_include_exr(!pi_save.empty());
    v1::PerformanceImage response;
    if (int rc = Unary(global, "performance image of " + job_id, request, &response,
                       &v1::RenderNode::Stub::GetPerformanceImage)) {
      return rc;
    }
    if (!pi_save.empty()) {
      std::ofstream out(pi_save, std::ios::binary);
      if (!out.write(response.exr().data(), static_cast<std::streamsize>(response.exr().size()))) {
        std::cerr << "error: cannot write " << pi_save << "\n";
        return rc::kExitUsage;
      }
    }
    if (global.json) {
      response.clear_exr();
      std::printf("%s\n", rc::ToJson(response).c_str());
      return rc::kExitOk;
    }
    std::printf("performance image of job %s frame %d (%dx%d): %s\n", job_id.c_str(), pi_frame,
                response.width(), response.height(), response.path().c_str());
    std::printf("  %-16s %14s %12s %12s %12s %12s\n", "channel", "sum", "mean", "p50", "p99",
                "max");
    for (const v1::PerformanceChannel& c : response.channels()) {
      std::printf("  %-16s %14.6g %12.6g %12.6g %12.6g %12.6g\n", c.name().c_str(), c.sum(),
                  c.mean(), c.p50(), c.p99(), c.max());
    }
    if (!pi_save.empty()) {
      std::printf("saved %s\n", pi_save.c_str());
    }
    return rc::kExitOk;
  }
  if (constants_cmd->parsed()) {
    std::error_code ec;
    const std::string scene_path =
        constants_scene.empty() ? ""
                                : fs::absolute(constants_scene, ec).lexically_normal().string();
    v1::GetCostConstantsRequest get;
    get.set_scene_path(scene_path);
    v1::CostConstants current;
    if (int rc = Unary(global, "cost constants", get, &current,
                       &v1::RenderNode::Stub::GetCostConstants)) {
      return rc;
    }
    if (!constants_set.empty()) {
      v1::SetCostConstantsRequest set;
      set.set_scene_path(scene_path);
      v1::CostConstants* c = set.mutable_constants();
      *c = current;
      c->clear_history();
      for (const std::string& item : constants_set) {
        const size_t eq = item.find('=');
        const std::string name = item.substr(0, eq);
        double value = 0;
        try {
          value = std::stod(item.substr(eq == std::string::npos ? item.size() : eq + 1));
        } catch (const std::exception&) {
          std::cerr << "error: --set " << item << ": expected NAME=NUMBER\n";
          return rc::kExitUsage;
        }
        if (name == "t_t")
          c->set_t_t(value);
        else if (name == "t_a")
          c->set_t_a(value);
        else if (name == "k_geo")
          c->set_k_geo(value);
        else if (name == "k_mat")
          c->set_k_mat(value);
        else if (name == "t_sample")
          c->set_t_sample(value);
        else {
          std::cerr << "error: --set: unknown constant \"" << name
                    << "\" (t_t, t_a, k_geo, k_mat, t_sample)\n";
          return rc::kExitUsage;
        }
      }
      if (int rc = Unary(global, "set cost constants", set, &current,
                         &v1::RenderNode::Stub::SetCostConstants)) {
        return rc;
      }
    }
    if (global.json) {
      std::printf("%s\n", rc::ToJson(current).c_str());
      return rc::kExitOk;
    }
    std::printf(
        "cost constants (%s%s): t_t %.4g s  t_a %.4g s  k_geo %.4g  k_mat %.4g s  t_sample %.4g "
        "s\n",
        current.source().c_str(),
        current.job_id().empty()
            ? ""
            : (", job " + current.job_id() + " frame " + std::to_string(current.frame())).c_str(),
        current.t_t(), current.t_a(), current.k_geo(), current.k_mat(), current.t_sample());
    for (const v1::CostConstants& h : current.history()) {
      std::printf("  %-8s job %-14s frame %4d: t_t %.4g t_a %.4g k_mat %.4g t_sample %.4g\n",
                  h.source().c_str(), h.job_id().c_str(), h.frame(), h.t_t(), h.t_a(), h.k_mat(),
                  h.t_sample());
    }
    return rc::kExitOk;
  }
  if (logs_cmd->parsed()) {
    v1::StreamLogRequest request;
    request.set_job_id(job_id);
    request.set_follow(follow);
    auto stub = rc::Connect(global);
    grpc::ClientContext context;
    rc::Authorize(&context, global);
    auto reader = stub->StreamLog(&context, request);
    v1::LogLine line;
    while (reader->Read(&line)) {
      std::printf("%s\n", line.text().c_str());
      std::fflush(stdout);
    }
    const grpc::Status status = reader->Finish();
    return status.ok() ? rc::kExitOk : rc::ReportRpcError("logs " + job_id, status, global);
  }
  if (fetch_cmd->parsed()) {
    if (!fetch_frame_set) {
      v1::GetJobRequest get;
      get.set_job_id(job_id);
      v1::Job job;
      if (int rc = Unary(global, "get job " + job_id, get, &job, &v1::RenderNode::Stub::GetJob)) {
        return rc;
      }
      fetch_frame = job.settings().frame_start();
    }
    const std::map<std::string, v1::OutputKind> kinds = {{"beauty", v1::OUTPUT_KIND_BEAUTY_EXR},
                                                         {"png", v1::OUTPUT_KIND_BEAUTY_PNG},
                                                         {"aovs", v1::OUTPUT_KIND_AOVS},
                                                         {"pi", v1::OUTPUT_KIND_PERFORMANCE}};
    v1::FetchOutputRequest request;
    request.set_job_id(job_id);
    request.set_frame(fetch_frame);
    request.set_kind(kinds.at(fetch_kind));
    auto stub = rc::Connect(global);
    grpc::ClientContext context;
    rc::Authorize(&context, global);
    auto reader = stub->FetchOutput(&context, request);
    v1::OutputChunk chunk;
    std::ofstream out;
    std::string target = fetch_out;
    int64_t written = 0, total = 0;
    while (reader->Read(&chunk)) {
      if (!out.is_open()) {
        if (target.empty())
          target = chunk.file_name();
        total = chunk.total_size();
        out.open(target, std::ios::binary | std::ios::trunc);
        if (!out) {
          std::cerr << "error: cannot write " << target << "\n";
          context.TryCancel();
          return rc::kExitUsage;
        }
      }
      out.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
      written += static_cast<int64_t>(chunk.data().size());
    }
    const grpc::Status status = reader->Finish();
    if (!status.ok()) {
      return rc::ReportRpcError("fetch " + job_id, status, global);
    }
    std::printf("wrote %s (%lld of %lld bytes)\n", target.c_str(), static_cast<long long>(written),
                static_cast<long long>(total));
    return written == total ? rc::kExitOk : rc::kExitJobFailed;
  }
  if (upload_cmd->parsed()) {
    return rc::UploadBundle(upload_path, global);
  }
  if (report_cmd->parsed() || drain_cmd->parsed() || resume_cmd->parsed() || lock_cmd->parsed() ||
      unlock_cmd->parsed()) {
    v1::NodeReport report;
    int code = rc::kExitOk;
    // "all" or a positive count of cores.
    auto parse_cores = [&](const std::string& text, int* cores, bool* all) {
      if (text == "all") {
        *all = true;
        return true;
      }
      try {
        size_t used = 0;
        *cores = std::stoi(text, &used);
        return used == text.size() && *cores > 0;
      } catch (const std::exception&) {
        return false;
      }
    };
    if (report_cmd->parsed()) {
      code = Unary(global, "node report", v1::GetNodeReportRequest(), &report,
                   &v1::RenderNode::Stub::GetNodeReport);
    } else if (drain_cmd->parsed()) {
      v1::DrainNodeRequest request;
      request.set_mode(drain_immediate ? v1::DrainNodeRequest::MODE_IMMEDIATE
                                       : v1::DrainNodeRequest::MODE_LAZY);
      code = Unary(global, "drain", request, &report, &v1::RenderNode::Stub::DrainNode);
    } else if (resume_cmd->parsed()) {
      code = Unary(global, "resume", v1::ResumeNodeRequest(), &report,
                   &v1::RenderNode::Stub::ResumeNode);
    } else {
      const bool locking = lock_cmd->parsed();
      const std::string& text = locking ? lock_count : unlock_count;
      int cores = 0;
      bool all = false;
      if (!parse_cores(text, &cores, &all)) {
        std::fprintf(stderr, "error: cores: expected a positive number or 'all', got '%s'\n",
                     text.c_str());
        return rc::kExitUsage;
      }
      if (locking) {
        v1::LockCoresRequest request;
        request.set_cores(cores);
        request.set_all(all);
        code = Unary(global, "lock", request, &report, &v1::RenderNode::Stub::LockCores);
      } else {
        v1::UnlockCoresRequest request;
        request.set_cores(cores);
        request.set_all(all);
        code = Unary(global, "unlock", request, &report, &v1::RenderNode::Stub::UnlockCores);
      }
    }
    if (code != rc::kExitOk) {
      return code;
    }
    if (global.json) {
      std::printf("%s\n", rc::ToJson(report).c_str());
    } else {
      rc::PrintNodeReport(report, global.node);
    }
    return rc::kExitOk;
  }
  if (status_cmd->parsed()) {
    v1::NodeStatus response;
    if (int rc = Unary(global, "node status", v1::GetNodeStatusRequest(), &response,
                       &v1::RenderNode::Stub::GetNodeStatus)) {
      return rc;
    }
    if (global.json) {
      std::printf("%s\n", rc::ToJson(response).c_str());
      return rc::kExitOk;
    }
    std::printf("node %s (rendernoded %s) at %s, up %s%s\n", response.hostname().c_str(),
                response.version().c_str(), global.node.c_str(),
                rc::FormatDuration(response.uptime_seconds()).c_str(),
                response.draining() ? ", draining" : "");
    std::printf("  cores %d, memory %.1f GiB free of %.1f GiB\n", response.cores(),
                response.memory_available_bytes() / 1073741824.0,
                response.memory_total_bytes() / 1073741824.0);
    std::printf("  queue %d job(s), running %s\n", response.queue_length(),
                response.running_job_id().empty() ? "nothing"
                                                  : (response.running_job_id() + " frame " +
                                                     std::to_string(response.running_frame()))
                                                        .c_str());
    return rc::kExitOk;
  }
  return rc::kExitUsage;
}
