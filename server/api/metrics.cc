#include "server/api/metrics.h"

#include <exception>
#include <limits>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <prometheus/collectable.h>
#include <prometheus/exposer.h>
#include <prometheus/metric_family.h>

#include "server/idle/idle_tester.h"
#include "server/jobs/job_manager.h"
#include "server/node/host_info.h"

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

using Labels = std::vector<prometheus::ClientMetric::Label>;

// Starts a family; Sample adds to the last one.
void Family(std::vector<prometheus::MetricFamily>* out,
            const char* name,
            prometheus::MetricType type,
            const char* help) {
  prometheus::MetricFamily& f = out->emplace_back();
  f.name = name;
  f.help = help;
  f.type = type;
}

void Sample(std::vector<prometheus::MetricFamily>* out, Labels labels, double value) {
  prometheus::MetricFamily& f = out->back();
  prometheus::ClientMetric& m = f.metric.emplace_back();
  m.label = std::move(labels);
  if (f.type == prometheus::MetricType::Counter) {
    m.counter.value = value;
  } else {
    m.gauge.value = value;
  }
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

void RpcMetrics::Collect(std::vector<prometheus::MetricFamily>* out) const {
  std::lock_guard lock(mu_);
  Family(out, "rendernode_rpc_requests_total", prometheus::MetricType::Counter,
         "RPCs handled, by method and status.");
  for (const auto& [method, m] : methods_) {
    for (const auto& [code, n] : m.by_code) {
      Sample(out, {{"method", method}, {"code", CodeName(code)}}, static_cast<double>(n));
    }
  }
  Family(out, "rendernode_rpc_duration_seconds", prometheus::MetricType::Histogram,
         "Time from receiving an RPC to its status (whole stream for streaming RPCs).");
  for (const auto& [method, m] : methods_) {
    prometheus::ClientMetric& metric = out->back().metric.emplace_back();
    metric.label = {{"method", method}};
    uint64_t cumulative = 0;
    for (size_t b = 0; b <= kBuckets.size(); ++b) {
      cumulative += m.buckets[b];
      metric.histogram.bucket.push_back(
          {cumulative,
           b < kBuckets.size() ? kBuckets[b] : std::numeric_limits<double>::infinity()});
    }
    metric.histogram.sample_sum = m.sum;
    metric.histogram.sample_count = m.count;
  }
}

static void CollectIdleMetrics(IdleTester& idle, std::vector<prometheus::MetricFamily>* out) {
  const IdleStatus s = idle.Status();
  Family(out, "rendernode_idle_trials_total", prometheus::MetricType::Counter,
         "Idle-time trials finished since the daemon started.");
  Sample(out, {}, static_cast<double>(s.trials_this_run));
  Family(out, "rendernode_idle_trial_seconds_total", prometheus::MetricType::Counter,
         "Seconds spent in idle-time trials since the daemon started.");
  Sample(out, {}, s.seconds_this_run);
  Family(out, "rendernode_idle_preemptions_total", prometheus::MetricType::Counter,
         "Times jobs pre-empted running trials since the daemon started.");
  Sample(out, {}, static_cast<double>(s.preemptions));
  Family(out, "rendernode_idle_preempt_seconds", prometheus::MetricType::Gauge,
         "Pre-emption latency: median, 99th percentile and worst (a job arriving to every trial "
         "thread stopped).");
  Sample(out, {{"quantile", "0.5"}}, s.preempt_p50);
  Sample(out, {{"quantile", "0.99"}}, s.preempt_p99);
  Sample(out, {{"quantile", "1"}}, s.preempt_max);
  Family(out, "rendernode_idle_testing", prometheus::MetricType::Gauge, "Trials in flight.");
  Sample(out, {}, static_cast<double>(s.running.size()));
}

std::vector<prometheus::MetricFamily> CollectMetrics(JobManager& jobs,
                                                     const RpcMetrics& rpcs,
                                                     IdleTester* idle) {
  std::vector<prometheus::MetricFamily> out;
  if (idle != nullptr) {
    CollectIdleMetrics(*idle, &out);
  }
  const NodeSnapshot node = jobs.Status();
  Family(&out, "rendernode_up", prometheus::MetricType::Gauge, "1 while the daemon serves.");
  Sample(&out, {}, 1);
  Family(&out, "rendernode_node_state", prometheus::MetricType::Gauge,
         "1 for the node's state (up, draining, drained).");
  for (NodeState s : {NodeState::kUp, NodeState::kDraining, NodeState::kDrained}) {
    Sample(&out, {{"state", std::string(NodeStateName(s))}}, node.state == s ? 1 : 0);
  }
  Family(&out, "rendernode_uptime_seconds", prometheus::MetricType::Gauge,
         "Seconds since the daemon started.");
  Sample(&out, {}, node.uptime_seconds);
  Family(&out, "rendernode_queue_length", prometheus::MetricType::Gauge,
         "Queued jobs, not counting the running one.");
  Sample(&out, {}, node.queue_length);
  Family(&out, "rendernode_cores", prometheus::MetricType::Gauge,
         "Render cores: total, locked, in use.");
  Sample(&out, {{"kind", "total"}}, node.cores_total);
  Sample(&out, {{"kind", "locked"}}, node.cores_locked);
  Sample(&out, {{"kind", "in_use"}}, node.cores_in_use);
  Family(&out, "rendernode_daemon_rss_bytes", prometheus::MetricType::Gauge,
         "Resident memory of the daemon.");
  Sample(&out, {}, static_cast<double>(ProcessRssBytes()));
  if (absl::StatusOr<std::map<db::JobState, int>> counts = jobs.JobCounts(); counts.ok()) {
    Family(&out, "rendernode_jobs", prometheus::MetricType::Gauge, "Jobs in the store, by state.");
    for (db::JobState s : {db::JobState::kQueued, db::JobState::kRunning, db::JobState::kSucceeded,
                           db::JobState::kFailed, db::JobState::kCancelled}) {
      const auto it = counts->find(s);
      Sample(&out, {{"state", std::string(db::ToString(s))}}, it == counts->end() ? 0 : it->second);
    }
  }
  const RenderTotals t = jobs.Totals();
  Family(&out, "rendernode_deadline_frames_total", prometheus::MetricType::Counter,
         "Frames of jobs with a deadline that were at risk: decisions applied (at_risk), and "
         "those that could not be made to fit even so (unmet).");
  Sample(&out, {{"result", "at_risk"}}, static_cast<double>(t.deadline_frames_at_risk));
  Sample(&out, {{"result", "unmet"}}, static_cast<double>(t.deadline_frames_unmet));
  Family(&out, "rendernode_frames_total", prometheus::MetricType::Counter,
         "Frames finished since start, by result.");
  Sample(&out, {{"result", "done"}}, static_cast<double>(t.frames_done));
  Sample(&out, {{"result", "failed"}}, static_cast<double>(t.frames_failed));
  Family(&out, "rendernode_rays_total", prometheus::MetricType::Counter,
         "Rays traced by finished frames.");
  Sample(&out, {}, static_cast<double>(t.rays));
  Family(&out, "rendernode_samples_total", prometheus::MetricType::Counter,
         "Camera samples of finished frames.");
  Sample(&out, {}, static_cast<double>(t.samples));
  Family(&out, "rendernode_render_seconds_total", prometheus::MetricType::Counter,
         "Wall time finished frames rendered (rays/s = rate(rays) / rate(render_seconds)).");
  Sample(&out, {}, t.render_seconds);
  Family(&out, "rendernode_last_frame_rays_per_second", prometheus::MetricType::Gauge,
         "Of the last finished frame.");
  Sample(&out, {}, t.last_rays_per_second);
  Family(&out, "rendernode_last_frame_samples_per_second", prometheus::MetricType::Gauge,
         "Of the last finished frame.");
  Sample(&out, {}, t.last_samples_per_second);
  Family(&out, "rendernode_last_frame_seconds", prometheus::MetricType::Gauge,
         "Predicted (cost model, CPU seconds / threads) and actual wall time of the last frame.");
  Sample(&out, {{"kind", "actual"}}, t.last_frame_seconds);
  if (t.last_predicted_seconds > 0) {
    Sample(&out, {{"kind", "predicted"}}, t.last_predicted_seconds);
  }
  rpcs.Collect(&out);
  return out;
}

namespace {

// Asks the node for its families at every scrape.
class NodeCollectable final : public prometheus::Collectable {
 public:
  explicit NodeCollectable(std::function<std::vector<prometheus::MetricFamily>()> collect)
      : collect_(std::move(collect)) {}
  std::vector<prometheus::MetricFamily> Collect() const override { return collect_(); }

 private:
  std::function<std::vector<prometheus::MetricFamily>()> collect_;
};

}  // namespace

struct MetricsServer::Impl {
  std::shared_ptr<NodeCollectable> collectable;
  std::unique_ptr<prometheus::Exposer> exposer;  // stops serving before the collectable goes
};

absl::StatusOr<std::unique_ptr<MetricsServer>> MetricsServer::Start(
    const std::string& listen, std::function<std::vector<prometheus::MetricFamily>()> collect) {
  if (listen.rfind(':') == std::string::npos) {
    return absl::InvalidArgumentError(
        absl::StrCat("metrics.listen: expected host:port, got \"", listen, "\""));
  }
  auto impl = std::make_unique<Impl>();
  impl->collectable = std::make_shared<NodeCollectable>(std::move(collect));
  try {
    // Four threads, and a slow client is cut off after 5 s: one client cannot hold the
    // endpoint, a handful cannot hold it for long.
    impl->exposer = std::make_unique<prometheus::Exposer>(std::vector<std::string>{
        "listening_ports", listen, "num_threads", "4", "request_timeout_ms", "5000"});
  } catch (const std::exception& e) {
    return absl::UnavailableError(
        absl::StrCat("metrics.listen: cannot listen on ", listen, ": ", e.what()));
  }
  impl->exposer->RegisterCollectable(impl->collectable);
  const std::vector<int> ports = impl->exposer->GetListeningPorts();
  if (ports.empty()) {
    return absl::UnavailableError(absl::StrCat("metrics.listen: cannot listen on ", listen));
  }
  return std::unique_ptr<MetricsServer>(new MetricsServer(std::move(impl), ports.front()));
}

MetricsServer::MetricsServer(std::unique_ptr<Impl> impl, int port)
    : impl_(std::move(impl)), port_(port) {}

MetricsServer::~MetricsServer() = default;

}  // namespace rendernode::server
