#include "server/job_manager.h"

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
#include "renderer/cost/performance_blend.h"
#include "renderer/film/performance_image.h"
#include "renderer/frame/cost_partition.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/checkpoint.h"
#include "renderer/io/image_io.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/host_info.h"
#include "server/logging.h"
#include "server/output_dir.h"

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

// Frame numbers a job may name (the scene format's range).
constexpr int64_t kMaxFrameNumber = 1000000;
// Free text in a request: bounded, without NUL bytes or control characters.
constexpr size_t kMaxNameBytes = 256;
constexpr size_t kMaxPathBytes = 4096;
constexpr size_t kMaxPathComponentBytes = 255;  // NAME_MAX of Linux file systems

absl::Status CheckPathText(const std::string& path, const char* field) {
  if (path.find('\0') != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(field, " contains a NUL byte"));
  }
  if (path.size() > kMaxPathBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " has ", path.size(), " bytes (at most ", kMaxPathBytes, ")"));
  }
  for (const auto& component : fs::path(path)) {
    if (component.native().size() > kMaxPathComponentBytes) {
      return absl::InvalidArgumentError(absl::StrCat(field, " has a component of ",
                                                     component.native().size(), " bytes (at most ",
                                                     kMaxPathComponentBytes, ")"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckName(const std::string& name, const char* field) {
  if (name.size() > kMaxNameBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " has ", name.size(), " bytes (at most ", kMaxNameBytes, ")"));
  }
  for (const char c : name) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, " contains a control character (\\x",
                       absl::Hex(static_cast<unsigned char>(c), absl::kZeroPad2), ")"));
    }
  }
  return absl::OkStatus();
}

std::string ReplaceAll(std::string text, const std::string& from, const std::string& to) {
  for (size_t at = text.find(from); !from.empty() && at != std::string::npos;
       at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
  return text;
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

// Temporary files a killed process left behind: "<dir>/.<prefix>...tmp<pid>..." (see
// image_io's atomic writes and checkpoint files). Removes those in `dir` whose name starts with
// "." + prefix (all of them for an empty prefix), and the spool / unpack directories of
// interrupted bundle uploads.
int RemoveStaleTemporaries(const fs::path& dir, const std::string& prefix) {
  int removed = 0;
  std::error_code ec;
  for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const bool temporary = name.find(".tmp") != std::string::npos &&
                           (name.rfind("." + prefix, 0) == 0 ||
                            (prefix.empty() && name.find(".ckpt.tmp") != std::string::npos));
    const bool upload =
        prefix.empty() && (name.rfind(".upload-", 0) == 0 || name.rfind(".unpack-", 0) == 0);
    if (temporary || upload) {
      std::error_code ignored;
      removed += fs::remove_all(it->path(), ignored) > 0 ? 1 : 0;
    }
  }
  return removed;
}

// Everything a frame's pixels depend on: a checkpoint written under another key is not used.
std::string CheckpointKey(const db::JobRecord& job, int frame) {
  return absl::StrCat("job ", job.id, " frame ", frame, " scene ", job.scene_hash, " ", job.width,
                      "x", job.height, " spp ", job.samples_per_pixel, " depth ", job.max_depth,
                      " seed ", job.seed, " filter ", job.filter, " region ", job.region_x0, ",",
                      job.region_y0, ",", job.region_x1, ",", job.region_y1);
}

}  // namespace

// Forwards renderer progress into the manager's live state (called from render threads).
// Also checkpoints the frame between sample passes, stops it there when the node drains, and
// cancels it when the process grows beyond the frame's memory limit.
class JobManager::FrameProgress final : public renderer::ProgressSink {
 public:
  FrameProgress(JobManager& manager,
                std::string job_id,
                std::string checkpoint_path,
                std::string checkpoint_key,
                int64_t memory_limit,
                renderer::CancellationToken* cancel)
      : manager_(manager),
        job_id_(std::move(job_id)),
        checkpoint_path_(std::move(checkpoint_path)),
        checkpoint_key_(std::move(checkpoint_key)),
        memory_(memory_limit),
        cancel_(cancel),
        last_checkpoint_(std::chrono::steady_clock::now()) {}

  void OnFrameStarted(int frame, int tiles_total, int64_t samples_total) override {
    Update(LiveFrame{frame, 0, tiles_total, 0, samples_total});
  }
  void OnTileDone(const renderer::TileProgress& p) override {
    CheckMemory();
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

  bool OnPassDone(const renderer::Accumulation& state) override {
    bool stop;
    int interval;
    {
      std::lock_guard lock(manager_.mu_);
      stop = manager_.StopAtPassLocked();
      interval = manager_.config_.checkpoint.interval_seconds;
    }
    const auto now = std::chrono::steady_clock::now();
    const bool due = interval > 0 && now - last_checkpoint_ >= std::chrono::seconds(interval);
    if (stop || due) {
      last_checkpoint_ = now;
      if (absl::Status s = renderer::WriteCheckpoint(checkpoint_path_, checkpoint_key_, state);
          !s.ok()) {
        // The frame goes on (or stops and starts over later): a failed checkpoint loses time,
        // never the frame's correctness.
        JobsLog()->error("[job {}] frame {}: checkpoint failed: {}", job_id_, state.frame,
                         std::string(s.message()));
      } else {
        checkpointed_samples_ = state.samples_done;
        JobsLog()->info("[job {}] frame {}: checkpoint at {} samples per pixel", job_id_,
                        state.frame, state.samples_done);
      }
    }
    return !stop;
  }
  int PassThreads() override {
    std::lock_guard lock(manager_.mu_);
    const int threads = std::max(1, manager_.RenderThreadsLocked());
    if (manager_.running_) {
      manager_.running_->threads = threads;
    }
    return threads;
  }
  bool memory_exceeded() const { return memory_.exceeded(); }
  int64_t peak_growth() const { return memory_.peak_growth(); }
  int checkpointed_samples() const { return checkpointed_samples_; }

 private:
  void CheckMemory() {
    if (memory_.Check()) {
      cancel_->Cancel();
    }
  }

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
  const std::string job_id_;
  const std::string checkpoint_path_;
  const std::string checkpoint_key_;
  MemoryWatchdog memory_;
  renderer::CancellationToken* cancel_;
  std::chrono::steady_clock::time_point last_checkpoint_;
  int checkpointed_samples_ = 0;
  std::atomic<int> published_step_{-1};
};

std::string_view NodeStateName(NodeState state) {
  switch (state) {
    case NodeState::kUp:
      return "up";
    case NodeState::kDraining:
      return "draining";
    case NodeState::kDrained:
      return "drained";
  }
  return "up";
}

JobManager::JobManager(db::JobStore& store, renderer::ResourceManager& resources, NodeConfig config)
    : store_(store),
      resources_(resources),
      config_(std::move(config)),
      policy_(config_.roots, config_.state_dir),
      bundles_((fs::path(config_.state_dir) / "bundles").string(),
               BundleLimits{config_.limits.max_bundle_mb << 20, config_.limits.max_bundle_mb << 22,
                            100000, 100, config_.limits.max_bundles_total_mb << 20}),
      renderer_(std::make_unique<renderer::Renderer>(renderer::RendererOptions{
          config_.render_threads, /*reuse_geometry=*/true, config_.async_bvh_rebuild})),
      estimator_(std::make_unique<CostEstimator>(store_, *renderer_)),
      started_(std::chrono::steady_clock::now()),
      cores_total_(config_.render_threads > 0 ? config_.render_threads : HardwareCores()),
      // Physical memory does not change while the node runs: read /proc once, not per RPC.
      frame_memory_limit_(config_.limits.max_job_memory_mb > 0
                              ? config_.limits.max_job_memory_mb << 20
                              : MemoryTotalBytes() / 10 * 9) {}

JobManager::~JobManager() {
  Shutdown();
}

bool JobManager::PausedLocked() const {
  return drain_.has_value() || locked_cores_ >= cores_total_;
}

bool JobManager::StopAtPassLocked() const {
  return stop_worker_ || drain_ == DrainMode::kImmediate || locked_cores_ >= cores_total_;
}

int JobManager::RenderThreadsLocked() const {
  return std::max(0, cores_total_ - locked_cores_);
}

int64_t JobManager::FrameMemoryLimit() const {
  return frame_memory_limit_;
}

std::string JobManager::CheckpointPath(const std::string& job_id, int frame) const {
  return (fs::path(config_.state_dir) / "checkpoints" / absl::StrCat(job_id, ".", frame, ".ckpt"))
      .string();
}

void JobManager::RemoveCheckpoints(const db::JobRecord& job) {
  std::error_code ec;
  for (int64_t f = job.frame_start; f <= job.frame_end; ++f) {
    fs::remove(CheckpointPath(job.id, static_cast<int>(f)), ec);
  }
}

void JobManager::PersistNodeSettings() {
  std::string drain;
  int locked;
  {
    std::lock_guard lock(mu_);
    drain = !drain_ ? "" : *drain_ == DrainMode::kLazy ? "lazy" : "immediate";
    locked = locked_cores_;
  }
  for (absl::Status s : {store_.SetNodeSetting("drain", drain),
                         store_.SetNodeSetting("locked_cores", absl::StrCat(locked))}) {
    if (!s.ok()) {
      ServerLog()->error("cannot save the node's drain and lock state: {}", s.ToString());
    }
  }
}

NodeSnapshot JobManager::Drain(DrainMode mode) {
  {
    std::lock_guard lock(mu_);
    if (!drain_ || mode == DrainMode::kImmediate) {
      drain_ = mode;
    }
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
    drain_.reset();
    work_hint_ = true;
  }
  PersistNodeSettings();
  ServerLog()->info("resumed: taking work again");
  Notify();
  return Status();
}

absl::StatusOr<NodeSnapshot> JobManager::LockCores(int count) {
  return ChangeLockedCores(count < 0 ? cores_total_ : count);
}

absl::StatusOr<NodeSnapshot> JobManager::UnlockCores(int count) {
  return ChangeLockedCores(count < 0 ? -cores_total_ : -count);
}

absl::StatusOr<NodeSnapshot> JobManager::ChangeLockedCores(int delta) {
  if (delta == 0) {
    return absl::InvalidArgumentError("cores must be positive (or -1 for all)");
  }
  {
    std::lock_guard lock(mu_);
    // 64-bit: LockCores(INT_MAX) twice must not wrap around to "nothing locked".
    locked_cores_ =
        static_cast<int>(std::clamp<int64_t>(int64_t{locked_cores_} + delta, 0, cores_total_));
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
  {
    // The state directory is ours alone (it is locked): whatever temporaries are there were
    // left by a crash.
    const fs::path state(config_.state_dir);
    int removed = RemoveStaleTemporaries(state / "checkpoints", "") +
                  RemoveStaleTemporaries(state / "bundles", "");
    if (const int unvalidated = bundles_.RemoveUnvalidated(); unvalidated > 0) {
      ServerLog()->warn("removed {} bundle(s) whose validation did not finish (a crash?)",
                        unvalidated);
    }
    std::error_code ec;
    for (auto it = fs::directory_iterator(state / "outputs", ec);
         !ec && it != fs::directory_iterator(); it.increment(ec)) {
      removed += RemoveStaleTemporaries(it->path(), "");
    }
    // Half-written converted textures, compiled shaders and glTF images ("<name>.tmp-<pid>...").
    for (const char* cache : {"textures", "shaders", "gltf-images"}) {
      std::error_code cache_ec;
      for (auto it = fs::directory_iterator(state / "cache" / cache, cache_ec);
           !cache_ec && it != fs::directory_iterator(); it.increment(cache_ec)) {
        if (it->path().filename().string().find(".tmp-") != std::string::npos) {
          std::error_code ignored;
          removed += fs::remove(it->path(), ignored) ? 1 : 0;
        }
      }
    }
    if (removed > 0) {
      ServerLog()->info("removed {} temporary file(s) left by an interrupted run", removed);
    }
  }
  if (requeued > 0) {
    JobsLog()->info("requeued {} job(s) interrupted by the previous run", requeued);
  }
  RN_ASSIGN_OR_RETURN(const std::optional<std::string> drain, store_.GetNodeSetting("drain"));
  RN_ASSIGN_OR_RETURN(const std::optional<std::string> locked,
                      store_.GetNodeSetting("locked_cores"));
  {
    std::lock_guard lock(mu_);
    if (drain == "lazy") {
      drain_ = DrainMode::kLazy;
    } else if (drain == "immediate") {
      drain_ = DrainMode::kImmediate;
    }
    int cores = 0;
    if (locked && absl::SimpleAtoi(*locked, &cores)) {
      locked_cores_ = std::clamp(cores, 0, cores_total_);
    }
    if (drain_) {
      ServerLog()->warn("the node was drained before it stopped and stays drained until Resume");
    }
    if (locked_cores_ > 0) {
      ServerLog()->info("{} of {} cores locked (as before the restart)", locked_cores_,
                        cores_total_);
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

absl::StatusOr<renderer::Scene> JobManager::LoadAllowedScene(const std::string& scene_path,
                                                             int64_t memory_budget) {
  RN_RETURN_IF_ERROR(policy_.Check(scene_path, "scene_path"));
  std::string bundle_dir;
  if (IsWithin(scene_path, bundles_.root())) {
    const fs::path relative = fs::path(scene_path).lexically_relative(bundles_.root());
    if (!relative.empty() && relative.begin() != relative.end()) {
      bundle_dir = (fs::path(bundles_.root()) / *relative.begin()).string();
    }
  }
  const renderer::AssetCheck check = [&](const std::string& asset) -> absl::Status {
    if (!bundle_dir.empty()) {
      return PathPolicy({bundle_dir}, "").Check(asset, "asset (bundles are self-contained)");
    }
    return policy_.Check(asset, "asset");
  };
  // Every file the scene names is opened through this gate; each may take the job's memory.
  const renderer::FileGate gate(check, memory_budget > 0 ? memory_budget : FrameMemoryLimit());
  absl::StatusOr<renderer::Scene> scene = renderer::LoadScene(scene_path, resources_, gate);
  if (scene.ok()) {
    for (const std::string& warning : scene->warnings) {
      spdlog::warn("{}", warning);
    }
    return scene;
  }
  // Errors go to clients: they name files inside a bundle relative to it (the daemon log has
  // the full message).
  ServerLog()->info("scene {} refused: {}", scene_path, std::string(scene.status().message()));
  std::string message(scene.status().message());
  if (!bundle_dir.empty()) {
    message =
        ReplaceAll(ReplaceAll(message, bundle_dir + "/", ""), CanonicalPath(bundle_dir) + "/", "");
  }
  return ForClient(absl::Status(scene.status().code(), message));
}

absl::Status JobManager::ForClient(const absl::Status& status) const {
  if (status.ok()) {
    return status;
  }
  const std::string message = ReplaceAll(
      ReplaceAll(std::string(status.message()), CanonicalPath(config_.state_dir), "<state>"),
      config_.state_dir, "<state>");
  return absl::Status(status.code(), message);
}

absl::StatusOr<BundleInfo> JobManager::UploadBundle(
    const std::function<absl::StatusOr<bool>(std::string*)>& next) {
  absl::StatusOr<BundleInfo> stored = StoreBundle(next);
  return stored.ok() ? stored : ForClient(stored.status());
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
  absl::StatusOr<renderer::Scene> scene = LoadAllowedScene(info.scene_path);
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

absl::Status JobManager::Validate(const JobRequest& r, db::JobRecord* job) {
  std::string requested_path = r.scene_path;
  if (!r.bundle_id.empty()) {
    if (!r.scene_path.empty()) {
      return absl::InvalidArgumentError("give either scene_path or bundle_id, not both");
    }
    RN_ASSIGN_OR_RETURN(const BundleInfo bundle, bundles_.Find(r.bundle_id));
    requested_path = bundle.scene_path;
  }
  if (requested_path.empty()) {
    return absl::InvalidArgumentError("scene_path (or bundle_id) is required");
  }
  RN_RETURN_IF_ERROR(CheckPathText(requested_path, "scene_path"));
  RN_RETURN_IF_ERROR(CheckName(r.name, "name"));
  std::error_code ec;
  const std::string scene_path = fs::absolute(requested_path, ec).lexically_normal().string();
  if (r.memory_limit_bytes < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("memory_limit_mb must not be negative, got ", r.memory_limit_bytes >> 20));
  }
  const int64_t node_memory = FrameMemoryLimit();
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene,
                      LoadAllowedScene(scene_path, r.memory_limit_bytes > 0
                                                       ? std::min(r.memory_limit_bytes, node_memory)
                                                       : node_memory));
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
  if (job->frame_start < -kMaxFrameNumber || job->frame_end > kMaxFrameNumber) {
    return absl::InvalidArgumentError(absl::StrCat("frame range ", job->frame_start, "-",
                                                   job->frame_end, " is outside [",
                                                   -kMaxFrameNumber, ", ", kMaxFrameNumber, "]"));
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
  if (r.name.empty()) {
    // The scene's own name becomes the job's: bounded like a requested one (listings carry it).
    RN_RETURN_IF_ERROR(CheckName(scene.name, "the scene's name"));
  }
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
  if (r.memory_limit_bytes > node_memory) {
    return absl::ResourceExhaustedError(absl::StrCat("memory_limit_mb ", r.memory_limit_bytes >> 20,
                                                     " exceeds this node's per-frame limit of ",
                                                     node_memory >> 20, " MiB"));
  }
  job->memory_limit_bytes = r.memory_limit_bytes;
  {
    renderer::RenderSettings settings = SettingsFor(*job);
    const int64_t needed =
        renderer::EstimateFrameMemory(scene, settings) + renderer::SceneMemory(scene);
    const int64_t limit = r.memory_limit_bytes > 0 ? r.memory_limit_bytes : node_memory;
    if (needed > limit) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "a ", job->width, "x", job->height, " frame of ", scene_path, " needs about ",
          needed >> 20, " MiB (frame buffers, geometry, textures); the limit is ", limit >> 20,
          " MiB"));
    }
  }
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
    RN_RETURN_IF_ERROR(CheckPathText(out.string(), "output_dir"));
    RN_RETURN_IF_ERROR(policy_.CheckOutputDir(out.string(), ""));
    if (!CanCreateDirectory(out)) {
      return absl::InvalidArgumentError(
          absl::StrCat("output_dir ", out.string(), " is not a writable directory"));
    }
    job->output_dir = out.string();
  }
  return absl::OkStatus();
}

absl::StatusOr<JobSnapshot> JobManager::Submit(const JobRequest& request,
                                               const std::function<bool()>& abandoned) {
  {
    std::lock_guard lock(mu_);
    if (stop_worker_) {
      return absl::UnavailableError("this node is shutting down and accepts no new jobs");
    }
    if (drain_) {
      return absl::UnavailableError(
          "this node is drained and accepts no new jobs until it is resumed (ResumeNode)");
    }
  }
  db::JobRecord job;
  RN_RETURN_IF_ERROR(ForClient(Validate(request, &job)));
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
    s.draining = drain_.has_value() || stop_worker_;
    s.state = !s.draining ? NodeState::kUp : running_ ? NodeState::kDraining : NodeState::kDrained;
    s.cores_total = cores_total_;
    s.cores_locked = locked_cores_;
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

  absl::StatusOr<renderer::Scene> scene = LoadAllowedScene(job.scene_path, job.memory_limit_bytes);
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
                        stop_worker_ ? "shutting down"
                        : drain_     ? "draining"
                                     : "all cores locked",
                        frame.frame);
        interrupted = true;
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
  RN_RETURN_IF_ERROR(ForClient(Validate(request, &job)));
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, LoadAllowedScene(job.scene_path));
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
    RN_ASSIGN_OR_RETURN(const renderer::Scene scene, LoadAllowedScene(scene_path));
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
    RN_ASSIGN_OR_RETURN(const renderer::Scene scene, LoadAllowedScene(scene_path));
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
  renderer::RenderSettings settings = SettingsFor(job);
  settings.samples_per_pass = config_.checkpoint.samples_per_pass;
  const std::string checkpoint_path = CheckpointPath(job.id, frame.frame);
  const std::string checkpoint_key = CheckpointKey(job, frame.frame);
  std::optional<renderer::Accumulation> resume;
  if (absl::StatusOr<renderer::Accumulation> saved =
          renderer::ReadCheckpoint(checkpoint_path, checkpoint_key);
      saved.ok()) {
    resume = *std::move(saved);
    JobsLog()->info("[job {}] frame {} resumes from its checkpoint at {} of {} samples per pixel",
                    job.id, frame.frame, resume->samples_done, job.samples_per_pixel);
  } else if (!absl::IsNotFound(saved.status())) {
    JobsLog()->warn("[job {}] frame {}: checkpoint not used, starting over: {}", job.id,
                    frame.frame, std::string(saved.status().message()));
    std::error_code ec;
    fs::remove(checkpoint_path, ec);
  } else {
    JobsLog()->info("[job {}] frame {} started", job.id, frame.frame);
  }
  // The output directory is checked now, when it is written, and written through its
  // descriptor: what it was at submission proves nothing about what it is today.
  absl::StatusOr<OutputDirectory> out_dir = OutputDirectory::Open(
      job.output_dir, [&](const std::string& p) { return policy_.CheckOutputDir(p, job.id); });
  if (!out_dir.ok()) {
    frame.state = db::FrameState::kFailed;
    frame.finished_at = Now();
    frame.error = std::string(out_dir.status().message());
    JobsLog()->error("[job {}] frame {} failed: {}", job.id, frame.frame, frame.error);
    if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
      JobsLog()->error("[job {}] cannot record frame {}: {}", job.id, frame.frame, s.ToString());
    }
    std::lock_guard lock(mu_);
    ++totals_.frames_failed;
    return frame;
  }
  const std::string stem = renderer::OutputStem(job.scene_path);
  const renderer::FrameOutputPaths paths =
      renderer::OutputPathsFor(out_dir->WritePath(""), stem, frame.frame);
  const renderer::FrameOutputPaths recorded =
      renderer::OutputPathsFor(out_dir->real_path(), stem, frame.frame);
  // A crash while this frame's files were written (possibly outside the state directory).
  RemoveStaleTemporaries(out_dir->WritePath(""), fs::path(paths.beauty_exr).stem().string() + ".");
  const int64_t memory_limit =
      job.memory_limit_bytes > 0 ? job.memory_limit_bytes : FrameMemoryLimit();
  {
    std::lock_guard lock(mu_);
    if (running_) {
      running_->estimate_bytes = renderer::EstimateFrameMemory(scene, settings);
    }
  }
  FrameProgress progress(*this, job.id, checkpoint_path, checkpoint_key, memory_limit,
                         cancel.get());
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
  absl::StatusOr<renderer::FrameResult> result = renderer_->RenderFrame(
      scene, frame.frame, settings, &progress, cancel.get(), resume ? &*resume : nullptr);
  resume.reset();
  frame.finished_at = Now();
  bool stopped_for_shutdown;
  {
    std::lock_guard lock(mu_);
    stopped_for_shutdown = shutdown_cancelled_;
  }
  if (absl::IsAborted(result.status()) ||
      (absl::IsCancelled(result.status()) && stopped_for_shutdown)) {
    // Stopped between passes for a drain, a shutdown or locked cores (checkpointed if it
    // could), or cancelled mid-pass by a shutdown that could not wait: it runs again.
    frame.state = db::FrameState::kPending;
    frame.finished_at = 0;
    JobsLog()->info(
        "[job {}] frame {} stopped at a sample pass ({})", job.id, frame.frame,
        progress.checkpointed_samples() > 0
            ? absl::StrCat("continues from ", progress.checkpointed_samples(), " samples per pixel")
            : std::string("no checkpoint: starts over"));
    if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
      JobsLog()->error("[job {}] cannot record frame {}: {}", job.id, frame.frame, s.ToString());
    }
    Notify();
    return frame;
  }
  if (!result.ok() && progress.memory_exceeded()) {
    frame.state = db::FrameState::kFailed;
    frame.error = absl::StrCat("RESOURCE_EXHAUSTED: the frame grew beyond its memory limit of ",
                               memory_limit >> 20, " MiB (", progress.peak_growth() >> 20,
                               " MiB more than at its start)");
  } else if (!result.ok()) {
    frame.state =
        absl::IsCancelled(result.status()) ? db::FrameState::kCancelled : db::FrameState::kFailed;
    frame.error = std::string(result.status().message());
  } else {
    absl::Status written = renderer::WriteFrameOutputs(result->images, paths);
    if (written.ok()) {
      written = renderer::WritePerformanceImage(result->performance, paths.pi_exr);
    }
    if (!written.ok()) {
      frame.state = db::FrameState::kFailed;
      frame.error = std::string(written.message());
    } else {
      frame.pi_exr = recorded.pi_exr;
      frame.state = db::FrameState::kDone;
      frame.beauty_exr = recorded.beauty_exr;
      frame.beauty_png = recorded.beauty_png;
      frame.aov_exr = recorded.aov_exr;
      frame.render_seconds = result->stats.render_seconds;
      JobsLog()->info("[job {}] frame {}: BVH {} in {:.2f} ms", job.id, frame.frame,
                      result->stats.bvh_swapped    ? "swapped in (rebuilt in the background)"
                      : result->stats.bvh_rebuilt  ? "built"
                      : result->stats.bvh_refitted ? "refitted"
                                                   : "reused",
                      1000 * result->stats.bvh_seconds);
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
    std::error_code ec;
    fs::remove(checkpoint_path, ec);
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
    double predicted = 0;
    if (auto complexity = store_.GetFrameComplexity(job.id, frame.frame);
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
    totals_.rays += frame.rays;
    totals_.samples += frame.samples;
    totals_.render_seconds += frame.render_seconds;
    totals_.last_frame_seconds = frame.render_seconds;
    if (frame.render_seconds > 0) {
      totals_.last_rays_per_second = static_cast<double>(frame.rays) / frame.render_seconds;
      totals_.last_samples_per_second = static_cast<double>(frame.samples) / frame.render_seconds;
    }
  } else if (frame.state == db::FrameState::kFailed) {
    std::lock_guard lock(mu_);
    ++totals_.frames_failed;
  }
  JobsLog()->info("[job {}] frame {} {} in {:.2f} s{}{}", job.id, frame.frame,
                  db::ToString(frame.state), frame.finished_at - frame.started_at,
                  frame.error.empty() ? "" : ": ", frame.error);
  Notify();
  return frame;
}

}  // namespace rendernode::server
