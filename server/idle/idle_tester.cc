#include "server/idle/idle_tester.h"

#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <vector>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <tbb/task_arena.h>

#include "common/status_macros.h"
#include "renderer/frame/cost_partition.h"
#include "renderer/frame/renderer.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/io/image_io.h"
#include "renderer/techniques/technique_registry.h"
#include "server/bundles/output_dir.h"
#include "server/idle/image_metrics.h"
#include "server/idle/sample_search.h"
#include "server/jobs/decisions.h"
#include "server/jobs/frame_pipeline.h"
#include "server/jobs/job_manager.h"
#include "server/jobs/scene_hashes.h"
#include "server/node/host_info.h"
#include "server/node/logging.h"
#include "server/prediction/frame_aovs.h"
#include "server/prediction/technique_costs.h"

namespace fs = std::filesystem;

namespace rendernode::server {
namespace {

constexpr const char* kEnabledSetting = "idle.enabled";
constexpr const char* kTauSetting = "idle.tau";
constexpr int kRegions = 4;

double Now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Frames of [first, last] in the order a short idle window should try them: the middle, the
// ends, then the quarters (a van der Corput walk over the range).
std::vector<int> SpreadFrames(const std::vector<int>& done, int count) {
  std::vector<int> order;
  if (done.empty()) {
    return order;
  }
  const size_t n = done.size();
  std::vector<bool> taken(n, false);
  const auto take = [&](size_t i) {
    if (!taken[i] && static_cast<int>(order.size()) < count) {
      taken[i] = true;
      order.push_back(done[i]);
    }
  };
  take(n / 2);
  take(0);
  take(n - 1);
  for (int level = 2; static_cast<int>(order.size()) < count && order.size() < n; level *= 2) {
    for (int k = 1; k < level; k += 2) {
      take(std::min(n - 1, n * static_cast<size_t>(k) / static_cast<size_t>(level)));
    }
  }
  return order;
}

// The job's beauty, ids and per-pixel time as written.
struct FrameData {
  int width = 0, height = 0;
  Image beauty;
  std::vector<uint32_t> ids;
  std::vector<float> time;  // empty without a performance image
};

absl::StatusOr<Image> ReadBeauty(const std::string& path, int* width, int* height) {
  RN_RETURN_IF_ERROR(OpenWrittenOutput(path).status());
  RN_ASSIGN_OR_RETURN(const renderer::DecodedImage img, renderer::ReadImage(path));
  const size_t stride = img.channel_names.size();
  if (stride < 3) {
    return absl::DataLossError(absl::StrCat(path, ": not an RGB image"));
  }
  Image out(static_cast<size_t>(img.width) * img.height);
  for (size_t i = 0; i < out.size(); ++i) {
    out[i] = renderer::Vec3(img.pixels[i * stride], img.pixels[i * stride + 1],
                            img.pixels[i * stride + 2]);
  }
  *width = img.width;
  *height = img.height;
  return out;
}

absl::StatusOr<FrameData> ReadFrame(const db::FrameRecord& f) {
  FrameData d;
  RN_ASSIGN_OR_RETURN(d.beauty, ReadBeauty(f.beauty_exr, &d.width, &d.height));
  RN_ASSIGN_OR_RETURN(FrameAovs aovs, ReadFrameAovs(f.aov_exr));
  if (aovs.width != d.width || aovs.height != d.height) {
    return absl::DataLossError(absl::StrCat(f.aov_exr, ": not the frame's size"));
  }
  d.ids = std::move(aovs.ids);
  if (!f.pi_exr.empty() && OpenWrittenOutput(f.pi_exr).ok()) {
    if (absl::StatusOr<renderer::PerformanceImage> pi = renderer::ReadPerformanceImage(f.pi_exr);
        pi.ok()) {
      d.time = (*pi)[renderer::PiChannel::kTime];
    }
  }
  return d;
}

double Sum(const std::vector<float>& v, const PixelMask& mask = {}) {
  double s = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    s += mask.empty() || mask[i] ? v[i] : 0.0f;
  }
  return s;
}

// The error a choice adds over the frame as rendered (independent noise adds in quadrature).
double Excess(double with, double without) {
  return std::sqrt(std::max(0.0, with * with - without * without));
}

// A render that a pre-emption may stop: the state after its last finished sample pass, and
// the render seconds up to that pass, for the settings it is of.
// What tells two trial renders of a frame apart.
std::string SettingsKey(const renderer::RenderSettings& s) {
  std::string key = absl::StrCat(s.samples_per_pixel, "|", s.seed);
  for (const auto& [object, technique] : s.technique_overrides) {
    absl::StrAppend(&key, "|", object, "=", technique);
  }
  return key;
}

struct Resumable {
  std::string key;  // SettingsKey of the render the state belongs to
  std::optional<renderer::Accumulation> state;
  double seconds = 0;

  // Nothing rendered yet of the render `s` describes.
  static Resumable For(const renderer::RenderSettings& s) {
    Resumable r;
    r.key = SettingsKey(s);
    return r;
  }
};

// Keeps the state of every finished sample pass with the seconds it took, and the share of
// samples done.
class TrialSink final : public renderer::ProgressSink {
 public:
  TrialSink(Resumable* resume, double base_seconds, std::atomic<double>* progress)
      : resume_(resume), base_(base_seconds), progress_(progress) {}
  void OnTileDone(const renderer::TileProgress& p) override {
    if (p.samples_total > 0) {
      progress_->store(static_cast<double>(p.samples_done) / static_cast<double>(p.samples_total));
    }
  }
  bool OnPassDone(const renderer::Accumulation& state) override {
    resume_->state = state;
    resume_->seconds = base_ + Seconds(start_);
    return true;
  }

 private:
  Resumable* resume_;
  double base_;
  std::atomic<double>* progress_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

// A swap worth trying: an object of the frame moved to a cheaper technique that can render its
// material, scored by the expected seconds saved per trial second.
struct SwapCandidate {
  std::string object;
  uint32_t object_id = 0;
  std::string from, to;
  double score = 0;
};

std::vector<SwapCandidate> SwapCandidates(
    const renderer::Scene& scene,
    const renderer::TechniquePlan& techniques,
    const std::vector<uint32_t>& ids,
    bool can_raster,
    const std::function<double(const std::string&)>& cost_of,
    const std::function<bool(const std::string& object, const std::string& to)>& skip) {
  const renderer::TechniqueRegistry& registry = renderer::TechniqueRegistry::BuiltIn();
  std::map<uint32_t, int64_t> pixels;
  for (const uint32_t id : ids) {
    ++pixels[id];
  }
  std::vector<SwapCandidate> out;
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const renderer::Object& o = scene.objects[i];
    const auto visible = pixels.find(o.id);
    if (visible == pixels.end()) {
      continue;
    }
    const std::string& current = techniques.of(i);
    const renderer::TechniqueInfo* own = registry.Find(current);
    const renderer::Material& material = scene.materials[static_cast<size_t>(o.material)];
    for (const std::string& name : registry.Names()) {
      const renderer::TechniqueInfo* info = registry.Find(name);
      if (info == nullptr || own == nullptr || info->relative_cost >= own->relative_cost ||
          (scene.HasMedia() && !info->media) || (name == "vrl" && !scene.HasMedia()) ||
          (name.rfind("raster", 0) == 0 && !can_raster) ||
          (info->cannot_render && !info->cannot_render(material).empty()) || skip(o.name, name)) {
        continue;
      }
      // Expected seconds saved per trial second: the object's share of the frame times the
      // cost it sheds, over what the trial costs (one frame at the cheaper cost).
      const double ratio = cost_of(name) / cost_of(current);
      const double share = static_cast<double>(visible->second) / static_cast<double>(ids.size());
      out.push_back({o.name, o.id, current, name, share * (1 - ratio) / (1 - share * (1 - ratio))});
    }
  }
  return out;
}

}  // namespace

struct IdleTester::Planned {
  enum class Kind { kReference, kTechnique, kSamples };
  Kind kind = Kind::kReference;
  db::JobRecord job;
  db::FrameRecord frame;
  std::string object;  // kTechnique
  uint32_t object_id = 0;
  std::string from, to;
  double score = 0;
  Resumable resume;  // the render a pre-emption stopped
  // A sample search's finished renders by SettingsKey: a search stopped by a job goes on from
  // where it was.
  struct Finished {
    Image beauty;      // kept for the two halves only
    double error = 0;  // rel_rmse against the reference
    double seconds = 0;
  };
  std::map<std::string, Finished> finished;

  std::string Describe() const {
    const std::string where =
        absl::StrCat(renderer::OutputStem(job.scene_path), " frame ", frame.frame);
    switch (kind) {
      case Kind::kReference:
        return absl::StrCat("reference for ", where);
      case Kind::kTechnique:
        return absl::StrCat(where, ": ", object, " ", from, " -> ", to);
      case Kind::kSamples:
        return absl::StrCat(where, ": samples per pixel from ", job.samples_per_pixel);
    }
    return where;
  }
};

// A frame's reference and its files as the job wrote them: read once for all its trials.
struct IdleTester::TrialInputs {
  Image reference;
  FrameData data;
};

absl::StatusOr<std::shared_ptr<const IdleTester::TrialInputs>> IdleTester::Inputs(
    const Planned& trial, const std::string& reference_exr) {
  const std::string key = absl::StrCat(trial.job.id, "|", trial.frame.frame);
  {
    std::lock_guard lock(mu_);
    if (const auto it = inputs_.find(key); it != inputs_.end()) {
      return it->second;
    }
  }
  auto in = std::make_shared<TrialInputs>();
  int w = 0, h = 0;
  RN_ASSIGN_OR_RETURN(in->reference, ReadBeauty(reference_exr, &w, &h));
  RN_ASSIGN_OR_RETURN(in->data, ReadFrame(trial.frame));
  if (w != in->data.width || h != in->data.height) {
    return absl::DataLossError("the reference and the frame differ in size");
  }
  std::lock_guard lock(mu_);
  if (inputs_.size() >= 16) {
    inputs_.clear();  // bounded: frames are tried in turn
  }
  inputs_[key] = in;
  return std::shared_ptr<const TrialInputs>(in);
}

std::string IdleTester::Key(const Planned& p) {
  return absl::StrCat(p.job.id, "|", p.Describe());
}

struct IdleTester::Worker {
  std::thread thread;
  std::unique_ptr<renderer::Renderer> renderer;
  std::shared_ptr<renderer::CancellationToken> cancel;  // of the trial in flight
  std::unique_ptr<Planned> current;                     // guarded by mu_
  std::atomic<double> progress{0};
  std::string priority;  // what the thread got: "SCHED_IDLE" or "nice 19"
};

IdleTester::IdleTester(db::JobStore& store,
                       JobManager& jobs,
                       const NodeConfig& config,
                       renderer::RasterDeviceFactory raster)
    : store_(store), jobs_(jobs), config_(config), raster_(std::move(raster)) {}

IdleTester::~IdleTester() {
  Shutdown();
}

void IdleTester::Start() {
  const int threads = config_.idle.threads > 0 ? config_.idle.threads : jobs_.Status().cores_total;
  for (int k = 0; k < std::max(1, threads); ++k) {
    auto w = std::make_unique<Worker>();
    renderer::RendererOptions options;
    options.threads = 1;
    options.raster_device = raster_;
    w->renderer = std::make_unique<renderer::Renderer>(options);
    workers_.push_back(std::move(w));
  }
  for (auto& w : workers_) {
    w->thread = std::thread([this, raw = w.get()] { Work(raw); });
  }
  dispatcher_ = std::thread([this] { Dispatch(); });
}

void IdleTester::Shutdown() {
  {
    std::lock_guard lock(mu_);
    if (shutdown_) {
      return;
    }
    shutdown_ = true;
  }
  StopWorkers(false);
  cv_.notify_all();
  if (dispatcher_.joinable()) {
    dispatcher_.join();
  }
  for (auto& w : workers_) {
    if (w->thread.joinable()) {
      w->thread.join();
    }
  }
}

void IdleTester::StopWorkers(bool record_latency) {
  const auto start = std::chrono::steady_clock::now();
  std::unique_lock lock(mu_);
  bool any = false;
  for (auto& w : workers_) {
    if (w->current != nullptr && w->cancel != nullptr) {
      w->cancel->Cancel();
      any = true;
    }
  }
  cv_.wait(lock, [&] {
    return std::none_of(workers_.begin(), workers_.end(),
                        [](const auto& w) { return w->current != nullptr; });
  });
  if (record_latency && any) {
    ++preemptions_;
    latencies_.push_back(Seconds(start));
    JobsLog()->info("[idle] {}", absl::StrFormat("trials pre-empted in %.3f s", latencies_.back()));
  }
}

void IdleTester::Preempt() {
  {
    std::lock_guard lock(mu_);
    preempted_ = true;
  }
  StopWorkers(true);
}

bool IdleTester::Enabled() {
  {
    std::lock_guard lock(mu_);
    if (enabled_) {
      return *enabled_;
    }
  }
  const absl::StatusOr<std::optional<std::string>> stored = store_.GetNodeSetting(kEnabledSetting);
  const bool on = stored.ok() && stored->has_value() ? **stored == "1" : config_.idle.enabled;
  std::lock_guard lock(mu_);
  enabled_ = on;
  return on;
}

bool IdleTester::NodeIdle() {
  const NodeSnapshot s = jobs_.Status();
  return s.queue_length == 0 && s.running_job_id.empty() && !s.draining && s.cores_locked == 0 &&
         s.state == NodeState::kUp;
}

absl::Status IdleTester::SetEnabled(bool enabled) {
  RN_RETURN_IF_ERROR(store_.SetNodeSetting(kEnabledSetting, enabled ? "1" : "0"));
  {
    std::lock_guard lock(mu_);
    enabled_ = enabled;
    replan_ = true;
  }
  if (!enabled) {
    Preempt();
  }
  cv_.notify_all();
  JobsLog()->info("[idle] {}", enabled ? "idle tests on" : "idle tests off");
  return absl::OkStatus();
}

absl::Status IdleTester::SetPermission(const std::string& scene_path, bool allowed) {
  RN_RETURN_IF_ERROR(jobs_.LoadScene(scene_path).status());
  RN_RETURN_IF_ERROR(store_.SetIdlePermission(scene_path, allowed));
  {
    std::lock_guard lock(mu_);
    replan_ = true;
  }
  JobsLog()->info(
      "[idle] {}",
      absl::StrCat(allowed ? "idle tests allowed on " : "idle tests denied on ", scene_path));
  if (!allowed) {
    // Trials already planned for the scene go.
    std::lock_guard lock(mu_);
    queue_.erase(std::remove_if(queue_.begin(), queue_.end(),
                                [&](const auto& p) { return p->job.scene_path == scene_path; }),
                 queue_.end());
  }
  return absl::OkStatus();
}

IdleStatus IdleTester::Status() {
  IdleStatus s;
  s.enabled = Enabled();
  const absl::StatusOr<db::TrialTotals> totals = store_.CountTrials();
  if (totals.ok()) {
    s.trials_done = totals->trials;
    s.seconds_used = totals->seconds;
  }
  const bool idle = NodeIdle();
  std::lock_guard lock(mu_);
  double progress = 0;
  for (const auto& w : workers_) {
    if (w->current != nullptr) {
      s.running.push_back(absl::StrCat(w->current->Describe(), " (", w->priority, ")"));
      progress += w->progress.load();
    }
  }
  s.progress = s.running.empty() ? 0 : progress / static_cast<double>(s.running.size());
  s.planned = static_cast<int64_t>(queue_.size());
  s.preemptions = preemptions_;
  s.trials_this_run = trials_this_run_;
  s.seconds_this_run = seconds_this_run_;
  if (!latencies_.empty()) {
    std::vector<double> l = latencies_;
    std::sort(l.begin(), l.end());
    const auto at = [&](double q) {
      return l[std::min(l.size() - 1, static_cast<size_t>(q * static_cast<double>(l.size())))];
    };
    s.preempt_p50 = at(0.5);
    s.preempt_p99 = at(0.99);
    s.preempt_max = l.back();
  }
  s.state = !s.enabled                        ? "off"
            : !s.running.empty()              ? "testing"
            : preempted_ || !idle             ? (preempted_ ? "preempted" : "waiting")
            : queue_.empty() && planned_once_ ? "done"
                                              : "waiting";
  return s;
}

absl::StatusOr<std::vector<db::TrialRecord>> IdleTester::ListTrials(const std::string& scene_path,
                                                                    int limit) {
  return store_.ListTrials(scene_path, limit);
}

absl::StatusOr<std::vector<db::DecisionRecord>> IdleTester::ListDecisions(
    const std::string& scene_path) {
  RN_ASSIGN_OR_RETURN(std::vector<db::DecisionRecord> decisions, store_.ListDecisions(scene_path));
  if (decisions.empty()) {
    return decisions;
  }
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, jobs_.LoadScene(scene_path));
  const SceneHashes hashes = HashScene(scene);
  for (db::DecisionRecord& d : decisions) {
    if (d.status != db::DecisionStatus::kStale && IsStale(d, scene, hashes)) {
      d.status = db::DecisionStatus::kStale;
      d.updated_at = Now();
      RN_RETURN_IF_ERROR(store_.SaveDecision(d));
    }
  }
  return decisions;
}

void IdleTester::Dispatch() {
  std::optional<std::chrono::steady_clock::time_point> idle_since;
  std::optional<std::chrono::steady_clock::time_point> last_plan;
  for (;;) {
    {
      std::unique_lock lock(mu_);
      cv_.wait_for(lock, std::chrono::milliseconds(200), [&] { return shutdown_; });
      if (shutdown_) {
        return;
      }
    }
    const bool idle = Enabled() && NodeIdle();
    bool busy = false;
    {
      std::lock_guard lock(mu_);
      busy = std::any_of(workers_.begin(), workers_.end(),
                         [](const auto& w) { return w->current != nullptr; });
    }
    if (!idle) {
      idle_since.reset();
      if (busy) {
        Preempt();  // the node got work (or was drained, or tests were turned off)
      }
      continue;
    }
    if (!idle_since) {
      idle_since = std::chrono::steady_clock::now();
    }
    if (Seconds(*idle_since) < config_.idle.min_idle_seconds) {
      continue;
    }
    bool empty = false;
    {
      std::lock_guard lock(mu_);
      preempted_ = false;
      empty = queue_.empty() && !busy;
    }
    // Plan again when everything planned is done and something may have changed since: trials
    // ran (references written), a job finished, a permission changed; at most every 2 s.
    const auto counts = store_.CountJobs();
    const int finished = counts.ok() && counts->count(db::JobState::kSucceeded)
                             ? counts->at(db::JobState::kSucceeded)
                             : 0;
    bool changed = false;
    {
      std::lock_guard lock(mu_);
      changed = replan_ || finished != finished_jobs_;
    }
    if (empty && changed && (!last_plan || Seconds(*last_plan) > 2)) {
      last_plan = std::chrono::steady_clock::now();
      {
        std::lock_guard lock(mu_);
        replan_ = false;
        finished_jobs_ = finished;
      }
      if (absl::StatusOr<int64_t> n = Plan(); !n.ok()) {
        JobsLog()->warn("[idle] {}", absl::StrCat("planning trials: ", n.status().message()));
      }
    }
    cv_.notify_all();
  }
}

absl::StatusOr<int64_t> IdleTester::PlanNow() {
  return Plan();
}

absl::StatusOr<int64_t> IdleTester::Plan() {
  RN_ASSIGN_OR_RETURN(const std::vector<db::JobRecord> jobs,
                      store_.ListJobs(200, db::JobState::kSucceeded));
  TechniqueCosts costs(store_);
  const renderer::TechniqueRegistry& registry = renderer::TechniqueRegistry::BuiltIn();
  const auto cost_of = [&](const std::string& technique) {
    if (const std::optional<double> c = costs.SecondsPerSample(technique); c && *c > 0) {
      return *c;
    }
    const renderer::TechniqueInfo* info = registry.Find(technique);
    return info != nullptr ? info->relative_cost / 100.0 : 1.0;
  };
  std::vector<std::unique_ptr<Planned>> plan;
  std::set<std::string> seen_scene_frames;
  int64_t skipped = 0;  // swaps to techniques that lost every time on their scene
  for (const db::JobRecord& job : jobs) {
    RN_ASSIGN_OR_RETURN(const std::optional<bool> permission,
                        store_.GetIdlePermission(job.scene_path));
    if (!(permission ? *permission : job.allow_idle_tests) || job.region_x1 > job.region_x0) {
      continue;  // not allowed, or a region of a frame (no whole reference)
    }
    absl::StatusOr<renderer::Scene> scene = jobs_.LoadScene(job.scene_path);
    if (!scene.ok() || scene->content_hash != job.scene_hash) {
      continue;  // gone, or edited since: its outputs no longer show the scene
    }
    RN_ASSIGN_OR_RETURN(const std::vector<db::FrameRecord> frames, store_.ListFrames(job.id));
    std::vector<int> done;
    for (const db::FrameRecord& f : frames) {
      if (f.state == db::FrameState::kDone) {
        done.push_back(f.frame);
      }
    }
    const renderer::RenderSettings settings = SettingsFor(job, scene->settings);
    absl::StatusOr<renderer::TechniquePlan> techniques =
        renderer::PlanTechniques(*scene, settings, registry);
    if (!techniques.ok()) {
      continue;
    }
    RN_ASSIGN_OR_RETURN(const std::vector<db::TrialRecord> tried,
                        store_.ListTrials(job.scene_path, 10000));
    const std::set<std::string> losing =
        config_.idle.skip_losing_after > 0
            ? LosingTechniques(tried, HashScene(*scene).visibility, config_.idle.skip_losing_after)
            : std::set<std::string>{};
    for (const int number : SpreadFrames(done, std::max(1, config_.idle.frames_per_choice))) {
      const auto frame = std::find_if(frames.begin(), frames.end(),
                                      [&](const db::FrameRecord& f) { return f.frame == number; });
      // One job per scene and frame: the newest.
      if (!seen_scene_frames
               .insert(absl::StrCat(job.scene_path, "#", number, "#", job.width, "x", job.height))
               .second) {
        continue;
      }
      const std::string ref_dir =
          (fs::path(config_.state_dir) / "idle" / "references" / job.id).string();
      const renderer::FrameOutputPaths ref =
          renderer::OutputPathsFor(ref_dir, renderer::OutputStem(job.scene_path), number);
      auto make = [&](Planned::Kind kind, double score) {
        auto p = std::make_unique<Planned>();
        p->kind = kind;
        p->job = job;
        p->frame = *frame;
        p->score = score;
        return p;
      };
      if (!fs::exists(ref.beauty_exr)) {
        // The trials of the frame measure against it: they are planned once it exists.
        plan.push_back(make(Planned::Kind::kReference, 1e9));
        continue;
      }
      const auto was_tried = [&](const std::string& kind, const std::string& target,
                                 const std::string& to) {
        return std::any_of(tried.begin(), tried.end(), [&](const db::TrialRecord& t) {
          return t.job_id == job.id && t.frame == number && t.kind == kind && t.target == target &&
                 (to.empty() || t.to_choice == to);
        });
      };
      absl::StatusOr<FrameData> data = ReadFrame(*frame);
      if (!data.ok()) {
        continue;
      }
      const auto skip = [&](const std::string& object, const std::string& to) {
        if (was_tried("technique", object, to)) {
          return true;
        }
        skipped += losing.count(to);  // every swap to it tried on this scene cost time
        return losing.count(to) > 0;
      };
      for (SwapCandidate& c :
           SwapCandidates(*scene, *techniques, data->ids, raster_ != nullptr, cost_of, skip)) {
        auto p = make(Planned::Kind::kTechnique, c.score);
        p->object = std::move(c.object);
        p->object_id = c.object_id;
        p->from = std::move(c.from);
        p->to = std::move(c.to);
        plan.push_back(std::move(p));
      }
      if (!was_tried("samples", absl::StrCat("frame ", number), "")) {
        // A search renders about three frames' worth; fewer samples often save half.
        plan.push_back(make(Planned::Kind::kSamples, 0.5 / 3));
      }
    }
  }
  std::stable_sort(plan.begin(), plan.end(),
                   [](const auto& a, const auto& b) { return a->score > b->score; });
  std::lock_guard lock(mu_);
  plan.erase(std::remove_if(plan.begin(), plan.end(),
                            [&](const auto& p) { return failed_.count(Key(*p)) > 0; }),
             plan.end());
  planned_once_ = true;
  const int64_t n = static_cast<int64_t>(plan.size());
  for (auto& p : plan) {
    queue_.push_back(std::move(p));
  }
  if (n > 0 || skipped > 0) {
    JobsLog()->info("[idle] {}",
                    absl::StrCat(n, " trials planned",
                                 skipped > 0 ? absl::StrCat("; ", skipped,
                                                            " swaps not planned: to techniques "
                                                            "whose every swap on the scene cost "
                                                            "time")
                                             : ""));
  }
  cv_.notify_all();
  return n;
}

void IdleTester::Work(Worker* worker) {
  // The lowest CPU priority for this thread; it renders inside a one-thread arena, so no
  // normal-priority TBB worker ever joins its trials.
  const pid_t tid = static_cast<pid_t>(syscall(SYS_gettid));
  sched_param param{};
  if (sched_setscheduler(tid, SCHED_IDLE, &param) == 0) {
    worker->priority = "SCHED_IDLE";
  } else {
    setpriority(PRIO_PROCESS, static_cast<id_t>(tid), 19);
    worker->priority = "nice 19";
  }
  tbb::task_arena arena(1, 1);
  for (;;) {
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] {
        return shutdown_ || (!preempted_ && !queue_.empty() && enabled_.value_or(false));
      });
      if (shutdown_) {
        return;
      }
      worker->current = std::move(queue_.front());
      queue_.pop_front();
      worker->cancel = std::make_shared<renderer::CancellationToken>();
      worker->progress = 0;
    }
    const auto start = std::chrono::steady_clock::now();
    absl::Status status;
    arena.execute([&] { status = RunTrial(*worker, *worker->current); });
    std::lock_guard lock(mu_);
    replan_ = true;  // a reference may now exist, or a frame be done with
    if (absl::IsCancelled(status)) {
      queue_.push_front(std::move(worker->current));  // resumes when idle again
    } else {
      if (!status.ok()) {
        JobsLog()->warn("[idle] {}",
                        absl::StrCat(worker->current->Describe(), ": ", status.message()));
        failed_.insert(Key(*worker->current));  // not tried again while the daemon runs
      } else {
        ++trials_this_run_;
        seconds_this_run_ += Seconds(start);
      }
      worker->current.reset();
    }
    worker->current.reset();
    worker->cancel.reset();
    cv_.notify_all();
  }
}

// What every trial of a frame works with.
struct IdleTester::TrialFrame {
  const renderer::Scene& scene;
  renderer::RenderSettings settings;  // the job's, tiles in scan order
  int n = 0;                          // the job's samples per pixel
  std::shared_ptr<const TrialInputs> in;
  db::TrialRecord base;  // scene, job, frame, metric, tau, node filled in
  // One render of the frame and its render seconds; with `resume`, resumable across
  // pre-emptions (the seconds then add up the stopped render's passes kept and the rest).
  std::function<absl::StatusOr<renderer::FrameResult>(
      const renderer::RenderSettings&, Resumable* resume, double* seconds)>
      render;
};

absl::Status IdleTester::RunTrial(Worker& worker, Planned& trial) {
  RN_ASSIGN_OR_RETURN(const renderer::Scene scene, jobs_.LoadScene(trial.job.scene_path));
  if (scene.content_hash != trial.job.scene_hash) {
    return absl::FailedPreconditionError("the scene changed since the job: not tried");
  }
  TrialFrame f{scene, SettingsFor(trial.job, scene.settings)};
  // Tiles in scan order: a trial needs no cost prediction (and makes none).
  f.settings.subdivision = renderer::Subdivision::kFixed;
  f.settings.tile_order = renderer::TileOrder::kScan;
  f.settings.cost_map.reset();
  f.n = trial.job.samples_per_pixel;
  const int frame = trial.frame.frame;
  f.render = [&worker, &scene, frame](const renderer::RenderSettings& s, Resumable* resume,
                                      double* seconds) -> absl::StatusOr<renderer::FrameResult> {
    Resumable scratch;
    Resumable* r = resume != nullptr ? resume : &scratch;
    if (r->key != SettingsKey(s) || (r->state && r->state->samples_done >= s.samples_per_pixel)) {
      *r = Resumable::For(s);
    }
    const renderer::Accumulation* from = r->state ? &*r->state : nullptr;
    double base = from != nullptr ? r->seconds : 0;
    auto start = std::chrono::steady_clock::now();
    std::optional<TrialSink> sink(std::in_place, r, base, &worker.progress);
    absl::StatusOr<renderer::FrameResult> result =
        worker.renderer->RenderFrame(scene, frame, s, &*sink, worker.cancel.get(), from);
    if (!result.ok() && absl::IsInvalidArgument(result.status()) && from != nullptr) {
      *r = Resumable::For(s);  // a state that does not fit: start over
      base = 0;
      start = std::chrono::steady_clock::now();
      sink.emplace(r, base, &worker.progress);
      result = worker.renderer->RenderFrame(scene, frame, s, &*sink, worker.cancel.get(), nullptr);
    }
    if (result.ok()) {
      *seconds = base + Seconds(start);
      *r = Resumable{};  // done: nothing to resume
    }
    return result;
  };
  const renderer::FrameOutputPaths ref_paths = renderer::OutputPathsFor(
      (fs::path(config_.state_dir) / "idle" / "references" / trial.job.id).string(),
      renderer::OutputStem(trial.job.scene_path), frame);
  if (trial.kind == Planned::Kind::kReference) {
    renderer::RenderSettings s = f.settings;
    s.samples_per_pixel = std::min(4096, f.n * std::max(2, config_.idle.reference_factor));
    // Samples of its own: with the job's seed its first samples would be the frame's.
    s.seed ^= 0x9E3779B97F4A7C15ULL;
    double seconds = 0;
    RN_ASSIGN_OR_RETURN(const renderer::FrameResult r, f.render(s, &trial.resume, &seconds));
    fs::create_directories(fs::path(ref_paths.beauty_exr).parent_path());
    RN_RETURN_IF_ERROR(renderer::WriteFrameOutputs(r.images, ref_paths));
    JobsLog()->info("[idle] {}: {} samples per pixel", trial.Describe(), s.samples_per_pixel);
    return absl::OkStatus();
  }
  if (trial.kind == Planned::Kind::kTechnique && config_.idle.skip_losing_after > 0) {
    // Trials of the same plan may have shown since it was made that this technique loses here.
    RN_ASSIGN_OR_RETURN(const std::vector<db::TrialRecord> tried,
                        store_.ListTrials(trial.job.scene_path, 10000));
    if (LosingTechniques(tried, HashScene(scene).visibility, config_.idle.skip_losing_after)
            .count(trial.to) > 0) {
      JobsLog()->info("[idle] {}", absl::StrCat(trial.Describe(), ": not tried, every swap to ",
                                                trial.to, " on this scene cost time"));
      return absl::OkStatus();
    }
  }
  RN_ASSIGN_OR_RETURN(f.in, Inputs(trial, ref_paths.beauty_exr));
  f.base.scene_path = trial.job.scene_path;
  f.base.scene_hash = scene.content_hash;
  f.base.job_id = trial.job.id;
  f.base.frame = frame;
  f.base.metric = "rel_rmse";
  f.base.tau = config_.idle.tau;
  f.base.node = HostName();
  const auto start = std::chrono::steady_clock::now();
  std::vector<db::TrialRecord> records;
  if (trial.kind == Planned::Kind::kTechnique) {
    RN_ASSIGN_OR_RETURN(records, SwapTrial(f, trial));
  } else {
    RN_ASSIGN_OR_RETURN(records, SampleTrials(f, trial));
  }
  const double spent = Seconds(start);
  for (db::TrialRecord& r : records) {
    if (r.seconds_spent == 0 && r.renders > 0) {
      r.seconds_spent = spent;
    }
  }
  return StoreTrials(scene, trial.Describe(), &records);
}

absl::StatusOr<double> IdleTester::ControlSeconds(TrialFrame& f) {
  const std::string key = absl::StrCat(f.base.job_id, "|", f.base.frame);
  {
    std::lock_guard lock(mu_);
    if (const auto it = control_.find(key); it != control_.end()) {
      return it->second;
    }
  }
  double seconds = 0;
  RN_RETURN_IF_ERROR(f.render(f.settings, nullptr, &seconds).status());
  std::lock_guard lock(mu_);
  control_[key] = seconds;
  return seconds;
}

absl::StatusOr<std::vector<db::TrialRecord>> IdleTester::SwapTrial(TrialFrame& f, Planned& trial) {
  // The frame as the job asked it, rendered as the trial is (one thread, idle priority): what
  // the swap's time is compared with, everything per frame (a technique's setup) included.
  RN_ASSIGN_OR_RETURN(const double control, ControlSeconds(f));
  renderer::RenderSettings s = f.settings;
  s.technique_overrides.emplace_back(trial.object, trial.to);
  double seconds = 0;
  RN_ASSIGN_OR_RETURN(const renderer::FrameResult r, f.render(s, &trial.resume, &seconds));
  const PixelMask mask = ObjectMask(f.in->data.ids, trial.object_id);
  db::TrialRecord t = f.base;
  t.kind = "technique";
  t.target = trial.object;
  t.from_choice = trial.from;
  t.to_choice = trial.to;
  t.error = Excess(RelRmse(r.images.beauty, f.in->reference),
                   RelRmse(f.in->data.beauty, f.in->reference));
  t.target_error = Excess(RelRmse(r.images.beauty, f.in->reference, mask),
                          RelRmse(f.in->data.beauty, f.in->reference, mask));
  t.ssim = Ssim(r.images.beauty, f.in->reference, f.in->data.width, f.in->data.height);
  t.frame_seconds = control;
  t.seconds_saved = control - seconds;
  return std::vector<db::TrialRecord>{t};
}

absl::StatusOr<std::vector<db::TrialRecord>> IdleTester::SampleTrials(TrialFrame& f,
                                                                      Planned& trial) {
  const int n = f.n;
  const double tau = config_.idle.tau;
  // Every render of the search is kept with its seconds: a search a job stopped goes on from
  // where it was (the stopped render from its last pass), and each method is charged the
  // seconds of the renders it asked for, whether they were made now or before.
  double* charged = nullptr;
  const auto render = [&](const renderer::RenderSettings& s,
                          bool keep) -> absl::StatusOr<const Planned::Finished*> {
    const std::string key = SettingsKey(s);
    auto it = trial.finished.find(key);
    if (it == trial.finished.end()) {
      Planned::Finished done;
      RN_ASSIGN_OR_RETURN(renderer::FrameResult r, f.render(s, &trial.resume, &done.seconds));
      done.error = RelRmse(r.images.beauty, f.in->reference);
      if (keep) {
        done.beauty = std::move(r.images.beauty);
      }
      it = trial.finished.emplace(key, std::move(done)).first;
    }
    *charged += it->second.seconds;
    return &it->second;
  };
  // The frame's own noise from two independent halves (one frame's worth of samples), then
  // the closed form, verified against the reference; and the walk on the same frame.
  double closed_seconds = 0, walk_seconds = 0;
  charged = &closed_seconds;
  renderer::RenderSettings a = f.settings, b = f.settings;
  a.samples_per_pixel = b.samples_per_pixel = std::max(1, n / 2);
  a.seed = f.settings.seed * 2 + 1;
  b.seed = f.settings.seed * 2 + 2;
  RN_ASSIGN_OR_RETURN(const Planned::Finished* half_a, render(a, true));
  RN_ASSIGN_OR_RETURN(const Planned::Finished* half_b, render(b, true));
  const Image& ha = half_a->beauty;
  const Image& hb = half_b->beauty;
  const double e0 = RelRmseFromHalves(ha, hb, f.in->reference);
  // The reference's own noise, from its sample count, taken out of measured errors.
  const double ref_share = 1.0 / std::max(2, config_.idle.reference_factor);
  const ErrorOf error_of = [&](int samples) -> absl::StatusOr<double> {
    renderer::RenderSettings s = f.settings;
    s.samples_per_pixel = samples;
    RN_ASSIGN_OR_RETURN(const Planned::Finished* done, render(s, false));
    const double e = done->error;
    return std::sqrt(std::max(0.0, e * e - e0 * e0 * ref_share));
  };
  SearchLimits limits;
  limits.max_samples = std::max(n * 4, 16);
  RN_ASSIGN_OR_RETURN(const SearchResult closed, ClosedFormSearch(n, e0, tau, limits, error_of));
  charged = &walk_seconds;
  RN_ASSIGN_OR_RETURN(const SearchResult walk, HalvingWalk(n, tau, limits, error_of));
  RN_ASSIGN_OR_RETURN(const double frame_seconds, ControlSeconds(f));
  const std::string target = absl::StrCat("frame ", f.base.frame);
  const auto record = [&](const SearchResult& r, const std::string& method, double spent) {
    db::TrialRecord s = f.base;
    s.kind = "samples";
    s.target = target;
    s.from_choice = std::to_string(n);
    s.to_choice = std::to_string(r.samples);
    s.method = method;
    s.renders = r.renders + (method == "closed_form" ? 1 : 0);  // the halves are two renders
    s.error = s.target_error = r.error;
    s.seconds_saved = frame_seconds * (1 - static_cast<double>(r.samples) / n);
    s.frame_seconds = frame_seconds;
    s.seconds_spent = spent;
    return s;
  };
  std::vector<db::TrialRecord> records = {record(closed, "closed_form", closed_seconds),
                                          record(walk, "walk", walk_seconds)};
  if (f.in->data.time.empty()) {
    return records;
  }
  // Regions of equal predicted cost: the closed form from the same halves (not verified).
  const int w = f.in->data.width, h = f.in->data.height;
  const renderer::SummedAreaTable sat(w, h, f.in->data.time);
  for (const renderer::TileRect& region : renderer::KdTreePartition(sat, {0, 0, w, h}, kRegions)) {
    const PixelMask mask = RegionMask(w, h, region.x0, region.y0, region.x1, region.y1);
    const double er = RelRmseFromHalves(ha, hb, f.in->reference, mask);
    const int nr = SamplesFor(n, er, tau, limits);
    db::TrialRecord s = f.base;
    s.kind = "samples";
    s.target = absl::StrCat(target, " ", region.x0, ",", region.y0, ",", region.x1, ",", region.y1);
    s.from_choice = std::to_string(n);
    s.to_choice = std::to_string(nr);
    s.method = "closed_form";
    s.renders = 0;  // from the halves already rendered
    s.error = s.target_error = er * std::sqrt(static_cast<double>(n) / nr);
    // The region's share of the frame, by its performance image.
    s.frame_seconds =
        frame_seconds * Sum(f.in->data.time, mask) / std::max(1e-12, Sum(f.in->data.time));
    s.seconds_saved = s.frame_seconds * (1 - static_cast<double>(nr) / n);
    records.push_back(s);
  }
  return records;
}

absl::Status IdleTester::StoreTrials(const renderer::Scene& scene,
                                     const std::string& what,
                                     std::vector<db::TrialRecord>* records) {
  const SceneHashes hashes = HashScene(scene);
  for (db::TrialRecord& r : *records) {
    const TrialDependencies deps = DependenciesOf(scene, hashes, r.kind, r.target);
    r.object_hash = deps.object_hash;
    r.material_hash = deps.material_hash;
    r.visibility_hash = deps.visibility_hash;
    r.created_at = Now();
    RN_ASSIGN_OR_RETURN(r.id, store_.InsertTrial(r));
    JobsLog()->info(
        "[idle] {}",
        absl::StrFormat("%s: %s -> %s: error %.4f (tau %.3g), %.2f s saved per frame%s", what,
                        r.target, r.to_choice, r.target_error, r.tau, r.seconds_saved,
                        r.method.empty() ? "" : absl::StrCat(" (", r.method, ")")));
    if (r.method == "walk") {
      continue;  // the walk is measured for comparison; the closed form decides
    }
    RN_ASSIGN_OR_RETURN(const std::vector<db::TrialRecord> all,
                        store_.TrialsOf(r.scene_path, r.kind, r.target, r.to_choice));
    std::vector<db::TrialRecord> same_method;
    for (const db::TrialRecord& x : all) {
      if (x.method == r.method) {
        same_method.push_back(x);
      }
    }
    RN_RETURN_IF_ERROR(store_.SaveDecision(Decide(same_method, Now())));
  }
  return absl::OkStatus();
}

}  // namespace rendernode::server
