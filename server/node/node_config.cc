#include "server/node/node_config.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>

namespace rendernode::server {

std::string DefaultStateDir() {
  if (const char* xdg = std::getenv("XDG_STATE_HOME"); xdg != nullptr && *xdg != '\0') {
    return (std::filesystem::path(xdg) / "rendernode").string();
  }
  if (const char* home = std::getenv("HOME"); home != nullptr && *home != '\0') {
    return (std::filesystem::path(home) / ".local" / "state" / "rendernode").string();
  }
  return "/tmp/rendernode-" + std::to_string(getuid());
}

}  // namespace rendernode::server
