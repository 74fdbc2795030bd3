#include "renderer/renderer.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <new>
#include <optional>
#include <set>

#include <absl/strings/str_cat.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "common/status_macros.h"
#include "renderer/cost_partition.h"
#include "renderer/embree_scene.h"
#include "renderer/mip_texture.h"
#include "renderer/path_tracer.h"
#include "renderer/realistic_lens.h"
#include "renderer/sampling.h"
#include "renderer/shade_material.h"

namespace rendernode::renderer {
namespace {

using Clock = std::chrono::steady_clock;

int64_t ThreadCpuNanoseconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
}

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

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
  if (s.tile_size < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("tile size must be positive, got ", s.tile_size));
  }
  if (scene.camera.keys.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(scene.path, ": the scene has no camera"));
  }
  return absl::OkStatus();
}

// Maps image-plane positions to camera rays and world points back to pixels.
struct Projection {
  CameraPose pose;
  float width, height, aspect;

  Projection(const CameraPose& p, int w, int h)
      : pose(p),
        width(static_cast<float>(w)),
        height(static_cast<float>(h)),
        aspect(static_cast<float>(w) / static_cast<float>(h)) {}

  Vec3 Direction(float fx, float fy) const {
    const float x = (2 * fx / width - 1) * pose.tan_half_fov_y * aspect;
    const float y = (1 - 2 * fy / height) * pose.tan_half_fov_y;
    return Normalize(pose.forward + pose.right * x + pose.up * y);
  }

  std::optional<std::array<float, 2>> Project(const Vec3& q) const {
    const Vec3 d = q - pose.position;
    const float z = Dot(d, pose.forward);
    if (z <= 0) {
      return std::nullopt;
    }
    const float x = Dot(d, pose.right) / (z * pose.tan_half_fov_y * aspect);
    const float y = Dot(d, pose.up) / (z * pose.tan_half_fov_y);
    return std::array<float, 2>{(x + 1) / 2 * width, (1 - y) / 2 * height};
  }
};

// Sub-pixel sample position in [0, 1)^2 (box) or around the centre (Gaussian, sigma 0.5 px,
// truncated at 1.5 px: filter importance sampling, so every sample has weight one).
std::array<float, 2> PixelOffset(PixelFilter filter, Pcg32& rng) {
  if (filter == PixelFilter::kBox) {
    return rng.Next2D();
  }
  constexpr float kSigma = 0.5f;
  constexpr float kRadius = 1.5f;
  for (int attempt = 0; attempt < 64; ++attempt) {
    const float r = kSigma * std::sqrt(-2 * std::log(1 - rng.NextFloat()));
    const float phi = 2 * kPi * rng.NextFloat();
    const float dx = r * std::cos(phi);
    const float dy = r * std::sin(phi);
    if (std::abs(dx) <= kRadius && std::abs(dy) <= kRadius) {
      return {0.5f + dx, 0.5f + dy};
    }
  }
  return {0.5f, 0.5f};
}

struct FrameContext {
  const Scene& scene;
  const RenderSettings& settings;
  int frame;
  const PathTracer& tracer;
  Projection current;
  Projection previous;
  std::vector<Transform> world_to_object;  // current frame, per object
  std::vector<Transform> previous_object_to_world;
  const CancellationToken* cancel = nullptr;  // checked between samples
};

// The camera ray of one sample: a time in the shutter interval (motion blur), the camera pose
// at that time, and a point on the lens (thin lens: every ray through the pixel's point on the
// focal plane). Draws random numbers only for the features the camera has, so a pinhole
// without motion blur renders exactly as before.
// `weight` (realistic lenses: vignetting; 0 when the lens blocks the ray) scales the sample.
void CameraRay(const FrameContext& ctx,
               float fx,
               float fy,
               Pcg32& rng,
               Vec3* origin,
               Vec3* dir,
               float* time,
               float* weight) {
  *weight = 1;
  const Camera& camera = ctx.scene.camera;
  *time = 0;
  const Projection* projection = &ctx.current;
  std::optional<Projection> moved;
  if (camera.motion_blur()) {
    *time = rng.NextFloat();
    if (camera.keys.size() > 1) {
      const float t = static_cast<float>(ctx.frame) + camera.shutter_open +
                      *time * (camera.shutter_close - camera.shutter_open);
      moved.emplace(camera.PoseAt(t), ctx.settings.width, ctx.settings.height);
      projection = &*moved;
    }
  }
  *origin = projection->pose.position;
  *dir = projection->Direction(fx, fy);
  if (camera.lens != nullptr) {
    // The film (sensor height, the image's aspect) behind the lens: the lens inverts the
    // image, so the film point of the image's right edge is on the left.
    const CameraPose& pose = projection->pose;
    const float h = camera.lens->sensor_height();
    const float w = h * projection->aspect;
    const float film_x = -(fx / projection->width - 0.5f) * w;
    const float film_y = -(0.5f - fy / projection->height) * h;
    Vec3 o, d;
    if (!camera.lens->GenerateRay(film_x, film_y, rng.Next2D(), &o, &d, weight)) {
      *weight = 0;
      return;
    }
    *origin = pose.position + pose.right * o.x + pose.up * o.y + pose.forward * o.z;
    *dir = Normalize(pose.right * d.x + pose.up * d.y + pose.forward * d.z);
    return;
  }
  if (camera.thin_lens()) {
    const auto disk = SampleUniformDisk(rng.Next2D());
    const CameraPose& pose = projection->pose;
    const Vec3 focus = *origin + *dir * (camera.focus_distance / Dot(*dir, pose.forward));
    *origin += (pose.right * disk[0] + pose.up * disk[1]) * camera.aperture_radius;
    *dir = Normalize(focus - *origin);
  }
}

// The shutter time of the frame itself (the AOVs show the scene at the frame).
float FrameTime(const Camera& camera) {
  if (!camera.motion_blur()) {
    return 0;
  }
  return std::clamp(-camera.shutter_open / (camera.shutter_close - camera.shutter_open), 0.0f,
                    1.0f);
}

struct TileCounters {
  int64_t rays = 0;
  int64_t nonfinite = 0;
};

// Renders samples [first, last) of pixel (x, y) into the accumulation. The final pass also
// resolves the beauty and traces the pixel-centre ray of the AOVs.
void RenderPixel(const FrameContext& ctx,
                 int x,
                 int y,
                 int first,
                 int last,
                 bool final_pass,
                 Accumulation* acc,
                 FrameImages* images,
                 TileCounters* counters) {
  const auto start = Clock::now();
  const RenderSettings& s = ctx.settings;
  const size_t index =
      static_cast<size_t>(y) * static_cast<size_t>(images->width) + static_cast<size_t>(x);
  Pcg32 rng = PixelRng(s.seed, ctx.frame, x, y);
  if (first > 0) {
    rng.set_state(acc->rng_state[index]);
  }
  Vec3 sum = acc->radiance_sum[index];
  PathCounters work;
  const float exposure = ctx.scene.camera.exposure;
  for (int i = first; i < last; ++i) {
    if (ctx.cancel != nullptr && ctx.cancel->IsCancelled()) {
      return;  // the frame is discarded: nothing of this pixel is kept
    }
    const auto offset = PixelOffset(s.filter, rng);
    Vec3 origin, dir;
    float time = 0, weight = 1;
    CameraRay(ctx, static_cast<float>(x) + offset[0], static_cast<float>(y) + offset[1], rng,
              &origin, &dir, &time, &weight);
    if (weight == 0) {
      continue;  // blocked by the lens: a black sample
    }
    Vec3 li = ctx.tracer.Li(origin, dir, rng, &work, time) * weight;
    if (!IsFinite(li)) {
      ++counters->nonfinite;
      li = Vec3(0);
    }
    sum += exposure == 1 ? li : li * exposure;
  }
  acc->radiance_sum[index] = sum;
  acc->rng_state[index] = rng.state();

  if (final_pass) {
    const float cx = static_cast<float>(x) + 0.5f;
    const float cy = static_cast<float>(y) + 0.5f;
    const Vec3 center_dir = ctx.current.Direction(cx, cy);
    ++work.rays;
    const PrimaryHit primary =
        ctx.tracer.TracePrimary(ctx.current.pose.position, center_dir, ctx.current.pose.forward,
                                FrameTime(ctx.scene.camera));
    images->depth[index] = primary.hit ? primary.depth : std::numeric_limits<float>::infinity();
    images->normal[index] = primary.normal;
    images->albedo[index] = primary.albedo;
    images->object_id[index] = primary.object_id;
    images->velocity[index] = {0, 0};
    if (primary.hit) {
      Vec3 previous_point = primary.position;
      if (primary.object >= 0) {
        const auto o = static_cast<size_t>(primary.object);
        previous_point =
            ctx.previous_object_to_world[o].Point(ctx.world_to_object[o].Point(primary.position));
      }
      const auto before = ctx.previous.Project(previous_point);
      if (before) {
        images->velocity[index] = {cx - (*before)[0], cy - (*before)[1]};
      }
    }
  }
  counters->rays += work.rays;
  if (s.capture_performance) {
    // Each pixel is written by exactly one thread: the PI needs no synchronisation.
    PerformanceImage& pi = acc->performance;
    pi[PiChannel::kTime][index] += static_cast<float>(SecondsSince(start));
    pi[PiChannel::kRays][index] += static_cast<float>(work.rays);
    pi[PiChannel::kSamples][index] += static_cast<float>(last - first);
    pi[PiChannel::kMaxDepth][index] =
        std::max(pi[PiChannel::kMaxDepth][index], static_cast<float>(work.max_depth));
    pi[PiChannel::kTextureSamples][index] += static_cast<float>(work.texture_samples);
    pi[PiChannel::kTexelBytes][index] += static_cast<float>(work.texel_bytes);
    pi[PiChannel::kMisses][index] += static_cast<float>(work.misses);
  }
}

}  // namespace

absl::StatusOr<std::vector<TileRect>> PlanTiles(const RenderSettings& s, int threads) {
  const TileRect frame{0, 0, s.width, s.height};
  const TileRect region = s.region.value_or(frame);
  if (region.empty() || region.x0 < 0 || region.y0 < 0 || region.x1 > s.width ||
      region.y1 > s.height) {
    return absl::InvalidArgumentError(
        absl::StrCat("region [", region.x0, ", ", region.x1, ") x [", region.y0, ", ", region.y1,
                     ") is empty or outside the ", s.width, "x", s.height, " frame"));
  }
  const bool needs_costs =
      s.subdivision != Subdivision::kFixed || s.tile_order == TileOrder::kCostDescending;
  if (!needs_costs) {
    return FixedTiles(region, s.tile_size);
  }
  const size_t pixels = static_cast<size_t>(s.width) * static_cast<size_t>(s.height);
  if (s.cost_map == nullptr || s.cost_map->size() != pixels) {
    return absl::InvalidArgumentError(
        absl::StrCat("the ", std::string(SubdivisionName(s.subdivision)),
                     " subdivision and cost order need a cost map of ", pixels, " values, got ",
                     s.cost_map ? s.cost_map->size() : 0));
  }
  const SummedAreaTable sat(s.width, s.height, *s.cost_map);
  std::vector<TileRect> tiles;
  switch (s.subdivision) {
    case Subdivision::kFixed:
      tiles = FixedTiles(region, s.tile_size);
      break;
    case Subdivision::kQuadTree: {
      constexpr int kTasksPerThread = 8;
      const double max_leaf = sat.Sum(region) / (kTasksPerThread * std::max(1, threads));
      tiles = QuadTreePartition(sat, region, max_leaf, 8);
      break;
    }
    case Subdivision::kKdTree:
      tiles =
          KdTreePartition(sat, region, static_cast<int>(FixedTiles(region, s.tile_size).size()));
      break;
    case Subdivision::kSortedPixels:
      tiles = FixedTiles(region, 1);
      break;
  }
  if (s.tile_order == TileOrder::kCostDescending) {
    SortByDescendingCost(sat, &tiles);
  }
  return tiles;
}

int64_t SceneMemory(const Scene& scene) {
  std::set<const void*> seen;
  int64_t bytes = 0;
  for (const Object& o : scene.objects) {
    if (o.mesh != nullptr && seen.insert(o.mesh.get()).second) {
      bytes += static_cast<int64_t>(o.mesh->positions.size() * sizeof(Vec3) +
                                    o.mesh->normals.size() * sizeof(Vec3) +
                                    o.mesh->uvs.size() * sizeof(o.mesh->uvs[0]) +
                                    o.mesh->triangles.size() * sizeof(o.mesh->triangles[0]));
    }
  }
  for (const Material& m : scene.materials) {
    if (m.base_color_texture != nullptr && seen.insert(m.base_color_texture.get()).second) {
      bytes += m.base_color_texture->bytes();
    }
    if (m.shader != nullptr) {
      for (const auto& t : m.shader->textures()) {
        if (t != nullptr && seen.insert(t.get()).second) {
          bytes += t->bytes();
        }
      }
    }
  }
  return bytes;
}

int64_t EstimateFrameMemory(const Scene& scene, const RenderSettings& settings) {
  const int64_t pixels = static_cast<int64_t>(settings.width) * settings.height;
  // beauty 12, depth 4, normal 12, albedo 12, id 4, velocity 8, radiance sums 12, rng 8.
  int64_t per_pixel = 72;
  if (settings.capture_performance) {
    per_pixel += kPiChannelCount * static_cast<int64_t>(sizeof(float));
  }
  int64_t geometry = 0;
  for (const Object& o : scene.objects) {
    if (o.mesh != nullptr) {
      // World-space vertices and indices for Embree plus its BVH (about 2 nodes per triangle).
      geometry += static_cast<int64_t>(o.mesh->positions.size()) * 16 +
                  static_cast<int64_t>(o.mesh->triangles.size()) * (12 + 128);
    }
  }
  constexpr int64_t kFixedOverhead = 16 << 20;  // thread stacks, tile plans, Embree device
  return pixels * per_pixel + geometry + kFixedOverhead;
}

Renderer::Renderer(RendererOptions options)
    : options_(options), device_(std::make_unique<EmbreeDevice>()) {}

Renderer::~Renderer() = default;

absl::StatusOr<std::shared_ptr<SceneGeometry>> Renderer::GeometryFor(const Scene& scene,
                                                                     float frame,
                                                                     bool* built) {
  *built = true;
  if (!options_.reuse_geometry) {
    return SceneGeometry::Build(scene, *device_, frame);
  }
  std::lock_guard lock(geometry_mu_);
  *built = geometry_ == nullptr || !geometry_->Matches(scene);
  if (*built) {
    geometry_.reset();  // release the old scene's memory before building the new one
    RN_ASSIGN_OR_RETURN(geometry_, SceneGeometry::Build(scene, *device_));
  }
  return geometry_;
}

absl::StatusOr<FrameResult> Renderer::RenderFrame(const Scene& scene,
                                                  int frame,
                                                  const RenderSettings& settings,
                                                  ProgressSink* progress,
                                                  const CancellationToken* cancel,
                                                  const Accumulation* resume) try {
  RN_RETURN_IF_ERROR(ValidateSettings(scene, settings));
  const int threads =
      options_.threads > 0 ? options_.threads : tbb::this_task_arena::max_concurrency();
  RN_ASSIGN_OR_RETURN(const std::vector<TileRect> tiles, PlanTiles(settings, threads));
  const auto start = Clock::now();
  const float f = static_cast<float>(frame);
  bool built = false;
  RN_ASSIGN_OR_RETURN(std::shared_ptr<SceneGeometry> shared, GeometryFor(scene, f, &built));
  // Deforming meshes are moved to this frame in place: no other frame may trace meanwhile.
  std::unique_lock<std::mutex> deform_lock;
  bool refitted = false;
  bool swapped = false;
  if (shared->deforms()) {
    deform_lock = std::unique_lock<std::mutex>(deform_mu_);
    shared->set_async_rebuild(options_.async_rebuild);
    RN_ASSIGN_OR_RETURN(const bool rebuilt, shared->Deform(scene, f, *device_));
    swapped = rebuilt && shared->last_rebuild_async();
    refitted = !rebuilt && !built;
    built = built || rebuilt;
  }
  RN_ASSIGN_OR_RETURN(const std::unique_ptr<EmbreeScene> geometry,
                      EmbreeScene::Build(scene, f, *device_, shared));
  FrameResult result;
  result.stats.bvh_seconds = SecondsSince(start);
  result.stats.bvh_rebuilt = built;
  result.stats.bvh_refitted = refitted;
  result.stats.bvh_swapped = swapped;

  const PathTracer tracer(scene, *geometry, settings);
  FrameContext ctx{scene,
                   settings,
                   frame,
                   tracer,
                   Projection(scene.camera.PoseAt(f), settings.width, settings.height),
                   Projection(scene.camera.PoseAt(f - 1), settings.width, settings.height),
                   {},
                   {},
                   cancel};
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    ctx.world_to_object.push_back(geometry->object_transforms()[i].Inverse());
    ctx.previous_object_to_world.push_back(scene.objects[i].TransformAt(f - 1));
  }

  const size_t pixels = static_cast<size_t>(settings.width) * static_cast<size_t>(settings.height);
  Accumulation acc;
  if (resume != nullptr) {
    if (resume->width != settings.width || resume->height != settings.height ||
        resume->frame != frame || resume->samples_done < 0 ||
        resume->samples_done >= settings.samples_per_pixel ||
        resume->radiance_sum.size() != pixels || resume->rng_state.size() != pixels ||
        (settings.capture_performance && (resume->performance.width != settings.width ||
                                          resume->performance.height != settings.height))) {
      return absl::InvalidArgumentError(absl::StrCat(
          "cannot continue frame ", frame, " at ", settings.width, "x", settings.height, ", ",
          settings.samples_per_pixel, " spp from a state of frame ", resume->frame, " at ",
          resume->width, "x", resume->height, " with ", resume->samples_done, " samples done"));
    }
    acc = *resume;
  } else {
    acc.width = settings.width;
    acc.height = settings.height;
    acc.frame = frame;
    acc.radiance_sum.assign(pixels, Vec3(0));
    acc.rng_state.assign(pixels, 0);
    if (settings.capture_performance) {
      acc.performance.Resize(settings.width, settings.height);
    }
  }

  FrameImages& images = result.images;
  images.width = settings.width;
  images.height = settings.height;
  images.depth.assign(pixels, 0);
  images.normal.assign(pixels, Vec3(0));
  images.albedo.assign(pixels, Vec3(0));
  images.object_id.assign(pixels, 0);
  images.velocity.assign(pixels, {0, 0});

  int64_t region_pixels = 0;
  for (const TileRect& t : tiles) {
    region_pixels += t.area();
  }
  const int spp = settings.aovs_only ? 0 : settings.samples_per_pixel;
  const int per_pass = settings.samples_per_pass > 0 ? settings.samples_per_pass : std::max(1, spp);
  const int first_pass_start = acc.samples_done;
  const int passes_left = std::max(1, (spp - first_pass_start + per_pass - 1) / per_pass);
  const int tiles_total = static_cast<int>(tiles.size()) * passes_left;
  const int64_t samples_total = region_pixels * spp;
  if (progress != nullptr) {
    progress->OnFrameStarted(frame, tiles_total, samples_total);
  }
  std::atomic<int> tiles_done{0};
  std::atomic<int64_t> cpu_nanoseconds{0};
  std::atomic<int64_t> samples_done{region_pixels * first_pass_start};
  std::atomic<int64_t> rays{0};
  std::atomic<int64_t> nonfinite{0};
  for (int pass = 0; pass < passes_left; ++pass) {
    const int first = first_pass_start + pass * per_pass;
    const int last = std::min(spp, first + per_pass);
    const bool final_pass = pass == passes_left - 1;
    const auto pass_start = Clock::now();
    auto render_tile = [&](size_t t) {
      if (cancel != nullptr && cancel->IsCancelled()) {
        return;  // checked between tiles
      }
      const TileRect& tile = tiles[t];
      TileCounters counters;
      const int64_t cpu_start = ThreadCpuNanoseconds();
      // Checked per pixel as well: one tile of an expensive scene can take minutes, and a
      // cancelled frame (or a node shutting down) must stop within a second.
      for (int y = tile.y0; y < tile.y1; ++y) {
        for (int x = tile.x0; x < tile.x1; ++x) {
          if (cancel != nullptr && cancel->IsCancelled()) {
            return;
          }
          RenderPixel(ctx, x, y, first, last, final_pass, &acc, &images, &counters);
        }
      }
      cpu_nanoseconds += ThreadCpuNanoseconds() - cpu_start;
      rays += counters.rays;
      nonfinite += counters.nonfinite;
      TileProgress p{frame,
                     tile,
                     ++tiles_done,
                     tiles_total,
                     samples_done += tile.area() * (last - first),
                     samples_total};
      if (progress != nullptr) {
        progress->OnTileDone(p);
      }
    };
    int pass_threads = progress != nullptr ? progress->PassThreads() : 0;
    if (pass_threads <= 0) {
      pass_threads = threads;
    }
    // A dynamic queue: each thread takes the next tile in plan order, so the order (scan or
    // most-expensive-first) is exactly the order work starts in.
    std::atomic<size_t> next_tile{0};
    tbb::task_arena arena(pass_threads);
    arena.execute([&] {
      tbb::parallel_for(0, pass_threads, [&](int) {
        for (size_t t = next_tile++; t < tiles.size(); t = next_tile++) {
          render_tile(t);
        }
      });
    });
    if (cancel != nullptr && cancel->IsCancelled()) {
      return absl::CancelledError(absl::StrCat("frame ", frame, " cancelled"));
    }
    acc.samples_done = last;
    acc.rays += rays.exchange(0);
    acc.nonfinite_samples += nonfinite.exchange(0);
    acc.render_seconds += SecondsSince(pass_start);
    if (!final_pass && progress != nullptr && !progress->OnPassDone(acc)) {
      return absl::AbortedError(absl::StrCat("frame ", frame, " stopped after ", last, " of ", spp,
                                             " samples per pixel"));
    }
  }

  images.beauty = std::move(acc.radiance_sum);
  for (Vec3& c : images.beauty) {
    c = c / static_cast<float>(settings.samples_per_pixel);
  }
  result.performance = std::move(acc.performance);

  double sum[3] = {0, 0, 0};
  for (const Vec3& c : images.beauty) {
    sum[0] += c.x;
    sum[1] += c.y;
    sum[2] += c.z;
  }
  const double n = static_cast<double>(pixels);  // of the whole frame
  result.stats.mean_rgb = Vec3(static_cast<float>(sum[0] / n), static_cast<float>(sum[1] / n),
                               static_cast<float>(sum[2] / n));
  result.stats.samples = samples_total;
  result.stats.rays = acc.rays;
  result.stats.nonfinite_samples = acc.nonfinite_samples;
  result.stats.tiles = static_cast<int>(tiles.size());
  result.stats.render_seconds =
      SecondsSince(start) + (resume != nullptr ? resume->render_seconds : 0);
  if (!settings.aovs_only && resume == nullptr && cpu_nanoseconds > 0) {
    // Rays per CPU second of the render threads: other load on the machine stretches wall time
    // but not this, so the rebuild policy reacts to the tree, not to the neighbours.
    shared->ReportThroughput(
        static_cast<double>(acc.rays) / (1e-9 * static_cast<double>(cpu_nanoseconds.load())),
        acc.rays);
  }
  return result;
} catch (const std::bad_alloc&) {
  return absl::ResourceExhaustedError(absl::StrCat("out of memory rendering frame ", frame, " at ",
                                                   settings.width, "x", settings.height));
}

}  // namespace rendernode::renderer
