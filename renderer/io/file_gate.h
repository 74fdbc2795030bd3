// The one gate every file a job makes the renderer open goes through: scene files, OBJ and MTL
// files, textures, glTF files with their buffers and images, lens descriptions and spectra.
// The confinement check is asked about the file the opened descriptor refers to (its path read
// back from /proc/self/fd), so a symlink swapped in after an earlier check of the name cannot
// redirect the read; only regular files are read (no FIFOs or devices that would block or never
// end), and a file larger than the budget is refused before it is read.
#ifndef RENDERNODE_RENDERER_IO_FILE_GATE_H_
#define RENDERNODE_RENDERER_IO_FILE_GATE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <utility>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

namespace rendernode::renderer {

// Decides whether a file may be read (e.g. confinement to allowed directories) given its
// canonical path; its error is returned as is, prefixed with whatever names the file's role.
using AssetCheck = std::function<absl::Status(const std::string& path)>;

struct FileGate {
  // Files read whole and images decoded for one job may take at most this many bytes each.
  static constexpr int64_t kDefaultBudgetBytes = int64_t{4} << 30;

  FileGate() = default;
  FileGate(AssetCheck c, int64_t budget = 0) : check(std::move(c)), budget_bytes(budget) {}

  AssetCheck check;          // null: any file this process can read
  int64_t budget_bytes = 0;  // 0: kDefaultBudgetBytes

  int64_t budget() const { return budget_bytes > 0 ? budget_bytes : kDefaultBudgetBytes; }
  // The check alone (for a name before it is opened; the open checks again).
  absl::Status Allow(const std::string& path) const;
  // The whole file: NOT_FOUND if it cannot be opened, INVALID_ARGUMENT if it is not a regular
  // file, the check's error if it lies outside, RESOURCE_EXHAUSTED beyond the budget.
  absl::StatusOr<std::string> Read(const std::string& path) const;
  // Counts `bytes` the job keeps (decoded textures, generated meshes) against the budget,
  // across every copy of this gate: RESOURCE_EXHAUSTED naming `what` once the total would exceed
  // it. A non-empty `key` (a file's path) is charged once however often it is used.
  absl::Status Charge(int64_t bytes, const std::string& what, const std::string& key = {}) const;

 private:
  struct Charged {
    std::mutex mu;
    int64_t bytes = 0;
    std::set<std::string> keys;
  };
  std::shared_ptr<Charged> charged_ = std::make_shared<Charged>();
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_FILE_GATE_H_
