// Query load on a rendering node: many concurrent clients issue status and query RPCs
// (GetNodeStatus, GetJob, ListJobs, GetNodeReport) at a fixed total rate while the daemon
// renders a frame. Reports the achieved rate, p50/p99/max latency, errors, and the frame's
// render time against the same frame rendered without load (baselines before and after each
// loaded run, to cancel drift on a noisy machine). Target: p99 < 5 ms at >= 1000 queries/s,
// render slowdown < 5%. The clients run in this process on the same two cores as the render, so
// the slowdown includes the load generator's own CPU ("client CPU s"); on a farm the manager
// queries from another machine.
//
// Then ListJobs alone, closed loop, against stores of 1,000 jobs (1 frame each) and of 1,030
// jobs of which 30 have 10,000 frames: queries/s, latency and the daemon's RSS.
//
// Usage: rpc_load [--quick] [--clients N] [--rates R1,R2,...]
#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include "rendernode/v1/render_node.grpc.pb.h"
#include "server/app/daemon.h"
#include "server/node/host_info.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = rendernode::v1;
using Clock = std::chrono::steady_clock;

struct Load {
  double achieved_qps = 0;
  double p50_ms = 0;
  double p99_ms = 0;
  double max_ms = 0;
  int64_t calls = 0;
  int64_t errors = 0;
  double client_cpu_seconds = 0;  // CPU the load generator itself used (same machine)
};

double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

std::unique_ptr<v1::RenderNode::Stub> NewStub(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // one connection per client
  return v1::RenderNode::NewStub(
      grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
}

std::string SubmitFrame(v1::RenderNode::Stub& stub, int size, int spp) {
  v1::SubmitJobRequest r;
  r.set_scene_path(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box/scene.json");
  r.set_width(size);
  r.set_height(size);
  r.set_samples_per_pixel(spp);
  r.set_has_seed(true);
  r.set_seed(1);
  r.set_subdivision(v1::SUBDIVISION_FIXED);
  grpc::ClientContext context;
  v1::SubmitJobResponse response;
  const grpc::Status s = stub.SubmitJob(&context, r, &response);
  if (!s.ok()) {
    std::fprintf(stderr, "submit failed: %s\n", s.error_message().c_str());
    std::exit(1);
  }
  return response.job().id();
}

v1::Job GetJob(v1::RenderNode::Stub& stub, const std::string& id) {
  grpc::ClientContext context;
  v1::GetJobRequest r;
  r.set_job_id(id);
  v1::Job job;
  (void)stub.GetJob(&context, r, &job);
  return job;
}

// Waits for the job to reach `state` (or to end) and returns it.
v1::Job WaitFor(v1::RenderNode::Stub& stub, const std::string& id, bool until_running) {
  for (;;) {
    v1::Job job = GetJob(stub, id);
    const bool ended = job.state() == v1::JOB_STATE_SUCCEEDED ||
                       job.state() == v1::JOB_STATE_FAILED ||
                       job.state() == v1::JOB_STATE_CANCELLED;
    if (ended || (until_running && job.state() == v1::JOB_STATE_RUNNING)) {
      return job;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(until_running ? 2 : 20));
  }
}

// Renders one frame with `rate` queries/s from `clients` clients; returns its render seconds.
double RenderUnderLoad(
    const std::string& address, int size, int spp, double rate, int clients, Load* load) {
  auto control = NewStub(address);
  const std::string id = SubmitFrame(*control, size, spp);
  WaitFor(*control, id, /*until_running=*/true);
  std::atomic<bool> stop{false};
  std::vector<std::vector<double>> latencies(static_cast<size_t>(clients));
  std::vector<int64_t> errors(static_cast<size_t>(clients), 0);
  std::vector<double> cpu(static_cast<size_t>(clients), 0);
  std::vector<std::thread> threads;
  const auto start = Clock::now();
  if (rate > 0) {
    for (int c = 0; c < clients; ++c) {
      threads.emplace_back([&, c] {
        const double cpu_start = ThreadCpuSeconds();
        auto stub = NewStub(address);
        const auto period = std::chrono::duration<double>(clients / rate);
        auto next =
            Clock::now() + std::chrono::duration_cast<Clock::duration>(period * c / clients);
        for (int64_t i = 0; !stop; ++i) {
          std::this_thread::sleep_until(next);
          next += std::chrono::duration_cast<Clock::duration>(period);
          if (next < Clock::now()) {
            next = Clock::now();  // behind: no burst to catch up
          }
          grpc::ClientContext context;
          context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
          const auto t0 = Clock::now();
          grpc::Status s;
          switch ((i + c) % 10) {
            case 0:
            case 1:
            case 2:
            case 3: {
              v1::NodeStatus r;
              s = stub->GetNodeStatus(&context, v1::GetNodeStatusRequest(), &r);
              break;
            }
            case 4:
            case 5:
            case 6: {
              v1::GetJobRequest q;
              q.set_job_id(id);
              v1::Job r;
              s = stub->GetJob(&context, q, &r);
              break;
            }
            case 7:
            case 8: {
              v1::ListJobsRequest q;
              q.set_page_size(20);
              v1::ListJobsResponse r;
              s = stub->ListJobs(&context, q, &r);
              break;
            }
            default: {
              v1::NodeReport r;
              s = stub->GetNodeReport(&context, v1::GetNodeReportRequest(), &r);
              break;
            }
          }
          latencies[static_cast<size_t>(c)].push_back(
              std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
          if (!s.ok()) {
            ++errors[static_cast<size_t>(c)];
          }
        }
        cpu[static_cast<size_t>(c)] = ThreadCpuSeconds() - cpu_start;
      });
    }
  }
  const v1::Job job = WaitFor(*control, id, /*until_running=*/false);
  stop = true;
  for (std::thread& t : threads) {
    t.join();
  }
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  std::vector<double> all;
  for (size_t c = 0; c < latencies.size(); ++c) {
    all.insert(all.end(), latencies[c].begin(), latencies[c].end());
    load->errors += errors[c];
    load->client_cpu_seconds += cpu[c];
  }
  std::sort(all.begin(), all.end());
  load->calls = static_cast<int64_t>(all.size());
  if (!all.empty()) {
    load->achieved_qps = static_cast<double>(all.size()) / elapsed;
    load->p50_ms = all[all.size() / 2];
    load->p99_ms = all[std::min(all.size() - 1, all.size() * 99 / 100)];
    load->max_ms = all.back();
  }
  if (job.state() != v1::JOB_STATE_SUCCEEDED || job.frames_size() != 1) {
    std::fprintf(stderr, "job %s did not succeed: %s\n", id.c_str(), job.error().c_str());
    std::exit(1);
  }
  return job.frames(0).render_seconds();
}

// Closed-loop ListJobs (page of `page` jobs) from `clients` clients for `seconds`.
Load ListLoad(const std::string& address, int clients, int page, double seconds) {
  std::vector<std::vector<double>> latencies(static_cast<size_t>(clients));
  std::vector<int64_t> errors(static_cast<size_t>(clients), 0);
  std::vector<std::thread> threads;
  const auto start = Clock::now();
  const auto end =
      start + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      auto stub = NewStub(address);
      while (Clock::now() < end) {
        grpc::ClientContext context;
        v1::ListJobsRequest q;
        q.set_page_size(page);
        v1::ListJobsResponse r;
        const auto t0 = Clock::now();
        const grpc::Status s = stub->ListJobs(&context, q, &r);
        latencies[static_cast<size_t>(c)].push_back(
            std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
        if (!s.ok() || r.jobs_size() != page) {
          ++errors[static_cast<size_t>(c)];
        }
      }
    });
  }
  for (std::thread& t : threads) {
    t.join();
  }
  Load load;
  std::vector<double> all;
  for (size_t c = 0; c < latencies.size(); ++c) {
    all.insert(all.end(), latencies[c].begin(), latencies[c].end());
    load.errors += errors[c];
  }
  std::sort(all.begin(), all.end());
  load.calls = static_cast<int64_t>(all.size());
  if (!all.empty()) {
    load.achieved_qps = static_cast<double>(all.size()) /
                        std::chrono::duration<double>(Clock::now() - start).count();
    load.p50_ms = all[all.size() / 2];
    load.p99_ms = all[std::min(all.size() - 1, all.size() * 99 / 100)];
    load.max_ms = all.back();
  }
  return load;
}

// Fills the store with `jobs` queued jobs of `frames` frames each (cores locked: they stay
// queued) and measures ListJobs against it.
void ListingTable(const std::string& address, bool quick) {
  auto stub = NewStub(address);
  {
    grpc::ClientContext context;
    v1::LockCoresRequest lock;
    lock.set_all(true);
    v1::NodeReport report;
    if (const grpc::Status s = stub->LockCores(&context, lock, &report); !s.ok()) {
      std::fprintf(stderr, "lock cores failed: %s\n", s.error_message().c_str());
      std::exit(1);
    }
  }
  std::printf(
      "\nListJobs against a full store (closed loop, %d clients, cores locked so the jobs stay "
      "queued)\n\n| jobs stored | frames per job | page | q/s | p50 ms | p99 ms | max ms | errors "
      "| daemon RSS MiB |\n|---|---|---|---|---|---|---|---|---|\n",
      quick ? 2 : 8);
  int stored = 0;
  const std::vector<std::pair<int, int>> stores =
      quick ? std::vector<std::pair<int, int>>{{100, 1}}
            : std::vector<std::pair<int, int>>{{1000, 1}, {1030, 10000}};
  for (const auto& [jobs, frames] : stores) {
    for (; stored < jobs; ++stored) {
      v1::SubmitJobRequest r;
      r.set_scene_path(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box/scene.json");
      r.set_width(16);
      r.set_height(16);
      r.set_samples_per_pixel(1);
      r.set_frame_start(1);
      r.set_frame_end(frames);
      r.set_name("listing job " + std::to_string(stored));
      grpc::ClientContext context;
      v1::SubmitJobResponse response;
      const grpc::Status s = stub->SubmitJob(&context, r, &response);
      if (!s.ok()) {
        std::fprintf(stderr, "submit failed: %s\n", s.error_message().c_str());
        std::exit(1);
      }
    }
    for (int page : {20, 100}) {
      const Load load = ListLoad(address, quick ? 2 : 8, page, quick ? 1.0 : 5.0);
      std::printf("| %d | %d | %d | %.0f | %.2f | %.2f | %.2f | %lld | %.0f |\n", jobs, frames,
                  page, load.achieved_qps, load.p50_ms, load.p99_ms, load.max_ms,
                  static_cast<long long>(load.errors),
                  static_cast<double>(rendernode::server::ProcessRssBytes()) / (1 << 20));
      std::fflush(stdout);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  int clients = 16;
  std::vector<double> rates = {1000, 2000};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") {
      quick = true;
    } else if (a == "--clients" && i + 1 < argc) {
      clients = std::atoi(argv[++i]);
    } else if (a == "--rates" && i + 1 < argc) {
      rates.clear();
      for (std::string list = argv[++i]; !list.empty();) {
        const size_t comma = list.find(',');
        rates.push_back(std::atof(list.substr(0, comma).c_str()));
        list = comma == std::string::npos ? "" : list.substr(comma + 1);
      }
    } else {
      std::fprintf(stderr, "usage: rpc_load [--quick] [--clients N] [--rates R1,R2,...]\n");
      return 2;
    }
  }
  const int size = quick ? 64 : 256;
  const int spp = quick ? 16 : 160;
  if (quick) {
    rates = {200};
    clients = 4;
  }
  spdlog::set_level(spdlog::level::warn);
  const fs::path state =
      fs::temp_directory_path() / ("rendernode-rpc-load-" + std::to_string(getpid()));
  rendernode::server::NodeConfig config;
  config.listen = "127.0.0.1:0";
  config.state_dir = state.string();
  config.render_threads = 2;
  config.limits.max_queue_length = 2000;  // the listing table stores more than the default
  auto daemon = rendernode::server::Daemon::Start(config);
  if (!daemon.ok()) {
    std::fprintf(stderr, "cannot start the daemon: %s\n", daemon.status().ToString().c_str());
    return 1;
  }
  spdlog::set_level(spdlog::level::warn);  // the daemon's loggers exist now
  const std::string address = "127.0.0.1:" + std::to_string((*daemon)->port());
  std::printf(
      "rpc_load: Cornell box %dx%d, %d spp, 2 render threads; %d clients, mix 40%% "
      "GetNodeStatus / 30%% GetJob / 20%% ListJobs(20) / 10%% GetNodeReport\n",
      size, size, spp, clients);
  Load none;
  RenderUnderLoad(address, size, spp, 0, 0, &none);  // warm-up (scene cache, BVH code paths)
  std::printf(
      "\n| target q/s | achieved q/s | calls | errors | p50 ms | p99 ms | max ms | "
      "render s (no load before / loaded / after) | slowdown | client CPU s |\n"
      "|---|---|---|---|---|---|---|---|---|---|\n");
  double before = RenderUnderLoad(address, size, spp, 0, 0, &none);
  for (double rate : rates) {
    Load load;
    const double loaded = RenderUnderLoad(address, size, spp, rate, clients, &load);
    const double after = RenderUnderLoad(address, size, spp, 0, 0, &none);
    const double baseline = (before + after) / 2;
    std::printf(
        "| %.0f | %.0f | %lld | %lld | %.3f | %.3f | %.2f | %.2f / %.2f / %.2f | %+.1f%% | %.2f "
        "|\n",
        rate, load.achieved_qps, static_cast<long long>(load.calls),
        static_cast<long long>(load.errors), load.p50_ms, load.p99_ms, load.max_ms, before, loaded,
        after, 100 * (loaded / baseline - 1), load.client_cpu_seconds);
    std::fflush(stdout);
    before = after;
  }
  ListingTable(address, quick);
  (*daemon)->Shutdown();
  daemon->reset();
  std::error_code ec;
  fs::remove_all(state, ec);
  return 0;
}
