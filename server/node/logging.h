// Loggers of the daemon's components (spdlog), writing to standard error.
#ifndef RENDERNODE_SERVER_NODE_LOGGING_H_
#define RENDERNODE_SERVER_NODE_LOGGING_H_

#include <cstdint>
#include <memory>
#include <string>

#include <spdlog/logger.h>

namespace rendernode::server {

// Job manager and worker; every job line starts with "[job ID]".
std::shared_ptr<spdlog::logger> JobsLog();
// RPC service, start-up and shutdown.
std::shared_ptr<spdlog::logger> ServerLog();

// Also writes every "[job ID] ..." line of JobsLog() to <dir>/<ID>.log, each file capped at
// `cap_bytes` (a last line says so when the cap is reached). Call once per process.
void AttachJobLogFiles(const std::string& dir, uint64_t cap_bytes);

// The log file of a job under `dir`.
std::string JobLogPath(const std::string& dir, const std::string& job_id);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_NODE_LOGGING_H_
