// The standard gRPC health protocol (grpc.health.v1.Health) for the node, as load balancers,
// Kubernetes-style probes and grpc-health-probe ask it:
//   - "" (the server as a whole) and "rendernode.v1.RenderNode" are SERVING while the node
//     takes work, NOT_SERVING while it drains or is drained, and from the moment it begins to
//     shut down;
//   - any other name is NOT_FOUND for Check and SERVICE_UNKNOWN for Watch, as the protocol asks.
// It needs no token: a probe carries none, and the answer tells nothing a job could use.
// Being a generated service, reflection describes it (gRPC's built-in health service has no
// descriptors in the binary, so reflection could list it but not describe it).
#ifndef RENDERNODE_SERVER_API_HEALTH_SERVICE_H_
#define RENDERNODE_SERVER_API_HEALTH_SERVICE_H_

#include <condition_variable>
#include <functional>
#include <mutex>

#include "grpc/health/v1/health.grpc.pb.h"

namespace rendernode::server {

class HealthService final : public grpc::health::v1::Health::Service {
 public:
  // `takes_work`: whether the node takes work now (not draining, drained or stopping).
  explicit HealthService(std::function<bool()> takes_work) : takes_work_(std::move(takes_work)) {}

  grpc::Status Check(grpc::ServerContext* context,
                     const grpc::health::v1::HealthCheckRequest* request,
                     grpc::health::v1::HealthCheckResponse* response) override;
  // Sends the status at once and again whenever it changes, until the client goes away or the
  // node shuts down (which it sends as NOT_SERVING first).
  grpc::Status Watch(grpc::ServerContext* context,
                     const grpc::health::v1::HealthCheckRequest* request,
                     grpc::ServerWriter<grpc::health::v1::HealthCheckResponse>* writer) override;

  // Every service NOT_SERVING from now on; Watch streams send it and end.
  void Shutdown();

 private:
  static bool Known(const std::string& service);
  grpc::health::v1::HealthCheckResponse::ServingStatus Current();

  std::function<bool()> takes_work_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool shutdown_ = false;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_API_HEALTH_SERVICE_H_
