// SHA-256 digests, hex encoded.
#ifndef RENDERNODE_RENDERER_CORE_CONTENT_HASH_H_
#define RENDERNODE_RENDERER_CORE_CONTENT_HASH_H_

#include <string>
#include <string_view>

namespace rendernode::renderer {

std::string Sha256Hex(std::string_view bytes);

// Deterministic name-based GUID (RFC 4122 version-5 layout over SHA-256 of `name`).
std::string NameGuid(std::string_view name);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_CONTENT_HASH_H_
