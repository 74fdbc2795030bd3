// Jobs and their frames: submission, the queue, state changes, crash recovery, and the scenes
// jobs were submitted with. Implementations are thread-safe.
#ifndef RENDERNODE_DB_JOB_REPOSITORY_H_
#define RENDERNODE_DB_JOB_REPOSITORY_H_

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "db/records.h"

namespace rendernode::db {

class JobRepository {
 public:
  virtual ~JobRepository() = default;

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
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_JOB_REPOSITORY_H_
