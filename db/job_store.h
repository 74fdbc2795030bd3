// The node's store: one database holding every repository the service uses (implemented by
// SqliteJobStore; tests use the same implementation on a temporary file). Code that needs one
// concern only can take that repository's interface.
#ifndef RENDERNODE_DB_JOB_STORE_H_
#define RENDERNODE_DB_JOB_STORE_H_

#include <absl/status/statusor.h>

#include "db/cost_repository.h"
#include "db/decision_repository.h"
#include "db/job_repository.h"
#include "db/node_settings_repository.h"

namespace rendernode::db {

class JobStore : public JobRepository,
                 public CostRepository,
                 public NodeSettingsRepository,
                 public DecisionRepository {
 public:
  ~JobStore() override = default;
  // The schema version the database is at (the last migration applied).
  virtual absl::StatusOr<int> SchemaVersion() = 0;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_JOB_STORE_H_
