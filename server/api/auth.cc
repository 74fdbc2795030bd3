#include "server/api/auth.h"

#include <algorithm>
#include <cctype>

namespace rendernode::server {

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) {
    return false;
  }
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  }
  return diff == 0;
}

absl::Status Authenticator::Check(const grpc::ServerContext& context) const {
  if (tokens_.empty()) {
    return absl::OkStatus();
  }
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return absl::UnauthenticatedError("this node requires a bearer token (authorization metadata)");
  }
  const std::string_view value(it->second.data(), it->second.size());
  // The scheme is case-insensitive (RFC 7235 section 2.1); one or more spaces follow it.
  constexpr std::string_view kScheme = "bearer";
  const bool bearer = value.size() > kScheme.size() && value[kScheme.size()] == ' ' &&
                      std::equal(kScheme.begin(), kScheme.end(), value.begin(), [](char a, char b) {
                        return a == std::tolower(static_cast<unsigned char>(b));
                      });
  if (!bearer) {
    return absl::UnauthenticatedError("authorization metadata must be \"Bearer <token>\"");
  }
  std::string_view token = value.substr(kScheme.size());
  while (!token.empty() && token.front() == ' ') {
    token.remove_prefix(1);
  }
  bool ok = false;
  for (const std::string& t : tokens_) {
    ok |= ConstantTimeEquals(token, t);  // check every token: no early exit
  }
  return ok ? absl::OkStatus() : absl::UnauthenticatedError("the bearer token is not accepted");
}

bool IsLoopbackListen(const std::string& listen) {
  std::string host = listen;
  if (!host.empty() && host.front() == '[') {
    host = host.substr(1, host.find(']') - 1);
  } else if (const size_t colon = host.rfind(':'); colon != std::string::npos) {
    host = host.substr(0, colon);
  }
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

}  // namespace rendernode::server
