// rendernode fetch: download an output file of a finished frame.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

class FetchCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("fetch", "Download an output file of a finished frame");
    cmd_->add_option("id", id_, "Job id")->required();
    cmd_->add_option("--frame", frame_, "Frame (default: the job's first)")
        ->each([&](const std::string&) { frame_set_ = true; });
    cmd_->add_option("--kind", kind_, "Which file")
        ->check(CLI::IsMember({"beauty", "png", "aovs", "pi"}))
        ->capture_default_str();
    cmd_->add_option("--out", out_, "Where to write it (default: its name, here)");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    if (!frame_set_) {
      if (int rc = FirstFrameOf(global, id_, &frame_)) {
        return rc;
      }
    }
    const std::map<std::string, v1::OutputKind> kinds = {{"beauty", v1::OUTPUT_KIND_BEAUTY_EXR},
                                                         {"png", v1::OUTPUT_KIND_BEAUTY_PNG},
                                                         {"aovs", v1::OUTPUT_KIND_AOVS},
                                                         {"pi", v1::OUTPUT_KIND_PERFORMANCE}};
    v1::FetchOutputRequest request;
    request.set_job_id(id_);
    request.set_frame(frame_);
    request.set_kind(kinds.at(kind_));
    auto stub = Connect(global);
    grpc::ClientContext context;
    Authorize(&context, global);
    auto reader = stub->FetchOutput(&context, request);
    return Receive(*reader, &context, global);
  }

 private:
  // Writes the streamed chunks to the target file (named by the first chunk unless --out).
  int Receive(grpc::ClientReader<v1::OutputChunk>& reader,
              grpc::ClientContext* context,
              const GlobalOptions& global) {
    v1::OutputChunk chunk;
    std::ofstream out;
    std::string target = out_;
    int64_t written = 0, total = 0;
    while (reader.Read(&chunk)) {
      if (!out.is_open()) {
        if (target.empty()) {
          target = chunk.file_name();
        }
        total = chunk.total_size();
        out.open(target, std::ios::binary | std::ios::trunc);
        if (!out) {
          std::cerr << "error: cannot write " << target << "\n";
          context->TryCancel();
          return kExitUsage;
        }
      }
      out.write(chunk.data().data(), static_cast<std::streamsize>(chunk.data().size()));
      written += static_cast<int64_t>(chunk.data().size());
    }
    const grpc::Status status = reader.Finish();
    if (!status.ok()) {
      return ReportRpcError("fetch " + id_, status, global);
    }
    std::printf("wrote %s (%lld of %lld bytes)\n", target.c_str(), static_cast<long long>(written),
                static_cast<long long>(total));
    return written == total ? kExitOk : kExitJobFailed;
  }

  CLI::App* cmd_ = nullptr;
  std::string id_, kind_ = "beauty", out_;
  int frame_ = 0;
  bool frame_set_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeFetchCommand() {
  return std::make_unique<FetchCommand>();
}

}  // namespace rendernode::client
