#include "server/node/logging.h"

#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/base_sink.h>
#include <spdlog/sinks/stdout_sinks.h>

namespace rendernode::server {
namespace {

// The message with control characters escaped (\n, \r, \t, \xNN): a scene path or a job name
// holding a newline must not forge a log line.
class EscapedMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg,
              const std::tm&,
              spdlog::memory_buf_t& dest) override {
    static constexpr char kHex[] = "0123456789abcdef";
    for (const char c : std::string_view(msg.payload.data(), msg.payload.size())) {
      const auto u = static_cast<unsigned char>(c);
      if (u >= 0x20 && u != 0x7f) {
        dest.push_back(c);
        continue;
      }
      const char* named = c == '\n' ? "\\n" : c == '\r' ? "\\r" : c == '\t' ? "\\t" : nullptr;
      if (named != nullptr) {
        dest.append(named, named + 2);
      } else {
        const char hex[4] = {'\\', 'x', kHex[u >> 4], kHex[u & 15]};
        dest.append(hex, hex + 4);
      }
    }
  }
  std::unique_ptr<custom_flag_formatter> clone() const override {
    return std::make_unique<EscapedMessage>();
  }
};

// `pattern` with %* for the escaped message.
std::unique_ptr<spdlog::formatter> Formatter(const std::string& pattern) {
  auto formatter = std::make_unique<spdlog::pattern_formatter>();
  formatter->add_flag<EscapedMessage>('*').set_pattern(pattern);
  return formatter;
}

std::shared_ptr<spdlog::logger> Make(const char* name) {
  static const auto sink = std::make_shared<spdlog::sinks::stderr_sink_mt>();
  auto logger = std::make_shared<spdlog::logger>(name, sink);
  logger->set_formatter(Formatter("%Y-%m-%dT%H:%M:%S.%e %^%l%$ [%n] %*"));
  logger->flush_on(spdlog::level::info);
  return logger;
}

}  // namespace

std::shared_ptr<spdlog::logger> JobsLog() {
  static const auto logger = Make("jobs");
  return logger;
}

std::shared_ptr<spdlog::logger> ServerLog() {
  static const auto logger = Make("server");
  return logger;
}

namespace {

// Routes job lines to per-job files, by the "[job ID]" prefix of the message.
class JobFileSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  JobFileSink(std::string dir, uint64_t cap) : dir_(std::move(dir)), cap_(cap) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    const std::string_view payload(msg.payload.data(), msg.payload.size());
    constexpr std::string_view kPrefix = "[job ";
    if (payload.substr(0, kPrefix.size()) != kPrefix)
      return;
    const size_t end = payload.find(']');
    if (end == std::string_view::npos)
      return;
    const std::string id(payload.substr(kPrefix.size(), end - kPrefix.size()));
    if (id.empty() || id.find('/') != std::string::npos)
      return;
    if (truncated_.contains(id))
      return;
    const std::string path = JobLogPath(dir_, id);
    std::error_code ec;
    const uint64_t size =
        std::filesystem::exists(path, ec) ? std::filesystem::file_size(path, ec) : 0;
    spdlog::memory_buf_t line;
    formatter_->format(msg, line);
    std::ofstream out(path, std::ios::app | std::ios::binary);
    if (size + line.size() > cap_) {
      out << "[log truncated: it reached the " << cap_ << "-byte cap]\n";
      truncated_.insert(id);
      return;
    }
    out.write(line.data(), static_cast<std::streamsize>(line.size()));
  }
  void flush_() override {}

 private:
  std::string dir_;
  uint64_t cap_;
  std::set<std::string> truncated_;
};

}  // namespace

std::string JobLogPath(const std::string& dir, const std::string& job_id) {
  return (std::filesystem::path(dir) / (job_id + ".log")).string();
}

void AttachJobLogFiles(const std::string& dir, uint64_t cap_bytes) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  auto sink = std::make_shared<JobFileSink>(dir, cap_bytes);
  sink->set_formatter(Formatter("%Y-%m-%dT%H:%M:%S.%e %l %*"));
  JobsLog()->sinks().push_back(std::move(sink));
}

}  // namespace rendernode::server
