#include "renderer/io/file_gate.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <absl/strings/str_cat.h>
#include <sys/stat.h>

#include "common/unique_fd.h"

namespace rendernode::renderer {

absl::Status FileGate::Charge(int64_t bytes,
                              const std::string& what,
                              const std::string& key) const {
  std::lock_guard lock(charged_->mu);
  if (!key.empty() && charged_->keys.contains(key)) {
    return absl::OkStatus();
  }
  const int64_t total = charged_->bytes + bytes;
  if (total > budget()) {
    return absl::ResourceExhaustedError(absl::StrCat(
        what, ": ", bytes >> 20, " MiB more of textures and meshes would take the scene to ",
        total >> 20, " MiB; the job's budget is ", budget() >> 20, " MiB"));
  }
  charged_->bytes = total;
  if (!key.empty()) {
    charged_->keys.insert(key);
  }
  return absl::OkStatus();
}

absl::Status FileGate::Allow(const std::string& path) const {
  return check ? check(path) : absl::OkStatus();
}

absl::StatusOr<std::string> FileGate::Read(const std::string& path) const {
  // O_PATH first: the file is located, not opened, so nothing outside the roots is opened
  // (opening some devices has effects: a tape rewinds, a watchdog starts) and a FIFO cannot
  // block. The check sees where the kernel resolved it; only then is that same inode opened
  // for reading, through the descriptor.
  const UniqueFd located(::open(path.c_str(), O_PATH | O_CLOEXEC));
  if (!located.valid()) {
    return absl::NotFoundError(absl::StrCat("cannot open ", path, ": ", std::strerror(errno)));
  }
  if (check) {
    const std::string opened = OpenedPath(located.get());
    if (opened.empty()) {
      return absl::PermissionDeniedError(absl::StrCat(path, ": cannot tell which file it is"));
    }
    if (absl::Status s = check(opened); !s.ok()) {
      return s;
    }
  }
  struct stat st {};
  if (::fstat(located.get(), &st) != 0 || !S_ISREG(st.st_mode)) {
    return absl::InvalidArgumentError(absl::StrCat(path, " is not a regular file"));
  }
  if (st.st_size > budget()) {
    return absl::ResourceExhaustedError(absl::StrCat(
        path, " has ", st.st_size >> 20, " MiB; the job's budget is ", budget() >> 20, " MiB"));
  }
  const UniqueFd fd(::open(absl::StrCat("/proc/self/fd/", located.get()).c_str(),
                           O_RDONLY | O_CLOEXEC | O_NOCTTY));
  if (!fd.valid()) {
    return absl::NotFoundError(absl::StrCat("cannot open ", path, ": ", std::strerror(errno)));
  }
  std::string bytes(static_cast<size_t>(st.st_size), '\0');
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::read(fd.get(), bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) {
      continue;
    }
    if (n < 0) {
      return absl::UnavailableError(absl::StrCat("cannot read ", path, ": ", std::strerror(errno)));
    }
    if (n == 0) {
      break;  // the file shrank while being read
    }
    done += static_cast<size_t>(n);
  }
  bytes.resize(done);
  return bytes;
}

}  // namespace rendernode::renderer
