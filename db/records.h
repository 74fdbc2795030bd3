// Rows of the store, as plain values. No renderer or RPC types: the server maps between them.
#ifndef RENDERNODE_DB_RECORDS_H_
#define RENDERNODE_DB_RECORDS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace rendernode::db {

enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };
enum class FrameState { kPending, kRunning, kDone, kFailed, kCancelled };

std::string_view ToString(JobState state);
std::string_view ToString(FrameState state);
std::optional<JobState> ParseJobState(std::string_view text);
std::optional<FrameState> ParseFrameState(std::string_view text);
inline bool IsTerminal(JobState s) {
  return s == JobState::kSucceeded || s == JobState::kFailed || s == JobState::kCancelled;
}

// Times are Unix seconds (UTC); 0 means "not yet".
struct JobRecord {
  std::string id;
  JobState state = JobState::kQueued;
  std::string name;
  std::string scene_path;
  std::string scene_hash;
  int frame_start = 1;
  int frame_end = 1;
  int width = 0;
  int height = 0;
  int samples_per_pixel = 0;
  int max_depth = 0;
  uint64_t seed = 0;
  std::string filter;  // "box" or "gaussian"
  std::string output_dir;
  std::string subdivision = "fixed";  // "fixed", "quadtree", "kdtree" or "pixels"
  int priority = 0;                   // higher runs first; equal priorities run in submission order
  double deadline = 0;                // Unix seconds the job should be done by; 0 = none
  int64_t memory_limit_bytes = 0;     // the job fails beyond this much memory per frame
  std::string technique = "path";     // the frames' technique where no object chooses its own
  // Per-object technique overrides as the job gave them: "OBJECT=NAME" lines, in order.
  std::string technique_overrides;
  // Whoever submitted the job lets the node test cheaper choices on its frames in idle time.
  bool allow_idle_tests = false;
  // With a deadline: the most error a decision applied to meet it may add (rel_rmse); 0: each
  // decision's own threshold.
  double max_error = 0;
  // Adaptive sampling: the noise threshold a pixel stops at (0: off), and the fewest samples a
  // pixel takes (0: chosen from samples_per_pixel).
  double noise_threshold = 0;
  int min_spp = 0;
  // Region of each frame to render, half-open; all zero means the whole frame.
  int region_x0 = 0, region_y0 = 0, region_x1 = 0, region_y1 = 0;
  double created_at = 0;
  double started_at = 0;
  double finished_at = 0;
  std::string error;
};

struct FrameRecord {
  std::string job_id;
  int frame = 0;
  FrameState state = FrameState::kPending;
  double started_at = 0;
  double finished_at = 0;
  double render_seconds = 0;
  int64_t samples = 0;
  int64_t rays = 0;
  std::string beauty_exr;
  std::string beauty_png;
  std::string aov_exr;
  std::string pi_exr;  // the performance image
  // What each technique rendered: "name pixels seconds" lines (pixel centres it shaded and the
  // render-thread seconds spent in them).
  std::string techniques;
  // The idle-time decisions applied to meet the job's deadline, one per line
  // (deadline.h: EncodeApplied), and a last line "deadline: ..." when even they were not enough.
  std::string decisions;
  std::string error;
  double mean_r = 0, mean_g = 0, mean_b = 0;
};

// What start-up found of the previous run: frames that were running when it died.
struct CrashedFrame {
  std::string job_id;
  int frame = 0;
  int crashes = 0;      // times the daemon died while rendering it, this one included
  bool failed = false;  // over the limit: the frame and its job failed
};
struct Recovery {
  int requeued = 0;  // jobs queued again
  std::vector<CrashedFrame> crashed;
};

// Summary of one performance-image channel of a frame (renderer/performance_image.h names).
struct PerformanceSummary {
  std::string channel;
  double sum = 0, mean = 0, min = 0, max = 0, p50 = 0, p99 = 0;
};

// A rendered frame whose performance image can predict another frame of the same scene.
struct ReferenceFrame {
  std::string job_id;
  int frame = 0;
  int samples_per_pixel = 0;  // what the frame was rendered with (a deadline may lower it)
  std::string techniques;     // FrameRecord::techniques
  std::string pi_exr;
  std::string aov_exr;
};

// Cost-model constants (renderer/cost_model.h) for one scene on one machine; scene_hash empty
// means the machine-wide default.
struct CostConstantsRecord {
  std::string scene_hash;
  std::string machine;
  double t_t = 0, t_a = 0, k_geo = 0, k_mat = 0, t_sample = 0;
  std::string source;  // "fit" (from a rendered frame) or "manager" (set through the API)
  std::string job_id;  // the frame the fit came from, if any
  int frame = 0;
  double updated_at = 0;
};

// What the cost model saw in a rendered frame, and what it predicted before the frame's fit.
struct FrameComplexityRecord {
  std::string job_id;
  int frame = 0;
  int triangles = 0;
  int leaves = 0;
  double mean_n_t = 0, max_n_t = 0, mean_n_a = 0, mean_m = 0;
  double predicted_seconds = 0;  // c0 summed, with the constants in force before this frame
  double measured_seconds = 0;   // the PI's time channel summed
  double feature_seconds = 0;    // time spent computing the features
  int width = 0, height = 0;
  std::string cost_map;  // zlib-compressed float32 c0 map, row-major (may be empty)
};

struct SceneRecord {
  std::string path;
  std::string content_hash;
  double first_seen = 0;
  double last_used = 0;
};

// One idle-time trial: a frame of a finished job rendered with a cheaper choice and measured
// against that frame's reference image.
struct TrialRecord {
  int64_t id = 0;
  std::string scene_path;
  std::string scene_hash;
  std::string job_id;  // the finished job whose frame was tried
  int frame = 0;
  std::string kind;    // "technique" (an object's technique swapped) or "samples"
  std::string target;  // the object's name, or "" (the whole frame) or "x0,y0,x1,y1" (a region)
  std::string from_choice, to_choice;  // technique names, or samples per pixel
  std::string metric;                  // "rel_rmse" (root of relMSE)
  double tau = 0;                      // the threshold the trial was judged by
  double error = 0;                    // whole image against the reference
  double target_error = 0;             // inside the target's pixels
  double ssim = 0;                     // whole image
  double seconds_saved = 0;            // per frame, render-thread seconds (may be negative)
  double frame_seconds = 0;            // the frame's render-thread seconds as the job rendered it
  double seconds_spent = 0;            // what the trial took
  int renders = 1;                     // renders the trial took (sample searches: several)
  std::string method;                  // samples: "closed_form" or "walk"
  std::string node;
  std::string object_hash, material_hash, visibility_hash;  // what the result depends on
  double created_at = 0;
};

enum class DecisionStatus { kRecommended, kRejected, kStale };
std::string_view ToString(DecisionStatus s);
std::optional<DecisionStatus> ParseDecisionStatus(std::string_view s);

// What the trials of a scene concluded about one choice (kind, target, to_choice).
struct DecisionRecord {
  std::string scene_path;
  std::string scene_hash;                           // of the scene the last trial used
  std::string kind, target, from_choice, decision;  // decision: the to_choice
  std::string metric;
  double tau = 0;
  double error = 0;           // worst target error over the frames tried
  double seconds_saved = 0;   // mean per frame
  double saved_fraction = 0;  // of the frame's time: what a frame of another size saves
  int frames = 0;             // frames tried
  int agreeing = 0;           // frames within tau
  double confidence = 0;      // agreeing / (frames + 1): more frames, more trust
  DecisionStatus status = DecisionStatus::kRejected;
  std::string object_hash, material_hash, visibility_hash;
  double updated_at = 0;
};

// Totals of the trials the node has run.
struct TrialTotals {
  int64_t trials = 0;
  double seconds = 0;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_RECORDS_H_
