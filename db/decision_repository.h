// What idle-time trials found: every trial, the decisions they add up to per scene, and which
// scenes their submitters allow the node to test. Implementations are thread-safe.
#ifndef RENDERNODE_DB_DECISION_REPOSITORY_H_
#define RENDERNODE_DB_DECISION_REPOSITORY_H_

#include <optional>
#include <string>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "db/records.h"

namespace rendernode::db {

class DecisionRepository {
 public:
  virtual ~DecisionRepository() = default;

  // Stores a trial; returns its id.
  virtual absl::StatusOr<int64_t> InsertTrial(const TrialRecord& trial) = 0;
  // Newest first, at most `limit`; only `scene_path`'s when not empty.
  virtual absl::StatusOr<std::vector<TrialRecord>> ListTrials(const std::string& scene_path,
                                                              int limit) = 0;
  // The trials of one choice on a scene (kind, target, to_choice), oldest first.
  virtual absl::StatusOr<std::vector<TrialRecord>> TrialsOf(const std::string& scene_path,
                                                            const std::string& kind,
                                                            const std::string& target,
                                                            const std::string& to_choice) = 0;
  virtual absl::StatusOr<TrialTotals> CountTrials() = 0;

  // Inserts or replaces the decision keyed by (scene_path, kind, target, decision).
  virtual absl::Status SaveDecision(const DecisionRecord& decision) = 0;
  // A scene's decisions, by kind, target and decision.
  virtual absl::StatusOr<std::vector<DecisionRecord>> ListDecisions(
      const std::string& scene_path) = 0;

  // Whether the node may run idle tests on a scene: empty when nobody said.
  virtual absl::StatusOr<std::optional<bool>> GetIdlePermission(const std::string& scene_path) = 0;
  virtual absl::Status SetIdlePermission(const std::string& scene_path, bool allowed) = 0;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_DECISION_REPOSITORY_H_
