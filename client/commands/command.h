// One subcommand of the rendernode CLI: it adds itself (with its options) to the app, and runs
// when the command line chose it. One file per command (or per family of commands) in this
// folder; main.cc only parses the global options and dispatches.
#ifndef RENDERNODE_CLIENT_COMMANDS_COMMAND_H_
#define RENDERNODE_CLIENT_COMMANDS_COMMAND_H_

#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "client/options.h"

namespace rendernode::client {

inline constexpr const char* kExitCodes =
    "Exit codes: 0 success, 1 job failed or cancelled, 2 bad usage or request rejected by the "
    "node, 3 node unreachable or not taking work (drained, shutting down).";

class Command {
 public:
  virtual ~Command() = default;
  // Adds the subcommand(s) to `app`; the command keeps the pointers to know which was chosen.
  virtual void Register(CLI::App& app) = 0;
  // Whether the command line chose this command.
  virtual bool Chosen() const = 0;
  // Runs it; returns the process's exit code (ExitCode).
  virtual int Run(const GlobalOptions& global) = 0;
};

// Every command of the CLI, in the order `rendernode --help` lists them.
std::vector<std::unique_ptr<Command>> AllCommands();

// The factories, one per file.
std::unique_ptr<Command> MakeRenderCommand();
std::unique_ptr<Command> MakeEstimateCommand();
std::unique_ptr<Command> MakeJobsCommand();
std::unique_ptr<Command> MakeJobCommands();  // job, watch, cancel, logs
std::unique_ptr<Command> MakeStatusCommand();
std::unique_ptr<Command> MakeMergeCommand();
std::unique_ptr<Command> MakeUploadCommand();
std::unique_ptr<Command> MakeNodeControlCommands();  // report, drain, resume, lock, unlock
std::unique_ptr<Command> MakeFetchCommand();
std::unique_ptr<Command> MakeConstantsCommand();
std::unique_ptr<Command> MakePerformanceImageCommand();
std::unique_ptr<Command> MakeIdleCommands();  // idle, trials, decisions

}  // namespace rendernode::client

#endif  // RENDERNODE_CLIENT_COMMANDS_COMMAND_H_
