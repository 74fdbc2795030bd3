#include "server/logging.h"

#include <spdlog/sinks/stdout_sinks.h>

namespace rendernode::server {
namespace {

std::shared_ptr<spdlog::logger> Make(const char* name) {
  static const auto sink = std::make_shared<spdlog::sinks::stderr_sink_mt>();
  auto logger = std::make_shared<spdlog::logger>(name, sink);
  logger->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ [%n] %v");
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

}  // namespace rendernode::server
