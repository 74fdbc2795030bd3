// Prometheus metrics: RPC counts and latencies recorded by the service, and a small HTTP
// endpoint (GET /metrics, text exposition format 0.0.4) that renders them together with the
// node's queue, jobs by state, render totals and capacity. Off unless [metrics] listen is set.
#ifndef RENDERNODE_SERVER_METRICS_H_
#define RENDERNODE_SERVER_METRICS_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>

#include <absl/status/statusor.h>

namespace rendernode::server {

class JobManager;

// Thread-safe. Histogram buckets (seconds) suit RPCs from sub-millisecond to seconds.
class RpcMetrics {
 public:
  static constexpr std::array<double, 14> kBuckets = {
      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
  void Record(std::string_view method, int code, double seconds);
  // Appends the rendernode_rpc_* families.
  void Render(std::string* out) const;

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

// The whole exposition: node gauges, job counts, render totals, RPC metrics.
std::string RenderMetrics(JobManager& jobs, const RpcMetrics& rpcs);

// Serves GET /metrics on `listen` (host:port; port 0 picks one) from its own thread, one
// connection at a time with a 2 s I/O timeout per connection.
class MetricsServer {
 public:
  static absl::StatusOr<std::unique_ptr<MetricsServer>> Start(const std::string& listen,
                                                              std::function<std::string()> render);
  ~MetricsServer();
  MetricsServer(const MetricsServer&) = delete;
  MetricsServer& operator=(const MetricsServer&) = delete;
  int port() const { return port_; }

 private:
  MetricsServer(int fd, int port, std::function<std::string()> render);
  void Serve();
  void Handle(int client);

  const int fd_;
  const int port_;
  const std::function<std::string()> render_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_METRICS_H_
