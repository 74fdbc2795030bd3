// Helpers the commands share for talking to the node and parsing their arguments.
#ifndef RENDERNODE_CLIENT_COMMANDS_RPC_H_
#define RENDERNODE_CLIENT_COMMANDS_RPC_H_

#include <chrono>
#include <optional>
#include <regex>
#include <string>
#include <utility>
#include <vector>

#include "client/cli.h"
#include "client/commands/command.h"

namespace rendernode::client {

// "A-B" / "N" and "WxH" style pairs: (a, b), b = a when the pattern's second group is absent.
std::optional<std::pair<int, int>> ParsePair(const std::string& text, const std::regex& re);

// `--technique` values, NAME (the frame's) or OBJECT=NAME (later ones win), into `technique`
// and `overrides`. False (after printing the usage error) for an empty name or object.
bool ParseTechniques(const std::vector<std::string>& values,
                     std::string* technique,
                     std::vector<std::pair<std::string, std::string>>* overrides);

// A unary RPC with the global options' credentials and a 60 s deadline. Prints the error and
// returns its exit code on failure, kExitOk on success.
template <typename Request, typename Response, typename Call>
int Unary(const GlobalOptions& g,
          const std::string& what,
          const Request& request,
          Response* response,
          Call call) {
  auto stub = Connect(g);
  grpc::ClientContext context;
  Authorize(&context, g);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  const grpc::Status status = ((*stub).*call)(&context, request, response);
  if (!status.ok()) {
    return ReportRpcError(what, status, g);
  }
  return kExitOk;
}

// The first frame of job `job_id` (for commands whose --frame defaults to it).
int FirstFrameOf(const GlobalOptions& g, const std::string& job_id, int* frame);

// Prints `message` as JSON when --json was given; returns whether it did.
bool PrintedJson(const GlobalOptions& g, const google::protobuf::Message& message);

}  // namespace rendernode::client

#endif  // RENDERNODE_CLIENT_COMMANDS_RPC_H_
