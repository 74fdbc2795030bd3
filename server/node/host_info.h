// What the machine and this process are using, read from /proc (Linux).
#ifndef RENDERNODE_SERVER_NODE_HOST_INFO_H_
#define RENDERNODE_SERVER_NODE_HOST_INFO_H_

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <limits>
#include <string>

namespace rendernode::server {

std::string HostName();
int HardwareCores();
int64_t MemoryTotalBytes();
int64_t MemoryAvailableBytes();
// Resident set size of this process; 0 if unknown.
int64_t ProcessRssBytes();
// 1, 5 and 15 minute load averages; zeros if unknown.
std::array<double, 3> LoadAverages();

// Watches a process's memory growth against a limit. Check() is cheap to call often from any
// thread: it samples at most every `period` and reports whether the growth since construction
// has ever exceeded the limit (a limit <= 0 is never exceeded).
class MemoryWatchdog {
 public:
  explicit MemoryWatchdog(int64_t limit_bytes,
                          std::function<int64_t()> rss = ProcessRssBytes,
                          std::chrono::microseconds period = std::chrono::milliseconds(20));
  bool Check();
  bool exceeded() const { return exceeded_.load(); }
  int64_t peak_growth() const { return peak_growth_.load(); }
  int64_t limit() const { return limit_; }

 private:
  const int64_t limit_;
  const std::function<int64_t()> rss_;
  const int64_t period_us_;
  const int64_t baseline_;
  std::atomic<int64_t> last_check_us_{std::numeric_limits<int64_t>::min() / 2};
  std::atomic<int64_t> peak_growth_{0};
  std::atomic<bool> exceeded_{false};
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_NODE_HOST_INFO_H_
