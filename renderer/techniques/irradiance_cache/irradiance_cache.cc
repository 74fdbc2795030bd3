#include "renderer/techniques/irradiance_cache/irradiance_cache.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <limits>
#include <map>
#include <mutex>

#include <absl/strings/str_cat.h>
#include <tbb/parallel_for.h>

#include "renderer/core/sampling.h"
#include "renderer/materials/surface_shading.h"
#include "renderer/shade/shade_material.h"
#include "renderer/techniques/direct_light.h"

namespace rendernode::renderer {
namespace {

namespace fs = std::filesystem;

constexpr float kInfinity = std::numeric_limits<float>::infinity();
constexpr size_t kMaxScenes = 4;          // scenes whose records stay in memory
constexpr size_t kMaxFilesPerScene = 8;   // frames whose records stay on disk, per scene
constexpr size_t kMaxSceneDirs = 16;      // scenes whose records stay on disk
constexpr int64_t kRecordBytes = 256;     // a record with its grid entries, for the estimate
constexpr float kRenderMinWeight = 0.1f;  // below: a path-traced indirect sample instead

// The records of the scenes rendered lately, shared by the frames of one renderer.
struct IrradianceCacheStore {
  struct Entry {
    std::shared_ptr<const IrradianceRecords> records;
    int frame = 0;
    uint64_t used = 0;  // when last taken, for evicting the least recent scene
  };
  std::mutex mu;  // held while a frame builds its records: the next frame waits for them
  std::map<std::string, Entry> scenes;
  uint64_t clock = 0;
};

// Whether the BSDF at a surface is the plain Lambertian one (what irradiance turns into
// radiance by albedo / pi).
bool IsPlainDiffuse(const Material& material, const SurfaceShading& s) {
  return material.shader == nullptr ? material.type == MaterialType::kDiffuse
                                    : s.metallic <= 0 && s.transmission <= 0;
}

size_t RecordLimit(const RenderSettings& s) {
  return std::max<size_t>(1024, static_cast<size_t>(s.width) * static_cast<size_t>(s.height) / 4);
}

std::string FramePath(const std::string& dir, int frame) {
  return (fs::path(dir) / absl::StrCat(frame, ".ric")).string();
}

// Frames with records in `dir`, by their file names.
std::vector<int> StoredFrames(const std::string& dir) {
  std::vector<int> frames;
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > 4 && name.size() < 16 && name.ends_with(".ric") && name[0] != '.') {
      char* stop = nullptr;
      const long f = std::strtol(name.c_str(), &stop, 10);
      if (stop == name.c_str() + name.size() - 4) {
        frames.push_back(static_cast<int>(f));
      }
    }
  }
  return frames;
}

// Keeps the records of the kMaxFilesPerScene frames nearest `frame`, and of the
// kMaxSceneDirs scenes written last.
void PruneStoredFrames(const std::string& dir, int frame) {
  std::error_code ec;
  std::vector<std::pair<fs::file_time_type, fs::path>> scenes;
  for (fs::directory_iterator it(fs::path(dir).parent_path(), ec), end; !ec && it != end;
       it.increment(ec)) {
    if (it->is_directory(ec)) {
      scenes.emplace_back(it->last_write_time(ec), it->path());
    }
  }
  if (scenes.size() > kMaxSceneDirs) {
    std::sort(scenes.begin(), scenes.end(), std::greater<>());
    for (size_t i = kMaxSceneDirs; i < scenes.size(); ++i) {
      if (scenes[i].second != fs::path(dir)) {
        fs::remove_all(scenes[i].second, ec);
      }
    }
  }
  std::vector<int> frames = StoredFrames(dir);
  if (frames.size() <= kMaxFilesPerScene) {
    return;
  }
  std::sort(frames.begin(), frames.end(), [frame](int a, int b) {
    return std::abs(static_cast<int64_t>(a) - frame) < std::abs(static_cast<int64_t>(b) - frame);
  });
  for (size_t i = kMaxFilesPerScene; i < frames.size(); ++i) {
    fs::remove(FramePath(dir, frames[i]), ec);
  }
}

bool SameTransform(const Transform& a, const Transform& b) {
  return a.m == b.m;
}

}  // namespace

IrradianceCacheTechnique::IrradianceCacheTechnique(const FrameInputs& inputs)
    : inputs_(inputs),
      scene_(inputs.scene),
      geometry_(inputs.geometry),
      lights_(inputs.lights),
      settings_(inputs.settings),
      path_(inputs),
      diagonal_(std::max(1e-6f, inputs.geometry.extent())) {
  lookup_.accuracy = settings_.ic_accuracy;
  lookup_.min_pixels = settings_.ic_min_pixels;
  lookup_.max_pixels = settings_.ic_max_pixels;
  lookup_.eye = inputs.camera.pose().position;
  lookup_.pixel_spread = PixelSpreadAngle(scene_.camera, settings_.height);
  lookup_.min_weight = kRenderMinWeight;
  // Cells about the largest validity radius half a scene diagonal from the camera.
  const float cell =
      std::max(diagonal_ / 1024, lookup_.max_pixels * lookup_.pixel_spread * diagonal_ * 0.5f);
  if (settings_.max_depth < 2) {
    records_ = std::make_shared<IrradianceRecords>(cell);  // direct light only: no records
    return;
  }
  std::shared_ptr<IrradianceCacheStore> store;
  std::unique_lock<std::mutex> lock;
  std::string dir;
  if (inputs.states != nullptr && !scene_.content_hash.empty()) {  // kept only by identity
    store = inputs.states->Get<IrradianceCacheStore>(
        "irradiance_cache", [] { return std::make_shared<IrradianceCacheStore>(); });
    lock = std::unique_lock<std::mutex>(store->mu);
    if (!inputs.states->cache_dir().empty()) {
      dir = (fs::path(inputs.states->cache_dir()) / "irradiance" / scene_.content_hash).string();
    }
  }
  std::shared_ptr<const IrradianceRecords> base;
  int base_frame = inputs.frame;
  if (store != nullptr) {
    const auto it = store->scenes.find(scene_.content_hash);
    if (it != store->scenes.end()) {
      base = it->second.records;
      base_frame = it->second.frame;
    }
  }
  if (!dir.empty() && (base == nullptr || base_frame != inputs.frame)) {
    // A restarted node, or another frame's records: exactly this frame's if stored, else the
    // nearest stored frame's (unless memory holds some already).
    std::vector<int> frames = StoredFrames(dir);
    std::sort(frames.begin(), frames.end(), [&](int a, int b) {
      return std::abs(static_cast<int64_t>(a) - inputs.frame) <
             std::abs(static_cast<int64_t>(b) - inputs.frame);
    });
    for (const int f : frames) {
      if (f != inputs.frame && base != nullptr) {
        break;
      }
      absl::StatusOr<IrradianceRecords> read =
          IrradianceRecords::Read(FramePath(dir, f), scene_.content_hash, f, cell);
      if (read.ok()) {
        base = std::make_shared<const IrradianceRecords>(*std::move(read));
        base_frame = f;
        break;
      }
      std::error_code ec;
      fs::remove(FramePath(dir, f), ec);  // malformed: not tried again
    }
  }
  if (base != nullptr && base_frame == inputs.frame) {
    records_ = base;  // this frame's own records: the same image as before
    reused_ = base->size();
  } else {
    IrradianceRecords working = base != nullptr ? *base : IrradianceRecords(cell);
    if (base != nullptr) {
      bool emitter_moved = false;
      const std::vector<Bounds3> moved = MovedBetween(base_frame, inputs.frame, &emitter_moved);
      if (emitter_moved) {
        invalidated_ = working.size();
        working = IrradianceRecords(cell);
      } else {
        invalidated_ = working.Invalidate(moved, settings_.ic_motion_tolerance);
      }
    }
    reused_ = working.size();
    Prime(&working);
    if (inputs.cancel != nullptr && inputs.cancel->IsCancelled()) {
      records_ = std::make_shared<const IrradianceRecords>(std::move(working));
      return;  // the frame is discarded: nothing is kept
    }
    working.KeepNewest(RecordLimit(settings_));
    records_ = std::make_shared<const IrradianceRecords>(std::move(working));
    if (!dir.empty()) {
      std::error_code ec;
      fs::create_directories(dir, ec);
      // A cache that cannot be written is only slower next time.
      if (!ec &&
          records_->Write(FramePath(dir, inputs.frame), scene_.content_hash, inputs.frame).ok()) {
        PruneStoredFrames(dir, inputs.frame);
      }
    }
  }
  if (store != nullptr) {
    IrradianceCacheStore::Entry& entry = store->scenes[scene_.content_hash];
    entry = {records_, inputs.frame, ++store->clock};
    while (store->scenes.size() > kMaxScenes) {
      auto oldest = store->scenes.begin();
      for (auto it = store->scenes.begin(); it != store->scenes.end(); ++it) {
        if (it->second.used < oldest->second.used) {
          oldest = it;
        }
      }
      store->scenes.erase(oldest);
    }
  }
}

std::vector<Bounds3> IrradianceCacheTechnique::MovedBetween(int from,
                                                            int to,
                                                            bool* emitter_moved) const {
  std::vector<Bounds3> moved;
  const int lo = std::min(from, to), hi = std::max(from, to);
  // At most 256 frames of the interval are looked at; the swept box is their union.
  const int step = std::max(1, (hi - lo) / 256);
  for (const Object& o : scene_.objects) {
    if (!o.deforms() && o.keys.size() < 2) {
      continue;  // static
    }
    const Transform start = o.TransformAt(static_cast<float>(lo));
    Bounds3 swept = WorldBounds(o, start);
    bool moves = o.deforms();
    for (int f = lo;; f = std::min(hi, f + step)) {
      const Transform at = o.TransformAt(static_cast<float>(f));
      moves = moves || !SameTransform(at, start);
      const Bounds3 b = WorldBounds(o, at);
      swept.Extend(b.lo);
      swept.Extend(b.hi);
      if (f == hi) {
        break;
      }
    }
    if (moves) {
      moved.push_back(swept);
      const Material& m = scene_.materials[static_cast<size_t>(o.material)];
      *emitter_moved =
          *emitter_moved || !IsBlack(m.emission) ||
          (m.shader != nullptr && m.shader->program().output(ShadeOutput::kEmission) >= 0 &&
           !m.shader->program().ConstantOutput(ShadeOutput::kEmission, nullptr));
    }
  }
  return moved;
}

IrradianceCacheTechnique::Site IrradianceCacheTechnique::SiteAt(const Vec3& origin,
                                                                const Vec3& dir,
                                                                float time,
                                                                WorkCounters* work) const {
  Site site;
  ++work->rays;
  if (!geometry_.Intersect(origin, dir, kInfinity, &site.hit, time) || site.hit.light >= 0) {
    return site;
  }
  const Material& material = scene_.materials[static_cast<size_t>(
      scene_.objects[static_cast<size_t>(site.hit.object)].material)];
  const SurfaceShading shading =
      ShadeSurface(scene_, material, site.hit, dir, site.hit.t * lookup_.pixel_spread, work);
  OrientForShading(material, shading, dir, &site.hit);
  site.diffuse = IsPlainDiffuse(material, shading);
  return site;
}

IrradianceRecord IrradianceCacheTechnique::ComputeRecord(const SurfaceHit& hit,
                                                         Pcg32& rng,
                                                         WorkCounters* work) const {
  // M x N strata of the cosine-weighted hemisphere, N about pi M (square cells).
  const int m = std::max(2, static_cast<int>(std::lround(std::sqrt(settings_.ic_samples / kPi))));
  const int n = std::max(4, settings_.ic_samples / m);
  const Frame frame = Frame::FromNormal(hit.ns);
  std::vector<Vec3> radiance(static_cast<size_t>(m * n));
  std::vector<float> distance(static_cast<size_t>(m * n));
  std::vector<float> tan_theta(static_cast<size_t>(m * n));
  for (int j = 0; j < m; ++j) {
    for (int k = 0; k < n; ++k) {
      const auto u = rng.Next2D();
      const float sin2 = (static_cast<float>(j) + u[0]) / static_cast<float>(m);
      const float sin_t = std::sqrt(sin2), cos_t = std::sqrt(std::max(0.0f, 1 - sin2));
      const float phi = 2 * kPi * (static_cast<float>(k) + u[1]) / static_cast<float>(n);
      const Vec3 dir = frame.ToWorld(Vec3(sin_t * std::cos(phi), sin_t * std::sin(phi), cos_t));
      const size_t c = static_cast<size_t>(j * n + k);
      radiance[c] = path_.Reflected(OffsetRayOrigin(hit, dir), dir, hit.time, MediumStack{},
                                    settings_.max_depth - 1, &distance[c], rng, work);
      tan_theta[c] = sin_t / std::max(cos_t, 1e-3f);
    }
  }
  IrradianceRecord r;
  r.p = hit.p;
  r.n = hit.ns;
  r.frame = inputs_.frame;
  const float cell_weight = kPi / static_cast<float>(m * n);
  double inverse_sum = 0;
  bool escaped = false;
  Vec3 rot_local[3] = {Vec3(0), Vec3(0), Vec3(0)};
  Vec3 trans_local[3] = {Vec3(0), Vec3(0), Vec3(0)};
  auto add = [](Vec3* g, const Vec3& axis, const Vec3& amount) {
    g[0] += axis * amount.x;
    g[1] += axis * amount.y;
    g[2] += axis * amount.z;
  };
  auto inverse = [](float a, float b) {
    const float d = std::min(a, b);
    return std::isfinite(d) && d > 0 ? 1 / d : 0.0f;
  };
  for (int k = 0; k < n; ++k) {
    const float phi = 2 * kPi * (static_cast<float>(k) + 0.5f) / static_cast<float>(n);
    const float phi_minus = 2 * kPi * static_cast<float>(k) / static_cast<float>(n);
    const Vec3 u_k(std::cos(phi), std::sin(phi), 0);
    const Vec3 v_k(-std::sin(phi), std::cos(phi), 0);
    const Vec3 v_minus(-std::sin(phi_minus), std::cos(phi_minus), 0);
    const int k_prev = (k + n - 1) % n;
    Vec3 tan_sum(0);
    for (int j = 0; j < m; ++j) {
      const size_t c = static_cast<size_t>(j * n + k);
      r.e += radiance[c] * cell_weight;
      tan_sum += radiance[c] * (-tan_theta[c]);
      if (std::isfinite(distance[c])) {
        inverse_sum += distance[c] > 0 ? 1.0 / distance[c] : 0.0;
        r.visibility = std::max(r.visibility, distance[c]);
      } else {
        escaped = true;
      }
      // Walls between cells: elevation (j - 1 | j) along u_k, azimuth (k - 1 | k) along v_k-.
      const float sin_minus = std::sqrt(static_cast<float>(j) / static_cast<float>(m));
      const float sin_plus = std::sqrt(static_cast<float>(j + 1) / static_cast<float>(m));
      if (j > 0) {
        const size_t below = static_cast<size_t>((j - 1) * n + k);
        const float cos2 = 1 - sin_minus * sin_minus;
        add(trans_local, u_k,
            (radiance[c] - radiance[below]) * (2 * kPi / static_cast<float>(n) * sin_minus * cos2 *
                                               inverse(distance[c], distance[below])));
      }
      const size_t side = static_cast<size_t>(j * n + k_prev);
      add(trans_local, v_minus,
          (radiance[c] - radiance[side]) *
              ((sin_plus - sin_minus) * inverse(distance[c], distance[side])));
    }
    add(rot_local, v_k, tan_sum * cell_weight);
  }
  for (size_t c = 0; c < 3; ++c) {
    r.grad_r[c] = frame.ToWorld(rot_local[c]);
    r.grad_t[c] = frame.ToWorld(trans_local[c]);
  }
  const double hits = static_cast<double>(m * n);
  r.radius = inverse_sum > 0 ? static_cast<float>(hits / inverse_sum) : diagonal_;
  r.radius = std::min(r.radius, 0.32f * diagonal_);
  // The gradient clamp: the extrapolation may not change the estimate by more than itself.
  const float e_max = MaxComponent(r.e);
  const float g_max = std::max({Length(r.grad_t[0]), Length(r.grad_t[1]), Length(r.grad_t[2])});
  if (g_max > 0 && e_max > 0) {
    r.radius = std::min(r.radius, e_max / g_max);
  }
  r.radius = std::max(r.radius, 1e-6f * diagonal_);
  if (escaped) {
    r.visibility = diagonal_;  // the sky is visible: any moving object may come in between
  }
  return r;
}

std::optional<IrradianceRecord> IrradianceCacheTechnique::RecordAt(const Vec3& origin,
                                                                   const Vec3& dir,
                                                                   Pcg32& rng) const {
  WorkCounters work;
  const Site site = SiteAt(origin, dir, inputs_.camera.FrameTime(), &work);
  if (!site.diffuse) {
    return std::nullopt;
  }
  return ComputeRecord(site.hit, rng, &work);
}

void IrradianceCacheTechnique::Prime(IrradianceRecords* records) {
  const TileRect area = settings_.RenderArea();
  IrradianceLookup covering = lookup_;
  covering.min_weight = 0.5f;
  const float time = inputs_.camera.FrameTime();
  const Vec3 eye = inputs_.camera.pose().position;
  const CancellationToken* cancel = inputs_.cancel;
  // Strides 8, 4, 2, 1, then every pixel again until all are covered: records added later
  // clamp the radii of their neighbours, which can uncover a centre covered before. Bounded;
  // the next frame finds any centre still uncovered.
  constexpr int kLevels[] = {8, 4, 2, 1, 1, 1, 1};
  for (size_t level = 0; level < std::size(kLevels); ++level) {
    const int stride = kLevels[level];
    std::vector<std::array<int, 2>> pixels;
    for (int y = area.y0; y < area.y1; y += stride) {
      for (int x = area.x0; x < area.x1; x += stride) {
        const bool earlier = level > 0 && level < 4 && (x - area.x0) % (2 * stride) == 0 &&
                             (y - area.y0) % (2 * stride) == 0;
        if (!earlier) {
          pixels.push_back({x, y});
        }
      }
    }
    std::vector<Site> sites(pixels.size());
    std::vector<char> needed(pixels.size(), 0);
    tbb::parallel_for(size_t{0}, pixels.size(), [&](size_t i) {
      if (cancel != nullptr && cancel->IsCancelled()) {
        return;
      }
      WorkCounters work;
      const Vec3 dir = inputs_.camera.Direction(static_cast<float>(pixels[i][0]) + 0.5f,
                                                static_cast<float>(pixels[i][1]) + 0.5f);
      sites[i] = SiteAt(eye, dir, time, &work);
      Vec3 e;
      needed[i] =
          sites[i].diffuse && !records->Interpolate(sites[i].hit.p, sites[i].hit.ns, covering, &e);
    });
    std::vector<IrradianceRecord> made(pixels.size());
    tbb::parallel_for(size_t{0}, pixels.size(), [&](size_t i) {
      if (!needed[i] || (cancel != nullptr && cancel->IsCancelled())) {
        return;
      }
      WorkCounters work;
      Pcg32 rng =
          SequenceRng(settings_.seed ^ 0x1c0ffee, inputs_.frame,
                      static_cast<uint64_t>(pixels[i][1]) * static_cast<uint64_t>(settings_.width) +
                          static_cast<uint64_t>(pixels[i][0]));
      made[i] = ComputeRecord(sites[i].hit, rng, &work);
    });
    if (cancel != nullptr && cancel->IsCancelled()) {
      return;
    }
    // Added in pixel order: the cache does not depend on the threads.
    size_t added = 0;
    for (size_t i = 0; i < pixels.size(); ++i) {
      if (needed[i]) {
        records->Add(made[i], covering);
        ++added;
      }
    }
    computed_ += added;
    if (level >= 3 && added == 0) {
      return;  // every centre is covered
    }
  }
}

Vec3 IrradianceCacheTechnique::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const {
  SurfaceHit hit;
  ++work->rays;
  if (!geometry_.Intersect(ray.origin, ray.dir, kInfinity, &hit, ray.time)) {
    ++work->misses;
    const Light* env = lights_.environment();
    return env != nullptr ? EnvironmentRadiance(*env, ray.dir) : Vec3(0);
  }
  if (hit.light >= 0) {
    return lights_.QuadEmission(static_cast<size_t>(hit.light), ray.dir);
  }
  const Material& material =
      scene_
          .materials[static_cast<size_t>(scene_.objects[static_cast<size_t>(hit.object)].material)];
  const SurfaceShading shading =
      ShadeSurface(scene_, material, hit, ray.dir, hit.t * lookup_.pixel_spread, work);
  if (!IsPlainDiffuse(material, shading)) {
    return path_.Li(ray, rng, work);  // what the cache cannot shade: the path tracer's sample
  }
  Vec3 radiance(0);
  if (Dot(hit.ng, ray.dir) < 0) {
    radiance += shading.emission + material.emission;
  }
  const bool transmissive = OrientForShading(material, shading, ray.dir, &hit);
  const Frame frame = Frame::FromNormal(hit.ns);
  const Vec3 wo = frame.ToLocal(-ray.dir);
  const DiffuseBsdf bsdf(shading.color);
  if (!lights_.empty()) {
    radiance +=
        SampleDirectLight(lights_, geometry_, LightSampling::kLightOnly,
                          ScatterPoint<Bsdf>{bsdf, frame, wo, hit, transmissive}, rng, work);
  }
  if (settings_.max_depth < 2) {
    return radiance;
  }
  Vec3 e;
  if (records_->Interpolate(hit.p, hit.ns, lookup_, &e)) {
    return radiance + shading.color * (e / kPi);
  }
  // Not covered (a jittered sample past an edge): one cosine-weighted path-traced sample.
  const Vec3 dir = frame.ToWorld(SampleCosineHemisphere(rng.Next2D()));
  return radiance + shading.color * path_.Reflected(OffsetRayOrigin(hit, dir), dir, ray.time,
                                                    MediumStack{}, settings_.max_depth - 1, nullptr,
                                                    rng, work);
}

void IrradianceCacheTechnique::ReportCounters(
    std::vector<std::pair<std::string, double>>* counters) const {
  counters->emplace_back("irradiance_cache.records", static_cast<double>(records_->size()));
  counters->emplace_back("irradiance_cache.records_computed", static_cast<double>(computed_));
  counters->emplace_back("irradiance_cache.records_reused", static_cast<double>(reused_));
  counters->emplace_back("irradiance_cache.records_invalidated", static_cast<double>(invalidated_));
}

TechniqueInfo IrradianceCacheInfo() {
  TechniqueInfo info;
  info.name = "irradiance_cache";
  info.summary =
      "irradiance caching with gradients, records kept across frames (biased: smooth indirect "
      "light on diffuse surfaces)";
  info.unbiased = false;
  info.relative_cost = 30;
  info.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<IrradianceCacheTechnique>(inputs);
  };
  info.cannot_render = [](const Material& m) -> std::string {
    if (m.shader == nullptr && m.type != MaterialType::kDiffuse) {
      return absl::StrCat("it is a ",
                          m.type == MaterialType::kConductor    ? "conductor"
                          : m.type == MaterialType::kDielectric ? "dielectric"
                                                                : "medium interface",
                          ", and the cache holds irradiance, which only a diffuse surface turns "
                          "into radiance; render it with \"path\"");
    }
    return "";
  };
  info.memory = [](const Scene&, const RenderSettings& s) -> int64_t {
    return 2 * static_cast<int64_t>(RecordLimit(s)) * kRecordBytes;  // the store's and the frame's
  };
  return info;
}

}  // namespace rendernode::renderer
