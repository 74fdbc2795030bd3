// Where a frame's files are written and from where they are served, checked at the moment of
// use rather than only at submission: an output directory swapped for a symlink after the job
// was accepted, or a symlink planted in place of a finished output, cannot make the node write
// or return files outside its roots.
#ifndef RENDERNODE_SERVER_BUNDLES_OUTPUT_DIR_H_
#define RENDERNODE_SERVER_BUNDLES_OUTPUT_DIR_H_

#include <functional>
#include <string>

#include <absl/status/statusor.h>

#include "common/unique_fd.h"

namespace rendernode::server {

// A job's output directory, opened (and created, component by component, without following a
// symlink in a created component) and verified once per frame. Files are written through the
// descriptor (`WritePath`, a /proc/self/fd path), so whatever the directory's name points to
// later, they land in the directory that was checked.
class OutputDirectory {
 public:
  // `check` is asked about the directory's real path (and, before creating missing
  // components, about the path they will have). Its error is returned as is.
  static absl::StatusOr<OutputDirectory> Open(
      const std::string& dir, const std::function<absl::Status(const std::string&)>& check);

  // The directory's real path, as checked: what the job's records name.
  const std::string& real_path() const { return real_path_; }
  // `name` in the directory, through the descriptor: for writing.
  std::string WritePath(const std::string& name) const;
  // `name` in the directory by its real path: for records and messages.
  std::string RealPath(const std::string& name) const;

 private:
  UniqueFd fd_;
  std::string real_path_;
};

// Opens a file the node wrote (its recorded real path) for serving: no symlink in its place
// (O_NOFOLLOW), a regular file, and the kernel's path for the descriptor equal to the recorded
// one (a directory swapped for a symlink leads elsewhere). DATA_LOSS when the file is missing,
// PERMISSION_DENIED when it is not the file the node wrote.
absl::StatusOr<UniqueFd> OpenWrittenOutput(const std::string& recorded_path);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_BUNDLES_OUTPUT_DIR_H_
