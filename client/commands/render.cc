// rendernode render: submit a scene (or an uploaded bundle) and follow it, or render locally.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "client/commands/rpc.h"
#include "client/local_render.h"

namespace rendernode::client {
namespace {

namespace fs = std::filesystem;

void SetSubdivisionAndFilter(const RenderOptions& o, v1::SubmitJobRequest* request) {
  if (o.subdivision == "quadtree") {
    request->set_subdivision(v1::SUBDIVISION_QUAD_TREE);
  } else if (o.subdivision == "kdtree") {
    request->set_subdivision(v1::SUBDIVISION_KD_TREE);
  } else if (o.subdivision == "pixels") {
    request->set_subdivision(v1::SUBDIVISION_SORTED_PIXELS);
  } else if (o.subdivision == "fixed") {
    request->set_subdivision(v1::SUBDIVISION_FIXED);
  }
  if (o.filter == "box") {
    request->set_filter(v1::PIXEL_FILTER_BOX);
  } else if (o.filter == "gaussian") {
    request->set_filter(v1::PIXEL_FILTER_GAUSSIAN);
  }
}

v1::SubmitJobRequest SubmitRequest(const RenderOptions& o) {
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
  SetSubdivisionAndFilter(o, &request);
  request.set_technique(o.technique);
  for (const auto& [object, technique] : o.technique_overrides) {
    v1::TechniqueOverride* t = request.add_technique_overrides();
    t->set_object(object);
    t->set_technique(technique);
  }
  request.set_allow_idle_tests(o.allow_idle_tests);
  request.set_max_error(o.max_error);
  if (o.noise_threshold) {
    request.set_has_noise_threshold(true);
    request.set_noise_threshold(*o.noise_threshold);
  }
  request.set_min_spp(o.min_spp);
  return request;
}

int Submit(const RenderOptions& o, const GlobalOptions& g) {
  auto stub = Connect(g);
  grpc::ClientContext context;
  Authorize(&context, g);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  v1::SubmitJobResponse response;
  const grpc::Status status = stub->SubmitJob(&context, SubmitRequest(o), &response);
  if (!status.ok()) {
    return ReportRpcError("submit " + o.scene, status, g);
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
    PrintedJson(g, job);
    return kExitOk;
  }
  return FollowJob(*stub, job.id(), g);
}

class RenderCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("render", "Render a scene and follow its progress");
    cmd_->footer(kExitCodes);
    auto* scene = cmd_->add_option("scene", o_.scene, "Scene JSON file")->check(CLI::ExistingFile);
    cmd_->add_option("--bundle", o_.bundle_id,
                     "Render a bundle uploaded with 'rendernode upload' instead of a scene file")
        ->excludes(scene);
    cmd_->add_option("--frames", frames_, "Frame range A-B, or one frame N (default: the scene's)");
    cmd_->add_option("--spp", o_.spp, "Samples per pixel (default: the scene's)")
        ->check(CLI::Range(1, 1 << 24));
    cmd_->add_option(
            "--noise-threshold", o_.noise_threshold,
            "Adaptive sampling: a pixel stops once its noise (its error in linear radiance, "
            "scaled to 64 samples) is below this "
            "(0.01 clean, 0.05 draft, 0.1 preview; 0 = off; default: the scene's); "
            "--spp is then the most a pixel takes")
        ->check(CLI::Range(0.0, 1.0));
    cmd_->add_option("--min-spp", o_.min_spp,
                     "Adaptive sampling: no pixel stops before this many samples "
                     "(default: the scene's, else spp/16 within 16-64)")
        ->check(CLI::Range(1, 1 << 24));
    cmd_->add_option("--resolution", resolution_, "Image size WxH (default: the scene's)");
    cmd_->add_option("--max-depth", o_.max_depth,
                     "Maximum path depth (default: the scene's, else 16)")
        ->check(CLI::Range(1, 1 << 16));
    cmd_->add_option("--seed", o_.seed, "Random seed (same seed, same image)");
    cmd_->add_option("--out", o_.out,
                     "Output directory (default: node's state dir; ./renders with --local)");
    cmd_->add_option("--filter", o_.filter, "Pixel filter")
        ->check(CLI::IsMember({"box", "gaussian"}));
    cmd_->add_flag("--local", local_, "Render in this process, without a daemon");
    cmd_->add_option("--threads", o_.threads, "Threads for --local (0 = all)")
        ->check(CLI::Range(0, 1024));
    cmd_->add_flag("--detach", o_.detach, "Submit and return without following");
    cmd_->add_option("--priority", o_.priority, "Higher runs first (-1000..1000)")
        ->check(CLI::Range(-1000, 1000));
    cmd_->add_option("--deadline", o_.deadline, "When the job should be done (Unix seconds)")
        ->check(CLI::NonNegativeNumber);
    cmd_->add_option("--memory-limit", o_.memory_limit_mb,
                     "Memory one frame may use, MiB (default: the node's limit)")
        ->check(CLI::NonNegativeNumber);
    cmd_->add_option("--region", region_, "Render only pixels x0,y0,x1,y1 (half-open)");
    cmd_->add_option(
            "--subdivision", o_.subdivision,
            "Tasks: quadtree (default) / kdtree by predicted cost, or fixed buckets in scan order")
        ->check(CLI::IsMember({"fixed", "quadtree", "kdtree", "pixels"}));
    cmd_->add_option("--technique", techniques_,
                     "Technique for the frame (NAME: path, vpl, irradiance_cache, vrl, raster, "
                     "raster+irradiance_cache, raster+vpl) or for one object "
                     "(OBJECT=NAME), repeatable; later ones win (default: the scene's)");
    cmd_->add_option("--max-error", o_.max_error,
                     "With --deadline: the most error (rel_rmse) an idle-time decision applied to "
                     "meet it may add (default: the decision's own threshold)")
        ->check(CLI::Range(0.0, 9.99));
    cmd_->add_flag("--allow-idle-tests", o_.allow_idle_tests,
                   "Let the node test cheaper techniques and sample counts on these frames when "
                   "it is idle (rendernode decisions shows what it found)");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    if (const int rc = ParseTexts(); rc != kExitOk) {
      return rc;
    }
    return local_ ? RenderLocally(o_) : Submit(o_, global);
  }

 private:
  // Checks the combination of options and parses the textual ones into `o_`.
  int ParseTexts() {
    auto usage = [](const std::string& message) {
      std::cerr << "error: " << message << "\n";
      return kExitUsage;
    };
    if (o_.scene.empty() == o_.bundle_id.empty()) {
      return usage("give a scene file or --bundle ID");
    }
    if (local_ && !o_.bundle_id.empty()) {
      return usage("--bundle renders on a node; it is not available with --local");
    }
    if (!frames_.empty()) {
      o_.frames = ParsePair(frames_, std::regex(R"((-?\d+)(?:-(-?\d+))?)"));
      if (!o_.frames || o_.frames->second < o_.frames->first) {
        return usage("--frames: expected A-B with A <= B, or N; got \"" + frames_ + "\"");
      }
    }
    if (!resolution_.empty()) {
      o_.resolution = ParsePair(resolution_, std::regex(R"((\d+)x(\d+))"));
      if (!o_.resolution || o_.resolution->first < 1 || o_.resolution->second < 1) {
        return usage("--resolution: expected WxH, got \"" + resolution_ + "\"");
      }
    }
    if (!region_.empty()) {
      std::smatch m;
      if (!std::regex_match(region_, m, std::regex(R"((\d+),(\d+),(\d+),(\d+))"))) {
        return usage("--region: expected x0,y0,x1,y1, got \"" + region_ + "\"");
      }
      o_.region = {std::stoi(m[1]), std::stoi(m[2]), std::stoi(m[3]), std::stoi(m[4])};
    }
    if (!ParseTechniques(techniques_, &o_.technique, &o_.technique_overrides)) {
      return kExitUsage;
    }
    if (local_ && !o_.subdivision.empty() && o_.subdivision != "fixed") {
      return usage("--subdivision " + o_.subdivision +
                   " needs the node's performance images; it is not available with --local");
    }
    return kExitOk;
  }

  CLI::App* cmd_ = nullptr;
  RenderOptions o_;
  std::string frames_, resolution_, region_;
  std::vector<std::string> techniques_;
  bool local_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeRenderCommand() {
  return std::make_unique<RenderCommand>();
}

}  // namespace rendernode::client
