// rendernode pi: where a frame's render time went (its performance image).
#include <cstdio>
#include <fstream>
#include <iostream>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

class PerformanceImageCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("pi", "Show where a frame's render time went (performance image)");
    cmd_->add_option("id", id_, "Job id")->required();
    cmd_->add_option("--frame", frame_, "Frame (default: the job's first)")
        ->each([&](const std::string&) { frame_set_ = true; });
    cmd_->add_option("--save", save_, "Also save the multi-channel EXR to this file");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    if (!frame_set_) {
      if (int rc = FirstFrameOf(global, id_, &frame_)) {
        return rc;
      }
    }
    v1::GetPerformanceImageRequest request;
    request.set_job_id(id_);
    request.set_frame(frame_);
    request.set_include_exr(!save_.empty());
    v1::PerformanceImage response;
    if (int rc = Unary(global, "performance image of " + id_, request, &response,
                       &v1::RenderNode::Stub::GetPerformanceImage)) {
      return rc;
    }
    if (!save_.empty()) {
      std::ofstream out(save_, std::ios::binary);
      if (!out.write(response.exr().data(), static_cast<std::streamsize>(response.exr().size()))) {
        std::cerr << "error: cannot write " << save_ << "\n";
        return kExitUsage;
      }
    }
    response.clear_exr();
    if (!PrintedJson(global, response)) {
      Print(response);
    }
    return kExitOk;
  }

 private:
  void Print(const v1::PerformanceImage& pi) const {
    std::printf("performance image of job %s frame %d (%dx%d): %s\n", id_.c_str(), frame_,
                pi.width(), pi.height(), pi.path().c_str());
    std::printf("  %-16s %14s %12s %12s %12s %12s\n", "channel", "sum", "mean", "p50", "p99",
                "max");
    for (const v1::PerformanceChannel& c : pi.channels()) {
      std::printf("  %-16s %14.6g %12.6g %12.6g %12.6g %12.6g\n", c.name().c_str(), c.sum(),
                  c.mean(), c.p50(), c.p99(), c.max());
    }
    if (!save_.empty()) {
      std::printf("saved %s\n", save_.c_str());
    }
  }

  CLI::App* cmd_ = nullptr;
  std::string id_, save_;
  int frame_ = 0;
  bool frame_set_ = false;
};

}  // namespace

std::unique_ptr<Command> MakePerformanceImageCommand() {
  return std::make_unique<PerformanceImageCommand>();
}

}  // namespace rendernode::client
