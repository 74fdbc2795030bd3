#include "common/json_text.h"

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <nlohmann/json.hpp>

namespace rendernode {
namespace {

constexpr size_t kShowChars = 60;

// 1-based line and column of byte `offset` in `text`.
std::pair<int64_t, int64_t> LineColumn(std::string_view text, size_t offset) {
  int64_t line = 1, column = 1;
  for (size_t i = 0; i < offset && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  return {line, column};
}

void AppendShown(const nlohmann::json& v, int depth, std::string* out) {
  if (out->size() > kShowChars) {
    return;
  }
  if (v.is_array() || v.is_object()) {
    const bool array = v.is_array();
    if (depth >= 3 && !v.empty()) {
      out->append(array ? "[...]" : "{...}");
      return;
    }
    out->push_back(array ? '[' : '{');
    bool first = true;
    for (auto it = v.begin(); it != v.end() && out->size() <= kShowChars; ++it) {
      if (!first) {
        out->push_back(',');
      }
      first = false;
      if (!array) {
        out->append(Snippet(nlohmann::json(it.key()).dump(), kShowChars));
        out->push_back(':');
      }
      AppendShown(*it, depth + 1, out);
    }
    out->push_back(array ? ']' : '}');
    return;
  }
  // Scalars print without recursion; strings are escaped by dump() and cut by Snippet.
  out->append(Snippet(v.dump(), kShowChars));
}

}  // namespace

absl::Status CheckJsonDepth(std::string_view text, const std::string& file) {
  int depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') {
        ++i;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) {
        const auto [line, column] = LineColumn(text, i);
        return absl::InvalidArgumentError(absl::StrCat(file, ": line ", line, ", column ", column,
                                                       ": arrays and objects nest more than ",
                                                       kMaxJsonDepth, " levels deep"));
      }
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return absl::OkStatus();
}

absl::Status ParseJsonText(std::string_view text, const std::string& file, nlohmann::json* out) {
  if (absl::Status s = CheckJsonDepth(text, file); !s.ok()) {
    return s;
  }
  try {
    *out = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    // nlohmann's message ends with "; last read: '<the file's bytes>'": not for clients.
    std::string what = e.what();
    if (const size_t at = what.find("; last read:"); at != std::string::npos) {
      what.resize(at);
    }
    if (const size_t at = what.find("] "); at != std::string::npos) {
      what.erase(0, at + 2);
    }
    return absl::InvalidArgumentError(absl::StrCat(file, ": malformed JSON: ", Snippet(what, 200)));
  } catch (const nlohmann::json::exception& e) {
    // out_of_range for numbers beyond double (found by fuzzing).
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": malformed JSON: ", Snippet(e.what(), 200)));
  }
  return absl::OkStatus();
}

std::string ShowJson(const nlohmann::json& value) {
  std::string s;
  AppendShown(value, 0, &s);
  if (s.size() > kShowChars) {
    s.resize(kShowChars - 3);
    s.append("...");
  }
  return s;
}

std::string Snippet(std::string_view text, size_t max) {
  std::string out;
  for (const char c : text) {
    if (out.size() >= max) {
      out.resize(max > 3 ? max - 3 : 0);
      out.append("...");
      break;
    }
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x20 || u >= 0x7f) {
      out.append(absl::StrFormat("\\x%02x", u));
    } else {
      out.push_back(c);
    }
  }
  return out;
}

}  // namespace rendernode
