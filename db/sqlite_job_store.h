// JobStore over one SQLite database file (WAL): the job, cost and node-settings repositories
// on one connection behind a mutex (thread-safe). Opening applies every pending migration
// (migrations.h). The repositories' methods live in sqlite_job_store.cc (jobs and frames),
// sqlite_cost_repository.cc, sqlite_node_settings.cc and sqlite_decision_repository.cc.
#ifndef RENDERNODE_DB_SQLITE_JOB_STORE_H_
#define RENDERNODE_DB_SQLITE_JOB_STORE_H_

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "db/job_store.h"
#include "db/migrations.h"
#include "db/sqlite.h"

namespace rendernode::db {

class SqliteJobStore final : public JobStore {
 public:
  static absl::StatusOr<std::unique_ptr<SqliteJobStore>> Open(const std::string& path);

  // JobRepository.
  absl::Status InsertJob(const JobRecord& job) override;
  absl::StatusOr<JobRecord> GetJob(const std::string& id) override;
  absl::StatusOr<std::vector<JobRecord>> ListJobs(int limit,
                                                  std::optional<JobState> state) override;
  absl::Status ForEachJob(std::optional<JobState> state,
                          const std::string& after_id,
                          int limit,
                          const std::function<bool(const JobRecord&, int)>& visit) override;
  absl::StatusOr<std::vector<JobRecord>> QueuedJobs() override;
  absl::StatusOr<std::vector<FrameRecord>> ListFrames(const std::string& job_id) override;
  absl::Status SetJobState(const std::string& id,
                           JobState state,
                           const std::string& error,
                           double now) override;
  absl::Status UpdateFrame(const FrameRecord& frame) override;
  absl::Status CancelPendingFrames(const std::string& job_id, double now) override;
  absl::StatusOr<Recovery> RecoverInterrupted(int max_crashes) override;
  absl::StatusOr<std::optional<SceneRecord>> GetScene(const std::string& path) override;
  absl::StatusOr<int> SchemaVersion() override;
  absl::StatusOr<std::map<JobState, int>> CountJobs() override;
  // NodeSettingsRepository.
  absl::StatusOr<std::optional<std::string>> GetNodeSetting(const std::string& key) override;
  absl::Status SetNodeSetting(const std::string& key, const std::string& value) override;
  // CostRepository.
  absl::StatusOr<std::optional<ReferenceFrame>> FindReferenceFrame(
      const std::string& scene_hash,
      int width,
      int height,
      int frame,
      const std::string& exclude_job = "",
      int exclude_frame = 0) override;
  absl::Status SaveReuseAgreement(const std::string& scene_hash,
                                  const std::string& machine,
                                  int distance,
                                  double agreement) override;
  absl::StatusOr<std::vector<std::pair<double, double>>> ReuseAgreements(
      const std::string& scene_hash, const std::string& machine, int limit) override;
  absl::StatusOr<std::optional<CostConstantsRecord>> GetCostConstants(
      const std::string& scene_hash, const std::string& machine) override;
  absl::Status SaveCostConstants(const CostConstantsRecord& constants) override;
  absl::StatusOr<std::vector<CostConstantsRecord>> CostConstantsHistory(
      const std::string& scene_hash, const std::string& machine, int limit) override;
  absl::Status SaveFrameComplexity(const FrameComplexityRecord& record) override;
  absl::StatusOr<std::optional<FrameComplexityRecord>> GetFrameComplexity(const std::string& job_id,
                                                                          int frame) override;
  absl::Status SavePerformanceSummary(const std::string& job_id,
                                      int frame,
                                      const std::vector<PerformanceSummary>& channels) override;
  absl::StatusOr<std::vector<PerformanceSummary>> GetPerformanceSummary(const std::string& job_id,
                                                                        int frame) override;
  // DecisionRepository.
  absl::StatusOr<int64_t> InsertTrial(const TrialRecord& trial) override;
  absl::StatusOr<std::vector<TrialRecord>> ListTrials(const std::string& scene_path,
                                                      int limit) override;
  absl::StatusOr<std::vector<TrialRecord>> TrialsOf(const std::string& scene_path,
                                                    const std::string& kind,
                                                    const std::string& target,
                                                    const std::string& to_choice) override;
  absl::StatusOr<TrialTotals> CountTrials() override;
  absl::Status SaveDecision(const DecisionRecord& decision) override;
  absl::StatusOr<std::vector<DecisionRecord>> ListDecisions(const std::string& scene_path) override;
  absl::StatusOr<std::optional<bool>> GetIdlePermission(const std::string& scene_path) override;
  absl::Status SetIdlePermission(const std::string& scene_path, bool allowed) override;

 private:
  explicit SqliteJobStore(std::unique_ptr<Connection> conn) : conn_(std::move(conn)) {}
  absl::Status Migrate();
  absl::StatusOr<int> SchemaVersionLocked();
  absl::StatusOr<std::vector<JobRecord>> QueryJobs(Statement& stmt);

  std::mutex mu_;
  std::unique_ptr<Connection> conn_;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_SQLITE_JOB_STORE_H_
