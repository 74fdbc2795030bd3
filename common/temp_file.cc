#include "common/temp_file.h"

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <system_error>

#include <absl/strings/str_cat.h>

namespace rendernode {
namespace fs = std::filesystem;

std::string TemporaryPathFor(const std::string& final_path) {
  static std::atomic<uint64_t> serial{0};
  const fs::path target(final_path);
  return (target.parent_path() / absl::StrCat(".", target.filename().string(), ".tmp-", getpid(),
                                              "-", serial.fetch_add(1),
                                              target.extension().string()))
      .string();
}

bool IsTemporaryName(std::string_view name, std::string_view prefix, SweepScope scope) {
  auto starts_with = [&](std::string_view head) { return name.substr(0, head.size()) == head; };
  const bool temporary = name.size() > prefix.size() && name[0] == '.' &&
                         name.substr(1, prefix.size()) == prefix &&
                         name.find(".tmp") != std::string_view::npos;
  // Checkpoints were once written as "<job>.<frame>.ckpt.tmp<pid>" (no leading dot).
  const bool old_checkpoint =
      starts_with(prefix) && name.find(".ckpt.tmp") != std::string_view::npos;
  // Caches once named theirs "<name>.tmp-<pid>-...": safe to match only where every name is
  // the node's own.
  const bool old_cache = scope == SweepScope::kNodeOnly && starts_with(prefix) &&
                         name.find(".tmp-") != std::string_view::npos;
  return temporary || old_checkpoint || old_cache;
}

int SweepTemporaries(const std::string& dir, std::string_view prefix, SweepScope scope) {
  int removed = 0;
  std::error_code ec;
  for (auto it = fs::directory_iterator(dir, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    if (IsTemporaryName(it->path().filename().string(), prefix, scope)) {
      std::error_code ignored;
      removed += fs::remove_all(it->path(), ignored) > 0 ? 1 : 0;
    }
  }
  return removed;
}

absl::Status CommitTemporary(const std::string& temporary, const std::string& final_path) {
  std::error_code ec;
  fs::rename(temporary, final_path, ec);
  if (!ec) {
    return absl::OkStatus();
  }
  std::error_code ignored;
  fs::remove(temporary, ignored);
  return absl::UnavailableError(
      absl::StrCat("cannot move ", temporary, " to ", final_path, ": ", ec.message()));
}

}  // namespace rendernode
