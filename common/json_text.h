// Bounded handling of JSON that comes from users (scene files, material graphs, glTF): nesting
// is limited before the text is parsed, so no recursive walk over a parsed value (copying,
// comparing, printing) can exhaust the stack, and values quoted in error messages are short and
// printed without deep recursion.
#ifndef RENDERNODE_COMMON_JSON_TEXT_H_
#define RENDERNODE_COMMON_JSON_TEXT_H_

#include <string>
#include <string_view>

#include <absl/status/status.h>
#include <nlohmann/json_fwd.hpp>

namespace rendernode {

// Arrays and objects may nest this deep in any JSON the node reads for a job. The deepest
// bundled scene nests 9 levels; shade-tree if/for regions add two levels each.
inline constexpr int kMaxJsonDepth = 128;

// INVALID_ARGUMENT naming `file`, the line and the column when arrays and objects in `text`
// nest deeper than kMaxJsonDepth. Linear in the text, no recursion.
absl::Status CheckJsonDepth(std::string_view text, const std::string& file);

// Checks the depth, then parses. Malformed JSON is INVALID_ARGUMENT naming the file, line and
// column; the message quotes none of the file's content.
absl::Status ParseJsonText(std::string_view text, const std::string& file, nlohmann::json* out);

// A value as it may appear in an error message: at most ~60 characters, control characters
// escaped, containers shown at most 3 levels deep.
std::string ShowJson(const nlohmann::json& value);

// Text from a user's file as it may appear in a message or a log line: at most `max` characters,
// control characters and non-ASCII bytes escaped as \xNN.
std::string Snippet(std::string_view text, size_t max = 40);

}  // namespace rendernode

#endif  // RENDERNODE_COMMON_JSON_TEXT_H_
