// rendernode job / watch / cancel / logs: one job, by id.
#include <cstdio>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

class JobCommands final : public Command {
 public:
  void Register(CLI::App& app) override {
    job_ = app.add_subcommand("job", "Show a job with its frames, outputs and statistics");
    watch_ = app.add_subcommand("watch", "Follow a job's progress until it ends");
    cancel_ = app.add_subcommand("cancel", "Cancel a queued or running job");
    logs_ = app.add_subcommand("logs", "Print a job's log");
    for (CLI::App* cmd : {job_, watch_, cancel_, logs_}) {
      cmd->add_option("id", id_, "Job id")->required();
    }
    logs_->add_flag("-f,--follow", follow_, "Keep printing until the job ends");
  }
  bool Chosen() const override {
    return job_->parsed() || watch_->parsed() || cancel_->parsed() || logs_->parsed();
  }

  int Run(const GlobalOptions& global) override {
    if (watch_->parsed()) {
      auto stub = Connect(global);
      return FollowJob(*stub, id_, global);
    }
    if (logs_->parsed()) {
      return PrintLog(global);
    }
    v1::Job response;
    int rc;
    if (job_->parsed()) {
      v1::GetJobRequest request;
      request.set_job_id(id_);
      rc = Unary(global, "get job " + id_, request, &response, &v1::RenderNode::Stub::GetJob);
    } else {
      v1::CancelJobRequest request;
      request.set_job_id(id_);
      rc = Unary(global, "cancel job " + id_, request, &response, &v1::RenderNode::Stub::CancelJob);
    }
    if (rc != kExitOk) {
      return rc;
    }
    if (!PrintedJson(global, response)) {
      PrintJob(response, true);
    }
    return kExitOk;
  }

 private:
  int PrintLog(const GlobalOptions& global) {
    v1::StreamLogRequest request;
    request.set_job_id(id_);
    request.set_follow(follow_);
    auto stub = Connect(global);
    grpc::ClientContext context;
    Authorize(&context, global);
    auto reader = stub->StreamLog(&context, request);
    v1::LogLine line;
    while (reader->Read(&line)) {
      std::printf("%s\n", line.text().c_str());
      std::fflush(stdout);
    }
    const grpc::Status status = reader->Finish();
    return status.ok() ? kExitOk : ReportRpcError("logs " + id_, status, global);
  }

  CLI::App* job_ = nullptr;
  CLI::App* watch_ = nullptr;
  CLI::App* cancel_ = nullptr;
  CLI::App* logs_ = nullptr;
  std::string id_;
  bool follow_ = false;
};

}  // namespace

std::unique_ptr<Command> MakeJobCommands() {
  return std::make_unique<JobCommands>();
}

}  // namespace rendernode::client
