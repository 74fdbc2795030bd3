// Runs the real rendernoded binary as a child process on a kernel-chosen loopback port.
#ifndef RENDERNODE_TESTS_INTEGRATION_DAEMON_PROCESS_H_
#define RENDERNODE_TESTS_INTEGRATION_DAEMON_PROCESS_H_

#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "rendernode/v1/render_node.grpc.pb.h"

namespace rendernode::testing {

class DaemonProcess {
 public:
  explicit DaemonProcess(std::string state_dir, std::vector<std::string> extra_args = {});
  ~DaemonProcess();

  // Starts the daemon and blocks until it reports its port (false if it exits first).
  bool Start();
  // Sends `signal` and waits for the process; returns its exit status as from waitpid.
  int Stop(int signal);
  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  std::unique_ptr<v1::RenderNode::Stub> Stub() const;
  std::string log() const;

 private:
  void ReadOutput(int fd);

  std::string state_dir_;
  std::vector<std::string> extra_args_;
  int pid_ = -1;
  int port_ = 0;
  std::thread reader_;
  mutable std::mutex mu_;
  std::string log_;
};

// GetJob through `stub` (a failed call is a test failure; an empty Job comes back).
v1::Job GetJob(v1::RenderNode::Stub& stub, const std::string& id);

// Runs a command through the shell; returns its exit code and fills `output` with stdout and
// stderr.
int RunCommand(const std::string& command, std::string* output);

}  // namespace rendernode::testing

#endif  // RENDERNODE_TESTS_INTEGRATION_DAEMON_PROCESS_H_
