// Which files a job may name: scene files, their assets and output directories must lie under
// one of the configured roots (shared-storage mounts) or the node's state directory (uploaded
// bundles, default outputs). Paths are compared after resolving symlinks and `..`, so a link
// inside a root that points outside it is outside.
#ifndef RENDERNODE_SERVER_BUNDLES_PATH_POLICY_H_
#define RENDERNODE_SERVER_BUNDLES_PATH_POLICY_H_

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
  // PERMISSION_DENIED naming `what` and the path as given when `path` is outside the roots.
  // The message names neither the roots nor where the path leads (the daemon log does).
  absl::Status Check(const std::string& path, std::string_view what) const;
  // Check, and PERMISSION_DENIED for the state directory's internals (bundles, the database,
  // caches, checkpoints, other jobs' outputs): only `<state>/outputs/<job id>`, the default
  // output directory the node picks itself, is allowed there, and only when
  // `default_output_of` names that job.
  absl::Status CheckOutputDir(const std::string& path, const std::string& default_output_of) const;

 private:
  bool confined_;
  std::vector<std::string> roots_;  // canonical, without a trailing slash
  std::string state_dir_;           // canonical
};

// `path` made absolute with symlinks and `..` resolved as far as it exists.
std::string CanonicalPath(const std::string& path);

// Whether `path` (already canonical) is `root` or inside it.
bool IsWithin(const std::string& path, const std::string& root);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_BUNDLES_PATH_POLICY_H_
