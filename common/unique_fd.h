// A file descriptor owned by one object, and the path the kernel resolved it to. Used wherever a
// file of a job is checked: the check is asked about the opened file, not about its name.
#ifndef RENDERNODE_COMMON_UNIQUE_FD_H_
#define RENDERNODE_COMMON_UNIQUE_FD_H_

#include <unistd.h>

#include <string>
#include <utility>

namespace rendernode {

class UniqueFd {
 public:
  UniqueFd() = default;
  explicit UniqueFd(int fd) : fd_(fd) {}
  ~UniqueFd() { Reset(); }
  UniqueFd(UniqueFd&& other) noexcept : fd_(std::exchange(other.fd_, -1)) {}
  UniqueFd& operator=(UniqueFd&& other) noexcept {
    if (this != &other) {
      Reset();
      fd_ = std::exchange(other.fd_, -1);
    }
    return *this;
  }
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;

  int get() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  void Reset() {
    if (fd_ >= 0) {
      ::close(fd_);
    }
    fd_ = -1;
  }

 private:
  int fd_ = -1;
};

// The absolute path of the file `fd` refers to (symlinks and `..` resolved when it was opened),
// read from /proc/self/fd; empty if it cannot be told (or the file was deleted).
inline std::string OpenedPath(int fd) {
  const std::string link = "/proc/self/fd/" + std::to_string(fd);
  char buffer[4096];
  const ssize_t n = ::readlink(link.c_str(), buffer, sizeof(buffer));
  if (n <= 0 || static_cast<size_t>(n) >= sizeof(buffer)) {
    return {};
  }
  std::string path(buffer, static_cast<size_t>(n));
  if (path.size() > 10 && path.compare(path.size() - 10, 10, " (deleted)") == 0) {
    return {};
  }
  return path;
}

}  // namespace rendernode

#endif  // RENDERNODE_COMMON_UNIQUE_FD_H_
