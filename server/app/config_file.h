// Layered configuration of rendernoded: defaults, then a TOML file, then the environment, then
// command-line flags (applied by main). Unknown keys and wrong types are INVALID_ARGUMENT errors
// naming the file, the key and the value. Every key is documented with its default in
// deploy/rendernoded.example.toml.
#ifndef RENDERNODE_SERVER_APP_CONFIG_FILE_H_
#define RENDERNODE_SERVER_APP_CONFIG_FILE_H_

#include <functional>
#include <string>

#include <absl/status/status.h>

#include "server/node/node_config.h"

namespace rendernode::server {

// Applies the file's settings over `config`. NOT_FOUND if the file is missing.
absl::Status ApplyConfigFile(const std::string& path, NodeConfig* config);
// Applies the TOML text (for tests); `path` is only used in messages.
absl::Status ApplyConfigText(const std::string& text, const std::string& path, NodeConfig* config);

// Applies RENDERNODE_LISTEN, RENDERNODE_STATE_DIR and RENDERNODE_THREADS when set. `getenv`
// is injectable for tests.
absl::Status ApplyEnvironment(const std::function<const char*(const char*)>& getenv,
                              NodeConfig* config);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_APP_CONFIG_FILE_H_
