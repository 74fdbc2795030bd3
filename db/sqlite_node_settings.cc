// SqliteJobStore's NodeSettingsRepository.
#include "common/status_macros.h"
#include "db/sqlite_job_store.h"

namespace rendernode::db {

absl::StatusOr<std::optional<std::string>> SqliteJobStore::GetNodeSetting(const std::string& key) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s, conn_->Prepare("SELECT value FROM node_settings WHERE key = ?"));
  s.Bind(1, key);
  RN_ASSIGN_OR_RETURN(const bool row, s.Step());
  return row ? std::optional<std::string>(s.Text(0)) : std::nullopt;
}

absl::Status SqliteJobStore::SetNodeSetting(const std::string& key, const std::string& value) {
  std::lock_guard lock(mu_);
  RN_ASSIGN_OR_RETURN(Statement s,
                      conn_->Prepare("INSERT INTO node_settings (key, value) VALUES (?1, ?2) "
                                     "ON CONFLICT (key) DO UPDATE SET value = ?2"));
  return s.Bind(1, key).Bind(2, value).Run();
}

}  // namespace rendernode::db
