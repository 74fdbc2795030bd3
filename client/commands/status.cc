// rendernode status: the node's capacity and activity in three lines.
#include <cstdio>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

class StatusCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("status", "Show the node's capacity and activity");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    v1::NodeStatus s;
    if (int rc = Unary(global, "node status", v1::GetNodeStatusRequest(), &s,
                       &v1::RenderNode::Stub::GetNodeStatus)) {
      return rc;
    }
    if (PrintedJson(global, s)) {
      return kExitOk;
    }
    std::printf("node %s (rendernoded %s) at %s, up %s%s\n", s.hostname().c_str(),
                s.version().c_str(), global.node.c_str(),
                FormatDuration(s.uptime_seconds()).c_str(), s.draining() ? ", draining" : "");
    std::printf("  cores %d, memory %.1f GiB free of %.1f GiB\n", s.cores(),
                s.memory_available_bytes() / 1073741824.0, s.memory_total_bytes() / 1073741824.0);
    const std::string running = s.running_job_id().empty() ? std::string("nothing")
                                                           : s.running_job_id() + " frame " +
                                                                 std::to_string(s.running_frame());
    std::printf("  queue %d job(s), running %s\n", s.queue_length(), running.c_str());
    return kExitOk;
  }

 private:
  CLI::App* cmd_ = nullptr;
};

}  // namespace

std::unique_ptr<Command> MakeStatusCommand() {
  return std::make_unique<StatusCommand>();
}

}  // namespace rendernode::client
