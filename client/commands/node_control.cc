// rendernode report / drain / resume / lock / unlock: the farm manager's capacity controls.
// Each answers with the node's report.
#include <cstdio>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

// "all" or a positive count of cores.
bool ParseCores(const std::string& text, int* cores, bool* all) {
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
}

class NodeControlCommands final : public Command {
 public:
  void Register(CLI::App& app) override {
    report_ = app.add_subcommand(
        "report", "Show the node's full report: cores, memory, load, state, running frame");
    drain_ = app.add_subcommand(
        "drain", "Stop taking work: finish the running frame (or checkpoint it with --immediate)");
    drain_->add_flag("--immediate", immediate_,
                     "Checkpoint the running frame at its next sample pass and stop");
    resume_ = app.add_subcommand("resume", "Take work again after a drain");
    lock_ = app.add_subcommand("lock", "Make cores unavailable to jobs");
    lock_->add_option("cores", cores_, "How many cores, or 'all'")->required();
    unlock_ = app.add_subcommand("unlock", "Give locked cores back to jobs");
    unlock_->add_option("cores", cores_, "How many cores, or 'all'")->required();
  }
  bool Chosen() const override {
    return report_->parsed() || drain_->parsed() || resume_->parsed() || lock_->parsed() ||
           unlock_->parsed();
  }

  int Run(const GlobalOptions& global) override {
    v1::NodeReport report;
    if (const int code = Call(global, &report); code != kExitOk) {
      return code;
    }
    if (!PrintedJson(global, report)) {
      PrintNodeReport(report, global.node);
    }
    return kExitOk;
  }

 private:
  int Call(const GlobalOptions& g, v1::NodeReport* report) {
    using Stub = v1::RenderNode::Stub;
    if (report_->parsed()) {
      return Unary(g, "node report", v1::GetNodeReportRequest(), report, &Stub::GetNodeReport);
    }
    if (drain_->parsed()) {
      v1::DrainNodeRequest request;
      request.set_mode(immediate_ ? v1::DrainNodeRequest::MODE_IMMEDIATE
                                  : v1::DrainNodeRequest::MODE_LAZY);
      return Unary(g, "drain", request, report, &Stub::DrainNode);
    }
    if (resume_->parsed()) {
      return Unary(g, "resume", v1::ResumeNodeRequest(), report, &Stub::ResumeNode);
    }
    int cores = 0;
    bool all = false;
    if (!ParseCores(cores_, &cores, &all)) {
      std::fprintf(stderr, "error: cores: expected a positive number or 'all', got '%s'\n",
                   cores_.c_str());
      return kExitUsage;
    }
    if (lock_->parsed()) {
      v1::LockCoresRequest request;
      request.set_cores(cores);
      request.set_all(all);
      return Unary(g, "lock", request, report, &Stub::LockCores);
    }
    v1::UnlockCoresRequest request;
    request.set_cores(cores);
    request.set_all(all);
    return Unary(g, "unlock", request, report, &Stub::UnlockCores);
  }

  CLI::App* report_ = nullptr;
  CLI::App* drain_ = nullptr;
  CLI::App* resume_ = nullptr;
  CLI::App* lock_ = nullptr;
  CLI::App* unlock_ = nullptr;
  bool immediate_ = false;
  std::string cores_;
};

}  // namespace

std::unique_ptr<Command> MakeNodeControlCommands() {
  return std::make_unique<NodeControlCommands>();
}

}  // namespace rendernode::client
