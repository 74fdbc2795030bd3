// rendernode constants: show (or override) the node's cost-model constants.
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

namespace fs = std::filesystem;

// Applies "NAME=VALUE" to `c`; false (with a message) for a bad item.
bool ApplySetting(const std::string& item, v1::CostConstants* c) {
  const size_t eq = item.find('=');
  const std::string name = item.substr(0, eq);
  double value = 0;
  try {
    value = std::stod(item.substr(eq == std::string::npos ? item.size() : eq + 1));
  } catch (const std::exception&) {
    std::cerr << "error: --set " << item << ": expected NAME=NUMBER\n";
    return false;
  }
  if (name == "t_t") {
    c->set_t_t(value);
  } else if (name == "t_a") {
    c->set_t_a(value);
  } else if (name == "k_geo") {
    c->set_k_geo(value);
  } else if (name == "k_mat") {
    c->set_k_mat(value);
  } else if (name == "t_sample") {
    c->set_t_sample(value);
  } else {
    std::cerr << "error: --set: unknown constant \"" << name
              << "\" (t_t, t_a, k_geo, k_mat, t_sample)\n";
    return false;
  }
  return true;
}

void PrintConstants(const v1::CostConstants& c) {
  const std::string origin =
      c.job_id().empty() ? "" : ", job " + c.job_id() + " frame " + std::to_string(c.frame());
  std::printf(
      "cost constants (%s%s): t_t %.4g s  t_a %.4g s  k_geo %.4g  k_mat %.4g s  t_sample %.4g "
      "s\n",
      c.source().c_str(), origin.c_str(), c.t_t(), c.t_a(), c.k_geo(), c.k_mat(), c.t_sample());
  for (const v1::CostConstants& h : c.history()) {
    std::printf("  %-8s job %-14s frame %4d: t_t %.4g t_a %.4g k_mat %.4g t_sample %.4g\n",
                h.source().c_str(), h.job_id().c_str(), h.frame(), h.t_t(), h.t_a(), h.k_mat(),
                h.t_sample());
  }
}

class ConstantsCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand("constants", "Show (or override) the node's cost-model constants");
    cmd_->add_option("scene", scene_, "Scene JSON (default: the node's default)")
        ->check(CLI::ExistingFile);
    cmd_->add_option("--set", set_,
                     "Override: NAME=VALUE for t_t, t_a, k_geo, k_mat, t_sample (seconds)");
  }
  bool Chosen() const override { return cmd_->parsed(); }

  int Run(const GlobalOptions& global) override {
    std::error_code ec;
    const std::string scene_path =
        scene_.empty() ? "" : fs::absolute(scene_, ec).lexically_normal().string();
    v1::GetCostConstantsRequest get;
    get.set_scene_path(scene_path);
    v1::CostConstants current;
    if (int rc = Unary(global, "cost constants", get, &current,
                       &v1::RenderNode::Stub::GetCostConstants)) {
      return rc;
    }
    if (!set_.empty()) {
      v1::SetCostConstantsRequest set;
      set.set_scene_path(scene_path);
      v1::CostConstants* c = set.mutable_constants();
      *c = current;
      c->clear_history();
      for (const std::string& item : set_) {
        if (!ApplySetting(item, c)) {
          return kExitUsage;
        }
      }
      if (int rc = Unary(global, "set cost constants", set, &current,
                         &v1::RenderNode::Stub::SetCostConstants)) {
        return rc;
      }
    }
    if (!PrintedJson(global, current)) {
      PrintConstants(current);
    }
    return kExitOk;
  }

 private:
  CLI::App* cmd_ = nullptr;
  std::string scene_;
  std::vector<std::string> set_;
};

}  // namespace

std::unique_ptr<Command> MakeConstantsCommand() {
  return std::make_unique<ConstantsCommand>();
}

}  // namespace rendernode::client
