// rendernode estimate: a frame's predicted cost, optionally split into equal-cost regions.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

namespace fs = std::filesystem;

void PrintEstimate(const v1::FrameEstimate& e) {
  std::printf("predicted %.3f CPU seconds (mean %.3g s/pixel, p99 %.3g, max %.3g)\n",
              e.predicted_seconds(), e.mean_pixel_seconds(), e.p99_pixel_seconds(),
              e.max_pixel_seconds());
  std::printf("  from the %s; %.1f%% of pixels tracked\n", e.source().c_str(),
              100 * e.valid_fraction());
  for (int i = 0; i < e.regions_size(); ++i) {
    const v1::PredictedRegion& r = e.regions(i);
    std::printf("  region %d: --region %d,%d,%d,%d  predicted %.3f s\n", i, r.region().x0(),
                r.region().y0(), r.region().x1(), r.region().y1(), r.predicted_seconds());
  }
  for (const v1::TechniqueEstimate& t : e.techniques()) {
    std::printf("  technique %-24s %8lld pixels  predicted %.3f s", t.technique().c_str(),
                static_cast<long long>(t.pixels()), t.predicted_seconds());
    if (t.measured_seconds() > 0) {
      std::printf("  (at this node's measured cost of the technique: %.3f s)",
                  t.measured_seconds());
    }
    std::printf("\n");
  }
  for (const v1::ObjectTechnique& c : e.auto_choices()) {
    std::printf("  auto: %s -> %s (%s)\n", c.object().c_str(), c.technique().c_str(),
                c.reason().c_str());
  }
}

class EstimateCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("estimate", "Predict a frame's cost; split it for K nodes");
    cmd_->add_option("scene", scene_, "Scene JSON file")->required()->check(CLI::ExistingFile);
    cmd_->add_option("--frame", frame_, "Frame (default: the scene's first)");
    cmd_->add_option("--resolution", resolution_, "Image size WxH (default: the scene's)");
    cmd_->add_option("--spp", spp_, "Samples per pixel (default: the scene's)")
        ->check(CLI::Range(1, 1 << 24));
    cmd_->add_option("--split", split_, "Also split into K equal-cost regions")
        ->check(CLI::Range(0, 4096));
    cmd_->add_option("--technique", techniques_,
                     "As for render: NAME (auto, path, ...) or OBJECT=NAME, repeatable");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    v1::EstimateFrameRequest request;
    std::error_code ec;
    request.set_scene_path(fs::absolute(scene_, ec).lexically_normal().string());
    request.set_frame(frame_);
    request.set_samples_per_pixel(spp_);
    request.set_split(split_);
    if (!resolution_.empty()) {
      const auto wh = ParsePair(resolution_, std::regex(R"((\d+)x(\d+))"));
      if (!wh) {
        std::cerr << "error: --resolution: expected WxH, got \"" << resolution_ << "\"\n";
        return kExitUsage;
      }
      request.set_width(wh->first);
      request.set_height(wh->second);
    }
    std::string technique;
    std::vector<std::pair<std::string, std::string>> overrides;
    if (!ParseTechniques(techniques_, &technique, &overrides)) {
      return kExitUsage;
    }
    request.set_technique(technique);
    for (const auto& [object, name] : overrides) {
      v1::TechniqueOverride* o = request.add_technique_overrides();
      o->set_object(object);
      o->set_technique(name);
    }
    v1::FrameEstimate response;
    if (int rc = Unary(global, "estimate " + scene_, request, &response,
                       &v1::RenderNode::Stub::EstimateFrame)) {
      return rc;
    }
    if (!PrintedJson(global, response)) {
      PrintEstimate(response);
    }
    return kExitOk;
  }

 private:
  CLI::App* cmd_ = nullptr;
  std::string scene_, resolution_;
  std::vector<std::string> techniques_;
  int frame_ = 0, spp_ = 0, split_ = 0;
};

}  // namespace

std::unique_ptr<Command> MakeEstimateCommand() {
  return std::make_unique<EstimateCommand>();
}

}  // namespace rendernode::client
