#include "renderer/frame/frame_loop.h"

#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <span>
#include <vector>

#include <absl/strings/str_cat.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "renderer/core/sampling.h"
#include "renderer/film/pixel_filter.h"
#include "renderer/frame/adaptive_sampling.h"

namespace rendernode::renderer {
namespace {

using Clock = std::chrono::steady_clock;

int64_t ThreadCpuNanoseconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<int64_t>(t.tv_sec) * 1000000000 + t.tv_nsec;
}

struct TileCounters {
  int64_t samples = 0;  // camera samples taken
  int64_t rays = 0;
  int64_t nonfinite = 0;
};

// Adds one pixel's work to the performance image. Each pixel is written by exactly one thread:
// the PI needs no synchronisation.
void RecordWork(
    size_t index, const WorkCounters& work, int samples, double seconds, PerformanceImage* pi) {
  (*pi)[PiChannel::kTime][index] += static_cast<float>(seconds);
  (*pi)[PiChannel::kRays][index] += static_cast<float>(work.rays);
  (*pi)[PiChannel::kSamples][index] += static_cast<float>(samples);
  (*pi)[PiChannel::kMaxDepth][index] =
      std::max((*pi)[PiChannel::kMaxDepth][index], static_cast<float>(work.max_depth));
  (*pi)[PiChannel::kTextureSamples][index] += static_cast<float>(work.texture_samples);
  (*pi)[PiChannel::kTexelBytes][index] += static_cast<float>(work.texel_bytes);
  (*pi)[PiChannel::kMisses][index] += static_cast<float>(work.misses);
}

// One pixel's samples of a pass: [next, last), with adaptive sampling from the pixel's own count
// (none for a pixel that stopped); the running sums and generator until they are written back.
struct PixelSamples {
  int x = 0, y = 0;
  size_t index = 0;
  int first = 0, next = 0, last = 0;
  bool adaptive = false;
  Pcg32 rng{0, 0};
  Vec3 sum, odd_sum;
  WorkCounters work;
};

PixelSamples BeginPixel(const FrameLoopInputs& in,
                        int x,
                        int y,
                        int first,
                        int last,
                        const Accumulation& acc,
                        const FrameImages& images) {
  PixelSamples p;
  p.x = x;
  p.y = y;
  p.index = static_cast<size_t>(y) * static_cast<size_t>(images.width) + static_cast<size_t>(x);
  p.adaptive = !acc.active.empty();
  if (p.adaptive) {
    first = acc.active[p.index] != 0 ? acc.pixel_samples[p.index] : last;
  }
  p.first = p.next = first;
  p.last = last;
  p.rng = PixelRng(in.settings.seed, in.frame, x, y);
  if (first > 0) {
    p.rng.set_state(acc.rng_state[p.index]);
  }
  p.sum = acc.radiance_sum[p.index];
  p.odd_sum = p.adaptive ? acc.odd_sum[p.index] : Vec3(0);
  return p;
}

// The camera ray of the pixel's next sample (weight 0: blocked by the lens, a black sample).
CameraRay NextCameraRay(const FrameLoopInputs& in, PixelSamples* p) {
  const auto offset = PixelOffset(in.settings.filter, p->rng);
  return in.camera.Generate(static_cast<float>(p->x) + offset[0],
                            static_cast<float>(p->y) + offset[1], p->rng);
}

// Adds sample `i` (radiance `li`, already times its camera ray's weight) to the pixel's sums.
void AddSample(const FrameLoopInputs& in, int i, Vec3 li, PixelSamples* p, TileCounters* counters) {
  if (!IsFinite(li)) {
    ++counters->nonfinite;
    li = Vec3(0);
  }
  const float exposure = in.scene.camera.exposure;
  li = exposure == 1 ? li : li * exposure;
  p->sum += li;
  if (p->adaptive && (i & 1) != 0) {
    p->odd_sum += li;
  }
}

// Writes the pixel's samples back into the accumulation; the final pass also traces the
// pixel-centre ray of the AOVs. `seconds`: the time its samples took.
void FinishPixel(const FrameLoopInputs& in,
                 bool final_pass,
                 double seconds,
                 PixelSamples* p,
                 Accumulation* acc,
                 FrameImages* images,
                 TileCounters* counters) {
  if (p->first < p->last) {
    acc->radiance_sum[p->index] = p->sum;
    acc->rng_state[p->index] = p->rng.state();
    if (p->adaptive) {
      acc->odd_sum[p->index] = p->odd_sum;
      acc->pixel_samples[p->index] = p->last;
    }
    counters->samples += p->last - p->first;
  } else if (!final_pass) {
    return;  // a pixel that stopped sampling: nothing to record
  }
  if (final_pass) {
    const auto start = Clock::now();
    in.aovs.TracePixel(p->x, p->y, images, &p->work);
    seconds += SecondsSince(start);
  }
  counters->rays += p->work.rays;
  if (in.settings.capture_performance) {
    RecordWork(p->index, p->work, p->last - p->first, seconds, &acc->performance);
  }
}

// Renders the pass's samples of pixel (x, y) one after another. False when cancelled (the frame
// is then discarded: nothing of this pixel is kept).
bool RenderPixel(const FrameLoopInputs& in,
                 int x,
                 int y,
                 int first,
                 int last,
                 bool final_pass,
                 Accumulation* acc,
                 FrameImages* images,
                 TileCounters* counters) {
  const auto start = Clock::now();
  PixelSamples p = BeginPixel(in, x, y, first, last, *acc, *images);
  for (; p.next < p.last; ++p.next) {
    if (in.cancel != nullptr && in.cancel->IsCancelled()) {
      return false;
    }
    const CameraRay ray = NextCameraRay(in, &p);
    if (ray.weight != 0) {
      AddSample(in, p.next, in.technique.Li(ray, p.rng, &p.work) * ray.weight, &p, counters);
    }
  }
  FinishPixel(in, final_pass, SecondsSince(start), &p, acc, images, counters);
  return true;
}

// Pixels a technique that traces in batches gets at a time: a row or more of a tile, whose
// camera rays Embree traces as one coherent stream.
constexpr size_t kBatchPixels = 256;

// Renders the pass's samples of `pixels` (a run of one tile) in rounds: each round takes the next
// sample of every pixel that still needs one, and the technique traces them as one batch. Each
// pixel draws from its own generator in the order RenderPixel would, so the image is the same.
// The time of the rounds is shared among the pixels by the rays they traced. False when
// cancelled.
bool RenderBatch(const FrameLoopInputs& in,
                 std::span<PixelSamples> pixels,
                 bool final_pass,
                 Accumulation* acc,
                 FrameImages* images,
                 TileCounters* counters) {
  const auto start = Clock::now();
  std::vector<CameraRay> rays;
  std::vector<Pcg32*> rngs;
  std::vector<WorkCounters*> work;
  std::vector<size_t> owner;  // the pixel of each ray
  std::vector<Vec3> radiance;
  for (;;) {
    if (in.cancel != nullptr && in.cancel->IsCancelled()) {
      return false;
    }
    rays.clear();
    rngs.clear();
    work.clear();
    owner.clear();
    bool sampled = false;
    for (size_t k = 0; k < pixels.size(); ++k) {
      PixelSamples& p = pixels[k];
      if (p.next >= p.last) {
        continue;
      }
      sampled = true;
      const CameraRay ray = NextCameraRay(in, &p);
      if (ray.weight == 0) {
        ++p.next;
        continue;
      }
      rays.push_back(ray);
      rngs.push_back(&p.rng);
      work.push_back(&p.work);
      owner.push_back(k);
    }
    if (!sampled) {
      break;
    }
    radiance.resize(rays.size());
    in.technique.LiBatch(rays, rngs, work, radiance);
    for (size_t j = 0; j < rays.size(); ++j) {
      PixelSamples& p = pixels[owner[j]];
      AddSample(in, p.next++, radiance[j] * rays[j].weight, &p, counters);
    }
  }
  const double seconds = SecondsSince(start);
  int64_t rays_total = 0;
  for (const PixelSamples& p : pixels) {
    rays_total += p.work.rays;
  }
  for (PixelSamples& p : pixels) {
    const double share = rays_total > 0 ? static_cast<double>(p.work.rays) / rays_total
                                        : 1.0 / static_cast<double>(pixels.size());
    FinishPixel(in, final_pass, seconds * share, &p, acc, images, counters);
  }
  return true;
}

int PassThreads(const FrameLoopInputs& in) {
  const int threads = in.progress != nullptr ? in.progress->PassThreads() : 0;
  return threads > 0 ? threads : in.threads;
}

// Tiles one render thread takes at a time: one tile, or once pixels stop, consecutive tiles of
// the pass's order whose still-sampling pixels together fill a batch (see TileGroups).
using TileGroup = std::vector<size_t>;

// Shared by the render threads of one pass.
struct PassState {
  int first = 0, last = 0;
  const std::vector<TileGroup>* groups = nullptr;  // in the order to hand out; null: planned
  bool final_pass = false;
  int tiles_total = 0;
  int64_t samples_total = 0;
  std::atomic<size_t> next_group{0};
  std::atomic<int>* tiles_done = nullptr;
  std::atomic<int64_t>* samples_done = nullptr;
  std::atomic<int64_t> cpu_nanoseconds{0};
  std::atomic<int64_t> rays{0};
  std::atomic<int64_t> nonfinite{0};
};

// Renders the pass's samples of one tile's pixels; false when cancelled. Pixels of a technique
// that traces in batches are collected into `batch` (possibly across the tiles of a group) and
// rendered whenever it is full; only those that still sample join it, so batches stay full once
// pixels stop. Those that stopped only trace their AOVs, in the final pass.
bool RenderTilePixels(const FrameLoopInputs& in,
                      const TileRect& tile,
                      const PassState& pass,
                      std::vector<PixelSamples>* batch,
                      Accumulation* acc,
                      FrameImages* images,
                      TileCounters* counters) {
  // Checked per pixel (per batch round) as well: one tile of an expensive scene can take
  // minutes, and a cancelled frame (or a node shutting down) must stop within a second.
  if (!in.technique.batches()) {
    for (int y = tile.y0; y < tile.y1; ++y) {
      for (int x = tile.x0; x < tile.x1; ++x) {
        if (!RenderPixel(in, x, y, pass.first, pass.last, pass.final_pass, acc, images, counters)) {
          return false;
        }
      }
    }
    return true;
  }
  for (int y = tile.y0; y < tile.y1; ++y) {
    for (int x = tile.x0; x < tile.x1; ++x) {
      PixelSamples p = BeginPixel(in, x, y, pass.first, pass.last, *acc, *images);
      if (p.first >= p.last) {
        FinishPixel(in, pass.final_pass, 0, &p, acc, images, counters);
        continue;
      }
      batch->push_back(std::move(p));
      if (batch->size() == kBatchPixels) {
        if (!RenderBatch(in, *batch, pass.final_pass, acc, images, counters)) {
          return false;
        }
        batch->clear();
      }
    }
  }
  return true;
}

void RenderTiles(const FrameLoopInputs& in,
                 std::span<const size_t> group,
                 PassState* pass,
                 Accumulation* acc,
                 FrameImages* images) {
  if (in.cancel != nullptr && in.cancel->IsCancelled()) {
    return;  // checked between tiles
  }
  TileCounters counters;
  const int64_t cpu_start = ThreadCpuNanoseconds();
  std::vector<PixelSamples> batch;
  for (const size_t t : group) {
    if (!RenderTilePixels(in, in.tiles[t], *pass, &batch, acc, images, &counters)) {
      return;
    }
  }
  if (!batch.empty() && !RenderBatch(in, batch, pass->final_pass, acc, images, &counters)) {
    return;
  }
  pass->cpu_nanoseconds += ThreadCpuNanoseconds() - cpu_start;
  pass->rays += counters.rays;
  pass->nonfinite += counters.nonfinite;
  const int64_t samples_done = *pass->samples_done += counters.samples;
  for (const size_t t : group) {
    TileProgress p{in.frame,          in.tiles[t],  ++*pass->tiles_done,
                   pass->tiles_total, samples_done, pass->samples_total};
    if (in.progress != nullptr) {
      in.progress->OnTileDone(p);
    }
  }
}

// Once pixels stop, the work of a pass gathers in a few tiles. The tiles are handed out most
// active pixels first (longest processing time first), so no thread is left with one at the
// end, and tiles with fewer active pixels than a batch are grouped with the tiles after them
// until the group fills one (Embree traces a batch's rays as one stream; small batches trace
// each ray dearer).
std::vector<TileGroup> TileGroups(const std::vector<TileRect>& tiles,
                                  const Accumulation& acc,
                                  int threads) {
  std::vector<int64_t> active(tiles.size());
  std::vector<size_t> order(tiles.size());
  for (size_t t = 0; t < tiles.size(); ++t) {
    active[t] = CountActive(acc, tiles[t]);
    order[t] = t;
  }
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return active[a] > active[b]; });
  // At least four groups a thread while there are pixels for them.
  int64_t total = 0;
  for (const int64_t a : active) {
    total += a;
  }
  const int64_t target = std::clamp<int64_t>(total / (4 * std::max(1, threads)), 1,
                                             static_cast<int64_t>(kBatchPixels));
  std::vector<TileGroup> groups;
  int64_t filled = target;
  for (const size_t t : order) {
    if (filled >= target) {
      groups.emplace_back();
      filled = 0;
    }
    groups.back().push_back(t);
    filled += active[t];
  }
  return groups;
}

// A dynamic queue: each thread takes the next tile (or group) in plan order, so the order (scan
// or most-expensive-first) is exactly the order work starts in.
void RunPass(const FrameLoopInputs& in, PassState* pass, Accumulation* acc, FrameImages* images) {
  const int threads = PassThreads(in);
  const size_t count = pass->groups != nullptr ? pass->groups->size() : in.tiles.size();
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_for(0, threads, [&](int) {
      for (size_t g = pass->next_group++; g < count; g = pass->next_group++) {
        if (pass->groups != nullptr) {
          RenderTiles(in, (*pass->groups)[g], pass, acc, images);
        } else {
          RenderTiles(in, std::span<const size_t>(&g, 1), pass, acc, images);
        }
      }
    });
  });
}

}  // namespace

absl::Status RunSamplePasses(const FrameLoopInputs& in,
                             Accumulation* acc,
                             FrameImages* images,
                             FrameLoopTotals* totals) {
  const RenderSettings& settings = in.settings;
  const TileRect area = settings.RenderArea();
  const int64_t region_pixels = area.area();
  const int spp = settings.aovs_only ? 0 : settings.samples_per_pixel;
  const int min_pass = settings.samples_per_pass > 0 ? settings.samples_per_pass : std::max(1, spp);
  int per_pass = min_pass;
  // Passes end every per_pass samples and wherever adaptive sampling checks its pixels, so the
  // checks (and the image) do not depend on the pass size.
  const AdaptivePlan plan = AdaptivePlanFor(settings);
  const auto pass_end = [&](int done) {
    return std::min({done + per_pass, plan.NextCheckAfter(done), spp});
  };
  const auto tiles_planned = [&](int done) {
    int passes_left = 0;  // at most: adaptive sampling may finish early
    for (; done < spp; done = pass_end(done)) {
      ++passes_left;
    }
    return static_cast<int>(in.tiles.size()) * std::max(1, passes_left);
  };
  int tiles_total = tiles_planned(acc->samples_done);
  const int64_t samples_planned = region_pixels * spp;
  if (in.progress != nullptr) {
    in.progress->OnFrameStarted(in.frame, tiles_total, samples_planned);
  }
  int64_t active = plan.enabled() ? CountActive(*acc, area) : region_pixels;
  std::vector<TileGroup> groups;  // after the first check: tiles by their active pixels
  std::atomic<int> tiles_done{0};
  std::atomic<int64_t> samples_done{SamplesTaken(*acc, area)};
  for (;;) {
    PassState pass;
    pass.first = acc->samples_done;
    // Once every pixel has stopped, one last pass traces the AOVs alone.
    pass.last = active > 0 ? pass_end(pass.first) : pass.first;
    pass.final_pass = pass.last >= spp || active == 0;
    // The final pass traces every pixel's AOVs as well: tile by tile, in the groups' order.
    std::vector<TileGroup> singles;
    if (pass.final_pass) {
      for (const TileGroup& g : groups) {
        for (const size_t t : g) {
          singles.push_back({t});
        }
      }
    }
    pass.groups = groups.empty() ? nullptr : pass.final_pass ? &singles : &groups;
    pass.tiles_total = tiles_total;
    pass.samples_total = samples_planned;
    pass.tiles_done = &tiles_done;
    pass.samples_done = &samples_done;
    const auto pass_start = Clock::now();
    RunPass(in, &pass, acc, images);
    totals->cpu_nanoseconds += pass.cpu_nanoseconds;
    if (in.cancel != nullptr && in.cancel->IsCancelled()) {
      return absl::CancelledError(absl::StrCat("frame ", in.frame, " cancelled"));
    }
    acc->samples_done = pass.last;
    acc->rays += pass.rays;
    acc->nonfinite_samples += pass.nonfinite;
    const double pass_seconds = SecondsSince(pass_start);
    acc->render_seconds += pass_seconds;
    if (pass.final_pass) {
      break;
    }
    if (settings.pass_seconds > 0 && pass.last > pass.first && pass_seconds > 0) {
      const double fits = settings.pass_seconds / pass_seconds * (pass.last - pass.first);
      per_pass = std::min(static_cast<int>(std::clamp(fits, 1.0 * min_pass, 4.0 * per_pass)),
                          std::max(1, spp));
      // The tiles of the passes now planned, after those done (the progress total shrinks).
      tiles_total = tiles_done.load() + tiles_planned(pass.last);
    }
    if (plan.ChecksAt(pass.last)) {
      active = UpdateActivePixels(plan, area, acc);
      groups = TileGroups(in.tiles, *acc, PassThreads(in));
    }
    if (in.progress != nullptr && !in.progress->OnPassDone(*acc)) {
      return absl::AbortedError(absl::StrCat("frame ", in.frame, " stopped after ", pass.last,
                                             " of ", spp, " samples per pixel"));
    }
  }
  totals->samples_total = SamplesTaken(*acc, area);
  return absl::OkStatus();
}

}  // namespace rendernode::renderer
