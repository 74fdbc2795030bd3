// rendernode merge: the EXRs of a frame rendered as regions (a K-way split, one region per
// node) assembled into the frame, with each region's render time to show the split balanced.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "client/commands/command.h"
#include "renderer/io/region_merge.h"

namespace rendernode::client {
namespace {

namespace fs = std::filesystem;

// The performance image written beside a frame's beauty or AOV EXR (<stem>.<frame>.pi.exr).
std::string SiblingPerformanceImage(const std::string& path) {
  for (const char* suffix : {".pi.exr", ".aovs.exr", ".exr"}) {
    const std::string s(suffix);
    if (path.size() > s.size() && path.compare(path.size() - s.size(), s.size(), s) == 0) {
      return s == ".pi.exr" ? std::string() : path.substr(0, path.size() - s.size()) + ".pi.exr";
    }
  }
  return {};
}

class MergeCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("merge",
                              "Assemble a frame from the EXRs of its regions (beauty, AOVs or PI)");
    cmd_->add_option("output", output_, "The frame's EXR to write")->required();
    cmd_->add_option("regions", inputs_,
                     "The regions' EXRs, all of one kind; FILE@x0,y0,x1,y1 gives a region "
                     "for a file that does not carry one")
        ->required();
    cmd_->footer(
        "Files rendered with --region carry their region (EXR attribute rendernode:region). "
        "Overlapping regions, gaps, and files of another size or other channels are refused. "
        "Each region's render time comes from the performance image (the input itself, or "
        "the .pi.exr beside it).");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    std::vector<renderer::RegionInput> inputs;
    for (const std::string& arg : inputs_) {
      renderer::RegionInput in;
      in.path = arg;
      if (const size_t at = arg.rfind('@'); at != std::string::npos && !fs::exists(arg)) {
        in.path = arg.substr(0, at);
        in.region = renderer::ParseRegion(arg.substr(at + 1));
        if (!in.region) {
          std::fprintf(stderr, "error: %s: expected FILE@x0,y0,x1,y1\n", arg.c_str());
          return kExitUsage;
        }
      }
      inputs.push_back(std::move(in));
    }
    absl::StatusOr<renderer::MergeResult> merged = renderer::MergeRegions(inputs);
    if (!merged.ok()) {
      std::fprintf(stderr, "error: %s\n", std::string(merged.status().message()).c_str());
      return kExitUsage;
    }
    if (absl::Status s = renderer::WriteImage(merged->image, output_); !s.ok()) {
      std::fprintf(stderr, "error: %s\n", std::string(s.message()).c_str());
      return kExitUsage;
    }
    Report(*merged, global.json);
    return kExitOk;
  }

 private:
  // Each region's seconds: the input's own time channel, else its performance image's.
  static void FillSeconds(renderer::MergeResult* merged) {
    for (renderer::MergedRegion& r : merged->regions) {
      if (r.seconds) {
        continue;
      }
      const std::string pi = SiblingPerformanceImage(r.path);
      if (pi.empty() || !fs::exists(pi)) {
        continue;
      }
      absl::StatusOr<renderer::DecodedImage> image = renderer::ReadImage(pi);
      if (!image.ok()) {
        continue;
      }
      r.seconds = renderer::RegionSeconds(*image, r.region);
    }
  }

  void Report(renderer::MergeResult& merged, bool json) const {
    FillSeconds(&merged);
    double total = 0, most = 0;
    int timed = 0;
    for (const renderer::MergedRegion& r : merged.regions) {
      if (r.seconds) {
        total += *r.seconds;
        most = std::max(most, *r.seconds);
        ++timed;
      }
    }
    if (json) {
      std::printf("{\"output\": \"%s\", \"regions\": [", output_.c_str());
      for (size_t i = 0; i < merged.regions.size(); ++i) {
        const renderer::MergedRegion& r = merged.regions[i];
        std::printf("%s{\"file\": \"%s\", \"region\": [%d, %d, %d, %d], \"pixels\": %lld",
                    i ? ", " : "", r.path.c_str(), r.region[0], r.region[1], r.region[2],
                    r.region[3], static_cast<long long>(r.pixels));
        if (r.seconds) {
          std::printf(", \"seconds\": %.6f", *r.seconds);
        }
        std::printf("}");
      }
      std::printf("]}\n");
      return;
    }
    std::printf("merged %zu regions into %s (%dx%d, %zu channels)\n", merged.regions.size(),
                output_.c_str(), merged.image.width, merged.image.height,
                merged.image.channel_names.size());
    for (const renderer::MergedRegion& r : merged.regions) {
      std::printf("  %-40s region %d,%d,%d,%d  %8lld pixels", r.path.c_str(), r.region[0],
                  r.region[1], r.region[2], r.region[3], static_cast<long long>(r.pixels));
      if (r.seconds) {
        std::printf("  %.3f render-thread s (%.0f%% of the frame)", *r.seconds,
                    total > 0 ? 100 * *r.seconds / total : 0);
      }
      std::printf("\n");
    }
    if (timed == static_cast<int>(merged.regions.size()) && timed > 0 && total > 0) {
      std::printf("  balance: the slowest region took %.2fx the mean\n", most / (total / timed));
    }
  }

  CLI::App* cmd_ = nullptr;
  std::string output_;
  std::vector<std::string> inputs_;
};

}  // namespace

std::unique_ptr<Command> MakeMergeCommand() {
  return std::make_unique<MergeCommand>();
}

}  // namespace rendernode::client
