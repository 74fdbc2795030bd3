// Small node-wide settings that survive a restart (drain state, locked cores).
// Implementations are thread-safe.
#ifndef RENDERNODE_DB_NODE_SETTINGS_REPOSITORY_H_
#define RENDERNODE_DB_NODE_SETTINGS_REPOSITORY_H_

#include <optional>
#include <string>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "db/records.h"

namespace rendernode::db {

class NodeSettingsRepository {
 public:
  virtual ~NodeSettingsRepository() = default;

  // Small node-wide settings that survive a restart (locked cores, drain state); empty if unset.
  virtual absl::StatusOr<std::optional<std::string>> GetNodeSetting(const std::string& key) = 0;
  virtual absl::Status SetNodeSetting(const std::string& key, const std::string& value) = 0;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_NODE_SETTINGS_REPOSITORY_H_
