// rendernode upload: send a scene bundle to the node.
#include "client/bundle_upload.h"
#include "client/commands/rpc.h"

namespace rendernode::client {
namespace {

class UploadCommand final : public Command {
 public:
  void Register(CLI::App& app) override {
    cmd_ = app.add_subcommand(
        "upload", "Send a scene bundle (.zip or a directory with scene.json) to the node");
    cmd_->add_option("path", path_, "Bundle .zip, or a scene directory")
        ->required()
        ->check(CLI::ExistingPath);
  }
  bool Chosen() const override { return cmd_->parsed(); }
  int Run(const GlobalOptions& global) override { return UploadBundle(path_, global); }

 private:
  CLI::App* cmd_ = nullptr;
  std::string path_;
};

}  // namespace

std::unique_ptr<Command> MakeUploadCommand() {
  return std::make_unique<UploadCommand>();
}

}  // namespace rendernode::client
