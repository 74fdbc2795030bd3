// Which files a job may name: scene files, their assets and output directories must lie under
// one of the configured roots (shared-storage mounts) or the node's state directory (uploaded
// bundles, default outputs). Paths are compared after resolving symlinks and `..`, so a link
// inside a root that points outside it is outside.
#ifndef RENDERNODE_SERVER_PATH_POLICY_H_
#define RENDERNODE_SERVER_PATH_POLICY_H_

#include <string>
#include <string_view>
#include <vector>

#include <absl/status/status.h>

namespace rendernode::server {

class PathPolicy {
 public:
  // No roots: every path the daemon's user can reach is allowed (confinement off).
  PathPolicy(const std::vector<std::string>& roots, const std::string& state_dir);

  bool confined() const { return confined_; }
  const std::vector<std::string>& roots() const { return roots_; }
  // PERMISSION_DENIED naming `what`, the path and the roots when `path` is outside them.
  absl::Status Check(const std::string& path, std::string_view what) const;

 private:
  bool confined_;
  std::vector<std::string> roots_;  // canonical, without a trailing slash
};

// Whether `path` (already canonical) is `root` or inside it.
bool IsWithin(const std::string& path, const std::string& root);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_PATH_POLICY_H_
