// Shared pieces of the rendernode CLI: exit codes, the connection to a node, and printing.
#ifndef RENDERNODE_CLIENT_CLI_H_
#define RENDERNODE_CLIENT_CLI_H_

#include <cstdint>
#include <memory>
#include <string>

#include <grpcpp/grpcpp.h>

#include "rendernode/v1/render_node.grpc.pb.h"

namespace rendernode::client {

// Exit codes of every command.
enum ExitCode : int {
  kExitOk = 0,
  kExitJobFailed = 1,    // the job failed or was cancelled
  kExitUsage = 2,        // bad command line, or the node rejected the request
  kExitUnavailable = 3,  // the node could not be reached, or is drained / shutting down
};

struct GlobalOptions {
  std::string node = "127.0.0.1:50651";
  bool json = false;
  std::string token;  // bearer token for nodes that require one
  // TLS: on with `tls` or any of the files. PEM contents (read by LoadTlsFiles), not paths.
  bool tls = false;
  std::string ca_file, cert_file, key_file;
  std::string ca_pem, cert_pem, key_pem;
};

// Reads the TLS files named in `options`; false (with a message on stderr) if one is missing
// or not PEM, or only one of cert/key is given.
bool LoadTlsFiles(GlobalOptions* options);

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
