// The domain core of the node: validates and queues jobs, runs them one frame at a time on its
// own worker thread, records everything in the store, and publishes progress to watchers.
//
// Thread-safety: every public method may be called from any thread (the gRPC handlers).
// Lifetime: Start() once; Shutdown() stops accepting work, stops the running frame at its next
// sample pass (checkpointed), requeues the interrupted job and joins the worker. The destructor
// shuts down. Drain/Resume/LockCores are the farm manager's capacity controls.
#ifndef RENDERNODE_SERVER_JOB_MANAGER_H_
#define RENDERNODE_SERVER_JOB_MANAGER_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <absl/status/statusor.h>

#include "db/job_store.h"
#include "renderer/core/tile.h"
#include "renderer/scene/render_settings.h"
#include "server/bundle_store.h"
#include "server/cost_estimator.h"
#include "server/node_config.h"
#include "server/path_policy.h"

namespace rendernode::renderer {
class CancellationToken;
class Renderer;
class ResourceManager;
struct Scene;
struct PerformanceImage;
}  // namespace rendernode::renderer

namespace rendernode::server {

// What a client asks for; zero / empty fields take the scene's values.
struct JobRequest {
  std::string scene_path;
  int frame_start = 0;
  int frame_end = 0;
  int width = 0;
  int height = 0;
  int samples_per_pixel = 0;
  int max_depth = 0;
  std::optional<uint64_t> seed;
  std::string output_dir;
  std::optional<renderer::PixelFilter> filter;
  std::string name;
  std::optional<renderer::TileRect> region;  // part of each frame to render
  renderer::Subdivision subdivision = renderer::Subdivision::kFixed;
  int priority = 0;
  double deadline = 0;
  int64_t memory_limit_bytes = 0;  // 0: the node's limit
  std::string bundle_id;           // an uploaded bundle instead of scene_path
};

// A frame's predicted cost, and its split into equal-cost regions when asked.
struct FrameEstimate {
  double predicted_seconds = 0;  // CPU seconds, summed over pixels
  double mean_pixel_seconds = 0;
  double max_pixel_seconds = 0;
  double p99_pixel_seconds = 0;
  std::string source;
  double valid_fraction = 1;
  std::vector<std::pair<renderer::TileRect, double>> regions;  // region, predicted seconds
};

// Progress of the frame being rendered right now.
struct LiveFrame {
  int frame = 0;
  int tiles_done = 0;
  int tiles_total = 0;
  int64_t samples_done = 0;
  int64_t samples_total = 0;
};

// A job as the store has it, plus live progress when it is running.
struct JobSnapshot {
  db::JobRecord job;
  std::vector<db::FrameRecord> frames;
  std::optional<LiveFrame> live;
  int frames_done = 0;
  double progress = 0;      // [0, 1]
  double eta_seconds = -1;  // -1 = unknown
  uint64_t generation = 0;  // increases with every change of any job
};

// The performance image of a finished frame: where it is and its per-channel summary.
struct FramePerformance {
  int width = 0;
  int height = 0;
  std::string pi_exr;
  std::vector<db::PerformanceSummary> channels;
};

// Up: takes and runs jobs. Draining: a drain was asked for and a frame is still running.
// Drained: a drain was asked for and nothing runs; queued jobs wait for Resume.
enum class NodeState { kUp, kDraining, kDrained };
std::string_view NodeStateName(NodeState state);

// Lazy: finish the running frame, then stop. Immediate: checkpoint the running frame at its
// next sample pass, then stop; it continues from the checkpoint after Resume.
enum class DrainMode { kLazy, kImmediate };

struct NodeSnapshot {
  int queue_length = 0;
  std::string running_job_id;
  int running_frame = 0;
  bool draining = false;  // draining or drained, or shutting down
  NodeState state = NodeState::kUp;
  double uptime_seconds = 0;
  int cores_total = 0;   // render cores of this node (config threads, else hardware)
  int cores_locked = 0;  // not available to jobs (LockCores)
  int cores_in_use = 0;  // render threads of the running pass; 0 when idle
  int64_t frame_memory_limit_bytes = 0;      // per-frame memory limit of the node
  int64_t running_frame_estimate_bytes = 0;  // estimated memory of the running frame
};

// What finished frames did since the daemon started (for metrics).
struct RenderTotals {
  int64_t frames_done = 0;
  int64_t frames_failed = 0;
  int64_t rays = 0;
  int64_t samples = 0;
  double render_seconds = 0;
  double last_frame_seconds = 0;
  double last_predicted_seconds = 0;  // the cost model's wall-time prediction; 0 if none
  double last_rays_per_second = 0;
  double last_samples_per_second = 0;
};

class JobManager {
 public:
  JobManager(db::JobStore& store, renderer::ResourceManager& resources, NodeConfig config);
  ~JobManager();
  JobManager(const JobManager&) = delete;
  JobManager& operator=(const JobManager&) = delete;

  // Requeues jobs interrupted by a crash, restores the drain state and locked cores of the
  // previous run, and starts the worker.
  absl::Status Start();
  // For process exit: stops accepting jobs, checkpoints the running frame at its next sample
  // pass (a frame rendered in one pass finishes), requeues its job and joins the worker.
  void Shutdown();

  // Capacity control (RQD-style). Drain and lock state persist across restarts.
  // Drain: stop taking work (SubmitJob answers UNAVAILABLE); see DrainMode. Draining again
  // with kImmediate upgrades a lazy drain.
  NodeSnapshot Drain(DrainMode mode);
  // Takes work again; jobs requeued by the drain continue (from their checkpoints).
  NodeSnapshot Resume();
  // Makes `count` more cores (or all, with count < 0) unavailable to jobs, from the next
  // sample pass on; with every core locked the running frame checkpoints and waits. Locking
  // more than there are locks them all. INVALID_ARGUMENT for count == 0.
  absl::StatusOr<NodeSnapshot> LockCores(int count);
  // Gives `count` locked cores (all, with count < 0) back. INVALID_ARGUMENT for count == 0.
  absl::StatusOr<NodeSnapshot> UnlockCores(int count);

  // INVALID_ARGUMENT / NOT_FOUND for a bad scene or request, RESOURCE_EXHAUSTED beyond the
  // limits, UNAVAILABLE while draining. Nothing is stored on error.
  // `abandoned` (if given) is asked once validation is done: a client that gave up meanwhile
  // (deadline passed, connection gone) gets CANCELLED and nothing is stored.
  absl::StatusOr<JobSnapshot> Submit(const JobRequest& request,
                                     const std::function<bool()>& abandoned = nullptr);
  absl::StatusOr<JobSnapshot> Get(const std::string& id);
  // Jobs newest first, optionally in one state, after job `after_id` (empty: from the newest),
  // at most `limit`; their frames are not read (frames_done and progress are set). Streams:
  // `visit` gets one job at a time and returns false to stop.
  absl::Status ListJobs(std::optional<db::JobState> state,
                        const std::string& after_id,
                        int limit,
                        const std::function<bool(const JobSnapshot&)>& visit);
  // FAILED_PRECONDITION if the job already ended. Waits (bounded) for a running frame to stop.
  absl::StatusOr<JobSnapshot> Cancel(const std::string& id);
  NodeSnapshot Status();
  RenderTotals Totals();
  absl::StatusOr<std::map<db::JobState, int>> JobCounts() { return store_.CountJobs(); }
  // Predicts the cost of frame `frame` of a scene (request fields as for Submit; the frame range
  // is ignored) and splits it into `split` equal-cost regions when split > 1. Errors as Submit,
  // plus FAILED_PRECONDITION when there is nothing to predict from (see CostEstimator).
  absl::StatusOr<FrameEstimate> Estimate(const JobRequest& request, int frame, int split);
  // The cost-model constants in force for a scene on this machine (empty path: the machine's
  // default), and a manager's override (INVALID_ARGUMENT for negative or non-finite values).
  absl::StatusOr<db::CostConstantsRecord> GetCostConstants(const std::string& scene_path);
  absl::Status SetCostConstants(const std::string& scene_path, db::CostConstantsRecord constants);
  absl::StatusOr<std::vector<db::CostConstantsRecord>> CostConstantsHistory(
      const std::string& scene_hash, int limit) {
    return store_.CostConstantsHistory(scene_hash, CostEstimator::Machine(), limit);
  }
  // Receives a scene bundle (.zip) chunk by chunk: `next` fills the next chunk and returns
  // true, or returns false at the end (or an error status). The scene inside is validated
  // (assets confined to the bundle); an invalid bundle is not kept. Errors: as
  // BundleStore::Upload, plus the scene's INVALID_ARGUMENT / NOT_FOUND.
  absl::StatusOr<BundleInfo> UploadBundle(
      const std::function<absl::StatusOr<bool>(std::string*)>& next);
  const PathPolicy& path_policy() const { return policy_; }

  // NOT_FOUND for an unknown job or frame, FAILED_PRECONDITION if the frame is not done.
  absl::StatusOr<FramePerformance> GetPerformance(const std::string& job_id, int frame);

  // Calls `on_change` with a snapshot now and after every change of the job, until the job
  // has ended (after its final snapshot), `on_change` returns false, or `stop()` is true
  // (polled about every 200 ms).
  absl::Status Watch(const std::string& id,
                     const std::function<bool(const JobSnapshot&)>& on_change,
                     const std::function<bool()>& stop);

 private:
  class FrameProgress;
  struct Running {
    std::string job_id;
    std::shared_ptr<renderer::CancellationToken> cancel;
    std::optional<LiveFrame> live;  // set once a frame starts rendering
    std::chrono::steady_clock::time_point started;
    double seconds_done = 0;  // render time of frames finished in this run
    int frames_done_in_run = 0;
    int threads = 0;             // render threads of the current pass
    int64_t estimate_bytes = 0;  // estimated memory of the current frame
  };

  void WorkerLoop();
  void RunJob(const db::JobRecord& job);
  // Renders one frame; returns the frame's final record.
  db::FrameRecord RenderOneFrame(const db::JobRecord& job,
                                 const renderer::Scene& scene,
                                 db::FrameRecord frame,
                                 const std::shared_ptr<renderer::CancellationToken>& cancel);
  void RecordPerformance(const std::string& job_id,
                         int frame,
                         const renderer::PerformanceImage& pi);
  absl::Status Validate(const JobRequest& request, db::JobRecord* job);
  absl::StatusOr<BundleInfo> StoreBundle(
      const std::function<absl::StatusOr<bool>(std::string*)>& next);
  // `status` as a client may see it: the state directory's path replaced by "<state>".
  absl::Status ForClient(const absl::Status& status) const;
  // Loads a scene a job names: PERMISSION_DENIED outside the allowed roots; the assets of a
  // bundle's scene must stay inside that bundle.
  // `memory_budget` bounds each file read and image decoded (0: the node's frame limit).
  absl::StatusOr<renderer::Scene> LoadAllowedScene(const std::string& scene_path,
                                                   int64_t memory_budget = 0);
  absl::StatusOr<JobSnapshot> SnapshotLocked(const std::string& id);
  void Notify();
  double Now() const;
  // Whether the worker may start a job or frame / must stop the running frame at its next pass.
  bool PausedLocked() const;
  bool StopAtPassLocked() const;
  int RenderThreadsLocked() const;
  void PersistNodeSettings();
  std::string CheckpointPath(const std::string& job_id, int frame) const;
  void RemoveCheckpoints(const db::JobRecord& job);
  int64_t FrameMemoryLimit() const;
  // Adds `delta` locked cores (negative: unlocks), clamped to [0, cores_total_].
  absl::StatusOr<NodeSnapshot> ChangeLockedCores(int delta);

  db::JobStore& store_;
  renderer::ResourceManager& resources_;
  const NodeConfig config_;
  const PathPolicy policy_;
  BundleStore bundles_;
  std::unique_ptr<renderer::Renderer> renderer_;
  std::unique_ptr<CostEstimator> estimator_;
  const std::chrono::steady_clock::time_point started_;

  std::mutex mu_;
  std::condition_variable changed_;  // any job changed, or work arrived
  uint64_t generation_ = 0;
  bool stop_worker_ = false;         // shutting down
  bool shutdown_cancelled_ = false;  // the running frame was cancelled by Shutdown
  std::optional<DrainMode> drain_;
  int locked_cores_ = 0;
  const int cores_total_;
  const int64_t frame_memory_limit_;
  bool work_hint_ = false;  // a job may be queued
  std::optional<Running> running_;
  RenderTotals totals_;
  std::thread worker_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOB_MANAGER_H_
