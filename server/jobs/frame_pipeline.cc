#include "server/jobs/frame_pipeline.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <mutex>
#include <optional>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_split.h>
#include <spdlog/spdlog.h>

#include "common/status_macros.h"
#include "common/temp_file.h"
#include "renderer/film/performance_image.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/checkpoint.h"
#include "renderer/io/image_io.h"
#include "server/bundles/output_dir.h"
#include "server/bundles/path_policy.h"
#include "server/jobs/deadline.h"
#include "server/jobs/decisions.h"
#include "server/jobs/scene_hashes.h"
#include "server/node/host_info.h"
#include "server/node/logging.h"
#include "server/node/node_config.h"
#include "server/prediction/cost_estimator.h"
#include "server/prediction/technique_costs.h"

namespace rendernode::server {
namespace fs = std::filesystem;
namespace {

double Now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Everything a frame's pixels depend on: a checkpoint written under another key is not used.
// What a checkpoint must match: the job's settings and the decisions the frame applied.
std::string CheckpointKey(const db::JobRecord& job, int frame, const std::string& decisions) {
  return absl::StrCat("job ", job.id, " frame ", frame, " scene ", job.scene_hash, " ", job.width,
                      "x", job.height, " spp ", job.samples_per_pixel, " depth ", job.max_depth,
                      " seed ", job.seed, " filter ", job.filter, " region ", job.region_x0, ",",
                      job.region_y0, ",", job.region_x1, ",", job.region_y1,
                      decisions.empty() ? "" : " decisions ", decisions);
}

// Forwards renderer progress to the host (called from render threads). Also checkpoints the
// frame between sample passes, stops it there when the host says so, and cancels it when the
// process grows beyond the frame's memory limit.
class FrameProgress final : public renderer::ProgressSink {
 public:
  FrameProgress(FrameHost& host,
                std::string job_id,
                std::string checkpoint_path,
                std::string checkpoint_key,
                int checkpoint_interval_seconds,
                int64_t memory_limit,
                renderer::CancellationToken* cancel)
      : host_(host),
        job_id_(std::move(job_id)),
        checkpoint_path_(std::move(checkpoint_path)),
        checkpoint_key_(std::move(checkpoint_key)),
        interval_seconds_(checkpoint_interval_seconds),
        memory_(memory_limit),
        cancel_(cancel),
        last_checkpoint_(std::chrono::steady_clock::now()) {}

  void OnFrameStarted(int frame, int tiles_total, int64_t samples_total) override {
    host_.ReportLive(LiveFrame{frame, 0, tiles_total, 0, samples_total});
  }
  void OnTileDone(const renderer::TileProgress& p) override {
    if (memory_.Check()) {
      cancel_->Cancel();
    }
    // Publish at most ~200 steps a frame (with single-pixel tasks there are millions of tiles),
    // and at most ten a second: each wakes every watcher, which reads the job and writes to
    // its client while the render threads want the cores.
    const int step =
        static_cast<int>(static_cast<int64_t>(p.tiles_done) * 200 / std::max(1, p.tiles_total));
    const int64_t now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                               std::chrono::steady_clock::now().time_since_epoch())
                               .count();
    int published = published_step_.load();
    if (p.tiles_done != p.tiles_total &&
        (step <= published || now_ms - published_ms_.load() < 100 ||
         !published_step_.compare_exchange_strong(published, step))) {
      return;
    }
    published_ms_.store(now_ms);
    host_.ReportLive(
        LiveFrame{p.frame, p.tiles_done, p.tiles_total, p.samples_done, p.samples_total});
  }
  bool OnPassDone(const renderer::Accumulation& state) override {
    const bool stop = host_.StopAtPass();
    const auto now = std::chrono::steady_clock::now();
    const bool due =
        interval_seconds_ > 0 && now - last_checkpoint_ >= std::chrono::seconds(interval_seconds_);
    if (stop || due) {
      last_checkpoint_ = now;
      Checkpoint(state);
    }
    return !stop;
  }
  int PassThreads() override { return std::max(1, host_.PassThreads()); }

  bool memory_exceeded() const { return memory_.exceeded(); }
  int64_t peak_growth() const { return memory_.peak_growth(); }
  int checkpointed_samples() const { return checkpointed_samples_; }

 private:
  void Checkpoint(const renderer::Accumulation& state) {
    if (absl::Status s = renderer::WriteCheckpoint(checkpoint_path_, checkpoint_key_, state);
        !s.ok()) {
      // The frame goes on (or stops and starts over later): a failed checkpoint loses time,
      // never the frame's correctness.
      JobsLog()->error("[job {}] frame {}: checkpoint failed: {}", job_id_, state.frame,
                       std::string(s.message()));
      return;
    }
    checkpointed_samples_ = state.samples_done;
    JobsLog()->info("[job {}] frame {}: checkpoint at {} samples per pixel", job_id_, state.frame,
                    state.samples_done);
  }

  FrameHost& host_;
  const std::string job_id_;
  const std::string checkpoint_path_;
  const std::string checkpoint_key_;
  const int interval_seconds_;
  MemoryWatchdog memory_;
  renderer::CancellationToken* cancel_;
  std::chrono::steady_clock::time_point last_checkpoint_;
  int checkpointed_samples_ = 0;
  std::atomic<int> published_step_{-1};
  std::atomic<int64_t> published_ms_{0};
};

// Where a frame's files go: the open directory (the write paths go through its descriptor, so
// it stays open until they are written), the paths written and the real paths recorded.
struct FrameOutputs {
  OutputDirectory dir;
  renderer::FrameOutputPaths write;
  renderer::FrameOutputPaths recorded;
};

class RenderPipeline final : public FramePipeline {
 public:
  RenderPipeline(db::JobStore& store,
                 renderer::Renderer& renderer,
                 CostEstimator& estimator,
                 const PathPolicy& policy,
                 const NodeConfig& config,
                 int64_t frame_memory_limit)
      : store_(store),
        renderer_(renderer),
        estimator_(estimator),
        policy_(policy),
        config_(config),
        frame_memory_limit_(frame_memory_limit) {}

  db::FrameRecord Run(const FrameTask& task, FrameHost& host) override;

 private:
  // The checkpoint to continue from, if a usable one exists (an unusable one is removed).
  // A job with a deadline: the decisions that make the frames left fit (the frame's stored
  // ones when it ran before), applied to `settings` and recorded in `frame`.
  // Returns the frame's planned render-thread seconds (0: no plan was made).
  double PlanForDeadline(const FrameTask& task,
                         FrameHost& host,
                         db::FrameRecord* frame,
                         renderer::RenderSettings* settings);
  // A finished frame: what it cost beyond its pixels' render-thread seconds, for the deadline
  // plans of the scene. Two parts, as they scale differently when a decision makes the render
  // cheaper: the time outside the render (set-up, prediction, writing, learning), fixed per
  // frame, and the render threads' idle time inside it (waits at sample passes, the last
  // tiles), in proportion to the render.
  void LearnOverhead(const db::JobRecord& job,
                     double frame_wall_seconds,
                     double render_wall_seconds,
                     double pixel_seconds,
                     int threads);
  std::optional<renderer::Accumulation> Resume(const db::JobRecord& job,
                                               int frame,
                                               const std::string& path,
                                               const std::string& key);
  // Opens the job's output directory (checked now, when it is written) and sweeps what a crash
  // left of this frame's files there.
  absl::StatusOr<FrameOutputs> OpenOutputs(const db::JobRecord& job, int frame);
  // Orders the tiles by predicted cost, or falls back to fixed buckets.
  void Predict(const FrameTask& task, renderer::RenderSettings* settings);
  // Writes the images of a rendered frame and fills in its record.
  void Write(const db::JobRecord& job,
             const renderer::FrameResult& result,
             const FrameOutputs& outputs,
             db::FrameRecord* frame);
  // What a finished frame teaches: its PI summary, the reuse agreement and cost constants.
  void Learn(const FrameTask& task,
             const renderer::RenderSettings& settings,
             const renderer::FrameResult& result);
  void RecordPerformance(const std::string& job_id,
                         int frame,
                         const renderer::PerformanceImage& pi);
  // Stores `frame`, logging (not failing) when the store refuses.
  void Store(const db::JobRecord& job, const db::FrameRecord& frame);

  db::JobStore& store_;
  renderer::Renderer& renderer_;
  CostEstimator& estimator_;
  const PathPolicy& policy_;
  const NodeConfig& config_;
  const int64_t frame_memory_limit_;
  struct FrameOverhead {
    double fixed = 0;       // render-thread seconds outside the render, per frame
    double efficiency = 1;  // render wall seconds x threads over the pixels' seconds
  };
  std::mutex overhead_mu_;
  // Per scene (content hash), running means over its frames.
  std::map<std::string, FrameOverhead> overhead_;
};

void RenderPipeline::Store(const db::JobRecord& job, const db::FrameRecord& frame) {
  if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
    JobsLog()->error("[job {}] cannot record frame {}: {}", job.id, frame.frame, s.ToString());
  }
}

std::optional<renderer::Accumulation> RenderPipeline::Resume(const db::JobRecord& job,
                                                             int frame,
                                                             const std::string& path,
                                                             const std::string& key) {
  absl::StatusOr<renderer::Accumulation> saved = renderer::ReadCheckpoint(path, key);
  if (saved.ok()) {
    JobsLog()->info("[job {}] frame {} resumes from its checkpoint at {} of {} samples per pixel",
                    job.id, frame, saved->samples_done, job.samples_per_pixel);
    return *std::move(saved);
  }
  if (!absl::IsNotFound(saved.status())) {
    JobsLog()->warn("[job {}] frame {}: checkpoint not used, starting over: {}", job.id, frame,
                    std::string(saved.status().message()));
    std::error_code ec;
    fs::remove(path, ec);
  } else {
    JobsLog()->info("[job {}] frame {} started", job.id, frame);
  }
  return std::nullopt;
}

absl::StatusOr<FrameOutputs> RenderPipeline::OpenOutputs(const db::JobRecord& job, int frame) {
  // Checked now, when it is written, and written through its descriptor: what the directory
  // was at submission proves nothing about what it is today.
  RN_ASSIGN_OR_RETURN(OutputDirectory dir,
                      OutputDirectory::Open(job.output_dir, [&](const std::string& p) {
                        return policy_.CheckOutputDir(p, job.id);
                      }));
  const std::string stem = renderer::OutputStem(job.scene_path);
  FrameOutputs outputs{std::move(dir), {}, {}};
  outputs.write = renderer::OutputPathsFor(outputs.dir.WritePath(""), stem, frame);
  outputs.recorded = renderer::OutputPathsFor(outputs.dir.real_path(), stem, frame);
  // A crash while this frame's files were written (possibly outside the state directory).
  SweepTemporaries(outputs.dir.WritePath(""),
                   fs::path(outputs.write.beauty_exr).stem().string() + ".");
  return outputs;
}

void RenderPipeline::Predict(const FrameTask& task, renderer::RenderSettings* settings) {
  if (settings->subdivision == renderer::Subdivision::kFixed) {
    return;
  }
  const int frame = task.frame.frame;
  const absl::StatusOr<CostPrediction> prediction =
      estimator_.PredictFrame(task.scene, frame, *settings, PredictionUse::kTileOrder);
  if (prediction.ok()) {
    settings->cost_map = prediction->cost_map;
    settings->tile_order = renderer::TileOrder::kCostDescending;
    JobsLog()->info("[job {}] frame {}: {} tiles by cost from the {}", task.job.id, frame,
                    task.job.subdivision, prediction->source);
  } else {
    settings->subdivision = renderer::Subdivision::kFixed;
    JobsLog()->info("[job {}] frame {}: fixed buckets ({})", task.job.id, frame,
                    std::string(prediction.status().message()));
  }
}

void RenderPipeline::Write(const db::JobRecord& job,
                           const renderer::FrameResult& result,
                           const FrameOutputs& outputs,
                           db::FrameRecord* frame) {
  absl::Status written = renderer::WriteFrameOutputs(result.images, outputs.write);
  if (written.ok()) {
    written = renderer::WritePerformanceImage(result.performance, outputs.write.pi_exr);
  }
  if (!written.ok()) {
    frame->state = db::FrameState::kFailed;
    frame->error = std::string(written.message());
    return;
  }
  const renderer::FrameStats& stats = result.stats;
  frame->state = db::FrameState::kDone;
  frame->pi_exr = outputs.recorded.pi_exr;
  frame->techniques.clear();
  for (const renderer::TechniqueShare& t : stats.techniques) {
    absl::StrAppend(&frame->techniques, frame->techniques.empty() ? "" : "\n", t.name, " ",
                    t.pixels, " ", t.seconds);
  }
  frame->beauty_exr = outputs.recorded.beauty_exr;
  frame->beauty_png = outputs.recorded.beauty_png;
  frame->aov_exr = outputs.recorded.aov_exr;
  frame->render_seconds = stats.render_seconds;
  frame->samples = stats.samples;
  frame->rays = stats.rays;
  frame->mean_r = stats.mean_rgb.x;
  frame->mean_g = stats.mean_rgb.y;
  frame->mean_b = stats.mean_rgb.z;
  JobsLog()->info("[job {}] frame {}: BVH {} in {:.2f} ms", job.id, frame->frame,
                  stats.bvh_swapped    ? "swapped in (rebuilt in the background)"
                  : stats.bvh_rebuilt  ? "built"
                  : stats.bvh_refitted ? "refitted"
                                       : "reused",
                  1000 * stats.bvh_seconds);
}

void RenderPipeline::RecordPerformance(const std::string& job_id,
                                       int frame,
                                       const renderer::PerformanceImage& pi) {
  std::vector<db::PerformanceSummary> channels;
  for (int c = 0; c < renderer::kPiChannelCount; ++c) {
    const renderer::PiChannelStats st = renderer::Summarize(pi.channels[static_cast<size_t>(c)]);
    channels.push_back({std::string(renderer::PiChannelName(static_cast<renderer::PiChannel>(c))),
                        st.sum, st.mean, st.min, st.max, st.p50, st.p99});
  }
  if (absl::Status s = store_.SavePerformanceSummary(job_id, frame, channels); !s.ok()) {
    // The PI file is written; only its summary is missing. The frame stays done.
    JobsLog()->warn("[job {}] frame {}: cannot record the performance summary: {}", job_id, frame,
                    s.ToString());
  }
}

void RenderPipeline::Learn(const FrameTask& task,
                           const renderer::RenderSettings& settings,
                           const renderer::FrameResult& result) {
  const std::string& job_id = task.job.id;
  const int frame = task.frame.frame;
  RecordPerformance(job_id, frame, result.performance);
  const double pixels = static_cast<double>(settings.RenderArea().area());
  const double mean_spp = static_cast<double>(result.stats.samples) / std::max(1.0, pixels);
  if (absl::Status s = TechniqueCosts(store_).Learn(result.stats.techniques, mean_spp); !s.ok()) {
    JobsLog()->warn("[job {}] frame {}: technique costs not updated: {}", job_id, frame,
                    s.ToString());
  }
  if (settings.region) {
    return;  // part of a frame says little about the whole
  }
  // The cost model predicts a pixel's time at the frame's samples per pixel: a pixel that
  // stopped early (adaptive sampling) is counted at the time it would have taken.
  std::vector<float> time = result.performance[renderer::PiChannel::kTime];
  if (settings.noise_threshold > 0) {
    const std::vector<float>& samples = result.performance[renderer::PiChannel::kSamples];
    for (size_t i = 0; i < time.size(); ++i) {
      if (samples[i] > 0) {
        time[i] *= static_cast<float>(settings.samples_per_pixel) / samples[i];
      }
    }
  }
  if (absl::Status s =
          estimator_.MeasureReuse(task.scene, frame, settings, result.images, time, job_id);
      !s.ok()) {
    JobsLog()->warn("[job {}] frame {}: reuse agreement not measured: {}", job_id, frame,
                    s.ToString());
  }
  // Thesis §3.1.1: the constants are updated after every frame from its measured cost.
  if (absl::Status s = estimator_.Learn(task.scene, frame, settings, time, job_id); !s.ok()) {
    JobsLog()->warn("[job {}] frame {}: cost constants not updated: {}", job_id, frame,
                    s.ToString());
  }
}

void RenderPipeline::LearnOverhead(const db::JobRecord& job,
                                   double frame_wall_seconds,
                                   double render_wall_seconds,
                                   double pixel_seconds,
                                   int threads) {
  if (!(pixel_seconds > 0) || !(render_wall_seconds > 0)) {
    return;
  }
  FrameOverhead measured;
  measured.fixed = std::max(0.0, frame_wall_seconds - render_wall_seconds) * threads;
  measured.efficiency = std::clamp(render_wall_seconds * threads / pixel_seconds, 1.0, 4.0);
  std::lock_guard lock(overhead_mu_);
  const auto [it, fresh] = overhead_.emplace(job.scene_hash, measured);
  if (!fresh) {
    it->second.fixed = 0.5 * (it->second.fixed + measured.fixed);
    it->second.efficiency = 0.5 * (it->second.efficiency + measured.efficiency);
  }
}

double RenderPipeline::PlanForDeadline(const FrameTask& task,
                                       FrameHost& host,
                                       db::FrameRecord* frame,
                                       renderer::RenderSettings* settings) {
  const db::JobRecord& job = task.job;
  if (!frame->decisions.empty()) {
    ApplyDecisions(DecodeApplied(frame->decisions), settings);  // as the frame started
    return 0;
  }
  // The nearest rendered frame's performance image; for a scene never rendered at this
  // resolution a probe render rather than the geometric model: the plan rests on it.
  absl::StatusOr<CostPrediction> prediction =
      estimator_.PredictFrame(task.scene, frame->frame, *settings, PredictionUse::kTileOrder);
  if (prediction.ok() && prediction->references.empty()) {
    prediction =
        estimator_.PredictFrame(task.scene, frame->frame, *settings, PredictionUse::kEstimate);
  }
  absl::StatusOr<std::vector<db::FrameRecord>> frames = store_.ListFrames(job.id);
  if (!prediction.ok() || !frames.ok()) {
    JobsLog()->warn("[job {}] frame {}: no prediction to plan the deadline by", job.id,
                    frame->frame);
    return 0;
  }
  const int frames_left =
      static_cast<int>(std::count_if(frames->begin(), frames->end(), [](const db::FrameRecord& f) {
        return f.state == db::FrameState::kPending || f.state == db::FrameState::kRunning;
      }));
  const int threads = host.PassThreads() > 0 ? host.PassThreads() : HardwareCores();
  // Planned to finish with a tenth of the time to spare: for what the prediction misses.
  constexpr double kMargin = 0.9;
  const double budget = kMargin * std::max(0.0, job.deadline - Now()) * threads;
  FrameOverhead overhead;
  {
    std::lock_guard lock(overhead_mu_);
    if (const auto it = overhead_.find(job.scene_hash); it != overhead_.end()) {
      overhead = it->second;
    }
  }
  // The pixels' seconds as the render threads will spend them, waits included.
  const double frame_seconds = renderer::Summarize(*prediction->cost_map).sum * overhead.efficiency;
  std::vector<db::DecisionRecord> valid;
  if (frame_seconds * frames_left > budget) {
    const SceneHashes hashes = HashScene(task.scene);
    for (db::DecisionRecord& d :
         store_.ListDecisions(job.scene_path).value_or(std::vector<db::DecisionRecord>{})) {
      if (d.status == db::DecisionStatus::kRecommended && !IsStale(d, task.scene, hashes)) {
        valid.push_back(std::move(d));
      }
    }
  }
  const DeadlinePlan plan = PlanDeadline(frame_seconds, overhead.fixed, frames_left, budget,
                                         frame->frame, job.max_error, valid);
  if (!plan.at_risk) {
    return plan.planned_frame_seconds;
  }
  frame->decisions = EncodeApplied(plan);
  std::string names;
  for (const db::DecisionRecord& d : plan.applied) {
    absl::StrAppend(&names, names.empty() ? "" : ", ", d.target, " ", d.from_choice, " -> ",
                    d.decision);
  }
  JobsLog()->info(
      "[job {}] frame {}: the deadline is at risk ({:.1f} s of rendering for {} frames, {:.2f} s "
      "of them per-frame overhead, {:.1f} s left): {} decision(s) applied{}{}",
      job.id, frame->frame, plan.predicted_seconds, frames_left, overhead.fixed,
      plan.budget_seconds, plan.applied.size(), names.empty() ? "" : ": ", names);
  if (!plan.met) {
    JobsLog()->warn(
        "[job {}] frame {}: the deadline cannot be met even so ({:.1f} s of rendering predicted, "
        "{:.1f} s left); rendering the best it can",
        job.id, frame->frame, plan.planned_seconds, plan.budget_seconds);
  }
  ApplyDecisions(plan.applied, settings);
  Store(job, *frame);
  return plan.planned_frame_seconds;
}

db::FrameRecord RenderPipeline::Run(const FrameTask& task, FrameHost& host) {
  const db::JobRecord& job = task.job;
  db::FrameRecord frame = task.frame;
  frame.state = db::FrameState::kRunning;
  frame.started_at = Now();
  frame.error.clear();
  host.ReportLive(LiveFrame{frame.frame, 0, 0, 0, 0});
  if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
    frame.state = db::FrameState::kFailed;
    frame.error = s.ToString();
    return frame;
  }
  host.Changed();
  renderer::RenderSettings settings = SettingsFor(job, task.scene.settings);
  settings.samples_per_pass = config_.checkpoint.samples_per_pass;
  settings.pass_seconds = config_.checkpoint.pass_seconds;
  if (job.deadline > 0) {
    PlanForDeadline(task, host, &frame, &settings);
  }
  const std::string checkpoint = CheckpointPath(config_.state_dir, job.id, frame.frame);
  const std::string key = CheckpointKey(job, frame.frame, frame.decisions);
  std::optional<renderer::Accumulation> resume = Resume(job, frame.frame, checkpoint, key);
  absl::StatusOr<FrameOutputs> outputs = OpenOutputs(job, frame.frame);
  if (!outputs.ok()) {
    frame.state = db::FrameState::kFailed;
    frame.finished_at = Now();
    frame.error = std::string(outputs.status().message());
    JobsLog()->error("[job {}] frame {} failed: {}", job.id, frame.frame, frame.error);
    Store(job, frame);
    return frame;
  }
  const int64_t memory_limit =
      job.memory_limit_bytes > 0 ? job.memory_limit_bytes : frame_memory_limit_;
  host.ReportEstimate(renderer::EstimateFrameMemory(task.scene, settings));
  FrameProgress progress(host, job.id, checkpoint, key, config_.checkpoint.interval_seconds,
                         memory_limit, task.cancel);
  Predict(task, &settings);

  const double render_start = Now();
  absl::StatusOr<renderer::FrameResult> result = renderer_.RenderFrame(
      task.scene, frame.frame, settings, &progress, task.cancel, resume ? &*resume : nullptr);
  const double render_seconds = Now() - render_start;
  resume.reset();
  frame.finished_at = Now();
  if (absl::IsAborted(result.status()) ||
      (absl::IsCancelled(result.status()) && host.ShutdownCancelled())) {
    // Stopped between passes for a drain, a shutdown or locked cores (checkpointed if it
    // could), or cancelled mid-pass by a shutdown that could not wait: it runs again.
    frame.state = db::FrameState::kPending;
    frame.finished_at = 0;
    JobsLog()->info(
        "[job {}] frame {} stopped at a sample pass ({})", job.id, frame.frame,
        progress.checkpointed_samples() > 0
            ? absl::StrCat("continues from ", progress.checkpointed_samples(), " samples per pixel")
            : std::string("no checkpoint: starts over"));
    Store(job, frame);
    host.Changed();
    return frame;
  }
  if (!result.ok() && progress.memory_exceeded()) {
    frame.state = db::FrameState::kFailed;
    frame.error = absl::StrCat("RESOURCE_EXHAUSTED: the frame grew beyond its memory limit of ",
                               memory_limit >> 20, " MiB (", progress.peak_growth() >> 20,
                               " MiB more than at its start)");
  } else if (!result.ok()) {
    frame.state =
        absl::IsCancelled(result.status()) ? db::FrameState::kCancelled : db::FrameState::kFailed;
    frame.error = std::string(result.status().message());
  } else {
    Write(job, *result, *outputs, &frame);
  }
  if (absl::Status s = store_.UpdateFrame(frame); !s.ok()) {
    frame.state = db::FrameState::kFailed;
    frame.error = absl::StrCat("cannot record the frame: ", s.ToString());
  }
  if (frame.state == db::FrameState::kDone) {
    std::error_code ec;
    fs::remove(checkpoint, ec);
    Learn(task, settings, *result);
    // Everything the frame took, its writing and learning included, beyond its pixels' time.
    LearnOverhead(job, Now() - frame.started_at, render_seconds,
                  result->performance.empty()
                      ? 0
                      : renderer::Summarize(result->performance[renderer::PiChannel::kTime]).sum,
                  host.PassThreads() > 0 ? host.PassThreads() : HardwareCores());
  }
  JobsLog()->info("[job {}] frame {} {} in {:.2f} s{}{}", job.id, frame.frame,
                  db::ToString(frame.state), frame.finished_at - frame.started_at,
                  frame.error.empty() ? "" : ": ", frame.error);
  host.Changed();
  return frame;
}

}  // namespace

std::string EncodeTechniqueOverrides(
    const std::vector<std::pair<std::string, std::string>>& overrides) {
  std::string text;
  for (const auto& [object, technique] : overrides) {
    absl::StrAppend(&text, text.empty() ? "" : "\n", object, "=", technique);
  }
  return text;
}

std::vector<std::pair<std::string, std::string>> DecodeTechniqueOverrides(const std::string& text) {
  std::vector<std::pair<std::string, std::string>> overrides;
  for (const absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    const size_t eq = line.rfind('=');
    if (eq != absl::string_view::npos) {
      overrides.emplace_back(std::string(line.substr(0, eq)), std::string(line.substr(eq + 1)));
    }
  }
  return overrides;
}

renderer::RenderSettings SettingsFor(const db::JobRecord& job,
                                     const renderer::RenderSettings& scene_settings) {
  // The scene's settings the job does not carry (technique parameters, blend zones) stay.
  renderer::RenderSettings s = scene_settings;
  s.technique = job.technique;
  s.technique_overrides = DecodeTechniqueOverrides(job.technique_overrides);
  s.width = job.width;
  s.height = job.height;
  s.samples_per_pixel = job.samples_per_pixel;
  s.max_depth = job.max_depth;
  s.noise_threshold = static_cast<float>(job.noise_threshold);
  s.min_spp = job.min_spp;
  s.seed = job.seed;
  s.filter =
      job.filter == "gaussian" ? renderer::PixelFilter::kGaussian : renderer::PixelFilter::kBox;
  s.frame_start = job.frame_start;
  s.frame_end = job.frame_end;
  if (job.region_x1 > job.region_x0) {
    s.region = renderer::TileRect{job.region_x0, job.region_y0, job.region_x1, job.region_y1};
  }
  s.subdivision = renderer::ParseSubdivision(job.subdivision);
  return s;
}

std::string CheckpointPath(const std::string& state_dir, const std::string& job_id, int frame) {
  return (fs::path(state_dir) / "checkpoints" / absl::StrCat(job_id, ".", frame, ".ckpt")).string();
}

std::unique_ptr<FramePipeline> MakeRenderPipeline(db::JobStore& store,
                                                  renderer::Renderer& renderer,
                                                  CostEstimator& estimator,
                                                  const PathPolicy& policy,
                                                  const NodeConfig& config,
                                                  int64_t frame_memory_limit) {
  return std::make_unique<RenderPipeline>(store, renderer, estimator, policy, config,
                                          frame_memory_limit);
}

}  // namespace rendernode::server
