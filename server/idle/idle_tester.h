// The idle tester: when the node has nothing to do, and both the node's configuration and the
// scene's submitter allow it, renders frames of finished jobs again with cheaper choices and
// stores what each choice costs in error and saves in time (trials), and what the trials of a
// choice add up to (decisions).
//
// Idle means: no job queued or running, the node not drained, no cores locked, idle tests
// enabled ([idle] enabled, or SetEnabled), for at least [idle] min_idle_seconds. A scene is
// tested when its job was submitted with allow_idle_tests, or it was allowed with
// SetPermission, and not denied with SetPermission (a denial wins).
//
// What it tests, per frame of such a job (frames spread over the shot: middle, ends, quarters):
//   1. a reference at reference_factor x the job's samples (itself rendered in idle time; kept
//      under <state>/idle/references) and the frame's own error against it;
//   2. technique swaps: each visible object moved to each technique cheaper than its own that
//      can render its material; judged by the error the swap adds inside the object's pixels
//      over the frame as rendered, sqrt(max(0, E_swap^2 - E_frame^2));
//   3. a sample-count search for the frame and for four regions of equal predicted cost, by the
//      closed form and by the halving walk (sample_search.h), both recorded.
// Trials run most expected seconds saved per trial second first.
//
// Trial threads run at SCHED_IDLE (nice 19 where that is refused), each rendering one trial
// inside a one-thread TBB arena so no normal-priority worker joins. A submitted job, or the
// node ceasing to be idle, pre-empts them: their renders are cancelled at once, a render that
// finished sample passes keeps its state and resumes later; the pre-emption latency (call to
// every trial thread stopped) is measured. Trials are never jobs: they do not appear in the
// queue or the job list.
#ifndef RENDERNODE_SERVER_IDLE_IDLE_TESTER_H_
#define RENDERNODE_SERVER_IDLE_IDLE_TESTER_H_

#include <atomic>
#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <absl/status/statusor.h>

#include "db/job_store.h"
#include "renderer/core/cancellation.h"
#include "renderer/film/frame_images.h"
#include "renderer/scene/scene.h"
#include "renderer/techniques/raster/raster_device.h"
#include "server/node/node_config.h"

namespace rendernode::server {

class JobManager;

struct IdleStatus {
  bool enabled = false;
  // "off", "waiting" (the node is busy or not idle long enough), "testing", "done" (nothing
  // left to test), "preempted" (stopped for a job, waiting to be idle again).
  std::string state = "off";
  std::vector<std::string> running;                          // the trials in flight, described
  double progress = 0;                                       // of the trials in flight, 0..1
  int64_t planned = 0;                                       // trials waiting
  int64_t trials_done = 0;                                   // stored trials, ever
  double seconds_used = 0;                                   // their render time
  int64_t preemptions = 0;                                   // since the daemon started
  double preempt_p50 = 0, preempt_p99 = 0, preempt_max = 0;  // seconds
  int64_t trials_this_run = 0;                               // finished since the daemon started
  double seconds_this_run = 0;
};

class IdleTester {
 public:
  IdleTester(db::JobStore& store,
             JobManager& jobs,
             const NodeConfig& config,
             renderer::RasterDeviceFactory raster = nullptr);
  ~IdleTester();
  IdleTester(const IdleTester&) = delete;
  IdleTester& operator=(const IdleTester&) = delete;

  void Start();
  // Stops every trial (pre-empting it) and joins the threads.
  void Shutdown();
  // A job arrived: stop the trials now. Returns when every trial thread has stopped.
  void Preempt();

  IdleStatus Status();
  // Turns idle tests on or off (kept across restarts).
  absl::Status SetEnabled(bool enabled);
  // Allows or denies idle tests on a scene (a path the node may read).
  absl::Status SetPermission(const std::string& scene_path, bool allowed);
  absl::StatusOr<std::vector<db::TrialRecord>> ListTrials(const std::string& scene_path, int limit);
  // The scene's decisions, with those that no longer hold for the scene as it is now marked
  // stale (and stored so).
  absl::StatusOr<std::vector<db::DecisionRecord>> ListDecisions(const std::string& scene_path);

  // For tests: plans now as if the node had been idle long enough; returns the trials planned.
  absl::StatusOr<int64_t> PlanNow();

 private:
  struct Planned;
  struct Worker;
  struct TrialFrame;
  struct TrialInputs;

  bool Enabled();
  bool NodeIdle();
  void Dispatch();            // the dispatcher thread: idle detection, planning
  void Work(Worker* worker);  // a trial thread
  absl::Status RunTrial(Worker& worker, Planned& trial);
  absl::StatusOr<std::vector<db::TrialRecord>> SwapTrial(TrialFrame& frame, Planned& trial);
  absl::StatusOr<std::vector<db::TrialRecord>> SampleTrials(TrialFrame& frame, Planned& trial);
  // Seconds of the frame rendered as the job asked it, by a trial thread (measured once per
  // frame while the daemon runs).
  absl::StatusOr<double> ControlSeconds(TrialFrame& frame);
  // Stores the trials with what they depend on, and the decisions they change.
  absl::Status StoreTrials(const renderer::Scene& scene,
                           const std::string& what,
                           std::vector<db::TrialRecord>* records);
  absl::StatusOr<int64_t> Plan();
  void StopWorkers(bool record_latency);
  static std::string Key(const Planned& p);
  // The frame's reference and job outputs, read once per frame (cached, bounded).
  absl::StatusOr<std::shared_ptr<const TrialInputs>> Inputs(const Planned& trial,
                                                            const std::string& reference_exr);

  db::JobStore& store_;
  JobManager& jobs_;
  const NodeConfig& config_;
  renderer::RasterDeviceFactory raster_;

  std::mutex mu_;
  std::condition_variable cv_;
  bool shutdown_ = false;
  bool preempted_ = false;  // until the node is idle again
  std::deque<std::unique_ptr<Planned>> queue_;
  std::optional<bool> enabled_;  // SetEnabled's, over the config
  std::vector<double> latencies_;
  int64_t preemptions_ = 0;
  int64_t trials_this_run_ = 0;
  double seconds_this_run_ = 0;
  bool planned_once_ = false;
  std::set<std::string> failed_;           // trials that failed (Key), not planned again
  std::map<std::string, double> control_;  // ControlSeconds by "job|frame"
  std::map<std::string, std::shared_ptr<const TrialInputs>> inputs_;  // Inputs by "job|frame"
  // Planning again is worth it: trials ran, a permission or the switch changed (or a job
  // finished: finished_jobs_ changed).
  bool replan_ = true;
  int finished_jobs_ = -1;
  std::vector<std::unique_ptr<Worker>> workers_;
  std::thread dispatcher_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_IDLE_IDLE_TESTER_H_
