#include "renderer/frame/frame_loop.h"

#include <time.h>

#include <algorithm>
#include <atomic>
#include <chrono>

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

// Renders samples [first, last) of pixel (x, y) into the accumulation; with adaptive sampling,
// a pixel that stopped renders none, and one that starts again catches up from its own count.
// The final pass also traces the pixel-centre ray of the AOVs.
void RenderPixel(const FrameLoopInputs& in,
                 int x,
                 int y,
                 int first,
                 int last,
                 bool final_pass,
                 Accumulation* acc,
                 FrameImages* images,
                 TileCounters* counters) {
  const auto start = Clock::now();
  const RenderSettings& s = in.settings;
  const size_t index =
      static_cast<size_t>(y) * static_cast<size_t>(images->width) + static_cast<size_t>(x);
  const bool adaptive = !acc->active.empty();
  if (adaptive) {
    first = acc->active[index] != 0 ? acc->pixel_samples[index] : last;
  }
  Pcg32 rng = PixelRng(s.seed, in.frame, x, y);
  if (first > 0) {
    rng.set_state(acc->rng_state[index]);
  }
  Vec3 sum = acc->radiance_sum[index];
  Vec3 odd_sum = adaptive ? acc->odd_sum[index] : Vec3(0);
  WorkCounters work;
  const float exposure = in.scene.camera.exposure;
  for (int i = first; i < last; ++i) {
    if (in.cancel != nullptr && in.cancel->IsCancelled()) {
      return;  // the frame is discarded: nothing of this pixel is kept
    }
    const auto offset = PixelOffset(s.filter, rng);
    const CameraRay ray = in.camera.Generate(static_cast<float>(x) + offset[0],
                                             static_cast<float>(y) + offset[1], rng);
    if (ray.weight == 0) {
      continue;  // blocked by the lens: a black sample
    }
    Vec3 li = in.technique.Li(ray, rng, &work) * ray.weight;
    if (!IsFinite(li)) {
      ++counters->nonfinite;
      li = Vec3(0);
    }
    li = exposure == 1 ? li : li * exposure;
    sum += li;
    if (adaptive && (i & 1) != 0) {
      odd_sum += li;
    }
  }
  if (first < last) {
    acc->radiance_sum[index] = sum;
    acc->rng_state[index] = rng.state();
    if (adaptive) {
      acc->odd_sum[index] = odd_sum;
      acc->pixel_samples[index] = last;
    }
    counters->samples += last - first;
  } else if (!final_pass) {
    return;  // a pixel that stopped sampling: nothing to record
  }
  if (final_pass) {
    in.aovs.TracePixel(x, y, images, &work);
  }
  counters->rays += work.rays;
  if (s.capture_performance) {
    RecordWork(index, work, last - first, SecondsSince(start), &acc->performance);
  }
}

// Shared by the render threads of one pass.
struct PassState {
  int first = 0, last = 0;
  const std::vector<size_t>* order = nullptr;  // tiles in the order to hand out; null: planned
  bool final_pass = false;
  int tiles_total = 0;
  int64_t samples_total = 0;
  std::atomic<size_t> next_tile{0};
  std::atomic<int>* tiles_done = nullptr;
  std::atomic<int64_t>* samples_done = nullptr;
  std::atomic<int64_t> cpu_nanoseconds{0};
  std::atomic<int64_t> rays{0};
  std::atomic<int64_t> nonfinite{0};
};

void RenderTile(const FrameLoopInputs& in,
                const TileRect& tile,
                PassState* pass,
                Accumulation* acc,
                FrameImages* images) {
  if (in.cancel != nullptr && in.cancel->IsCancelled()) {
    return;  // checked between tiles
  }
  TileCounters counters;
  const int64_t cpu_start = ThreadCpuNanoseconds();
  // Checked per pixel as well: one tile of an expensive scene can take minutes, and a
  // cancelled frame (or a node shutting down) must stop within a second.
  for (int y = tile.y0; y < tile.y1; ++y) {
    for (int x = tile.x0; x < tile.x1; ++x) {
      if (in.cancel != nullptr && in.cancel->IsCancelled()) {
        return;
      }
      RenderPixel(in, x, y, pass->first, pass->last, pass->final_pass, acc, images, &counters);
    }
  }
  pass->cpu_nanoseconds += ThreadCpuNanoseconds() - cpu_start;
  pass->rays += counters.rays;
  pass->nonfinite += counters.nonfinite;
  TileProgress p{in.frame,
                 tile,
                 ++*pass->tiles_done,
                 pass->tiles_total,
                 *pass->samples_done += counters.samples,
                 pass->samples_total};
  if (in.progress != nullptr) {
    in.progress->OnTileDone(p);
  }
}

// Once pixels stop, the work of a pass gathers in a few tiles: they are handed out first, most
// active pixels first (longest processing time first), so no thread is left with one at the end.
std::vector<size_t> ByActivePixels(const std::vector<TileRect>& tiles, const Accumulation& acc) {
  std::vector<int64_t> active(tiles.size());
  for (size_t t = 0; t < tiles.size(); ++t) {
    active[t] = CountActive(acc, tiles[t]);
  }
  std::vector<size_t> order(tiles.size());
  for (size_t t = 0; t < order.size(); ++t) {
    order[t] = t;
  }
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return active[a] > active[b]; });
  return order;
}

// A dynamic queue: each thread takes the next tile in plan order, so the order (scan or
// most-expensive-first) is exactly the order work starts in.
void RunPass(const FrameLoopInputs& in, PassState* pass, Accumulation* acc, FrameImages* images) {
  int threads = in.progress != nullptr ? in.progress->PassThreads() : 0;
  if (threads <= 0) {
    threads = in.threads;
  }
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_for(0, threads, [&](int) {
      for (size_t t = pass->next_tile++; t < in.tiles.size(); t = pass->next_tile++) {
        RenderTile(in, in.tiles[pass->order != nullptr ? (*pass->order)[t] : t], pass, acc, images);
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
  const int per_pass = settings.samples_per_pass > 0 ? settings.samples_per_pass : std::max(1, spp);
  // Passes end every per_pass samples and wherever adaptive sampling checks its pixels, so the
  // checks (and the image) do not depend on the pass size.
  const AdaptivePlan plan = AdaptivePlanFor(settings);
  const auto pass_end = [&](int done) {
    return std::min({done + per_pass, plan.NextCheckAfter(done), spp});
  };
  int passes_left = 0;  // at most: adaptive sampling may finish early
  for (int done = acc->samples_done; done < spp; done = pass_end(done)) {
    ++passes_left;
  }
  const int tiles_total = static_cast<int>(in.tiles.size()) * std::max(1, passes_left);
  const int64_t samples_planned = region_pixels * spp;
  if (in.progress != nullptr) {
    in.progress->OnFrameStarted(in.frame, tiles_total, samples_planned);
  }
  int64_t active = plan.enabled() ? CountActive(*acc, area) : region_pixels;
  std::vector<size_t> order;  // after the first check: tiles by their active pixels
  std::atomic<int> tiles_done{0};
  std::atomic<int64_t> samples_done{SamplesTaken(*acc, area)};
  for (;;) {
    PassState pass;
    pass.first = acc->samples_done;
    // Once every pixel has stopped, one last pass traces the AOVs alone.
    pass.last = active > 0 ? pass_end(pass.first) : pass.first;
    pass.final_pass = pass.last >= spp || active == 0;
    pass.order = order.empty() ? nullptr : &order;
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
    acc->render_seconds += SecondsSince(pass_start);
    if (pass.final_pass) {
      break;
    }
    if (plan.ChecksAt(pass.last)) {
      active = UpdateActivePixels(plan, area, acc);
      order = ByActivePixels(in.tiles, *acc);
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
