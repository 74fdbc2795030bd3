// rendernode idle status|on|off|allow SCENE|deny SCENE, rendernode trials [SCENE],
// rendernode decisions SCENE: the node's idle-time trials and what they decided.
#include <cstdio>
#include <filesystem>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

namespace fs = std::filesystem;

std::string Absolute(const std::string& path) {
  std::error_code ec;
  return fs::absolute(path, ec).lexically_normal().string();
}

void PrintIdleStatus(const v1::IdleStatus& s) {
  std::printf("idle tests %s: %s\n", s.enabled() ? "on" : "off", s.state().c_str());
  for (const std::string& r : s.running()) {
    std::printf("  running: %s\n", r.c_str());
  }
  if (s.running_size() > 0) {
    std::printf("  progress %.0f%%\n", 100 * s.progress());
  }
  std::printf("  planned %lld, trials done %lld (%.1f s of rendering), %lld this run\n",
              static_cast<long long>(s.planned()), static_cast<long long>(s.trials_done()),
              s.seconds_used(), static_cast<long long>(s.trials_this_run()));
  if (s.preemptions() > 0) {
    std::printf("  pre-empted %lld times: latency p50 %.3f s, p99 %.3f s, max %.3f s\n",
                static_cast<long long>(s.preemptions()), s.preempt_p50_seconds(),
                s.preempt_p99_seconds(), s.preempt_max_seconds());
  }
}

class IdleCommands final : public Command {
 public:
  void Register(CLI::App& app) override {
    idle_ =
        app.add_subcommand("idle", "Idle-time trials: status, on, off, allow SCENE, deny SCENE");
    idle_->add_option("action", action_, "status (default), on, off, allow or deny")
        ->check(CLI::IsMember({"status", "on", "off", "allow", "deny"}));
    idle_->add_option("scene", scene_, "The scene to allow or deny idle tests on");
    trials_ = app.add_subcommand("trials", "List idle-time trials, newest first");
    trials_->add_option("scene", trials_scene_, "Only this scene's");
    trials_->add_option("--limit", limit_, "How many (default 100)")->check(CLI::Range(1, 100000));
    decisions_ = app.add_subcommand("decisions", "What the trials of a scene decided");
    decisions_->add_option("scene", decisions_scene_, "The scene")->required();
  }
  bool Chosen() const override {
    return idle_->parsed() || trials_->parsed() || decisions_->parsed();
  }

  int Run(const GlobalOptions& g) override {
    using Stub = v1::RenderNode::Stub;
    if (trials_->parsed()) {
      v1::ListTrialsRequest request;
      request.set_scene_path(trials_scene_.empty() ? "" : Absolute(trials_scene_));
      request.set_limit(limit_);
      v1::ListTrialsResponse response;
      if (const int code = Unary(g, "trials", request, &response, &Stub::ListTrials);
          code != kExitOk) {
        return code;
      }
      if (!PrintedJson(g, response)) {
        PrintTrials(response);
      }
      return kExitOk;
    }
    if (decisions_->parsed()) {
      v1::ListDecisionsRequest request;
      request.set_scene_path(Absolute(decisions_scene_));
      v1::ListDecisionsResponse response;
      if (const int code = Unary(g, "decisions", request, &response, &Stub::ListDecisions);
          code != kExitOk) {
        return code;
      }
      if (!PrintedJson(g, response)) {
        PrintDecisions(response);
      }
      return kExitOk;
    }
    v1::IdleStatus status;
    int code = kExitOk;
    if (action_ == "status") {
      if (!scene_.empty()) {
        std::fprintf(stderr, "error: idle status takes no scene\n");
        return kExitUsage;
      }
      code = Unary(g, "idle status", v1::GetIdleStatusRequest(), &status, &Stub::GetIdleStatus);
    } else {
      v1::SetIdlePolicyRequest request;
      if (action_ == "on" || action_ == "off") {
        if (!scene_.empty()) {
          std::fprintf(stderr, "error: idle %s takes no scene (allow or deny one instead)\n",
                       action_.c_str());
          return kExitUsage;
        }
        request.set_tests(action_ == "on" ? v1::SetIdlePolicyRequest::SWITCH_ON
                                          : v1::SetIdlePolicyRequest::SWITCH_OFF);
      } else {
        if (scene_.empty()) {
          std::fprintf(stderr, "error: idle %s needs the scene\n", action_.c_str());
          return kExitUsage;
        }
        request.set_scene_path(Absolute(scene_));
        request.set_permission(action_ == "allow" ? v1::SetIdlePolicyRequest::PERMISSION_ALLOW
                                                  : v1::SetIdlePolicyRequest::PERMISSION_DENY);
      }
      code = Unary(g, "idle", request, &status, &Stub::SetIdlePolicy);
    }
    if (code == kExitOk && !PrintedJson(g, status)) {
      PrintIdleStatus(status);
    }
    return code;
  }

 private:
  static void PrintTrials(const v1::ListTrialsResponse& r) {
    if (r.trials_size() == 0) {
      std::printf("no trials\n");
      return;
    }
    std::printf("%-6s %-10s %-6s %-9s %-26s %-24s %9s %9s %7s %9s %8s %7s\n", "id", "job", "frame",
                "kind", "target", "choice", "error", "in target", "SSIM", "saved s", "spent s",
                "renders");
    for (const v1::Trial& t : r.trials()) {
      const std::string choice = t.from_choice() + " -> " + t.to_choice() +
                                 (t.method().empty() ? "" : " (" + t.method() + ")");
      std::printf("%-6lld %-10.10s %-6d %-9s %-26.26s %-24.24s %9.4f %9.4f %7.4f %9.3f %8.2f %7d\n",
                  static_cast<long long>(t.id()), t.job_id().c_str(), t.frame(), t.kind().c_str(),
                  t.target().c_str(), choice.c_str(), t.error(), t.target_error(), t.ssim(),
                  t.seconds_saved(), t.seconds_spent(), t.renders());
    }
  }

  static void PrintDecisions(const v1::ListDecisionsResponse& r) {
    if (r.decisions_size() == 0) {
      std::printf("no decisions yet (idle tests not run on this scene)\n");
      return;
    }
    std::printf("%-26s %-10s %-24s %-8s %9s %10s %11s  %s\n", "object / region", "kind", "decision",
                "metric", "error", "saved s/fr", "confidence", "status");
    for (const v1::Decision& d : r.decisions()) {
      const std::string decision = d.from_choice() + " -> " + d.decision();
      const std::string confidence =
          std::to_string(d.agreeing()) + "/" + std::to_string(d.frames()) + " frames";
      std::printf("%-26.26s %-10s %-24.24s %-8s %9.4f %10.3f %11s  %s (tau %.3g)\n",
                  d.target().c_str(), d.kind().c_str(), decision.c_str(), d.metric().c_str(),
                  d.error(), d.seconds_saved(), confidence.c_str(), d.status().c_str(), d.tau());
    }
  }

  CLI::App* idle_ = nullptr;
  CLI::App* trials_ = nullptr;
  CLI::App* decisions_ = nullptr;
  std::string action_ = "status";
  std::string scene_;
  std::string trials_scene_;
  std::string decisions_scene_;
  int limit_ = 100;
};

}  // namespace

std::unique_ptr<Command> MakeIdleCommands() {
  return std::make_unique<IdleCommands>();
}

}  // namespace rendernode::client
