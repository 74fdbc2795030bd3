#include "server/jobs/job_validator.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <spdlog/spdlog.h>

#include "common/status_macros.h"
#include "renderer/frame/frame_memory.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/io/file_gate.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/jobs/frame_pipeline.h"
#include "server/node/logging.h"

namespace rendernode::server {
namespace fs = std::filesystem;
namespace {

// Free text in a request: bounded, without NUL bytes or control characters.
constexpr size_t kMaxNameBytes = 256;
constexpr size_t kMaxPathBytes = 4096;
constexpr size_t kMaxPathComponentBytes = 255;  // NAME_MAX of Linux file systems

absl::Status CheckPathText(const std::string& path, const char* field) {
  if (path.find('\0') != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(field, " contains a NUL byte"));
  }
  if (path.size() > kMaxPathBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " has ", path.size(), " bytes (at most ", kMaxPathBytes, ")"));
  }
  for (const auto& component : fs::path(path)) {
    if (component.native().size() > kMaxPathComponentBytes) {
      return absl::InvalidArgumentError(absl::StrCat(field, " has a component of ",
                                                     component.native().size(), " bytes (at most ",
                                                     kMaxPathComponentBytes, ")"));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckName(const std::string& name, const char* field) {
  if (name.size() > kMaxNameBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " has ", name.size(), " bytes (at most ", kMaxNameBytes, ")"));
  }
  for (const char c : name) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError(
          absl::StrCat(field, " contains a control character (\\x",
                       absl::Hex(static_cast<unsigned char>(c), absl::kZeroPad2), ")"));
    }
  }
  return absl::OkStatus();
}

std::string ReplaceAll(std::string text, const std::string& from, const std::string& to) {
  for (size_t at = text.find(from); !from.empty() && at != std::string::npos;
       at = text.find(from, at + to.size())) {
    text.replace(at, from.size(), to);
  }
  return text;
}

// True if `dir` exists as a writable directory or could be created under a writable ancestor.
bool CanCreateDirectory(const fs::path& dir) {
  std::error_code ec;
  fs::path p = dir;
  while (!p.empty() && !fs::exists(p, ec)) {
    p = p.parent_path();
  }
  return !p.empty() && fs::is_directory(p, ec) && access(p.c_str(), W_OK) == 0;
}

}  // namespace

absl::StatusOr<std::string> JobValidator::ScenePathOf(const JobRequest& r) const {
  std::string requested_path = r.scene_path;
  if (!r.bundle_id.empty()) {
    if (!r.scene_path.empty()) {
      return absl::InvalidArgumentError("give either scene_path or bundle_id, not both");
    }
    RN_ASSIGN_OR_RETURN(const BundleInfo bundle, bundles_.Find(r.bundle_id));
    requested_path = bundle.scene_path;
  }
  if (requested_path.empty()) {
    return absl::InvalidArgumentError("scene_path (or bundle_id) is required");
  }
  RN_RETURN_IF_ERROR(CheckPathText(requested_path, "scene_path"));
  RN_RETURN_IF_ERROR(CheckName(r.name, "name"));
  std::error_code ec;
  return fs::absolute(requested_path, ec).lexically_normal().string();
}

absl::Status JobValidator::CheckFrameSettings(const db::JobRecord& job) const {
  const Limits& limits = config_.limits;
  if (job.width < 1 || job.height < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("resolution ", job.width, "x", job.height, " must be at least 1x1"));
  }
  if (job.samples_per_pixel < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("samples_per_pixel must be at least 1, got ", job.samples_per_pixel));
  }
  if (job.max_depth < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_depth must be at least 1, got ", job.max_depth));
  }
  if (job.frame_start < -kMaxFrameNumber || job.frame_end > kMaxFrameNumber) {
    return absl::InvalidArgumentError(absl::StrCat("frame range ", job.frame_start, "-",
                                                   job.frame_end, " is outside [", -kMaxFrameNumber,
                                                   ", ", kMaxFrameNumber, "]"));
  }
  if (job.frame_end < job.frame_start) {
    return absl::InvalidArgumentError(absl::StrCat("frame range ", job.frame_start, "-",
                                                   job.frame_end, " is empty (end before start)"));
  }
  if (job.width > limits.max_width || job.height > limits.max_height ||
      static_cast<long long>(job.width) * job.height > limits.max_pixels) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "resolution ", job.width, "x", job.height, " exceeds this node's limit of ",
        limits.max_width, "x", limits.max_height, " (", limits.max_pixels, " pixels)"));
  }
  if (job.samples_per_pixel > limits.max_samples_per_pixel) {
    return absl::ResourceExhaustedError(absl::StrCat("samples_per_pixel ", job.samples_per_pixel,
                                                     " exceeds this node's limit of ",
                                                     limits.max_samples_per_pixel));
  }
  if (job.max_depth > limits.max_depth) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "max_depth ", job.max_depth, " exceeds this node's limit of ", limits.max_depth));
  }
  const long long frames = static_cast<long long>(job.frame_end) - job.frame_start + 1;
  if (frames > limits.max_frames_per_job) {
    return absl::ResourceExhaustedError(
        absl::StrCat("frame range ", job.frame_start, "-", job.frame_end, " has ", frames,
                     " frames; this node's limit is ", limits.max_frames_per_job, " per job"));
  }
  return absl::OkStatus();
}

absl::Status JobValidator::CheckMemory(const JobRequest& r,
                                       const renderer::Scene& scene,
                                       db::JobRecord* job) const {
  if (r.memory_limit_bytes > frame_memory_limit_) {
    return absl::ResourceExhaustedError(absl::StrCat("memory_limit_mb ", r.memory_limit_bytes >> 20,
                                                     " exceeds this node's per-frame limit of ",
                                                     frame_memory_limit_ >> 20, " MiB"));
  }
  job->memory_limit_bytes = r.memory_limit_bytes;
  const renderer::RenderSettings settings = SettingsFor(*job, scene.settings);
  const int64_t needed =
      renderer::EstimateFrameMemory(scene, settings) + renderer::SceneMemory(scene);
  const int64_t limit = r.memory_limit_bytes > 0 ? r.memory_limit_bytes : frame_memory_limit_;
  if (needed > limit) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "a ", job->width, "x", job->height, " frame of ", job->scene_path, " needs about ",
        needed >> 20, " MiB (frame buffers, geometry, textures); the limit is ", limit >> 20,
        " MiB"));
  }
  return absl::OkStatus();
}

absl::Status JobValidator::CheckTechniques(const JobRequest& r,
                                           const renderer::Scene& scene,
                                           db::JobRecord* job) const {
  constexpr size_t kMaxOverrides = 4096;
  if (r.technique_overrides.size() > kMaxOverrides) {
    return absl::InvalidArgumentError(absl::StrCat(
        r.technique_overrides.size(), " technique overrides; at most ", kMaxOverrides));
  }
  for (const auto& [object, technique] : r.technique_overrides) {
    RN_RETURN_IF_ERROR(CheckName(object, "technique override object"));  // no line breaks
    if (object.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("technique override \"=", technique, "\" names no object"));
    }
  }
  job->technique = r.technique.empty() ? scene.settings.technique : r.technique;
  job->technique_overrides = EncodeTechniqueOverrides(r.technique_overrides);
  // The plan the frames will make: unknown techniques and objects, and materials a technique
  // cannot render, are refused now, naming the object.
  const renderer::RenderSettings settings = SettingsFor(*job, scene.settings);
  renderer::AutoContext context;
  context.frame = job->frame_start;
  return renderer::PlanTechniques(scene, settings, renderer::TechniqueRegistry::BuiltIn(), context)
      .status();
}

absl::Status JobValidator::CheckRegion(const JobRequest& r, db::JobRecord* job) const {
  if (!r.region) {
    return absl::OkStatus();
  }
  const renderer::TileRect& g = *r.region;
  if (g.empty() || g.x0 < 0 || g.y0 < 0 || g.x1 > job->width || g.y1 > job->height) {
    return absl::InvalidArgumentError(absl::StrCat("region [", g.x0, ", ", g.x1, ") x [", g.y0,
                                                   ", ", g.y1, ") is empty or outside the ",
                                                   job->width, "x", job->height, " frame"));
  }
  job->region_x0 = g.x0;
  job->region_y0 = g.y0;
  job->region_x1 = g.x1;
  job->region_y1 = g.y1;
  return absl::OkStatus();
}

absl::Status JobValidator::CheckOutputDir(const JobRequest& r, db::JobRecord* job) const {
  if (r.output_dir.empty()) {
    return absl::OkStatus();
  }
  std::error_code ec;
  const fs::path out = fs::absolute(r.output_dir, ec).lexically_normal();
  RN_RETURN_IF_ERROR(CheckPathText(out.string(), "output_dir"));
  RN_RETURN_IF_ERROR(policy_.CheckOutputDir(out.string(), ""));
  if (!CanCreateDirectory(out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("output_dir ", out.string(), " is not a writable directory"));
  }
  job->output_dir = out.string();
  return absl::OkStatus();
}

absl::Status JobValidator::Validate(const JobRequest& r, db::JobRecord* job) const {
  RN_ASSIGN_OR_RETURN(const std::string scene_path, ScenePathOf(r));
  if (r.memory_limit_bytes < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("memory_limit_mb must not be negative, got ", r.memory_limit_bytes >> 20));
  }
  const int64_t budget = r.memory_limit_bytes > 0
                             ? std::min(r.memory_limit_bytes, frame_memory_limit_)
                             : frame_memory_limit_;
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, LoadAllowedScene(scene_path, budget));
  const renderer::RenderSettings& d = scene.settings;
  auto pick = [](int requested, int fallback) { return requested != 0 ? requested : fallback; };
  job->width = pick(r.width, d.width);
  job->height = pick(r.height, d.height);
  job->samples_per_pixel = pick(r.samples_per_pixel, d.samples_per_pixel);
  job->max_depth = pick(r.max_depth, d.max_depth);
  const bool scene_frames = r.frame_start == 0 && r.frame_end == 0;
  job->frame_start = scene_frames ? d.frame_start : r.frame_start;
  job->frame_end = scene_frames ? d.frame_end : r.frame_end;
  RN_RETURN_IF_ERROR(CheckFrameSettings(*job));
  job->scene_path = scene_path;
  job->scene_hash = scene.content_hash;
  job->seed = r.seed.value_or(d.seed);
  job->filter = std::string(renderer::PixelFilterName(r.filter.value_or(d.filter)));
  if (r.name.empty()) {
    // The scene's own name becomes the job's: bounded like a requested one (listings carry it).
    RN_RETURN_IF_ERROR(CheckName(scene.name, "the scene's name"));
  }
  job->name = r.name.empty() ? scene.name : r.name;
  job->subdivision = std::string(renderer::SubdivisionName(r.subdivision));
  if (r.priority < -1000 || r.priority > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("priority must be in [-1000, 1000], got ", r.priority));
  }
  if (!(r.deadline >= 0) || !std::isfinite(r.deadline)) {
    return absl::InvalidArgumentError(
        absl::StrCat("deadline must be a Unix time, got ", r.deadline));
  }
  job->priority = r.priority;
  job->deadline = r.deadline;
  job->allow_idle_tests = r.allow_idle_tests;
  if (!(r.max_error >= 0 && r.max_error < 10)) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_error must be in [0, 10) (a rel_rmse), got ", r.max_error));
  }
  job->max_error = r.max_error;
  job->noise_threshold = r.noise_threshold.value_or(d.noise_threshold);
  if (!(job->noise_threshold >= 0 && job->noise_threshold <= 1)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "noise_threshold must be in [0, 1] (0: no adaptive sampling), got ", job->noise_threshold));
  }
  if (r.min_spp < 0 || r.min_spp > job->samples_per_pixel) {
    return absl::InvalidArgumentError(absl::StrCat("min_spp must be in [0, samples_per_pixel = ",
                                                   job->samples_per_pixel, "], got ", r.min_spp));
  }
  // The scene's minimum is capped at the job's samples per pixel (adaptive_sampling.h).
  job->min_spp = r.min_spp != 0 ? r.min_spp : d.min_spp;
  RN_RETURN_IF_ERROR(CheckTechniques(r, scene, job));
  RN_RETURN_IF_ERROR(CheckMemory(r, scene, job));
  RN_RETURN_IF_ERROR(CheckRegion(r, job));
  return CheckOutputDir(r, job);
}

absl::StatusOr<renderer::Scene> JobValidator::LoadAllowedScene(const std::string& scene_path,
                                                               int64_t memory_budget) const {
  RN_RETURN_IF_ERROR(policy_.Check(scene_path, "scene_path"));
  std::string bundle_dir;
  if (IsWithin(scene_path, bundles_.root())) {
    const fs::path relative = fs::path(scene_path).lexically_relative(bundles_.root());
    if (!relative.empty() && relative.begin() != relative.end()) {
      bundle_dir = (fs::path(bundles_.root()) / *relative.begin()).string();
    }
  }
  const renderer::AssetCheck check = [&](const std::string& asset) -> absl::Status {
    if (!bundle_dir.empty()) {
      return PathPolicy({bundle_dir}, "").Check(asset, "asset (bundles are self-contained)");
    }
    return policy_.Check(asset, "asset");
  };
  // Every file the scene names is opened through this gate; each may take the job's memory.
  const renderer::FileGate gate(check, memory_budget > 0 ? memory_budget : frame_memory_limit_);
  absl::StatusOr<renderer::Scene> scene = renderer::LoadScene(scene_path, resources_, gate);
  if (scene.ok()) {
    for (const std::string& warning : scene->warnings) {
      spdlog::warn("{}", warning);
    }
    return scene;
  }
  // Errors go to clients: they name files inside a bundle relative to it (the daemon log has
  // the full message).
  ServerLog()->info("scene {} refused: {}", scene_path, std::string(scene.status().message()));
  std::string message(scene.status().message());
  if (!bundle_dir.empty()) {
    message =
        ReplaceAll(ReplaceAll(message, bundle_dir + "/", ""), CanonicalPath(bundle_dir) + "/", "");
  }
  return ForClient(absl::Status(scene.status().code(), message));
}

absl::Status JobValidator::ForClient(const absl::Status& status) const {
  if (status.ok()) {
    return status;
  }
  const std::string message = ReplaceAll(
      ReplaceAll(std::string(status.message()), CanonicalPath(config_.state_dir), "<state>"),
      config_.state_dir, "<state>");
  return absl::Status(status.code(), message);
}

}  // namespace rendernode::server
