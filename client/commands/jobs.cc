// rendernode jobs: the node's jobs, newest first.
#include <cstdio>
#include <map>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

class JobsCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("jobs", "List jobs, newest first");
    cmd_->add_option("--state", state_, "Only jobs in this state")
        ->check(CLI::IsMember({"queued", "running", "succeeded", "failed", "cancelled"}));
    cmd_->add_option("--limit", limit_, "At most this many")
        ->check(CLI::Range(1, 1 << 20))
        ->capture_default_str();
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    v1::ListJobsRequest request;
    request.set_page_size(limit_);
    const std::map<std::string, v1::JobState> states = {{"queued", v1::JOB_STATE_QUEUED},
                                                        {"running", v1::JOB_STATE_RUNNING},
                                                        {"succeeded", v1::JOB_STATE_SUCCEEDED},
                                                        {"failed", v1::JOB_STATE_FAILED},
                                                        {"cancelled", v1::JOB_STATE_CANCELLED}};
    if (!state_.empty()) {
      request.set_state(states.at(state_));
    }
    v1::ListJobsResponse response;
    if (int rc = Unary(global, "list jobs", request, &response, &v1::RenderNode::Stub::ListJobs)) {
      return rc;
    }
    if (PrintedJson(global, response)) {
      return kExitOk;
    }
    std::printf("%-14s %-10s %-9s %-7s %s\n", "ID", "STATE", "FRAMES", "DONE", "SCENE");
    for (const v1::Job& j : response.jobs()) {
      std::printf("%-14s %-10s %4d-%-4d %3d/%-3d %s\n", j.id().c_str(),
                  JobStateName(j.state()).c_str(), j.settings().frame_start(),
                  j.settings().frame_end(), j.frames_done(), j.frames_total(),
                  j.settings().scene_path().c_str());
    }
    return kExitOk;
  }

 private:
  CLI::App* cmd_ = nullptr;
  std::string state_;
  int limit_ = 20;
};

}  // namespace

std::unique_ptr<Command> MakeJobsCommand() {
  return std::make_unique<JobsCommand>();
}

}  // namespace rendernode::client
