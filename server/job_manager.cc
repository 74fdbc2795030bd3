#include "server/job_manager.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <random>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <spdlog/spdlog.h>

#include "common/status_macros.h"
#include "renderer/cost_partition.h"
#include "renderer/image_io.h"
#include "renderer/performance_blend.h"
#include "renderer/performance_image.h"
#include "renderer/renderer.h"
#include "renderer/resource_manager.h"
#include "renderer/scene_loader.h"
#include "server/logging.h"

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

// True if `dir` exists as a writable directory or could be created under a writable ancestor.
bool CanCreateDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::path p = dir;
  while (!p.empty() && !fs::exists(p, ec)) {
    p = p.parent_path();
  }
  return !p.empty() && fs::is_directory(p, ec) && access(p.c_str(), W_OK) == 0;
}

renderer::RenderSettings SettingsFor(const db::JobRecord& job) {
  renderer::RenderSettings s;
  s.width = job.width;
  s.height = job.height;
  s.samples_per_pixel = job.samples_per_pixel;
  s.max_depth = job.max_depth;
  s.seed = job.seed;
  s.filter =
      job.filter == "gaussian" ? renderer::PixelFilter::kGaussian : renderer::PixelFilter::kBox;
  s.frame_start = job.frame_start;
  s.frame_end = job.frame_end;
  if (job.region_x1 > job.region_x0) {
    s.region = renderer::TileRect{job.region_x0, job.region_y0, job.region_x1, job.region_y1};
  }
  s.subdivision = renderer::ParseSubdivision(job.subdivision);
  return s;
}

}  // namespace

// Forwards renderer progress into the manager's live state (called from render threads).
class JobManager::FrameProgress final : public renderer::ProgressSink {
 public:
  explicit FrameProgress(JobManager& manager) : manager_(manager) {}
  void OnFrameStarted(int frame, int tiles_total, int64_t samples_total) override {
    Update(LiveFrame{frame, 0, tiles_total, 0, samples_total});
  }
  void OnTileDone(const renderer::TileProgress& p) override {
    // Publish at most ~200 steps a frame: with single-pixel tasks there are millions of tiles.
    const int step =
        static_cast<int>(static_cast<int64_t>(p.tiles_done) * 200 / std::max(1, p.tiles_total));
    int published = published_step_.load();
    if (p.tiles_done != p.tiles_total &&
        (step <= published || !published_step_.compare_exchange_strong(published, step))) {
      return;
    }
    Update(LiveFrame{p.frame, p.tiles_done, p.tiles_total, p.samples_done, p.samples_total});
  }

 private:
  void Update(const LiveFrame& live) {
    {
      std::lock_guard lock(manager_.mu_);
      // Tiles finish out of order across threads: never move progress backwards.
      if (manager_.running_ && manager_.running_->live &&
          live.tiles_done >= manager_.running_->live->tiles_done) {
        manager_.running_->live = live;
      }
    }
    manager_.Notify();
  }
  JobManager& manager_;
  std::atomic<int> published_step_{-1};
};

JobManager::JobManager(db::JobStore& store, renderer::ResourceManager& resources, NodeConfig config)
    : store_(store),
      resources_(resources),
      config_(std::move(config)),
      renderer_(
          std::make_unique<renderer::Renderer>(renderer::RendererOptions{config_.render_threads})),
      estimator_(std::make_unique<CostEstimator>(store_, *renderer_)),
      started_(std::chrono::steady_clock::now()) {}

JobManager::~JobManager() {
  Drain();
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

absl::Status JobManager::Start() {
  RN_ASSIGN_OR_RETURN(const int requeued, store_.RecoverInterrupted());
  if (requeued > 0) {
    JobsLog()->info("requeued {} job(s) interrupted by the previous run", requeued);
  }
  {
    std::lock_guard lock(mu_);
    work_hint_ = true;
  }
  worker_ = std::thread([this] { WorkerLoop(); });
  return absl::OkStatus();
}

void JobManager::Drain() {
  {
    std::lock_guard lock(mu_);
    if (stop_worker_ && !worker_.joinable()) {
      return;
    }
    draining_ = true;
    stop_worker_ = true;
  }
  changed_.notify_all();
  if (worker_.joinable()) {
    worker_.join();
  }
}

absl::Status JobManager::Validate(const JobRequest& r, db::JobRecord* job) {
  if (r.scene_path.empty()) {
    return absl::InvalidArgumentError("scene_path is required");
  }
  std::error_code ec;
  const std::string scene_path = fs::absolute(r.scene_path, ec).lexically_normal().string();
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, renderer::LoadScene(scene_path, resources_));
  const renderer::RenderSettings& d = scene.settings;
  const Limits& limits = config_.limits;

  auto pick = [](int requested, int fallback) { return requested != 0 ? requested : fallback; };
  job->width = pick(r.width, d.width);
  job->height = pick(r.height, d.height);
  job->samples_per_pixel = pick(r.samples_per_pixel, d.samples_per_pixel);
  job->max_depth = pick(r.max_depth, d.max_depth);
  if (r.frame_start == 0 && r.frame_end == 0) {
    job->frame_start = d.frame_start;
    job->frame_end = d.frame_end;
  } else {
    job->frame_start = r.frame_start;
    job->frame_end = r.frame_end;
  }
  if (job->width < 1 || job->height < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("resolution ", job->width, "x", job->height, " must be at least 1x1"));
  }
  if (job->samples_per_pixel < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("samples_per_pixel must be at least 1, got ", job->samples_per_pixel));
  }
  if (job->max_depth < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_depth must be at least 1, got ", job->max_depth));
  }
  if (job->frame_end < job->frame_start) {
    return absl::InvalidArgumentError(absl::StrCat("frame range ", job->frame_start, "-",
                                                   job->frame_end, " is empty (end before start)"));
  }
  if (job->width > limits.max_width || job->height > limits.max_height ||
      static_cast<long long>(job->width) * job->height > limits.max_pixels) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "resolution ", job->width, "x", job->height, " exceeds this node's limit of ",
        limits.max_width, "x", limits.max_height, " (", limits.max_pixels, " pixels)"));
  }
  if (job->samples_per_pixel > limits.max_samples_per_pixel) {
    return absl::ResourceExhaustedError(absl::StrCat("samples_per_pixel ", job->samples_per_pixel,
                                                     " exceeds this node's limit of ",
                                                     limits.max_samples_per_pixel));
  }
  if (job->max_depth > limits.max_depth) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "max_depth ", job->max_depth, " exceeds this node's limit of ", limits.max_depth));
  }
  const long long frames = static_cast<long long>(job->frame_end) - job->frame_start + 1;
  if (frames > limits.max_frames_per_job) {
    return absl::ResourceExhaustedError(
        absl::StrCat("frame range ", job->frame_start, "-", job->frame_end, " has ", frames,
                     " frames; this node's limit is ", limits.max_frames_per_job, " per job"));
  }
  job->scene_path = scene_path;
  job->scene_hash = scene.content_hash;
  job->seed = r.seed.value_or(d.seed);
  job->filter = std::string(renderer::PixelFilterName(r.filter.value_or(d.filter)));
  job->name = r.name.empty() ? scene.name : r.name;
  job->subdivision = std::string(renderer::SubdivisionName(r.subdivision));
  if (r.priority < -1000 || r.priority > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("priority must be in [-1000, 1000], got ", r.priority));
  }
  if (!(r.deadline >= 0) || !std::isfinite(r.deadline)) {
    return absl::InvalidArgumentError(
        absl::StrCat("deadline must be a Unix time, got ", r.deadline));
  }
  job->priority = r.priority;
  job->deadline = r.deadline;
  if (r.region) {
    const renderer::TileRect& g = *r.region;
    if (g.empty() || g.x0 < 0 || g.y0 < 0 || g.x1 > job->width || g.y1 > job->height) {
      return absl::InvalidArgumentError(absl::StrCat("region [", g.x0, ", ", g.x1, ") x [", g.y0,
                                                     ", ", g.y1, ") is empty or outside the ",
                                                     job->width, "x", job->height, " frame"));
    }
    job->region_x0 = g.x0;
    job->region_y0 = g.y0;
    job->region_x1 = g.x1;
    job->region_y1 = g.y1;
  }
  if (!r.output_dir.empty()) {
    const fs::path out = fs::absolute(r.output_dir, ec).lexically_normal();
    if (!CanCreateDirectory(out)) {
      return absl::InvalidArgumentError(
          absl::StrCat("output_dir ", out.string(), " is not a writable directory"));
    }
    job->output_dir = out.string();
  }
  return absl::OkStatus();
}

absl::StatusOr<JobSnapshot> JobManager::Submit(const JobRequest& request) {
  {
    std::lock_guard lock(mu_);
    if (draining_) {
      return absl::UnavailableError("this node is draining and accepts no new jobs");
    }
  }
  db::JobRecord job;
  RN_RETURN_IF_ERROR(Validate(request, &job));
  RN_ASSIGN_OR_RETURN(const std::vector<db::JobRecord> queued, store_.QueuedJobs());
  if (static_cast<int>(queued.size()) >= config_.limits.max_queue_length) {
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
  // The reply describes the job as it was queued, whatever the worker does with it meanwhile.
  JobSnapshot snapshot;
  snapshot.job = job;
  for (int f = job.frame_start; f <= job.frame_end; ++f) {
    db::FrameRecord& frame = snapshot.frames.emplace_back();
    frame.job_id = job.id;
    frame.frame = f;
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

absl::StatusOr<std::vector<JobSnapshot>> JobManager::List(int limit,
                                                          std::optional<db::JobState> state) {
  RN_ASSIGN_OR_RETURN(const std::vector<db::JobRecord> jobs, store_.ListJobs(limit, state));
  std::vector<JobSnapshot> result;
  for (const db::JobRecord& job : jobs) {
    RN_ASSIGN_OR_RETURN(JobSnapshot snap, Get(job.id));
    result.push_back(std::move(snap));
  }
  return result;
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

NodeSnapshot JobManager::Status() {
  NodeSnapshot s;
  {
    std::lock_guard lock(mu_);
    s.draining = draining_;
    if (running_) {
      s.running_job_id = running_->job_id;
      s.running_frame = running_->live ? running_->live->frame : 0;
    }
  }
  s.uptime_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started_).count();
  if (auto queued = store_.QueuedJobs(); queued.ok()) {
    s.queue_length = static_cast<int>(queued->size());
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
      if (draining_ && !running_) {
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
      changed_.wait(lock, [&] { return stop_worker_ || work_hint_; });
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
    if (stop_worker_) {
      return;
    }
    absl::StatusOr<db::JobRecord> current = store_.GetJob(job.id);
    if (!current.ok() || current->state != db::JobState::kQueued) {
      return;  // cancelled since it was read from the queue
    }
    running_ = Running{job.id, cancel, std::nullopt, std::chrono::steady_clock::now(), 0, 0};
  }
  auto finish = [&](db::JobState state, const std::string& error) {
    const double now = Now();
    if (state != db::JobState::kQueued && state != db::JobState::kSucceeded) {
      if (absl::Status s = store_.CancelPendingFrames(job.id, now); !s.ok()) {
        JobsLog()->error("[job {}] cannot update frames: {}", job.id, s.ToString());
      }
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

  absl::StatusOr<renderer::Scene> scene = renderer::LoadScene(job.scene_path, resources_);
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
  for (const db::FrameRecord& frame : *frames) {
    if (frame.state == db::FrameState::kDone) {
      continue;  // a finished frame is never rendered twice
    }
    {
      std::lock_guard lock(mu_);
      if (stop_worker_) {
        JobsLog()->info("[job {}] draining: requeued before frame {}", job.id, frame.frame);
        break;
      }
    }
    if (cancel->IsCancelled()) {
      finish(db::JobState::kCancelled, "");
      return;
    }
    const db::FrameRecord result = RenderOneFrame(job, *scene, frame, cancel);
    if (result.state == db::FrameState::kCancelled) {
      finish(db::JobState::kCancelled, "");
      return;
    }
    if (result.state == db::FrameState::kFailed) {
      finish(db::JobState::kFailed, absl::StrCat("frame ", result.frame, ": ", result.error));
      return;
    }
  }
  bool requeue;
  {
    std::lock_guard lock(mu_);
    requeue = stop_worker_;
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

void JobManager::RecordPerformance(const std::string& job_id,
                                   int frame,
                                   const renderer::PerformanceImage& pi) {
  std::vector<db::PerformanceSummary> channels;
  for (int c = 0; c < renderer::kPiChannelCount; ++c) {
    const renderer::PiChannelStats st = renderer::Summarize(pi.channels[static_cast<size_t>(c)]);
    channels.push_back({std::string(renderer::PiChannelName(static_cast<renderer::PiChannel>(c))),
                        st.sum, st.mean, st.min, st.max, st.p50, st.p99});
  }
  if (absl::Status s = store_.SavePerformanceSummary(job_id, frame, channels); !s.ok()) {
    // The PI file is written; only its summary is missing. The frame stays done.
    JobsLog()->warn("[job {}] frame {}: cannot record the performance summary: {}", job_id, frame,
                    s.ToString());
  }
}

absl::StatusOr<FrameEstimate> JobManager::Estimate(const JobRequest& request,
                                                   int frame,
                                                   int split) {
  if (split < 0 || split > 4096) {
    return absl::InvalidArgumentError(absl::StrCat("split must be in [0, 4096], got ", split));
  }
  db::JobRecord job;
  RN_RETURN_IF_ERROR(Validate(request, &job));
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, renderer::LoadScene(job.scene_path, resources_));
  const renderer::RenderSettings settings = SettingsFor(job);
  const int wanted = frame != 0 ? frame : job.frame_start;
  absl::StatusOr<CostPrediction> warm = estimator_->Predict(scene, wanted, settings, /*warp=*/true);
  if (!warm.ok() && !absl::IsFailedPrecondition(warm.status())) {
    return warm.status();
  }
  absl::StatusOr<CostPrediction> cold = estimator_->PredictCold(scene, wanted, settings);
  CostPrediction prediction;
  if (warm.ok() && cold.ok()) {
    // Eq. 8: the cold c0 where the warp has no trusted reference, the reference elsewhere.
    std::vector<renderer::PerformanceReference> refs;
    for (const ReferenceMap& r : warm->references) {
      refs.push_back({r.cost.get(), r.valid.empty() ? nullptr : &r.valid,
                      static_cast<double>(r.frame_distance)});
    }
    const double k_img = estimator_->KImg(scene.content_hash);
    prediction = *warm;
    prediction.cost_map = std::make_shared<const std::vector<float>>(
        renderer::BlendPredictions(*cold->cost_map, refs, renderer::BlendConstants{1.0, k_img}));
    prediction.source = absl::StrCat(warm->source, ", blended with the cold model (Eq. 8, k_img ",
                                     absl::StrFormat("%.3g", k_img), ")");
  } else if (warm.ok()) {
    prediction = *std::move(warm);
  } else if (cold.ok()) {
    prediction = *std::move(cold);  // nothing rendered yet
  } else {
    return cold.status();
  }
  const renderer::PiChannelStats stats = renderer::Summarize(*prediction.cost_map);
  FrameEstimate estimate;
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

absl::StatusOr<db::CostConstantsRecord> JobManager::GetCostConstants(
    const std::string& scene_path) {
  std::string hash;
  if (!scene_path.empty()) {
    RN_ASSIGN_OR_RETURN(const renderer::Scene scene, renderer::LoadScene(scene_path, resources_));
    hash = scene.content_hash;
  }
  return estimator_->Constants(hash);
}

absl::Status JobManager::SetCostConstants(const std::string& scene_path,
                                          db::CostConstantsRecord constants) {
  for (double v :
       {constants.t_t, constants.t_a, constants.k_geo, constants.k_mat, constants.t_sample}) {
    if (!(v >= 0) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("cost constants must be finite and non-negative, got ", v));
    }
  }
  constants.scene_hash.clear();
  if (!scene_path.empty()) {
    RN_ASSIGN_OR_RETURN(const renderer::Scene scene, renderer::LoadScene(scene_path, resources_));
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

db::FrameRecord JobManager::RenderOneFrame(
    const db::JobRecord& job,
    const renderer::Scene& scene,
    db::FrameRecord frame,
    const std::shared_ptr<renderer::CancellationToken>& cancel) {
  frame.state = db::FrameState::kRunning;
  frame.started_at = Now();
  frame.error.clear();
  {
    std::lock_guard lock(mu_);
    if (running_) {
      running_->live = LiveFrame{frame.frame, 0, 0, 0, 0};
    }
  }
  if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
    frame.state = db::FrameState::kFailed;
    frame.error = s.ToString();
    return frame;
  }
  Notify();
  JobsLog()->info("[job {}] frame {} started", job.id, frame.frame);
  FrameProgress progress(*this);
  renderer::RenderSettings settings = SettingsFor(job);
  if (settings.subdivision != renderer::Subdivision::kFixed) {
    // The nearest rendered frame's PI orders the tiles; the warp is skipped here because only
    // the order matters and it would cost an extra pass (see bench/load_balance).
    absl::StatusOr<CostPrediction> prediction =
        estimator_->Predict(scene, frame.frame, settings, /*warp=*/false);
    if (!prediction.ok() && absl::IsFailedPrecondition(prediction.status())) {
      prediction = estimator_->PredictCold(scene, frame.frame, settings);  // first frame
    }
    if (prediction.ok()) {
      settings.cost_map = prediction->cost_map;
      settings.tile_order = renderer::TileOrder::kCostDescending;
      JobsLog()->info("[job {}] frame {}: {} tiles by cost from the {}", job.id, frame.frame,
                      job.subdivision, prediction->source);
    } else {
      settings.subdivision = renderer::Subdivision::kFixed;
      JobsLog()->info("[job {}] frame {}: fixed buckets ({})", job.id, frame.frame,
                      std::string(prediction.status().message()));
    }
  }
  absl::StatusOr<renderer::FrameResult> result =
      renderer_->RenderFrame(scene, frame.frame, settings, &progress, cancel.get());
  frame.finished_at = Now();
  if (!result.ok()) {
    frame.state =
        absl::IsCancelled(result.status()) ? db::FrameState::kCancelled : db::FrameState::kFailed;
    frame.error = std::string(result.status().message());
  } else {
    const renderer::FrameOutputPaths paths =
        renderer::OutputPathsFor(job.output_dir, renderer::OutputStem(job.scene_path), frame.frame);
    absl::Status written = renderer::WriteFrameOutputs(result->images, paths);
    if (written.ok()) {
      written = renderer::WritePerformanceImage(result->performance, paths.pi_exr);
    }
    if (!written.ok()) {
      frame.state = db::FrameState::kFailed;
      frame.error = std::string(written.message());
    } else {
      frame.pi_exr = paths.pi_exr;
      frame.state = db::FrameState::kDone;
      frame.beauty_exr = paths.beauty_exr;
      frame.beauty_png = paths.beauty_png;
      frame.aov_exr = paths.aov_exr;
      frame.render_seconds = result->stats.render_seconds;
      frame.samples = result->stats.samples;
      frame.rays = result->stats.rays;
      frame.mean_r = result->stats.mean_rgb.x;
      frame.mean_g = result->stats.mean_rgb.y;
      frame.mean_b = result->stats.mean_rgb.z;
    }
  }
  if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
    frame.state = db::FrameState::kFailed;
    frame.error = absl::StrCat("cannot record the frame: ", s.ToString());
  }
  if (frame.state == db::FrameState::kDone) {
    RecordPerformance(job.id, frame.frame, result->performance);
    if (!settings.region) {
      if (absl::Status s =
              estimator_->MeasureReuse(scene, frame.frame, settings, result->images,
                                       result->performance[renderer::PiChannel::kTime], job.id);
          !s.ok()) {
        JobsLog()->warn("[job {}] frame {}: reuse agreement not measured: {}", job.id, frame.frame,
                        s.ToString());
      }
      // Thesis §3.1.1: the constants are updated after every frame from its measured cost.
      if (absl::Status s =
              estimator_->Learn(scene, frame.frame, settings,
                                result->performance[renderer::PiChannel::kTime], job.id);
          !s.ok()) {
        JobsLog()->warn("[job {}] frame {}: cost constants not updated: {}", job.id, frame.frame,
                        s.ToString());
      }
    }
    std::lock_guard lock(mu_);
    if (running_) {
      ++running_->frames_done_in_run;
    }
  }
  JobsLog()->info("[job {}] frame {} {} in {:.2f} s{}{}", job.id, frame.frame,
                  db::ToString(frame.state), frame.finished_at - frame.started_at,
                  frame.error.empty() ? "" : ": ", frame.error);
  Notify();
  return frame;
}

}  // namespace rendernode::server
