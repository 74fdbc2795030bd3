// How every RPC handler runs: authenticated, timed into the metrics, its absl status turned
// into a gRPC one, and escaped exceptions answered (RESOURCE_EXHAUSTED for bad_alloc, INTERNAL
// otherwise) instead of taking the daemon down. Shared by the service's translation units.
#ifndef RENDERNODE_SERVER_API_RPC_GUARD_H_
#define RENDERNODE_SERVER_API_RPC_GUARD_H_

#include <chrono>
#include <exception>
#include <new>
#include <string>

#include <absl/status/status.h>
#include <grpcpp/grpcpp.h>

#include "server/api/auth.h"
#include "server/api/metrics.h"
#include "server/node/logging.h"

namespace rendernode::server {

inline grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) {
    return grpc::Status::OK;
  }
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

template <typename Body>
grpc::Status Guard(const Authenticator& auth,
                   RpcMetrics& metrics,
                   const grpc::ServerContext* context,
                   const char* rpc,
                   Body&& body) {
  const auto start = std::chrono::steady_clock::now();
  auto done = [&](grpc::Status status) {
    metrics.Record(rpc, static_cast<int>(status.error_code()),
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    return status;
  };
  if (absl::Status s = auth.Check(*context); !s.ok()) {
    ServerLog()->warn("{} refused from {}: {}", rpc, context->peer(), std::string(s.message()));
    return done(ToGrpc(s));
  }
  try {
    return done(ToGrpc(body()));
  } catch (const std::bad_alloc&) {
    ServerLog()->error("{}: out of memory", rpc);
    return done(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "out of memory"));
  } catch (const std::exception& e) {
    ServerLog()->error("{}: internal error: {}", rpc, e.what());
    return done(grpc::Status(grpc::StatusCode::INTERNAL, e.what()));
  }
}

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_API_RPC_GUARD_H_
