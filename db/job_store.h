// The store interface the job manager depends on (implemented by SqliteJobStore; tests may use
// the same implementation on a temporary file).
#ifndef RENDERNODE_DB_JOB_STORE_H_
#define RENDERNODE_DB_JOB_STORE_H_

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "db/records.h"

namespace rendernode::db {

class JobStore {
 public:
  virtual ~JobStore() = default;

  // Inserts the job, one pending frame row per frame of its range, and records its scene, in
  // one transaction. ALREADY_EXISTS if the id is taken.
  virtual absl::Status InsertJob(const JobRecord& job) = 0;
  // NOT_FOUND if there is no such job.
  virtual absl::StatusOr<JobRecord> GetJob(const std::string& id) = 0;
  // Newest first, at most `limit`, optionally only one state.
  virtual absl::StatusOr<std::vector<JobRecord>> ListJobs(int limit,
                                                          std::optional<JobState> state) = 0;
  // Newest first, optionally only one state, starting after job `after_id` (empty: from the
  // newest), at most `limit`: visits each job with its count of done frames, row by row, until
  // `visit` returns false. `visit` must not call the store. INVALID_ARGUMENT for an unknown
  // `after_id`.
  virtual absl::Status ForEachJob(std::optional<JobState> state,
                                  const std::string& after_id,
                                  int limit,
                                  const std::function<bool(const JobRecord&, int)>& visit) = 0;
  // Jobs to run, oldest first (queued ones).
  virtual absl::StatusOr<std::vector<JobRecord>> QueuedJobs() = 0;
  // How many jobs are in each state.
  virtual absl::StatusOr<std::map<JobState, int>> CountJobs() = 0;
  virtual absl::StatusOr<std::vector<FrameRecord>> ListFrames(const std::string& job_id) = 0;
  // Sets state, error and the matching timestamp (started_at for running, finished_at for a
  // terminal state).
  virtual absl::Status SetJobState(const std::string& id,
                                   JobState state,
                                   const std::string& error,
                                   double now) = 0;
  // Replaces a frame row (matched by job id and frame).
  virtual absl::Status UpdateFrame(const FrameRecord& frame) = 0;
  // Cancels every frame of the job that has not finished.
  virtual absl::Status CancelPendingFrames(const std::string& job_id, double now) = 0;
  // After a crash: every frame that was running counts one crash more; one that has now
  // crashed more than `max_crashes` times fails, and so does its job (its other unfinished
  // frames are cancelled): the crash-loop breaker. The other running frames become pending
  // and their jobs queued again.
  virtual absl::StatusOr<Recovery> RecoverInterrupted(int max_crashes) = 0;
  virtual absl::StatusOr<std::optional<SceneRecord>> GetScene(const std::string& path) = 0;
  // The done frame with a performance image of a scene (content hash) at this resolution whose
  // frame number is nearest `frame` (most recent first on ties); empty if there is none.
  // `exclude_job`/`exclude_frame` name a frame that must not be returned (the one just
  // rendered, when measuring how well others predict it).
  virtual absl::StatusOr<std::optional<ReferenceFrame>> FindReferenceFrame(
      const std::string& scene_hash,
      int width,
      int height,
      int frame,
      const std::string& exclude_job = "",
      int exclude_frame = 0) = 0;
  // Measured agreement (correlation) of a warped reference PI with a frame's own PI, by frame
  // distance, for fitting k_img (Eq. 8).
  virtual absl::Status SaveReuseAgreement(const std::string& scene_hash,
                                          const std::string& machine,
                                          int distance,
                                          double agreement) = 0;
  virtual absl::StatusOr<std::vector<std::pair<double, double>>> ReuseAgreements(
      const std::string& scene_hash, const std::string& machine, int limit) = 0;
  // Current constants of a scene on a machine (scene_hash "" = machine default), if any.
  virtual absl::StatusOr<std::optional<CostConstantsRecord>> GetCostConstants(
      const std::string& scene_hash, const std::string& machine) = 0;
  // Replaces the current constants and appends them to the history.
  virtual absl::Status SaveCostConstants(const CostConstantsRecord& constants) = 0;
  // Newest first.
  virtual absl::StatusOr<std::vector<CostConstantsRecord>> CostConstantsHistory(
      const std::string& scene_hash, const std::string& machine, int limit) = 0;
  // Replaces the complexity summary (and compressed cost map) of a frame.
  virtual absl::Status SaveFrameComplexity(const FrameComplexityRecord& record) = 0;
  virtual absl::StatusOr<std::optional<FrameComplexityRecord>> GetFrameComplexity(
      const std::string& job_id, int frame) = 0;
  // Replaces the performance-image summary of a frame.
  virtual absl::Status SavePerformanceSummary(const std::string& job_id,
                                              int frame,
                                              const std::vector<PerformanceSummary>& channels) = 0;
  // Empty if the frame has none (not rendered yet, or rendered before PIs were recorded).
  virtual absl::StatusOr<std::vector<PerformanceSummary>> GetPerformanceSummary(
      const std::string& job_id, int frame) = 0;
  virtual absl::StatusOr<int> SchemaVersion() = 0;
  // Small node-wide settings that survive a restart (locked cores, drain state); empty if unset.
  virtual absl::StatusOr<std::optional<std::string>> GetNodeSetting(const std::string& key) = 0;
  virtual absl::Status SetNodeSetting(const std::string& key, const std::string& value) = 0;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_JOB_STORE_H_
