#include "server/app/config_file.h"

#include <charconv>
#include <fstream>
#include <sstream>

#include <absl/strings/str_cat.h>
#include <toml++/toml.h>

#include "common/status_macros.h"

namespace rendernode::server {
namespace {

absl::Status Error(const std::string& path, const std::string& key, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(path, ": ", key, ": ", what));
}

absl::Status ReadString(const toml::table& t,
                        const std::string& key,
                        const std::string& path,
                        const std::string& prefix,
                        std::string* out) {
  const toml::node* node = t.get(key);
  if (node == nullptr)
    return absl::OkStatus();
  if (const auto* v = node->as_string()) {
    *out = v->get();
    return absl::OkStatus();
  }
  return Error(path, prefix + key, "expected a string");
}

absl::Status ReadBool(const toml::table& t,
                      const std::string& key,
                      const std::string& path,
                      const std::string& prefix,
                      bool* out) {
  const toml::node* node = t.get(key);
  if (node == nullptr)
    return absl::OkStatus();
  if (const auto* v = node->as_boolean()) {
    *out = v->get();
    return absl::OkStatus();
  }
  return Error(path, prefix + key, "expected true or false");
}

template <typename Int>
absl::Status ReadInt(const toml::table& t,
                     const std::string& key,
                     const std::string& path,
                     const std::string& prefix,
                     long long lo,
                     long long hi,
                     Int* out) {
  const toml::node* node = t.get(key);
  if (node == nullptr)
    return absl::OkStatus();
  const auto* v = node->as_integer();
  if (v == nullptr) {
    return Error(path, prefix + key, "expected an integer");
  }
  const long long value = v->get();
  if (value < lo || value > hi) {
    return Error(path, prefix + key,
                 absl::StrCat("value ", value, " is outside [", lo, ", ", hi, "]"));
  }
  *out = static_cast<Int>(value);
  return absl::OkStatus();
}

absl::Status CheckKeys(const toml::table& t,
                       std::initializer_list<std::string_view> known,
                       const std::string& path,
                       const std::string& prefix) {
  for (const auto& [key, value] : t) {
    bool ok = false;
    for (std::string_view k : known)
      ok = ok || key.str() == k;
    if (!ok) {
      return Error(path, prefix + std::string(key.str()), "unknown key");
    }
  }
  return absl::OkStatus();
}

// The [limits] table.
absl::Status ReadLimitsSection(const toml::table& table, const std::string& path, NodeConfig* c) {
  const toml::table* limits = &table;
  Limits& l = c->limits;
  const std::string p = "limits.";
  if (absl::Status s =
          CheckKeys(*limits,
                    {"max_width", "max_height", "max_pixels", "max_samples_per_pixel", "max_depth",
                     "max_frames_per_job", "max_queue_length", "max_job_memory_mb", "max_bundle_mb",
                     "max_bundles_total_mb", "max_frame_crashes"},
                    path, p);
      !s.ok()) {
    return s;
  }
  for (absl::Status s :
       {ReadInt(*limits, "max_width", path, p, 1, 1 << 20, &l.max_width),
        ReadInt(*limits, "max_height", path, p, 1, 1 << 20, &l.max_height),
        ReadInt(*limits, "max_pixels", path, p, 1, 1LL << 40, &l.max_pixels),
        ReadInt(*limits, "max_samples_per_pixel", path, p, 1, 1 << 24, &l.max_samples_per_pixel),
        ReadInt(*limits, "max_depth", path, p, 1, 1 << 16, &l.max_depth),
        ReadInt(*limits, "max_frames_per_job", path, p, 1, 1 << 24, &l.max_frames_per_job),
        ReadInt(*limits, "max_queue_length", path, p, 1, 1 << 24, &l.max_queue_length),
        ReadInt(*limits, "max_job_memory_mb", path, p, 0, 1LL << 30, &l.max_job_memory_mb),
        ReadInt(*limits, "max_bundle_mb", path, p, 1, 1LL << 30, &l.max_bundle_mb),
        ReadInt(*limits, "max_bundles_total_mb", path, p, 0, 1LL << 30, &l.max_bundles_total_mb),
        ReadInt(*limits, "max_frame_crashes", path, p, 0, 1000, &l.max_frame_crashes)}) {
    if (!s.ok())
      return s;
  }
  return absl::OkStatus();
}

// The [checkpoint] table.
absl::Status ReadCheckpointSection(const toml::table& table,
                                   const std::string& path,
                                   NodeConfig* c) {
  const toml::table* checkpoint = &table;
  const std::string p = "checkpoint.";
  if (absl::Status s =
          CheckKeys(*checkpoint, {"samples_per_pass", "pass_seconds", "interval_seconds"}, path, p);
      !s.ok()) {
    return s;
  }
  for (absl::Status s : {ReadInt(*checkpoint, "samples_per_pass", path, p, 1, 1 << 24,
                                 &c->checkpoint.samples_per_pass),
                         ReadInt(*checkpoint, "interval_seconds", path, p, 0, 1 << 24,
                                 &c->checkpoint.interval_seconds)}) {
    if (!s.ok())
      return s;
  }
  if (const toml::node* seconds = checkpoint->get("pass_seconds")) {
    const std::optional<double> v = seconds->value<double>();
    if (!v || !(*v >= 0 && *v <= 3600)) {
      return Error(path, "checkpoint.pass_seconds", "expected a number of seconds in [0, 3600]");
    }
    c->checkpoint.pass_seconds = *v;
  }
  return absl::OkStatus();
}

// The [idle] table.
absl::Status ReadIdleSection(const toml::table& table, const std::string& path, NodeConfig* c) {
  const std::string p = "idle.";
  RN_RETURN_IF_ERROR(CheckKeys(table,
                               {"enabled", "threads", "tau", "min_idle_seconds",
                                "frames_per_choice", "reference_factor", "skip_losing_after"},
                               path, p));
  IdleConfig& i = c->idle;
  long long min_idle = static_cast<long long>(i.min_idle_seconds);
  for (absl::Status s :
       {ReadBool(table, "enabled", path, p, &i.enabled),
        ReadInt(table, "threads", path, p, 0, 1024, &i.threads),
        ReadInt(table, "min_idle_seconds", path, p, 0, 86400, &min_idle),
        ReadInt(table, "frames_per_choice", path, p, 1, 1000, &i.frames_per_choice),
        ReadInt(table, "reference_factor", path, p, 2, 64, &i.reference_factor),
        ReadInt(table, "skip_losing_after", path, p, 0, 100000, &i.skip_losing_after)}) {
    RN_RETURN_IF_ERROR(s);
  }
  i.min_idle_seconds = static_cast<double>(min_idle);
  if (const toml::node* tau = table.get("tau")) {
    const std::optional<double> v = tau->value<double>();
    if (!v || !(*v > 0 && *v < 10)) {
      return Error(path, "idle.tau", "expected a number in (0, 10)");
    }
    i.tau = *v;
  }
  return absl::OkStatus();
}

// The [metrics] table.
absl::Status ReadMetricsSection(const toml::table& table, const std::string& path, NodeConfig* c) {
  const toml::table* metrics = &table;
  if (absl::Status s = CheckKeys(*metrics, {"listen"}, path, "metrics."); !s.ok()) {
    return s;
  }
  if (absl::Status s = ReadString(*metrics, "listen", path, "metrics.", &c->metrics_listen);
      !s.ok()) {
    return s;
  }
  return absl::OkStatus();
}

// The [paths] table.
absl::Status ReadPathsSection(const toml::table& table, const std::string& path, NodeConfig* c) {
  const toml::table* paths = &table;
  if (absl::Status s = CheckKeys(*paths, {"roots"}, path, "paths."); !s.ok()) {
    return s;
  }
  if (const toml::node* roots = paths->get("roots")) {
    const toml::array* list = roots->as_array();
    if (list == nullptr) {
      return Error(path, "paths.roots", "expected an array of strings");
    }
    c->roots.clear();
    for (const toml::node& r : *list) {
      const auto* v = r.as_string();
      if (v == nullptr || v->get().empty() || v->get()[0] != '/') {
        return Error(path, "paths.roots", "every root must be an absolute directory path");
      }
      c->roots.push_back(v->get());
    }
  }
  return absl::OkStatus();
}

// The [security] table.
absl::Status ReadSecuritySection(const toml::table& table, const std::string& path, NodeConfig* c) {
  const toml::table* security = &table;
  if (absl::Status s = CheckKeys(*security, {"tokens", "tls_cert", "tls_key", "tls_client_ca"},
                                 path, "security.");
      !s.ok()) {
    return s;
  }
  for (absl::Status s :
       {ReadString(*security, "tls_cert", path, "security.", &c->tls_cert),
        ReadString(*security, "tls_key", path, "security.", &c->tls_key),
        ReadString(*security, "tls_client_ca", path, "security.", &c->tls_client_ca)}) {
    if (!s.ok())
      return s;
  }
  if (c->tls_cert.empty() != c->tls_key.empty()) {
    return Error(path, c->tls_cert.empty() ? "security.tls_cert" : "security.tls_key",
                 "tls_cert and tls_key go together");
  }
  if (!c->tls_client_ca.empty() && c->tls_cert.empty()) {
    return Error(path, "security.tls_client_ca", "mutual TLS needs tls_cert and tls_key too");
  }
  if (const toml::node* tokens = security->get("tokens")) {
    const toml::array* list = tokens->as_array();
    if (list == nullptr) {
      return Error(path, "security.tokens", "expected an array of strings");
    }
    c->auth_tokens.clear();
    for (const toml::node& t : *list) {
      const auto* v = t.as_string();
      if (v == nullptr || v->get().size() < 16) {
        return Error(path, "security.tokens", "every token must be a string of 16+ characters");
      }
      c->auth_tokens.push_back(v->get());
    }
  }
  return absl::OkStatus();
}

using SectionReader = absl::Status (*)(const toml::table&, const std::string&, NodeConfig*);

}  // namespace

absl::Status ApplyConfigText(const std::string& text, const std::string& path, NodeConfig* c) {
  toml::table root;
  try {
    root = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ":", e.source().begin.line, ":",
                                                   e.source().begin.column, ": ",
                                                   std::string(e.description())));
  }
  if (absl::Status s = CheckKeys(
          root,
          {"listen", "state_dir", "threads", "async_bvh_rebuild", "shutdown_grace_seconds",
           "limits", "checkpoint", "security", "paths", "metrics", "idle"},
          path, "");
      !s.ok()) {
    return s;
  }
  for (absl::Status s :
       {ReadString(root, "listen", path, "", &c->listen),
        ReadString(root, "state_dir", path, "", &c->state_dir),
        ReadInt(root, "threads", path, "", 0, 1024, &c->render_threads),
        ReadBool(root, "async_bvh_rebuild", path, "", &c->async_bvh_rebuild),
        ReadInt(root, "shutdown_grace_seconds", path, "", 0, 3600, &c->shutdown_grace_seconds)}) {
    if (!s.ok())
      return s;
  }
  const std::pair<const char*, SectionReader> sections[] = {
      {"limits", ReadLimitsSection},   {"checkpoint", ReadCheckpointSection},
      {"metrics", ReadMetricsSection}, {"idle", ReadIdleSection},
      {"paths", ReadPathsSection},     {"security", ReadSecuritySection}};
  for (const auto& [name, read] : sections) {
    if (const toml::node* node = root.get(name)) {
      const toml::table* table = node->as_table();
      if (table == nullptr) {
        return Error(path, name, "expected a table");
      }
      RN_RETURN_IF_ERROR(read(*table, path, c));
    }
  }
  return absl::OkStatus();
}

absl::Status ApplyConfigFile(const std::string& path, NodeConfig* config) {
  std::ifstream in(path);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("configuration file not found: ", path));
  }
  std::ostringstream text;
  text << in.rdbuf();
  return ApplyConfigText(text.str(), path, config);
}

absl::Status ApplyEnvironment(const std::function<const char*(const char*)>& getenv,
                              NodeConfig* config) {
  if (const char* v = getenv("RENDERNODE_LISTEN"); v != nullptr && *v != '\0') {
    config->listen = v;
  }
  if (const char* v = getenv("RENDERNODE_STATE_DIR"); v != nullptr && *v != '\0') {
    config->state_dir = v;
  }
  if (const char* v = getenv("RENDERNODE_THREADS"); v != nullptr && *v != '\0') {
    int threads = -1;
    const char* end = v + std::char_traits<char>::length(v);
    const auto [ptr, ec] = std::from_chars(v, end, threads);
    if (ec != std::errc() || ptr != end || threads < 0 || threads > 1024) {
      return absl::InvalidArgumentError(
          absl::StrCat("RENDERNODE_THREADS: expected an integer in [0, 1024], got \"", v, "\""));
    }
    config->render_threads = threads;
  }
  return absl::OkStatus();
}

}  // namespace rendernode::server
