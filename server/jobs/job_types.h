// The values the job manager takes and gives: requests, snapshots of jobs and of the node,
// estimates and totals. Plain structs.
#ifndef RENDERNODE_SERVER_JOBS_JOB_TYPES_H_
#define RENDERNODE_SERVER_JOBS_JOB_TYPES_H_

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "db/records.h"
#include "renderer/core/tile.h"
#include "renderer/scene/render_settings.h"
#include "server/node/node_capacity.h"

namespace rendernode::server {

// What a client asks for; zero / empty fields take the scene's values.
struct JobRequest {
  std::string scene_path;
  int frame_start = 0;
  int frame_end = 0;
  int width = 0;
  int height = 0;
  int samples_per_pixel = 0;
  int max_depth = 0;
  std::optional<uint64_t> seed;
  std::string output_dir;
  std::optional<renderer::PixelFilter> filter;
  std::string name;
  std::optional<renderer::TileRect> region;  // part of each frame to render
  renderer::Subdivision subdivision = renderer::Subdivision::kFixed;
  int priority = 0;
  double deadline = 0;
  int64_t memory_limit_bytes = 0;  // 0: the node's limit
  std::string bundle_id;           // an uploaded bundle instead of scene_path
  std::string technique;           // empty: the scene's
  std::vector<std::pair<std::string, std::string>> technique_overrides;  // (object, technique)
  // The node may test cheaper choices on the job's frames in idle time (server/idle).
  bool allow_idle_tests = false;
  double max_error = 0;  // with a deadline: the error a decision applied to meet it may add
  std::optional<double> noise_threshold;  // adaptive sampling; unset: the scene's (0 = off)
  int min_spp = 0;                        // 0: the scene's
};

// A job's technique overrides as stored ("OBJECT=NAME" lines) and back. Technique names hold
// no '=', so a line splits at its last one; object names are checked free of line breaks.
std::string EncodeTechniqueOverrides(
    const std::vector<std::pair<std::string, std::string>>& overrides);
std::vector<std::pair<std::string, std::string>> DecodeTechniqueOverrides(const std::string& text);

// A frame's predicted cost, and its split into equal-cost regions when asked.
struct FrameEstimate {
  double predicted_seconds = 0;  // CPU seconds, summed over pixels
  double mean_pixel_seconds = 0;
  double max_pixel_seconds = 0;
  double p99_pixel_seconds = 0;
  std::string source;
  double valid_fraction = 1;
  std::vector<std::pair<renderer::TileRect, double>> regions;  // region, predicted seconds
  struct Technique {
    std::string name;
    int64_t pixels = 0;
    double predicted_seconds = 0;
    double measured_seconds = 0;  // pixels x samples x this node's learned cost; 0: unknown
  };
  std::vector<Technique> techniques;
  struct AutoChoice {
    std::string object, technique, reason;
  };
  std::vector<AutoChoice> auto_choices;
};

// Progress of the frame being rendered right now.
struct LiveFrame {
  int frame = 0;
  int tiles_done = 0;
  int tiles_total = 0;
  int64_t samples_done = 0;
  int64_t samples_total = 0;
};

// A job as the store has it, plus live progress when it is running.
struct JobSnapshot {
  db::JobRecord job;
  std::vector<db::FrameRecord> frames;
  std::optional<LiveFrame> live;
  int frames_done = 0;
  double progress = 0;      // [0, 1]
  double eta_seconds = -1;  // -1 = unknown
  uint64_t generation = 0;  // increases with every change of any job
};

// The performance image of a finished frame: where it is and its per-channel summary.
struct FramePerformance {
  int width = 0;
  int height = 0;
  std::string pi_exr;
  std::vector<db::PerformanceSummary> channels;
};

struct NodeSnapshot {
  int queue_length = 0;
  std::string running_job_id;
  int running_frame = 0;
  bool draining = false;  // draining or drained, or shutting down
  NodeState state = NodeState::kUp;
  double uptime_seconds = 0;
  int cores_total = 0;   // render cores of this node (config threads, else hardware)
  int cores_locked = 0;  // not available to jobs (LockCores)
  int cores_in_use = 0;  // render threads of the running pass; 0 when idle
  int64_t frame_memory_limit_bytes = 0;      // per-frame memory limit of the node
  int64_t running_frame_estimate_bytes = 0;  // estimated memory of the running frame
};

// What finished frames did since the daemon started (for metrics).
struct RenderTotals {
  int64_t frames_done = 0;
  int64_t frames_failed = 0;
  int64_t rays = 0;
  int64_t samples = 0;
  double render_seconds = 0;
  double last_frame_seconds = 0;
  double last_predicted_seconds = 0;  // the cost model's wall-time prediction; 0 if none
  double last_rays_per_second = 0;
  double last_samples_per_second = 0;
  // Frames of jobs with a deadline that were at risk (decisions applied, or none to apply),
  // and those of them that could not be made to fit.
  int64_t deadline_frames_at_risk = 0;
  int64_t deadline_frames_unmet = 0;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_JOB_TYPES_H_
