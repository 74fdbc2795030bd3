// Bearer-token authentication of RPCs. Tokens come from the configuration file; when any are
// configured every RenderNode RPC needs `authorization: Bearer <token>` metadata, compared in
// constant time. A node listening beyond loopback must have tokens (Daemon::Start refuses
// otherwise). Thread-safe (immutable after construction).
#ifndef RENDERNODE_SERVER_API_AUTH_H_
#define RENDERNODE_SERVER_API_AUTH_H_

#include <string>
#include <string_view>
#include <vector>

#include <absl/status/status.h>
#include <grpcpp/server_context.h>

namespace rendernode::server {

class Authenticator {
 public:
  explicit Authenticator(std::vector<std::string> tokens) : tokens_(std::move(tokens)) {}
  bool required() const { return !tokens_.empty(); }
  // UNAUTHENTICATED (naming what is wrong, never the expected token) or OK.
  absl::Status Check(const grpc::ServerContext& context) const;

 private:
  std::vector<std::string> tokens_;
};

// Equal contents, in time that depends only on the lengths.
bool ConstantTimeEquals(std::string_view a, std::string_view b);

// True for 127.0.0.0/8, [::1] and localhost listen addresses (host:port).
bool IsLoopbackListen(const std::string& listen);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_API_AUTH_H_
