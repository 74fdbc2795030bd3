// One running node: store, job manager and gRPC server (with health and reflection services)
// wired together. Owns everything it creates; Shutdown() drains and stops in order.
#ifndef RENDERNODE_SERVER_APP_DAEMON_H_
#define RENDERNODE_SERVER_APP_DAEMON_H_

#include <memory>

#include <absl/status/statusor.h>

#include "server/node/node_config.h"

namespace rendernode::server {

class Daemon {
 public:
  // Creates the state directory, takes its lock (FAILED_PRECONDITION if another rendernoded
  // holds it), opens and migrates the database, recovers interrupted jobs and starts serving.
  // UNAVAILABLE if the address cannot be bound.
  static absl::StatusOr<std::unique_ptr<Daemon>> Start(const NodeConfig& config);
  ~Daemon();

  // The bound port (useful with port 0).
  int port() const;
  // Stops accepting jobs, checkpoints the running frame at its next sample pass (a frame of
  // one pass finishes), requeues its job, then stops the RPC server.
  void Shutdown();
  // Blocks until the RPC server has stopped.
  void Wait();

 private:
  struct Impl;
  explicit Daemon(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_APP_DAEMON_H_
