#include "server/metrics.h"

#include <netdb.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/time.h>

#include "server/host_info.h"
#include "server/job_manager.h"

namespace rendernode::server {
namespace {

const char* CodeName(int code) {
  static constexpr const char* kNames[] = {"OK",
                                           "CANCELLED",
                                           "UNKNOWN",
                                           "INVALID_ARGUMENT",
                                           "DEADLINE_EXCEEDED",
                                           "NOT_FOUND",
                                           "ALREADY_EXISTS",
                                           "PERMISSION_DENIED",
                                           "RESOURCE_EXHAUSTED",
                                           "FAILED_PRECONDITION",
                                           "ABORTED",
                                           "OUT_OF_RANGE",
                                           "UNIMPLEMENTED",
                                           "INTERNAL",
                                           "UNAVAILABLE",
                                           "DATA_LOSS",
                                           "UNAUTHENTICATED"};
  return code >= 0 && code < 17 ? kNames[code] : "UNKNOWN";
}

void Family(std::string* out, const char* name, const char* type, const char* help) {
  absl::StrAppend(out, "# HELP ", name, " ", help, "\n# TYPE ", name, " ", type, "\n");
}

void Sample(std::string* out, const std::string& name, const std::string& labels, double value) {
  absl::StrAppend(out, name, labels.empty() ? "" : "{", labels, labels.empty() ? "" : "}", " ",
                  absl::StrFormat("%.17g", value), "\n");
}

}  // namespace

void RpcMetrics::Record(std::string_view method, int code, double seconds) {
  std::lock_guard lock(mu_);
  auto it = methods_.find(method);
  if (it == methods_.end()) {
    it = methods_.emplace(std::string(method), Method{}).first;
  }
  Method& m = it->second;
  ++m.by_code[code];
  size_t b = 0;
  while (b < kBuckets.size() && seconds > kBuckets[b]) {
    ++b;
  }
  ++m.buckets[b];
  m.sum += seconds;
  ++m.count;
}

void RpcMetrics::Render(std::string* out) const {
  std::lock_guard lock(mu_);
  Family(out, "rendernode_rpc_requests_total", "counter", "RPCs handled, by method and status.");
  for (const auto& [method, m] : methods_) {
    for (const auto& [code, n] : m.by_code) {
      Sample(out, "rendernode_rpc_requests_total",
             absl::StrCat("method=\"", method, "\",code=\"", CodeName(code), "\""),
             static_cast<double>(n));
    }
  }
  Family(out, "rendernode_rpc_duration_seconds", "histogram",
         "Time from receiving an RPC to its status (whole stream for streaming RPCs).");
  for (const auto& [method, m] : methods_) {
    uint64_t cumulative = 0;
    for (size_t b = 0; b <= kBuckets.size(); ++b) {
      cumulative += m.buckets[b];
      const std::string le =
          b < kBuckets.size() ? absl::StrFormat("%g", kBuckets[b]) : std::string("+Inf");
      Sample(out, "rendernode_rpc_duration_seconds_bucket",
             absl::StrCat("method=\"", method, "\",le=\"", le, "\""),
             static_cast<double>(cumulative));
    }
    Sample(out, "rendernode_rpc_duration_seconds_sum", absl::StrCat("method=\"", method, "\""),
           m.sum);
    Sample(out, "rendernode_rpc_duration_seconds_count", absl::StrCat("method=\"", method, "\""),
           static_cast<double>(m.count));
  }
}

std::string RenderMetrics(JobManager& jobs, const RpcMetrics& rpcs) {
  std::string out;
  const NodeSnapshot node = jobs.Status();
  Family(&out, "rendernode_up", "gauge", "1 while the daemon serves.");
  Sample(&out, "rendernode_up", "", 1);
  Family(&out, "rendernode_node_state", "gauge", "1 for the node's state (up, draining, drained).");
  for (NodeState s : {NodeState::kUp, NodeState::kDraining, NodeState::kDrained}) {
    Sample(&out, "rendernode_node_state",
           absl::StrCat("state=\"", std::string(NodeStateName(s)), "\""), node.state == s ? 1 : 0);
  }
  Family(&out, "rendernode_uptime_seconds", "gauge", "Seconds since the daemon started.");
  Sample(&out, "rendernode_uptime_seconds", "", node.uptime_seconds);
  Family(&out, "rendernode_queue_length", "gauge", "Queued jobs, not counting the running one.");
  Sample(&out, "rendernode_queue_length", "", node.queue_length);
  Family(&out, "rendernode_cores", "gauge", "Render cores: total, locked, in use.");
  Sample(&out, "rendernode_cores", "kind=\"total\"", node.cores_total);
  Sample(&out, "rendernode_cores", "kind=\"locked\"", node.cores_locked);
  Sample(&out, "rendernode_cores", "kind=\"in_use\"", node.cores_in_use);
  Family(&out, "rendernode_daemon_rss_bytes", "gauge", "Resident memory of the daemon.");
  Sample(&out, "rendernode_daemon_rss_bytes", "", static_cast<double>(ProcessRssBytes()));
  if (absl::StatusOr<std::map<db::JobState, int>> counts = jobs.JobCounts(); counts.ok()) {
    Family(&out, "rendernode_jobs", "gauge", "Jobs in the store, by state.");
    for (db::JobState s : {db::JobState::kQueued, db::JobState::kRunning, db::JobState::kSucceeded,
                           db::JobState::kFailed, db::JobState::kCancelled}) {
      const auto it = counts->find(s);
      Sample(&out, "rendernode_jobs", absl::StrCat("state=\"", std::string(db::ToString(s)), "\""),
             it == counts->end() ? 0 : it->second);
    }
  }
  const RenderTotals t = jobs.Totals();
  Family(&out, "rendernode_frames_total", "counter", "Frames finished since start, by result.");
  Sample(&out, "rendernode_frames_total", "result=\"done\"", static_cast<double>(t.frames_done));
  Sample(&out, "rendernode_frames_total", "result=\"failed\"",
         static_cast<double>(t.frames_failed));
  Family(&out, "rendernode_rays_total", "counter", "Rays traced by finished frames.");
  Sample(&out, "rendernode_rays_total", "", static_cast<double>(t.rays));
  Family(&out, "rendernode_samples_total", "counter", "Camera samples of finished frames.");
  Sample(&out, "rendernode_samples_total", "", static_cast<double>(t.samples));
  Family(&out, "rendernode_render_seconds_total", "counter",
         "Wall time finished frames rendered (rays/s = rate(rays) / rate(render_seconds)).");
  Sample(&out, "rendernode_render_seconds_total", "", t.render_seconds);
  Family(&out, "rendernode_last_frame_rays_per_second", "gauge", "Of the last finished frame.");
  Sample(&out, "rendernode_last_frame_rays_per_second", "", t.last_rays_per_second);
  Family(&out, "rendernode_last_frame_samples_per_second", "gauge", "Of the last finished frame.");
  Sample(&out, "rendernode_last_frame_samples_per_second", "", t.last_samples_per_second);
  Family(&out, "rendernode_last_frame_seconds", "gauge",
         "Predicted (cost model, CPU seconds / threads) and actual wall time of the last frame.");
  Sample(&out, "rendernode_last_frame_seconds", "kind=\"actual\"", t.last_frame_seconds);
  if (t.last_predicted_seconds > 0) {
    Sample(&out, "rendernode_last_frame_seconds", "kind=\"predicted\"", t.last_predicted_seconds);
  }
  rpcs.Render(&out);
  return out;
}

absl::StatusOr<std::unique_ptr<MetricsServer>> MetricsServer::Start(
    const std::string& listen, std::function<std::string()> render) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("metrics.listen: expected host:port, got \"", listen, "\""));
  }
  std::string host = listen.substr(0, colon);
  const std::string port = listen.substr(colon + 1);
  if (host.size() >= 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE;
  addrinfo* found = nullptr;
  if (const int e =
          getaddrinfo(host.empty() ? nullptr : host.c_str(), port.c_str(), &hints, &found);
      e != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("metrics.listen: cannot resolve \"", listen, "\": ", gai_strerror(e)));
  }
  int fd = -1;
  int error = 0;
  for (addrinfo* a = found; a != nullptr && fd < 0; a = a->ai_next) {
    fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
    if (fd < 0) {
      error = errno;
      continue;
    }
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
    if (bind(fd, a->ai_addr, a->ai_addrlen) != 0 || ::listen(fd, 16) != 0) {
      error = errno;
      close(fd);
      fd = -1;
    }
  }
  freeaddrinfo(found);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("metrics.listen: cannot listen on ", listen, ": ", std::strerror(error)));
  }
  sockaddr_storage bound{};
  socklen_t length = sizeof(bound);
  getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &length);
  const int actual =
      ntohs(bound.ss_family == AF_INET6 ? reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port
                                        : reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
  return std::unique_ptr<MetricsServer>(new MetricsServer(fd, actual, std::move(render)));
}

MetricsServer::MetricsServer(int fd, int port, std::function<std::string()> render)
    : fd_(fd), port_(port), render_(std::move(render)) {
  thread_ = std::thread([this] { Serve(); });
}

MetricsServer::~MetricsServer() {
  stop_ = true;
  shutdown(fd_, SHUT_RDWR);
  if (thread_.joinable()) {
    thread_.join();
  }
  close(fd_);
}

void MetricsServer::Serve() {
  while (!stop_) {
    pollfd p{fd_, POLLIN, 0};
    if (poll(&p, 1, 200) <= 0) {
      continue;
    }
    const int client = accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (client < 0) {
      continue;
    }
    Handle(client);
    close(client);
  }
}

void MetricsServer::Handle(int client) {
  timeval timeout{2, 0};
  setsockopt(client, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof(timeout));
  setsockopt(client, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof(timeout));
  std::string request;
  char buffer[4096];
  while (request.find("\r\n\r\n") == std::string::npos && request.size() < 16384) {
    const ssize_t n = recv(client, buffer, sizeof(buffer), 0);
    if (n <= 0) {
      return;
    }
    request.append(buffer, static_cast<size_t>(n));
  }
  const std::string line = request.substr(0, request.find("\r\n"));
  std::string status = "200 OK";
  std::string body;
  std::string type = "text/plain; version=0.0.4; charset=utf-8";
  if (line.rfind("GET ", 0) != 0) {
    status = "405 Method Not Allowed";
    body = "only GET\n";
    type = "text/plain";
  } else {
    const size_t end = line.find(' ', 4);
    std::string path = line.substr(4, end == std::string::npos ? std::string::npos : end - 4);
    path = path.substr(0, path.find('?'));
    if (path == "/metrics") {
      body = render_();
    } else {
      status = "404 Not Found";
      body = "metrics are at /metrics\n";
      type = "text/plain";
    }
  }
  const std::string response =
      absl::StrCat("HTTP/1.1 ", status, "\r\nContent-Type: ", type,
                   "\r\nContent-Length: ", body.size(), "\r\nConnection: close\r\n\r\n", body);
  for (size_t done = 0; done < response.size();) {
    const ssize_t n = send(client, response.data() + done, response.size() - done, MSG_NOSIGNAL);
    if (n <= 0) {
      return;
    }
    done += static_cast<size_t>(n);
  }
}

}  // namespace rendernode::server
