// Shared pieces of the rendernode CLI: exit codes, the connection to a node, and printing.
#ifndef RENDERNODE_CLIENT_CLI_H_
#define RENDERNODE_CLIENT_CLI_H_

#include <cstdint>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "client/options.h"
#include "rendernode/v1/render_node.grpc.pb.h"

namespace rendernode::client {

// A message as indented JSON with every field, for --json output.
std::string ToJson(const google::protobuf::Message& message);

// Adds the bearer token (if any) to a call.
void Authorize(grpc::ClientContext* context, const GlobalOptions& options);

std::unique_ptr<v1::RenderNode::Stub> Connect(const GlobalOptions& options);

// Prints "error: ..." for a failed RPC and returns the matching exit code.
int ReportRpcError(const std::string& what,
                   const grpc::Status& status,
                   const GlobalOptions& options);

// Draws a one-line progress bar on stderr (redrawn in place on a terminal, one line every few
// seconds otherwise).
class ProgressBar {
 public:
  ProgressBar();
  void Update(double fraction, const std::string& label);
  // Erases the bar (on a terminal) so other output can be printed; the next Update redraws it.
  void Clear();
  void Finish();

 private:
  bool tty_;
  double last_print_ = -1;
  bool drawn_ = false;
  std::string last_line_;
};

std::string FormatDuration(double seconds);
std::string JobStateName(v1::JobState state);
std::string FrameStateName(v1::FrameState state);

// Human-readable summary of a job: settings, then one line per frame with its outputs and
// statistics.
void PrintJob(const v1::Job& job, bool verbose);
void PrintFrameStats(const v1::Frame& frame);
// The node report as a short table.
void PrintNodeReport(const v1::NodeReport& report, const std::string& address);
std::string NodeStateName(v1::NodeState state);

// Follows a job until it ends, drawing progress; returns the exit code for its final state.
int FollowJob(v1::RenderNode::Stub& stub, const std::string& job_id, const GlobalOptions& options);

}  // namespace rendernode::client

#endif  // RENDERNODE_CLIENT_CLI_H_
