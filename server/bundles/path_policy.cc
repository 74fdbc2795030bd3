#include "server/bundles/path_policy.h"

#include <filesystem>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_join.h>

#include "common/status_macros.h"
#include "server/node/logging.h"

namespace rendernode::server {
namespace fs = std::filesystem;

std::string CanonicalPath(const std::string& path) {
  std::error_code ec;
  fs::path p = fs::weakly_canonical(fs::absolute(path, ec), ec);
  if (ec) {
    p = fs::absolute(path, ec).lexically_normal();
  }
  std::string s = p.string();
  while (s.size() > 1 && s.back() == '/') {
    s.pop_back();
  }
  return s;
}

bool IsWithin(const std::string& path, const std::string& root) {
  if (root == "/") {
    return !path.empty() && path[0] == '/';
  }
  return path == root || (path.size() > root.size() && path.compare(0, root.size(), root) == 0 &&
                          path[root.size()] == '/');
}

PathPolicy::PathPolicy(const std::vector<std::string>& roots, const std::string& state_dir)
    : confined_(!roots.empty()), state_dir_(state_dir.empty() ? "" : CanonicalPath(state_dir)) {
  for (const std::string& root : roots) {
    roots_.push_back(CanonicalPath(root));
  }
  if (confined_ && !state_dir.empty()) {
    roots_.push_back(CanonicalPath(state_dir));
  }
}

absl::Status PathPolicy::Check(const std::string& path, std::string_view what) const {
  if (!confined_) {
    return absl::OkStatus();
  }
  const std::string canonical = CanonicalPath(path);
  for (const std::string& root : roots_) {
    if (IsWithin(canonical, root)) {
      return absl::OkStatus();
    }
  }
  ServerLog()->warn("refused {} {} ({}): outside the roots {}", what, path, canonical,
                    absl::StrJoin(roots_, ", "));
  return absl::PermissionDeniedError(
      absl::StrCat(std::string(what), " ", path, " is outside this node's allowed roots"));
}

absl::Status PathPolicy::CheckOutputDir(const std::string& path,
                                        const std::string& default_output_of) const {
  RN_RETURN_IF_ERROR(Check(path, "output_dir"));
  if (state_dir_.empty()) {
    return absl::OkStatus();
  }
  const std::string canonical = CanonicalPath(path);
  if (!IsWithin(canonical, state_dir_)) {
    return absl::OkStatus();
  }
  const std::string own = state_dir_ + "/outputs/" + default_output_of;
  if (!default_output_of.empty() && canonical == own) {
    return absl::OkStatus();
  }
  ServerLog()->warn("refused output_dir {} ({}): inside the state directory", path, canonical);
  return absl::PermissionDeniedError(absl::StrCat(
      "output_dir ", path, " is inside this node's state directory, which is not for outputs"));
}

}  // namespace rendernode::server
