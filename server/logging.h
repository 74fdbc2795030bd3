// Loggers of the daemon's components (spdlog), writing to standard error.
#ifndef RENDERNODE_SERVER_LOGGING_H_
#define RENDERNODE_SERVER_LOGGING_H_

#include <memory>

#include <spdlog/logger.h>

namespace rendernode::server {

// Job manager and worker; every job line starts with "[job ID]".
std::shared_ptr<spdlog::logger> JobsLog();
// RPC service, start-up and shutdown.
std::shared_ptr<spdlog::logger> ServerLog();

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_LOGGING_H_
