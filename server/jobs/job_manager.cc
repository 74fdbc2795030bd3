#include "server/jobs/job_manager.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <limits>
#include <random>

#include <absl/strings/numbers.h>
#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <spdlog/spdlog.h>

#include "common/status_macros.h"
#include "common/temp_file.h"
#include "renderer/cost/performance_blend.h"
#include "renderer/film/performance_image.h"
#include "renderer/frame/cost_partition.h"
#include "renderer/frame/renderer.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/glraster/gl_raster_device.h"
#include "renderer/io/checkpoint.h"
#include "renderer/io/image_io.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/bundles/output_dir.h"
#include "server/jobs/deadline.h"
#include "server/node/host_info.h"
#include "server/node/logging.h"
#include "server/prediction/technique_costs.h"

namespace rendernode::server {
namespace fs = std::filesystem;
namespace {

std::string NewJobId() {
  std::random_device rd;
  std::mt19937_64 gen(
      (static_cast<uint64_t>(rd()) << 32) ^ rd() ^
      static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch().count()));
  return absl::StrFormat("%012x", gen() & 0xffffffffffffULL);
}

}  // namespace

// The scheduler's side of a running frame: live progress, capacity decisions, notifications.
class JobManager::Host final : public FrameHost {
 public:
  explicit Host(JobManager& manager) : manager_(manager) {}

  void ReportLive(const LiveFrame& live) override {
    {
      std::lock_guard lock(manager_.mu_);
      auto& running = manager_.running_;
      // Tiles finish out of order across threads: never move a frame's progress backwards.
      if (running && (!running->live || running->live->frame != live.frame ||
                      live.tiles_done >= running->live->tiles_done)) {
        running->live = live;
      }
    }
    manager_.Notify();
  }
  void ReportEstimate(int64_t bytes) override {
    std::lock_guard lock(manager_.mu_);
    if (manager_.running_) {
      manager_.running_->estimate_bytes = bytes;
    }
  }
  void Changed() override { manager_.Notify(); }
  bool StopAtPass() override {
    std::lock_guard lock(manager_.mu_);
    return manager_.StopAtPassLocked();
  }
  int PassThreads() override {
    std::lock_guard lock(manager_.mu_);
    const int threads = std::max(1, manager_.RenderThreadsLocked());
    if (manager_.running_) {
      manager_.running_->threads = threads;
    }
    return threads;
  }
  bool ShutdownCancelled() override {
    std::lock_guard lock(manager_.mu_);
    return manager_.shutdown_cancelled_;
  }

 private:
  JobManager& manager_;
};

JobManager::JobManager(db::JobStore& store,
                       renderer::ResourceManager& resources,
                       NodeConfig config,
                       std::unique_ptr<FramePipeline> pipeline)
    : store_(store),
      resources_(resources),
      config_(std::move(config)),
      policy_(config_.roots, config_.state_dir),
      bundles_((fs::path(config_.state_dir) / "bundles").string(),
               BundleLimits{config_.limits.max_bundle_mb << 20, config_.limits.max_bundle_mb << 22,
                            100000, 100, config_.limits.max_bundles_total_mb << 20}),
      renderer_(std::make_unique<renderer::Renderer>(renderer::RendererOptions{
          config_.render_threads, /*reuse_geometry=*/true, config_.async_bvh_rebuild,
          /*techniques=*/nullptr, (fs::path(config_.state_dir) / "cache" / "techniques").string(),
          renderer::MakeGlRasterDevice})),
      estimator_(std::make_unique<CostEstimator>(
          store_,
          *renderer_,
          [this](const std::string& technique) {
            return TechniqueCosts(store_).SecondsPerSample(technique);
          },
          &store_)),
      pipeline_(std::move(pipeline)),
      started_(std::chrono::steady_clock::now()),
      capacity_(config_.render_threads > 0 ? config_.render_threads : HardwareCores()),
      // Physical memory does not change while the node runs: read /proc once, not per RPC.
      frame_memory_limit_(config_.limits.max_job_memory_mb > 0
                              ? config_.limits.max_job_memory_mb << 20
                              : MemoryTotalBytes() / 10 * 9),
      validator_(config_, policy_, bundles_, resources_, frame_memory_limit_) {
  if (pipeline_ == nullptr) {
    pipeline_ =
        MakeRenderPipeline(store_, *renderer_, *estimator_, policy_, config_, frame_memory_limit_);
  }
}

JobManager::~JobManager() {
  Shutdown();
}

bool JobManager::PausedLocked() const {
  return capacity_.paused();
}

bool JobManager::StopAtPassLocked() const {
  return stop_worker_ || capacity_.stop_at_pass();
}

int JobManager::RenderThreadsLocked() const {
  return capacity_.cores_free();
}

int64_t JobManager::FrameMemoryLimit() const {
  return frame_memory_limit_;
}

void JobManager::RemoveCheckpoints(const db::JobRecord& job) {
  std::error_code ec;
  for (int64_t f = job.frame_start; f <= job.frame_end; ++f) {
    fs::remove(CheckpointPath(config_.state_dir, job.id, static_cast<int>(f)), ec);
  }
}

void JobManager::PersistNodeSettings() {
  std::string drain;
  std::string locked;
  {
    std::lock_guard lock(mu_);
    drain = capacity_.drain_setting();
    locked = capacity_.locked_setting();
  }
  for (absl::Status s :
       {store_.SetNodeSetting("drain", drain), store_.SetNodeSetting("locked_cores", locked)}) {
    if (!s.ok()) {
      ServerLog()->error("cannot save the node's drain and lock state: {}", s.ToString());
    }
  }
}

NodeSnapshot JobManager::Drain(DrainMode mode) {
  {
    std::lock_guard lock(mu_);
    capacity_.Drain(mode);
  }
  PersistNodeSettings();
  ServerLog()->info("draining ({})", mode == DrainMode::kLazy
                                         ? "lazy: the running frame finishes"
                                         : "immediate: the running frame checkpoints");
  Notify();
  return Status();
}

NodeSnapshot JobManager::Resume() {
  {
    std::lock_guard lock(mu_);
    capacity_.Resume();
    work_hint_ = true;
  }
  PersistNodeSettings();
  ServerLog()->info("resumed: taking work again");
  Notify();
  return Status();
}

absl::StatusOr<NodeSnapshot> JobManager::LockCores(int count) {
  return ChangeLockedCores([&] { return capacity_.Lock(count); });
}

absl::StatusOr<NodeSnapshot> JobManager::UnlockCores(int count) {
  return ChangeLockedCores([&] { return capacity_.Unlock(count); });
}

absl::StatusOr<NodeSnapshot> JobManager::ChangeLockedCores(
    const std::function<absl::Status()>& change) {
  {
    std::lock_guard lock(mu_);
    RN_RETURN_IF_ERROR(change());
    work_hint_ = true;  // unlocking may let queued work start
  }
  PersistNodeSettings();
  Notify();
  return Status();
}

double JobManager::Now() const {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void JobManager::Notify() {
  {
    std::lock_guard lock(mu_);
    ++generation_;
  }
  changed_.notify_all();
}

void JobManager::SweepStateDirectory() {
  // The state directory is ours alone (it is locked): whatever temporaries are there were left
  // by a crash: checkpoints, bundle uploads, outputs, converted textures, compiled shaders and
  // glTF images, all written by the one scheme of common/temp_file.h.
  const fs::path state(config_.state_dir);
  int removed =
      SweepTemporaries((state / "checkpoints").string()) + SweepTemporaries(bundles_.root());
  for (const char* cache : {"textures", "shaders", "gltf-images"}) {
    removed += SweepTemporaries((state / "cache" / cache).string(), "", SweepScope::kNodeOnly);
  }
  std::error_code ec;
  for (auto it = fs::directory_iterator(state / "outputs", ec);
       !ec && it != fs::directory_iterator(); it.increment(ec)) {
    removed += SweepTemporaries(it->path().string());
  }
  // Irradiance caches: one directory per scene content hash.
  for (auto it = fs::directory_iterator(state / "cache" / "techniques" / "irradiance", ec);
       !ec && it != fs::directory_iterator(); it.increment(ec)) {
    removed += SweepTemporaries(it->path().string(), "", SweepScope::kNodeOnly);
  }
  if (removed > 0) {
    ServerLog()->info("removed {} temporary file(s) left by an interrupted run", removed);
  }
  if (const int unvalidated = bundles_.RemoveUnvalidated(); unvalidated > 0) {
    ServerLog()->warn("removed {} bundle(s) whose validation did not finish (a crash?)",
                      unvalidated);
  }
}

absl::Status JobManager::Start() {
  RN_ASSIGN_OR_RETURN(const db::Recovery recovery,
                      store_.RecoverInterrupted(config_.limits.max_frame_crashes));
  const int requeued = recovery.requeued;
  for (const db::CrashedFrame& c : recovery.crashed) {
    // A frame that was RUNNING at start-up is a crash: the daemon did not stop it.
    const std::string what = c.failed
                                 ? absl::StrCat("failed: crashed ", c.crashes, " times (limit ",
                                                config_.limits.max_frame_crashes, ")")
                                 : absl::StrCat("runs again (crash ", c.crashes, " of at most ",
                                                config_.limits.max_frame_crashes, ")");
    JobsLog()->warn("[job {}] frame {} was running when the daemon died; {}", c.job_id, c.frame,
                    what);
    ServerLog()->warn("crash recovery: job {} frame {} {}", c.job_id, c.frame, what);
  }
  SweepStateDirectory();
  if (requeued > 0) {
    JobsLog()->info("requeued {} job(s) interrupted by the previous run", requeued);
  }
  RN_ASSIGN_OR_RETURN(const std::optional<std::string> drain, store_.GetNodeSetting("drain"));
  RN_ASSIGN_OR_RETURN(const std::optional<std::string> locked,
                      store_.GetNodeSetting("locked_cores"));
  {
    std::lock_guard lock(mu_);
    capacity_.Restore(drain, locked);
    if (capacity_.drain()) {
      ServerLog()->warn("the node was drained before it stopped and stays drained until Resume");
    }
    if (capacity_.cores_locked() > 0) {
      ServerLog()->info("{} of {} cores locked (as before the restart)", capacity_.cores_locked(),
                        capacity_.cores_total());
    }
    work_hint_ = true;
  }
  worker_ = std::thread([this] { WorkerLoop(); });
  return absl::OkStatus();
}

void JobManager::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (stop_worker_ && !worker_.joinable()) {
      return;
    }
    stop_worker_ = true;
  }
  changed_.notify_all();
  {
    // The running frame stops at its next sample pass; one whose pass would outlast the grace
    // period is cancelled (and requeued, not cancelled as a job) so that shutdown is bounded.
    std::unique_lock lock(mu_);
    const auto grace = std::chrono::seconds(config_.shutdown_grace_seconds);
    if (!changed_.wait_for(lock, grace, [&] { return !running_.has_value(); })) {
      ServerLog()->warn("the running frame did not reach a sample pass within {} s: stopping it",
                        config_.shutdown_grace_seconds);
      shutdown_cancelled_ = true;
      running_->cancel->Cancel();
    }
  }
  if (worker_.joinable()) {
    worker_.join();
  }
}

absl::StatusOr<BundleInfo> JobManager::UploadBundle(
    const std::function<absl::StatusOr<bool>(std::string*)>& next) {
  absl::StatusOr<BundleInfo> stored = StoreBundle(next);
  return stored.ok() ? stored : validator_.ForClient(stored.status());
}

absl::StatusOr<BundleInfo> JobManager::StoreBundle(
    const std::function<absl::StatusOr<bool>(std::string*)>& next) {
  // A bundle a queued or running job names is never evicted to make room for this one. The
  // jobs are read once, when eviction first asks (not once per stored bundle).
  std::optional<std::vector<std::string>> needed;  // scene paths; empty optional: not read yet
  bool unreadable = false;
  auto in_use = [&](const std::string& id) {
    if (!needed) {
      needed.emplace();
      for (const db::JobState state : {db::JobState::kQueued, db::JobState::kRunning}) {
        absl::StatusOr<std::vector<db::JobRecord>> jobs =
            store_.ListJobs(std::numeric_limits<int>::max(), state);
        if (!jobs.ok()) {
          unreadable = true;
          continue;
        }
        for (const db::JobRecord& job : *jobs) {
          needed->push_back(job.scene_path);
        }
      }
    }
    const std::string dir = (fs::path(bundles_.root()) / id).string();
    return unreadable || std::any_of(needed->begin(), needed->end(),
                                     [&](const std::string& p) { return IsWithin(p, dir); });
  };
  RN_ASSIGN_OR_RETURN(std::unique_ptr<BundleStore::Upload> upload, bundles_.Begin(in_use));
  std::string chunk;
  for (;;) {
    chunk.clear();
    RN_ASSIGN_OR_RETURN(const bool more, next(&chunk));
    if (!more) {
      break;
    }
    RN_RETURN_IF_ERROR(upload->Append(chunk));
  }
  RN_ASSIGN_OR_RETURN(BundleInfo info, upload->Finish());
  absl::StatusOr<renderer::Scene> scene = validator_.LoadAllowedScene(info.scene_path);
  if (!scene.ok()) {
    if (!info.already_present) {
      bundles_.Remove(info.id);
    }
    return absl::Status(scene.status().code(), absl::StrCat("bundle: ", scene.status().message()));
  }
  if (!info.already_present) {
    // Only now may jobs use it: a bundle whose validation crashed the node is not usable.
    RN_RETURN_IF_ERROR(bundles_.MarkValidated(info.id));
  }
  ServerLog()->info("bundle {} {}: {} files, {} bytes", info.id,
                    info.already_present ? "already present" : "stored", info.files,
                    info.archive_bytes);
  return info;
}

absl::StatusOr<JobSnapshot> JobManager::Submit(const JobRequest& request,
                                               const std::function<bool()>& abandoned) {
  {
    std::lock_guard lock(mu_);
    if (stop_worker_) {
      return absl::UnavailableError("this node is shutting down and accepts no new jobs");
    }
    if (capacity_.drain()) {
      return absl::UnavailableError(
          "this node is drained and accepts no new jobs until it is resumed (ResumeNode)");
    }
  }
  db::JobRecord job;
  RN_RETURN_IF_ERROR(validator_.ForClient(validator_.Validate(request, &job)));
  if (abandoned && abandoned()) {
    // Validation of a large scene can outlast the client's deadline: a job nobody waits for
    // the answer to is not stored behind its back.
    return absl::CancelledError("the client gave up before the job was validated; not stored");
  }
  RN_ASSIGN_OR_RETURN(const auto counts, store_.CountJobs());
  const auto queued = counts.find(db::JobState::kQueued);
  if (queued != counts.end() && queued->second >= config_.limits.max_queue_length) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "the queue is full (", config_.limits.max_queue_length, " jobs waiting); try again later"));
  }
  job.id = NewJobId();
  job.state = db::JobState::kQueued;
  job.created_at = Now();
  if (job.output_dir.empty()) {
    job.output_dir = (fs::path(config_.state_dir) / "outputs" / job.id).string();
  }
  RN_RETURN_IF_ERROR(store_.InsertJob(job));
  JobsLog()->info("[job {}] queued: {} frames {}-{} {}x{} {} spp", job.id, job.scene_path,
                  job.frame_start, job.frame_end, job.width, job.height, job.samples_per_pixel);
  if (work_arrived_) {
    work_arrived_();  // idle-time trials stop for it
  }
  // The reply describes the job as it was queued, whatever the worker does with it meanwhile.
  JobSnapshot snapshot;
  snapshot.job = job;
  for (int64_t f = job.frame_start; f <= job.frame_end; ++f) {
    db::FrameRecord& frame = snapshot.frames.emplace_back();
    frame.job_id = job.id;
    frame.frame = static_cast<int>(f);
  }
  {
    std::lock_guard lock(mu_);
    work_hint_ = true;
  }
  Notify();
  return snapshot;
}

absl::StatusOr<JobSnapshot> JobManager::Get(const std::string& id) {
  JobSnapshot snap;
  {
    std::lock_guard lock(mu_);
    snap.generation = generation_;
    if (running_ && running_->job_id == id) {
      snap.live = running_->live;
    }
  }
  RN_ASSIGN_OR_RETURN(snap.job, store_.GetJob(id));
  RN_ASSIGN_OR_RETURN(snap.frames, store_.ListFrames(id));
  if (db::IsTerminal(snap.job.state) || snap.job.state == db::JobState::kQueued) {
    snap.live.reset();
  }
  for (const db::FrameRecord& f : snap.frames) {
    snap.frames_done += f.state == db::FrameState::kDone ? 1 : 0;
  }
  const double total = static_cast<double>(std::max<size_t>(1, snap.frames.size()));
  double live_fraction = 0;
  if (snap.live && snap.live->samples_total > 0) {
    live_fraction = static_cast<double>(snap.live->samples_done) / snap.live->samples_total;
  }
  snap.progress = snap.job.state == db::JobState::kSucceeded
                      ? 1.0
                      : std::min(1.0, (snap.frames_done + live_fraction) / total);
  if (snap.live) {
    std::lock_guard lock(mu_);
    if (running_ && running_->job_id == id) {
      // Rate of this run: finished frames plus the current frame's samples, over wall time.
      const double elapsed =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - running_->started)
              .count();
      const double done_in_run = running_->frames_done_in_run + live_fraction;
      const double remaining = total - snap.frames_done - live_fraction;
      if (done_in_run > 0.01 && elapsed > 0) {
        snap.eta_seconds = remaining * elapsed / done_in_run;
      }
    }
  }
  return snap;
}

absl::Status JobManager::ListJobs(std::optional<db::JobState> state,
                                  const std::string& after_id,
                                  int limit,
                                  const std::function<bool(const JobSnapshot&)>& visit) {
  std::optional<std::pair<std::string, LiveFrame>> live;
  {
    std::lock_guard lock(mu_);
    if (running_ && running_->live) {
      live.emplace(running_->job_id, *running_->live);
    }
  }
  return store_.ForEachJob(state, after_id, limit, [&](const db::JobRecord& job, int done) {
    JobSnapshot snap;
    snap.job = job;
    snap.frames_done = done;
    const double total =
        std::max<double>(1.0, static_cast<double>(job.frame_end) - job.frame_start + 1);
    double live_fraction = 0;
    if (live && live->first == job.id && job.state == db::JobState::kRunning &&
        live->second.samples_total > 0) {
      snap.live = live->second;
      live_fraction = static_cast<double>(live->second.samples_done) / live->second.samples_total;
    }
    snap.progress =
        job.state == db::JobState::kSucceeded ? 1.0 : std::min(1.0, (done + live_fraction) / total);
    return visit(snap);
  });
}

absl::StatusOr<JobSnapshot> JobManager::Cancel(const std::string& id) {
  RN_ASSIGN_OR_RETURN(const db::JobRecord job, store_.GetJob(id));
  if (db::IsTerminal(job.state)) {
    return absl::FailedPreconditionError(
        absl::StrCat("job ", id, " already ended (", std::string(db::ToString(job.state)), ")"));
  }
  {
    std::unique_lock lock(mu_);
    if (running_ && running_->job_id == id) {
      running_->cancel->Cancel();
      // The worker stops at the next tile boundary and records the cancellation.
      changed_.wait_for(lock, std::chrono::seconds(30),
                        [&] { return !running_ || running_->job_id != id; });
    } else {
      // Queued. Holding mu_ keeps the worker from starting it meanwhile: it re-reads the
      // job's state under mu_ before it runs it.
      const double now = Now();
      RN_RETURN_IF_ERROR(store_.CancelPendingFrames(id, now));
      RN_RETURN_IF_ERROR(store_.SetJobState(id, db::JobState::kCancelled, "", now));
    }
  }
  JobsLog()->info("[job {}] cancelled", id);
  Notify();
  return Get(id);
}

RenderTotals JobManager::Totals() {
  std::lock_guard lock(mu_);
  return totals_;
}

NodeSnapshot JobManager::Status() {
  NodeSnapshot s;
  {
    std::lock_guard lock(mu_);
    s.draining = capacity_.drain().has_value() || stop_worker_;
    s.state = capacity_.state(running_.has_value(), stop_worker_);
    s.cores_total = capacity_.cores_total();
    s.cores_locked = capacity_.cores_locked();
    if (running_) {
      s.running_job_id = running_->job_id;
      s.running_frame = running_->live ? running_->live->frame : 0;
      s.cores_in_use = running_->threads;
      s.running_frame_estimate_bytes = running_->estimate_bytes;
    }
  }
  s.frame_memory_limit_bytes = FrameMemoryLimit();
  s.uptime_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  if (auto counts = store_.CountJobs(); counts.ok()) {
    const auto it = counts->find(db::JobState::kQueued);
    s.queue_length = it == counts->end() ? 0 : it->second;
  }
  return s;
}

absl::Status JobManager::Watch(const std::string& id,
                               const std::function<bool(const JobSnapshot&)>& on_change,
                               const std::function<bool()>& stop) {
  for (;;) {
    RN_ASSIGN_OR_RETURN(const JobSnapshot snap, Get(id));
    if (!on_change(snap) || db::IsTerminal(snap.job.state)) {
      return absl::OkStatus();
    }
    std::unique_lock lock(mu_);
    while (generation_ == snap.generation) {
      if (stop()) {
        return absl::CancelledError("watch cancelled by the client");
      }
      if (stop_worker_ && !running_) {
        return absl::UnavailableError(
            absl::StrCat("the node is shutting down; job ", id, " resumes when it restarts"));
      }
      changed_.wait_for(lock, std::chrono::milliseconds(200));
    }
  }
}

void JobManager::WorkerLoop() {
  for (;;) {
    {
      std::unique_lock lock(mu_);
      changed_.wait(lock, [&] { return stop_worker_ || (work_hint_ && !PausedLocked()); });
      if (stop_worker_) {
        return;
      }
      work_hint_ = false;
    }
    absl::StatusOr<std::vector<db::JobRecord>> queued = store_.QueuedJobs();
    if (!queued.ok()) {
      JobsLog()->error("cannot read the job queue: {}", queued.status().ToString());
      std::unique_lock lock(mu_);
      changed_.wait_for(lock, std::chrono::seconds(1), [&] { return stop_worker_; });
      work_hint_ = true;
      continue;
    }
    if (queued->empty()) {
      continue;
    }
    RunJob(queued->front());
    std::lock_guard lock(mu_);
    work_hint_ = true;  // look again: more may be queued
  }
}

void JobManager::RunJob(const db::JobRecord& job) {
  auto cancel = std::make_shared<renderer::CancellationToken>();
  {
    std::lock_guard lock(mu_);
    if (stop_worker_ || PausedLocked()) {
      return;
    }
    absl::StatusOr<db::JobRecord> current = store_.GetJob(job.id);
    if (!current.ok() || current->state != db::JobState::kQueued) {
      return;  // cancelled since it was read from the queue
    }
    running_ = Running{job.id, cancel, std::nullopt, std::chrono::steady_clock::now(), 0, 0, 0, 0};
  }
  auto finish = [&](db::JobState state, const std::string& error) {
    const double now = Now();
    if (state != db::JobState::kQueued && state != db::JobState::kSucceeded) {
      if (absl::Status s = store_.CancelPendingFrames(job.id, now); !s.ok()) {
        JobsLog()->error("[job {}] cannot update frames: {}", job.id, s.ToString());
      }
    }
    if (state != db::JobState::kQueued) {
      RemoveCheckpoints(job);
    }
    if (absl::Status s = store_.SetJobState(job.id, state, error, now); !s.ok()) {
      JobsLog()->error("[job {}] cannot record state {}: {}", job.id, db::ToString(state),
                       s.ToString());
    }
    {
      std::lock_guard lock(mu_);
      running_.reset();
    }
    Notify();
  };

  if (absl::Status s = store_.SetJobState(job.id, db::JobState::kRunning, "", Now()); !s.ok()) {
    JobsLog()->error("[job {}] cannot start: {}", job.id, s.ToString());
    finish(db::JobState::kFailed, s.ToString());
    return;
  }
  Notify();
  JobsLog()->info("[job {}] running", job.id);

  absl::StatusOr<renderer::Scene> scene =
      validator_.LoadAllowedScene(job.scene_path, job.memory_limit_bytes);
  if (!scene.ok()) {
    JobsLog()->error("[job {}] failed: {}", job.id, std::string(scene.status().message()));
    finish(db::JobState::kFailed, std::string(scene.status().message()));
    return;
  }
  if (scene->content_hash != job.scene_hash) {
    JobsLog()->warn(
        "[job {}] scene {} changed since the job was submitted; rendering it as it is now", job.id,
        job.scene_path);
  }
  absl::StatusOr<std::vector<db::FrameRecord>> frames = store_.ListFrames(job.id);
  if (!frames.ok()) {
    finish(db::JobState::kFailed, frames.status().ToString());
    return;
  }
  bool interrupted = false;
  for (const db::FrameRecord& frame : *frames) {
    if (frame.state == db::FrameState::kDone) {
      continue;  // a finished frame is never rendered twice
    }
    {
      std::lock_guard lock(mu_);
      if (stop_worker_ || PausedLocked()) {
        JobsLog()->info("[job {}] {}: requeued before frame {}", job.id,
                        stop_worker_ ? "shutting down" : capacity_.pause_reason(), frame.frame);
        interrupted = true;
        break;
      }
    }
    if (cancel->IsCancelled()) {
      finish(db::JobState::kCancelled, "");
      return;
    }
    Host host(*this);
    const db::FrameRecord result = pipeline_->Run({job, *scene, frame, cancel.get()}, host);
    CountFrame(result);
    if (result.state == db::FrameState::kCancelled) {
      finish(db::JobState::kCancelled, "");
      return;
    }
    if (result.state == db::FrameState::kFailed) {
      finish(db::JobState::kFailed, absl::StrCat("frame ", result.frame, ": ", result.error));
      return;
    }
    if (result.state == db::FrameState::kPending) {
      interrupted = true;  // stopped at a sample pass (checkpointed): back to the queue
      break;
    }
  }
  bool requeue = interrupted;
  {
    std::lock_guard lock(mu_);
    requeue = requeue || stop_worker_ || PausedLocked();
  }
  if (requeue) {
    // Check whether the last frame finished anyway.
    auto now_frames = store_.ListFrames(job.id);
    const bool all_done = now_frames.ok() && std::all_of(now_frames->begin(), now_frames->end(),
                                                         [](const db::FrameRecord& f) {
                                                           return f.state == db::FrameState::kDone;
                                                         });
    if (!all_done) {
      finish(db::JobState::kQueued, "");
      return;
    }
  }
  JobsLog()->info("[job {}] succeeded", job.id);
  finish(db::JobState::kSucceeded, "");
}

void JobManager::CountFrame(const db::FrameRecord& frame) {
  if (frame.state == db::FrameState::kFailed) {
    std::lock_guard lock(mu_);
    ++totals_.frames_failed;
    return;
  }
  if (frame.state != db::FrameState::kDone) {
    return;
  }
  double predicted = 0;
  if (auto complexity = store_.GetFrameComplexity(frame.job_id, frame.frame);
      complexity.ok() && complexity->has_value()) {
    predicted = (*complexity)->predicted_seconds;
  }
  std::lock_guard lock(mu_);
  if (running_) {
    ++running_->frames_done_in_run;
    if (predicted > 0) {
      totals_.last_predicted_seconds = predicted / std::max(1, running_->threads);
    }
  }
  ++totals_.frames_done;
  if (!frame.decisions.empty()) {
    ++totals_.deadline_frames_at_risk;
    totals_.deadline_frames_unmet += DeadlineNote(frame.decisions).empty() ? 0 : 1;
  }
  totals_.rays += frame.rays;
  totals_.samples += frame.samples;
  totals_.render_seconds += frame.render_seconds;
  totals_.last_frame_seconds = frame.render_seconds;
  if (frame.render_seconds > 0) {
    totals_.last_rays_per_second = static_cast<double>(frame.rays) / frame.render_seconds;
    totals_.last_samples_per_second = static_cast<double>(frame.samples) / frame.render_seconds;
  }
}

absl::StatusOr<FrameEstimate> JobManager::Estimate(const JobRequest& request,
                                                   int frame,
                                                   int split) {
  if (split < 0 || split > 4096) {
    return absl::InvalidArgumentError(absl::StrCat("split must be in [0, 4096], got ", split));
  }
  db::JobRecord job;
  RN_RETURN_IF_ERROR(validator_.ForClient(validator_.Validate(request, &job)));
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, validator_.LoadAllowedScene(job.scene_path));
  const renderer::RenderSettings settings = SettingsFor(job, scene.settings);
  const int wanted = frame != 0 ? frame : job.frame_start;
  RN_ASSIGN_OR_RETURN(CostPrediction prediction,
                      estimator_->PredictFrame(scene, wanted, settings, PredictionUse::kEstimate));
  FrameEstimate estimate;
  RN_RETURN_IF_ERROR(EstimateTechniques(scene, wanted, settings, &prediction, &estimate));
  const renderer::PiChannelStats stats = renderer::Summarize(*prediction.cost_map);
  estimate.predicted_seconds = stats.sum;
  estimate.mean_pixel_seconds = stats.mean;
  estimate.max_pixel_seconds = stats.max;
  estimate.p99_pixel_seconds = stats.p99;
  estimate.source = prediction.source;
  estimate.valid_fraction = prediction.valid_fraction;
  if (split > 1) {
    const renderer::SummedAreaTable sat(job.width, job.height, *prediction.cost_map);
    for (const renderer::TileRect& r :
         renderer::KdTreePartition(sat, {0, 0, job.width, job.height}, split)) {
      estimate.regions.emplace_back(r, sat.Sum(r));
    }
  }
  return estimate;
}

absl::Status JobManager::EstimateTechniques(const renderer::Scene& scene,
                                            int frame,
                                            const renderer::RenderSettings& settings,
                                            CostPrediction* prediction,
                                            FrameEstimate* estimate) {
  renderer::AutoContext context;
  context.frame = frame;
  RN_ASSIGN_OR_RETURN(
      const renderer::TechniquePlan plan,
      renderer::PlanTechniques(scene, settings, renderer::TechniqueRegistry::BuiltIn(), context));
  for (size_t i = 0; i < plan.auto_reason.size(); ++i) {
    if (!plan.auto_reason[i].empty()) {
      estimate->auto_choices.push_back({scene.objects[i].name, plan.of(i), plan.auto_reason[i]});
    }
  }
  // Which technique renders each pixel: an AOV-only preview (one ray per pixel).
  renderer::RenderSettings preview = settings;
  preview.aovs_only = true;
  preview.capture_performance = false;
  RN_ASSIGN_OR_RETURN(const renderer::FrameResult aovs,
                      renderer_->RenderFrame(scene, frame, preview, nullptr, nullptr));
  const std::vector<uint8_t>& technique = aovs.images.technique;
  TechniqueCosts costs(store_);
  std::vector<std::optional<double>> per_sample;
  for (const std::string& name : aovs.images.technique_names) {
    estimate->techniques.push_back({name, 0, 0, 0});
    per_sample.push_back(costs.SecondsPerSample(name));
  }
  // The cold model predicts path-tracing cost: where this node has measured both, a pixel of
  // another technique costs the ratio of their measured costs per sample.
  const std::optional<double> path = costs.SecondsPerSample("path");
  std::vector<float> map = *prediction->cost_map;
  const bool scale = prediction->references.empty() && !prediction->probed && path && *path > 0;
  bool scaled = false;
  for (size_t i = 0; i < technique.size() && i < map.size(); ++i) {
    const std::optional<double>& own = per_sample[technique[i]];
    if (scale && own && aovs.images.technique_names[technique[i]] != "path") {
      map[i] = static_cast<float>(map[i] * (*own / *path));
      scaled = true;
    }
    FrameEstimate::Technique& t = estimate->techniques[technique[i]];
    ++t.pixels;
    t.predicted_seconds += map[i];
  }
  if (scaled) {
    prediction->cost_map = std::make_shared<const std::vector<float>>(std::move(map));
    absl::StrAppend(&prediction->source,
                    "; other techniques' pixels scaled by this node's measured costs");
  }
  for (size_t k = 0; k < estimate->techniques.size(); ++k) {
    if (per_sample[k]) {
      estimate->techniques[k].measured_seconds =
          *per_sample[k] * static_cast<double>(estimate->techniques[k].pixels) *
          settings.samples_per_pixel;
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<renderer::Scene> JobManager::LoadScene(const std::string& scene_path) const {
  absl::StatusOr<renderer::Scene> scene =
      validator_.LoadAllowedScene(scene_path, frame_memory_limit_);
  if (!scene.ok()) {
    return validator_.ForClient(scene.status());
  }
  return scene;
}

absl::StatusOr<db::CostConstantsRecord> JobManager::GetCostConstants(
    const std::string& scene_path) {
  std::string hash;
  if (!scene_path.empty()) {
    RN_ASSIGN_OR_RETURN(const renderer::Scene scene, validator_.LoadAllowedScene(scene_path));
    hash = scene.content_hash;
  }
  return estimator_->Constants(hash);
}

absl::Status JobManager::SetCostConstants(const std::string& scene_path,
                                          db::CostConstantsRecord constants) {
  // Bounded so that no estimate can overflow to infinity: per-operation times are at most a
  // second (they are microseconds), scale factors at most 10^6.
  const std::pair<const char*, double> fields[] = {{"t_t", constants.t_t},
                                                   {"t_a", constants.t_a},
                                                   {"t_sample", constants.t_sample},
                                                   {"k_geo", constants.k_geo / 1e6},
                                                   {"k_mat", constants.k_mat / 1e6}};
  for (const auto& [name, v] : fields) {
    if (!(v >= 0 && v <= 1)) {
      const bool scale = name[0] == 'k';
      return absl::InvalidArgumentError(absl::StrCat("cost constant ", name, " must be in [0, ",
                                                     scale ? "1e6" : "1 s", "], got ",
                                                     scale ? v * 1e6 : v));
    }
  }
  constants.scene_hash.clear();
  if (!scene_path.empty()) {
    RN_ASSIGN_OR_RETURN(const renderer::Scene scene, validator_.LoadAllowedScene(scene_path));
    constants.scene_hash = scene.content_hash;
  }
  constants.machine = CostEstimator::Machine();
  constants.source = "manager";
  constants.updated_at = Now();
  return store_.SaveCostConstants(constants);
}

absl::StatusOr<FramePerformance> JobManager::GetPerformance(const std::string& job_id, int frame) {
  RN_ASSIGN_OR_RETURN(const db::JobRecord job, store_.GetJob(job_id));
  RN_ASSIGN_OR_RETURN(const std::vector<db::FrameRecord> frames, store_.ListFrames(job_id));
  const auto it = std::find_if(frames.begin(), frames.end(),
                               [&](const db::FrameRecord& f) { return f.frame == frame; });
  if (it == frames.end()) {
    return absl::NotFoundError(absl::StrCat("job ", job_id, " has no frame ", frame,
                                            " (it renders ", job.frame_start, "-", job.frame_end,
                                            ")"));
  }
  if (it->state != db::FrameState::kDone || it->pi_exr.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("frame ", frame, " of job ", job_id, " is ",
                                                      std::string(db::ToString(it->state)),
                                                      ": no performance image yet"));
  }
  FramePerformance result;
  result.width = job.width;
  result.height = job.height;
  result.pi_exr = it->pi_exr;
  RN_ASSIGN_OR_RETURN(result.channels, store_.GetPerformanceSummary(job_id, frame));
  return result;
}

}  // namespace rendernode::server
