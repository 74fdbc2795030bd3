#include "renderer/frame/renderer.h"

#include <chrono>
#include <map>
#include <mutex>
#include <new>

#include <absl/strings/str_cat.h>
#include <tbb/task_arena.h>

#include "common/status_macros.h"
#include "renderer/camera/camera.h"
#include "renderer/frame/adaptive_sampling.h"
#include "renderer/frame/aov.h"
#include "renderer/frame/frame_loop.h"
#include "renderer/frame/frame_session.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/lights/light_set.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {
namespace {

using Clock = std::chrono::steady_clock;

absl::Status ValidateSettings(const Scene& scene, const RenderSettings& s) {
  if (s.width < 1 || s.height < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("resolution ", s.width, "x", s.height, " must be at least 1x1"));
  }
  if (s.samples_per_pixel < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("samples per pixel must be at least 1, got ", s.samples_per_pixel));
  }
  if (s.max_depth < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max depth must be at least 1, got ", s.max_depth));
  }
  if (!(s.noise_threshold >= 0 && s.noise_threshold <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("noise threshold must be in [0, 1], got ", s.noise_threshold));
  }
  if (s.min_spp < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("min spp must not be negative, got ", s.min_spp));
  }
  if (s.tile_size < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("tile size must be positive, got ", s.tile_size));
  }
  if (scene.camera.keys.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(scene.path, ": the scene has no camera"));
  }
  return absl::OkStatus();
}

// What "auto" chose for the objects of a scene at its last frame, for hysteresis.
struct AutoChoices {
  std::mutex mu;
  std::map<std::string, std::vector<std::string>> by_scene;  // content hash -> per object
};

// Renders nothing: an AOV-only preview takes no camera samples, so its frame needs no
// technique prepared (no cache primed, nothing rasterised).
class NoTechnique final : public Technique {
 public:
  Vec3 Li(const CameraRay&, Pcg32&, WorkCounters*) const override { return Vec3(0); }
};

// The frame's technique: the one named, or with several per-object choices the dispatcher.
absl::StatusOr<std::unique_ptr<Technique>> CreateTechniques(const TechniqueRegistry& registry,
                                                            const TechniquePlan& plan,
                                                            const FrameInputs& inputs) {
  if (inputs.settings.aovs_only) {
    return std::make_unique<NoTechnique>();
  }
  std::vector<std::unique_ptr<Technique>> techniques;
  for (const std::string& name : plan.names) {
    RN_ASSIGN_OR_RETURN(std::unique_ptr<Technique> t, registry.Create(name, inputs));
    techniques.push_back(std::move(t));
  }
  if (!plan.mixed()) {
    return std::move(techniques[0]);
  }
  return std::make_unique<MixedTechnique>(inputs, plan, std::move(techniques));
}

// The technique AOV from the id AOV, and what each technique cost.
void RecordTechniques(const TechniquePlan& plan, FrameResult* result) {
  FrameImages& images = result->images;
  images.technique_names = plan.names;
  images.technique.assign(images.object_id.size(), 0);
  result->stats.techniques.clear();
  for (const std::string& name : plan.names) {
    result->stats.techniques.push_back({name, 0, 0});
  }
  const std::vector<float>* time =
      result->performance.width > 0 ? &result->performance[PiChannel::kTime] : nullptr;
  for (size_t i = 0; i < images.object_id.size(); ++i) {
    const uint32_t id = images.object_id[i];
    const uint8_t t = id > 0 && id <= plan.of_object.size() ? plan.of_object[id - 1] : 0;
    images.technique[i] = t;
    ++result->stats.techniques[t].pixels;
    if (time != nullptr) {
      result->stats.techniques[t].seconds += (*time)[i];
    }
  }
}

// Whether a state to resume has the adaptive buffers exactly when the settings sample adaptively.
bool AdaptiveBuffersFit(const RenderSettings& settings, const Accumulation& acc, size_t pixels) {
  if (!AdaptivePlanFor(settings).enabled()) {
    return acc.odd_sum.empty() && acc.pixel_samples.empty() && acc.active.empty();
  }
  return acc.odd_sum.size() == pixels && acc.pixel_samples.size() == pixels &&
         acc.active.size() == pixels;
}

// The accumulation to start from: `resume` after checking it fits, else an empty one.
absl::StatusOr<Accumulation> StartingAccumulation(const RenderSettings& settings,
                                                  int frame,
                                                  const Accumulation* resume) {
  const size_t pixels = static_cast<size_t>(settings.width) * static_cast<size_t>(settings.height);
  if (resume != nullptr) {
    if (resume->width != settings.width || resume->height != settings.height ||
        resume->frame != frame || resume->samples_done < 0 ||
        resume->samples_done >= settings.samples_per_pixel ||
        resume->radiance_sum.size() != pixels || resume->rng_state.size() != pixels ||
        !AdaptiveBuffersFit(settings, *resume, pixels) ||
        (settings.capture_performance && (resume->performance.width != settings.width ||
                                          resume->performance.height != settings.height))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "cannot continue frame ", frame, " at ", settings.width, "x", settings.height, ", ",
          settings.samples_per_pixel, " spp from a state of frame ", resume->frame, " at ",
          resume->width, "x", resume->height, " with ", resume->samples_done, " samples done"));
    }
    return *resume;
  }
  Accumulation acc;
  acc.width = settings.width;
  acc.height = settings.height;
  acc.frame = frame;
  acc.radiance_sum.assign(pixels, Vec3(0));
  acc.rng_state.assign(pixels, 0);
  if (AdaptivePlanFor(settings).enabled()) {
    StartAdaptive(pixels, &acc);
  }
  if (settings.capture_performance) {
    acc.performance.Resize(settings.width, settings.height);
  }
  return acc;
}

// Black images of the frame's size (the AOVs are written in the final pass).
void SizeImages(const RenderSettings& settings, FrameImages* images) {
  const size_t pixels = static_cast<size_t>(settings.width) * static_cast<size_t>(settings.height);
  images->width = settings.width;
  images->height = settings.height;
  images->depth.assign(pixels, 0);
  images->normal.assign(pixels, Vec3(0));
  images->albedo.assign(pixels, Vec3(0));
  images->object_id.assign(pixels, 0);
  images->velocity.assign(pixels, {0, 0});
}

// The beauty as the mean of each pixel's samples, and the frame's mean colour.
void ResolveBeauty(const RenderSettings& settings, Accumulation* acc, FrameResult* result) {
  FrameImages& images = result->images;
  images.beauty = std::move(acc->radiance_sum);
  if (acc->pixel_samples.empty()) {
    for (Vec3& c : images.beauty) {
      c = c / static_cast<float>(settings.samples_per_pixel);
    }
  } else {
    for (size_t i = 0; i < images.beauty.size(); ++i) {
      const int n = acc->pixel_samples[i];
      images.beauty[i] = n > 0 ? images.beauty[i] / static_cast<float>(n) : Vec3(0);
    }
  }
  result->performance = std::move(acc->performance);
  double sum[3] = {0, 0, 0};
  for (const Vec3& c : images.beauty) {
    sum[0] += c.x;
    sum[1] += c.y;
    sum[2] += c.z;
  }
  const double n = static_cast<double>(images.beauty.size());  // of the whole frame
  result->stats.mean_rgb = Vec3(static_cast<float>(sum[0] / n), static_cast<float>(sum[1] / n),
                                static_cast<float>(sum[2] / n));
}

}  // namespace

absl::StatusOr<TechniquePlan> Renderer::PlanFrame(const Scene& scene,
                                                  int frame,
                                                  const RenderSettings& settings,
                                                  const TechniqueRegistry& techniques) {
  TechniqueStates& states = session_->technique_states();
  const auto choices =
      states.Get<AutoChoices>("auto", [] { return std::make_shared<AutoChoices>(); });
  std::vector<std::string> previous;
  {
    std::lock_guard lock(choices->mu);
    if (const auto it = choices->by_scene.find(scene.content_hash); it != choices->by_scene.end()) {
      previous = it->second;
    }
  }
  AutoContext context;
  context.frame = frame;
  context.raster_available = static_cast<bool>(states.raster_device());
  context.previous = &previous;
  RN_ASSIGN_OR_RETURN(TechniquePlan plan, PlanTechniques(scene, settings, techniques, context));
  if (!settings.aovs_only && !scene.content_hash.empty()) {
    std::vector<std::string> chosen(plan.of_object.size());
    for (size_t i = 0; i < chosen.size(); ++i) {
      chosen[i] = plan.of(i);
    }
    std::lock_guard lock(choices->mu);
    choices->by_scene[scene.content_hash] = std::move(chosen);
  }
  return plan;
}

Renderer::Renderer(RendererOptions options)
    : options_(options),
      session_(std::make_unique<FrameSession>(options.reuse_geometry,
                                              options.async_rebuild,
                                              options.cache_dir,
                                              options.raster_device)) {}

Renderer::~Renderer() = default;

absl::StatusOr<FrameResult> Renderer::RenderFrame(const Scene& scene,
                                                  int frame,
                                                  const RenderSettings& settings,
                                                  ProgressSink* progress,
                                                  const CancellationToken* cancel,
                                                  const Accumulation* resume) try {
  const TechniqueRegistry& techniques =
      options_.techniques != nullptr ? *options_.techniques : TechniqueRegistry::BuiltIn();
  RN_RETURN_IF_ERROR(ValidateSettings(scene, settings));
  RN_ASSIGN_OR_RETURN(const TechniquePlan plan, PlanFrame(scene, frame, settings, techniques));
  const int threads =
      options_.threads > 0 ? options_.threads : tbb::this_task_arena::max_concurrency();
  RN_ASSIGN_OR_RETURN(const std::vector<TileRect> tiles, PlanTiles(settings, threads));
  const auto start = Clock::now();
  RN_ASSIGN_OR_RETURN(FrameGeometry geometry, session_->GeometryAt(scene, frame));
  FrameResult result;
  result.stats.bvh_seconds = SecondsSince(start);
  result.stats.bvh_rebuilt = geometry.built;
  result.stats.bvh_refitted = geometry.refitted;
  result.stats.bvh_swapped = geometry.swapped;

  const CameraModel camera(scene.camera, settings.width, settings.height,
                           static_cast<float>(frame));
  const LightSet lights(scene, geometry.scene->object_transforms());
  const FrameInputs inputs{scene,  *geometry.scene, lights, settings,
                           camera, frame,           cancel, &session_->technique_states()};
  RN_ASSIGN_OR_RETURN(const std::unique_ptr<Technique> technique,
                      CreateTechniques(techniques, plan, inputs));
  if (cancel != nullptr && cancel->IsCancelled()) {
    return absl::CancelledError(absl::StrCat("frame ", frame, " cancelled"));
  }
  const AovTracer aovs(scene, *geometry.scene, camera, settings.width, settings.height, frame);

  RN_ASSIGN_OR_RETURN(Accumulation acc, StartingAccumulation(settings, frame, resume));
  SizeImages(settings, &result.images);
  const FrameLoopInputs loop{scene, settings, frame,   *technique, camera,
                             aovs,  tiles,    threads, progress,   cancel};
  FrameLoopTotals totals;
  RN_RETURN_IF_ERROR(RunSamplePasses(loop, &acc, &result.images, &totals));

  ResolveBeauty(settings, &acc, &result);
  RecordTechniques(plan, &result);
  if (settings.region) {
    const TileRect& r = *settings.region;
    result.images.region = std::array<int, 4>{r.x0, r.y0, r.x1, r.y1};
    result.performance.region = result.images.region;
  }
  technique->ReportCounters(&result.stats.technique_counters);
  result.stats.samples = totals.samples_total;
  result.stats.rays = acc.rays;
  result.stats.nonfinite_samples = acc.nonfinite_samples;
  result.stats.tiles = static_cast<int>(tiles.size());
  result.stats.render_seconds =
      SecondsSince(start) + (resume != nullptr ? resume->render_seconds : 0);
  if (!settings.aovs_only && resume == nullptr && totals.cpu_nanoseconds > 0) {
    // Rays per CPU second of the render threads: other load on the machine stretches wall time
    // but not this, so the rebuild policy reacts to the tree, not to the neighbours.
    geometry.shared->ReportThroughput(
        static_cast<double>(acc.rays) / (1e-9 * static_cast<double>(totals.cpu_nanoseconds)),
        acc.rays);
  }
  return result;
} catch (const std::bad_alloc&) {
  return absl::ResourceExhaustedError(absl::StrCat("out of memory rendering frame ", frame, " at ",
                                                   settings.width, "x", settings.height));
}

}  // namespace rendernode::renderer
