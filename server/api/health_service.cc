#include "server/api/health_service.h"

#include <chrono>
#include <string>

namespace rendernode::server {
namespace {

using grpc::health::v1::HealthCheckResponse;

// How often a Watch looks for a change it was not told of (a drain comes through the job
// manager, which does not call here).
constexpr auto kWatchPoll = std::chrono::milliseconds(250);

}  // namespace

bool HealthService::Known(const std::string& service) {
  return service.empty() || service == "rendernode.v1.RenderNode";
}

HealthCheckResponse::ServingStatus HealthService::Current() {
  {
    std::lock_guard lock(mu_);
    if (shutdown_) {
      return HealthCheckResponse::NOT_SERVING;
    }
  }
  return takes_work_() ? HealthCheckResponse::SERVING : HealthCheckResponse::NOT_SERVING;
}

grpc::Status HealthService::Check(grpc::ServerContext* /*context*/,
                                  const grpc::health::v1::HealthCheckRequest* request,
                                  HealthCheckResponse* response) {
  if (!Known(request->service())) {
    return grpc::Status(grpc::StatusCode::NOT_FOUND,
                        "no service named \"" + request->service() +
                            "\" on this node (known: \"\" and rendernode.v1.RenderNode)");
  }
  response->set_status(Current());
  return grpc::Status::OK;
}

grpc::Status HealthService::Watch(grpc::ServerContext* context,
                                  const grpc::health::v1::HealthCheckRequest* request,
                                  grpc::ServerWriter<HealthCheckResponse>* writer) {
  HealthCheckResponse response;
  if (!Known(request->service())) {
    // The protocol: an unknown service is not an error for Watch (it may appear later).
    response.set_status(HealthCheckResponse::SERVICE_UNKNOWN);
    writer->Write(response);
    return grpc::Status::OK;
  }
  HealthCheckResponse::ServingStatus last = Current();
  response.set_status(last);
  if (!writer->Write(response)) {
    return grpc::Status::OK;  // the client went away
  }
  for (;;) {
    bool stopping = false;
    {
      std::unique_lock lock(mu_);
      cv_.wait_for(lock, kWatchPoll, [&] { return shutdown_; });
      stopping = shutdown_;
    }
    if (context->IsCancelled()) {
      return grpc::Status::OK;
    }
    const HealthCheckResponse::ServingStatus now = Current();
    if (now != last) {
      last = now;
      response.set_status(now);
      if (!writer->Write(response)) {
        return grpc::Status::OK;
      }
    }
    if (stopping) {
      return grpc::Status::OK;
    }
  }
}

void HealthService::Shutdown() {
  std::lock_guard lock(mu_);
  shutdown_ = true;
  cv_.notify_all();
}

}  // namespace rendernode::server
