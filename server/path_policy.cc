#include "server/path_policy.h"

#include <filesystem>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_join.h>

namespace rendernode::server {
namespace fs = std::filesystem;
namespace {

std::string Canonical(const std::string& path) {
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

}  // namespace

bool IsWithin(const std::string& path, const std::string& root) {
  if (root == "/") {
    return !path.empty() && path[0] == '/';
  }
  return path == root || (path.size() > root.size() && path.compare(0, root.size(), root) == 0 &&
                          path[root.size()] == '/');
}

PathPolicy::PathPolicy(const std::vector<std::string>& roots, const std::string& state_dir)
    : confined_(!roots.empty()) {
  for (const std::string& root : roots) {
    roots_.push_back(Canonical(root));
  }
  if (confined_ && !state_dir.empty()) {
    roots_.push_back(Canonical(state_dir));
  }
}

absl::Status PathPolicy::Check(const std::string& path, std::string_view what) const {
  if (!confined_) {
    return absl::OkStatus();
  }
  const std::string canonical = Canonical(path);
  for (const std::string& root : roots_) {
    if (IsWithin(canonical, root)) {
      return absl::OkStatus();
    }
  }
  return absl::PermissionDeniedError(
      absl::StrCat(std::string(what), " ", path,
                   canonical != path ? absl::StrCat(" (", canonical, ")") : std::string(),
                   " is outside this node's allowed roots: ", absl::StrJoin(roots_, ", ")));
}

}  // namespace rendernode::server
