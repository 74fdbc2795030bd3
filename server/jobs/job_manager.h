// The domain core of the node: validates and queues jobs, runs them one frame at a time on its
// own worker thread, records everything in the store, and publishes progress to watchers.
//
// Thread-safety: every public method may be called from any thread (the gRPC handlers).
// Lifetime: Start() once; Shutdown() stops accepting work, stops the running frame at its next
// sample pass (checkpointed), requeues the interrupted job and joins the worker. The destructor
// shuts down. Drain/Resume/LockCores are the farm manager's capacity controls.
#ifndef RENDERNODE_SERVER_JOBS_JOB_MANAGER_H_
#define RENDERNODE_SERVER_JOBS_JOB_MANAGER_H_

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
#include "server/bundles/bundle_store.h"
#include "server/bundles/path_policy.h"
#include "server/jobs/frame_pipeline.h"
#include "server/jobs/job_types.h"
#include "server/jobs/job_validator.h"
#include "server/node/node_capacity.h"
#include "server/node/node_config.h"
#include "server/prediction/cost_estimator.h"

namespace rendernode::renderer {
class CancellationToken;
class Renderer;
class ResourceManager;
struct Scene;
struct PerformanceImage;
}  // namespace rendernode::renderer

namespace rendernode::server {

class JobManager {
 public:
  // `pipeline` runs the frames (null: the one that renders; tests pass a fake).
  JobManager(db::JobStore& store,
             renderer::ResourceManager& resources,
             NodeConfig config,
             std::unique_ptr<FramePipeline> pipeline = nullptr);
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
  // A scene as jobs load it: confined by the path policy, within the node's frame memory.
  absl::StatusOr<renderer::Scene> LoadScene(const std::string& scene_path) const;
  // Called (from the submitting thread) after every job is queued: the idle tester's
  // pre-emption. Set before Start.
  void SetWorkArrived(std::function<void()> arrived) { work_arrived_ = std::move(arrived); }

  // NOT_FOUND for an unknown job or frame, FAILED_PRECONDITION if the frame is not done.
  absl::StatusOr<FramePerformance> GetPerformance(const std::string& job_id, int frame);

  // Calls `on_change` with a snapshot now and after every change of the job, until the job
  // has ended (after its final snapshot), `on_change` returns false, or `stop()` is true
  // (polled about every 200 ms).
  absl::Status Watch(const std::string& id,
                     const std::function<bool(const JobSnapshot&)>& on_change,
                     const std::function<bool()>& stop);

 private:
  // The techniques of a frame estimate: what "auto" chose, and the prediction per technique.
  // The techniques of a frame estimate: what "auto" chose, the prediction per technique, and
  // for a cold prediction each pixel scaled by its technique's measured cost relative to the
  // path tracer's.
  absl::Status EstimateTechniques(const renderer::Scene& scene,
                                  int frame,
                                  const renderer::RenderSettings& settings,
                                  CostPrediction* prediction,
                                  FrameEstimate* estimate);
  class Host;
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
  // Adds a finished frame to the totals.
  void CountFrame(const db::FrameRecord& frame);
  absl::StatusOr<BundleInfo> StoreBundle(
      const std::function<absl::StatusOr<bool>(std::string*)>& next);
  absl::StatusOr<JobSnapshot> SnapshotLocked(const std::string& id);
  void Notify();
  double Now() const;
  // Whether the worker may start a job or frame / must stop the running frame at its next pass.
  bool PausedLocked() const;
  bool StopAtPassLocked() const;
  int RenderThreadsLocked() const;
  void PersistNodeSettings();
  // At start-up: removes what a crash left half-written in the state directory.
  void SweepStateDirectory();
  void RemoveCheckpoints(const db::JobRecord& job);
  int64_t FrameMemoryLimit() const;
  // Applies a change of locked cores, persists it and wakes the worker.
  absl::StatusOr<NodeSnapshot> ChangeLockedCores(const std::function<absl::Status()>& change);

  db::JobStore& store_;
  renderer::ResourceManager& resources_;
  const NodeConfig config_;
  const PathPolicy policy_;
  BundleStore bundles_;
  std::unique_ptr<renderer::Renderer> renderer_;
  std::unique_ptr<CostEstimator> estimator_;
  std::unique_ptr<FramePipeline> pipeline_;
  const std::chrono::steady_clock::time_point started_;

  std::mutex mu_;
  std::condition_variable changed_;  // any job changed, or work arrived
  uint64_t generation_ = 0;
  bool stop_worker_ = false;         // shutting down
  bool shutdown_cancelled_ = false;  // the running frame was cancelled by Shutdown
  NodeCapacity capacity_;
  const int64_t frame_memory_limit_;
  bool work_hint_ = false;  // a job may be queued
  std::optional<Running> running_;
  RenderTotals totals_;
  const JobValidator validator_;  // after the members it borrows
  std::function<void()> work_arrived_;
  std::thread worker_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_JOB_MANAGER_H_
