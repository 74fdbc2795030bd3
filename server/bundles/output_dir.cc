#include "server/bundles/output_dir.h"

#include <fcntl.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <vector>

#include <absl/strings/str_cat.h>
#include <sys/stat.h>

#include "common/status_macros.h"

namespace rendernode::server {
namespace fs = std::filesystem;

absl::StatusOr<OutputDirectory> OutputDirectory::Open(
    const std::string& dir, const std::function<absl::Status(const std::string&)>& check) {
  std::error_code ec;
  fs::path existing = fs::absolute(dir, ec).lexically_normal();
  std::vector<std::string> missing;
  struct stat st {};
  while (::lstat(existing.c_str(), &st) != 0 && existing.has_relative_path()) {
    missing.insert(missing.begin(), existing.filename().string());
    existing = existing.parent_path();
  }
  UniqueFd fd(::open(existing.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (!fd.valid()) {
    return absl::FailedPreconditionError(
        absl::StrCat("output_dir ", dir, ": ", existing.string(),
                     " is not a directory we can open: ", std::strerror(errno)));
  }
  if (!missing.empty()) {
    fs::path would_be = OpenedPath(fd.get());
    for (const std::string& c : missing) {
      would_be /= c;
    }
    RN_RETURN_IF_ERROR(check(would_be.string()));
  }
  for (const std::string& component : missing) {
    if (::mkdirat(fd.get(), component.c_str(), 0755) != 0 && errno != EEXIST) {
      return absl::UnavailableError(
          absl::StrCat("cannot create output_dir ", dir, ": ", std::strerror(errno)));
    }
    UniqueFd next(
        ::openat(fd.get(), component.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC));
    if (!next.valid()) {
      return absl::PermissionDeniedError(absl::StrCat(
          "output_dir ", dir, ": ", component, " changed while it was created (a symlink?)"));
    }
    fd = std::move(next);
  }
  OutputDirectory out;
  out.real_path_ = OpenedPath(fd.get());
  if (out.real_path_.empty()) {
    return absl::UnavailableError(absl::StrCat("output_dir ", dir, " vanished"));
  }
  RN_RETURN_IF_ERROR(check(out.real_path_));
  out.fd_ = std::move(fd);
  return out;
}

std::string OutputDirectory::WritePath(const std::string& name) const {
  return absl::StrCat("/proc/self/fd/", fd_.get(), "/", name);
}

std::string OutputDirectory::RealPath(const std::string& name) const {
  return (fs::path(real_path_) / name).string();
}

absl::StatusOr<UniqueFd> OpenWrittenOutput(const std::string& recorded_path) {
  UniqueFd fd(::open(recorded_path.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC));
  if (!fd.valid()) {
    if (errno == ELOOP) {
      return absl::PermissionDeniedError(
          absl::StrCat("output file ", recorded_path, " was replaced by a symlink"));
    }
    return absl::DataLossError(absl::StrCat("output file ", recorded_path, " is missing"));
  }
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0 || !S_ISREG(st.st_mode)) {
    return absl::PermissionDeniedError(
        absl::StrCat("output file ", recorded_path, " is not a regular file"));
  }
  if (OpenedPath(fd.get()) != recorded_path) {
    return absl::PermissionDeniedError(absl::StrCat(
        "output file ", recorded_path, " is not the file this node wrote (its directory moved)"));
  }
  return fd;
}

}  // namespace rendernode::server
