#include "tests/integration/daemon_process.h"

#include <signal.h>
#include <unistd.h>

#include <condition_variable>
#include <cstdio>
#include <regex>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

namespace rendernode::testing {

DaemonProcess::DaemonProcess(std::string state_dir, std::vector<std::string> extra_args)
    : state_dir_(std::move(state_dir)), extra_args_(std::move(extra_args)) {}

DaemonProcess::~DaemonProcess() {
  if (pid_ > 0) {
    Stop(SIGKILL);
  }
}

bool DaemonProcess::Start() {
  int fds[2];
  if (pipe(fds) != 0) {
    return false;
  }
  std::vector<std::string> args = {RENDERNODE_DAEMON_PATH,
                                   "--listen",
                                   "127.0.0.1:0",
                                   "--state-dir",
                                   state_dir_,
                                   "--threads",
                                   "2"};
  args.insert(args.end(), extra_args_.begin(), extra_args_.end());
  pid_ = fork();
  if (pid_ == 0) {
    dup2(fds[1], STDERR_FILENO);
    dup2(fds[1], STDOUT_FILENO);
    close(fds[0]);
    close(fds[1]);
    std::vector<char*> argv;
    for (std::string& a : args) {
      argv.push_back(a.data());
    }
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(fds[1]);
  // Read the log until the daemon announces its port (or exits), then keep draining it.
  FILE* in = fdopen(fds[0], "r");
  const std::regex listening(R"(listening on port (\d+))");
  char line[4096];
  while (std::fgets(line, sizeof(line), in) != nullptr) {
    {
      std::lock_guard lock(mu_);
      log_ += line;
    }
    std::cmatch m;
    if (std::regex_search(line, m, listening)) {
      port_ = std::stoi(m[1].str());
      break;
    }
  }
  reader_ = std::thread([this, in] {
    char buf[4096];
    while (std::fgets(buf, sizeof(buf), in) != nullptr) {
      std::lock_guard lock(mu_);
      log_ += buf;
    }
    std::fclose(in);
  });
  return port_ != 0;
}

int DaemonProcess::Stop(int signal) {
  int status = -1;
  if (pid_ > 0) {
    kill(pid_, signal);
    waitpid(pid_, &status, 0);
    pid_ = -1;
  }
  if (reader_.joinable()) {
    reader_.join();
  }
  return status;
}

std::unique_ptr<v1::RenderNode::Stub> DaemonProcess::Stub() const {
  return v1::RenderNode::NewStub(
      grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
}

std::string DaemonProcess::log() const {
  std::lock_guard lock(mu_);
  return log_;
}

v1::Job GetJob(v1::RenderNode::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  v1::GetJobRequest request;
  request.set_job_id(id);
  v1::Job job;
  EXPECT_TRUE(stub.GetJob(&context, request, &job).ok()) << "GetJob " << id;
  return job;
}

int RunCommand(const std::string& command, std::string* output) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) {
    return -1;
  }
  output->clear();
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), pipe)) > 0) {
    output->append(buf, n);
  }
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace rendernode::testing
