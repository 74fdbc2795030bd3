// Prometheus metrics: RPC counts and latencies recorded by the service, and the HTTP endpoint
// (GET /metrics, text exposition format 0.0.4, prometheus-cpp) that serves them together with
// the node's queue, jobs by state, render totals and capacity. Off unless [metrics] listen is
// set.
#ifndef RENDERNODE_SERVER_API_METRICS_H_
#define RENDERNODE_SERVER_API_METRICS_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <absl/status/statusor.h>

namespace prometheus {
struct MetricFamily;
}  // namespace prometheus

namespace rendernode::server {

class IdleTester;

class JobManager;

// Thread-safe. Histogram buckets (seconds) suit RPCs from sub-millisecond to seconds.
class RpcMetrics {
 public:
  static constexpr std::array<double, 14> kBuckets = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
  void Record(std::string_view method, int code, double seconds);
  // Appends the rendernode_rpc_* families.
  void Collect(std::vector<prometheus::MetricFamily>* out) const;

 private:
  struct Method {
    std::map<int, uint64_t> by_code;
    std::array<uint64_t, kBuckets.size() + 1> buckets{};  // last: +Inf
    double sum = 0;
    uint64_t count = 0;
  };
  mutable std::mutex mu_;
  std::map<std::string, Method, std::less<>> methods_;
};

// Every family: node gauges, job counts, render totals, RPC metrics.
// `idle` may be null (no idle-time trial metrics).
std::vector<prometheus::MetricFamily> CollectMetrics(JobManager& jobs,
                                                     const RpcMetrics& rpcs,
                                                     IdleTester* idle = nullptr);

// Serves GET /metrics on `listen` (host:port; port 0 picks one) through prometheus-cpp's pull
// exposer (civetweb): scrapes are served by a pool of threads with a request timeout, so a
// client that sends a byte a second ties up one thread for at most that timeout and never the
// endpoint.
class MetricsServer {
 public:
  static absl::StatusOr<std::unique_ptr<MetricsServer>> Start(
      const std::string& listen, std::function<std::vector<prometheus::MetricFamily>()> collect);
  ~MetricsServer();
  MetricsServer(const MetricsServer&) = delete;
  MetricsServer& operator=(const MetricsServer&) = delete;
  int port() const { return port_; }

 private:
  struct Impl;
  MetricsServer(std::unique_ptr<Impl> impl, int port);
  std::unique_ptr<Impl> impl_;
  int port_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_API_METRICS_H_
