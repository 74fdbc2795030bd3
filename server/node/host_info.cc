#include "server/node/host_info.h"

#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <thread>

namespace rendernode::server {
namespace {

int64_t MemInfoBytes(const std::string& key) {
  std::ifstream in("/proc/meminfo");
  std::string name;
  int64_t kib = 0;
  std::string unit;
  while (in >> name >> kib >> unit) {
    if (name == key + ":") {
      return kib * 1024;
    }
  }
  return 0;
}

}  // namespace

std::string HostName() {
  char host[256] = {};
  gethostname(host, sizeof(host) - 1);
  return host;
}

int HardwareCores() {
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

int64_t MemoryTotalBytes() {
  static const int64_t total = MemInfoBytes("MemTotal");  // fixed while the process runs
  return total;
}

int64_t MemoryAvailableBytes() {
  return MemInfoBytes("MemAvailable");
}

int64_t ProcessRssBytes() {
  std::ifstream in("/proc/self/statm");
  int64_t size = 0;
  int64_t resident = 0;
  if (!(in >> size >> resident)) {
    return 0;
  }
  return resident * static_cast<int64_t>(sysconf(_SC_PAGESIZE));
}

std::array<double, 3> LoadAverages() {
  std::array<double, 3> load = {0, 0, 0};
  if (getloadavg(load.data(), 3) != 3) {
    return {0, 0, 0};
  }
  return load;
}

MemoryWatchdog::MemoryWatchdog(int64_t limit_bytes,
                               std::function<int64_t()> rss,
                               std::chrono::microseconds period)
    : limit_(limit_bytes),
      rss_(std::move(rss)),
      period_us_(period.count()),
      baseline_(limit_bytes > 0 ? rss_() : 0) {}

bool MemoryWatchdog::Check() {
  if (limit_ <= 0) {
    return false;
  }
  const int64_t now_us = std::chrono::duration_cast<std::chrono::microseconds>(
                             std::chrono::steady_clock::now().time_since_epoch())
                             .count();
  int64_t last = last_check_us_.load();
  if (now_us - last < period_us_ || !last_check_us_.compare_exchange_strong(last, now_us)) {
    return exceeded_.load();
  }
  const int64_t growth = rss_() - baseline_;
  int64_t peak = peak_growth_.load();
  while (growth > peak && !peak_growth_.compare_exchange_weak(peak, growth)) {
  }
  if (growth > limit_) {
    exceeded_.store(true);
  }
  return exceeded_.load();
}

}  // namespace rendernode::server
