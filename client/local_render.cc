#include "client/local_render.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>

#include <absl/strings/str_format.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/image_io.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace rendernode::client {
namespace fs = std::filesystem;
namespace {

// Same look as the remote progress bar, fed directly by the renderer.
class LocalProgress final : public renderer::ProgressSink {
 public:
  LocalProgress(int frame_index, int frame_count)
      : index_(frame_index), count_(frame_count), tty_(isatty(STDERR_FILENO) != 0) {}
  void OnTileDone(const renderer::TileProgress& p) override {
    std::lock_guard lock(mu_);
    const auto now = std::chrono::steady_clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    if (p.tiles_done != p.tiles_total && since < (tty_ ? 0.1 : 5.0)) {
      return;
    }
    last_ = now;
    const double fraction =
        (index_ + static_cast<double>(p.samples_done) / static_cast<double>(p.samples_total)) /
        count_;
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(std::lround(fraction * kWidth));
    std::fprintf(stderr,
                 tty_ ? "\r[%s%s] %5.1f%%  frame %d  tiles %d/%d   "
                      : "[%s%s] %5.1f%%  frame %d  tiles %d/%d\n",
                 std::string(filled, '#').c_str(), std::string(kWidth - filled, '.').c_str(),
                 fraction * 100, p.frame, p.tiles_done, p.tiles_total);
    if (tty_ && p.tiles_done == p.tiles_total) {
      std::fprintf(stderr, "\n");
    }
    std::fflush(stderr);
  }

 private:
  int index_, count_;
  bool tty_;
  std::mutex mu_;
  std::chrono::steady_clock::time_point last_{};
};

}  // namespace

int RenderLocally(const RenderOptions& o) {
  renderer::ResourceManager resources;
  std::error_code ec;
  const std::string path = fs::absolute(o.scene, ec).lexically_normal().string();
  absl::StatusOr<renderer::Scene> scene = renderer::LoadScene(path, resources);
  if (!scene.ok()) {
    std::fprintf(stderr, "error: %s\n", std::string(scene.status().message()).c_str());
    return 2;
  }
  for (const std::string& warning : scene->warnings) {
    std::fprintf(stderr, "warning: %s\n", warning.c_str());
  }
  renderer::RenderSettings s = scene->settings;
  if (o.resolution) {
    s.width = o.resolution->first;
    s.height = o.resolution->second;
  }
  if (o.spp > 0)
    s.samples_per_pixel = o.spp;
  if (o.max_depth > 0)
    s.max_depth = o.max_depth;
  if (o.seed)
    s.seed = *o.seed;
  if (o.noise_threshold)
    s.noise_threshold = static_cast<float>(*o.noise_threshold);
  if (o.min_spp > 0)
    s.min_spp = o.min_spp;
  if (o.filter == "gaussian")
    s.filter = renderer::PixelFilter::kGaussian;
  if (o.filter == "box")
    s.filter = renderer::PixelFilter::kBox;
  if (o.frames) {
    s.frame_start = o.frames->first;
    s.frame_end = o.frames->second;
  }
  if (o.region) {
    s.region = renderer::TileRect{(*o.region)[0], (*o.region)[1], (*o.region)[2], (*o.region)[3]};
  }
  if (!o.technique.empty()) {
    s.technique = o.technique;
  }
  s.technique_overrides = o.technique_overrides;
  const std::string out = o.out.empty() ? "renders" : o.out;
  renderer::Renderer renderer(renderer::RendererOptions{o.threads});
  const int count = s.frame_end - s.frame_start + 1;
  for (int frame = s.frame_start; frame <= s.frame_end; ++frame) {
    LocalProgress progress(frame - s.frame_start, count);
    absl::StatusOr<renderer::FrameResult> result =
        renderer.RenderFrame(*scene, frame, s, &progress, nullptr);
    if (!result.ok()) {
      std::fprintf(stderr, "error: frame %d: %s\n", frame,
                   std::string(result.status().message()).c_str());
      return 1;
    }
    const renderer::FrameOutputPaths paths =
        renderer::OutputPathsFor(fs::absolute(out, ec).string(), renderer::OutputStem(path), frame);
    absl::Status written = renderer::WriteFrameOutputs(result->images, paths);
    if (written.ok()) {
      written = renderer::WritePerformanceImage(result->performance, paths.pi_exr);
    }
    if (const absl::Status& st = written; !st.ok()) {
      std::fprintf(stderr, "error: frame %d: %s\n", frame, std::string(st.message()).c_str());
      return 1;
    }
    const renderer::FrameStats& st = result->stats;
    std::printf(
        "  frame %d: done in %.2f s, %lld samples, %lld rays (%.2f Mrays/s), mean RGB %.4f %.4f "
        "%.4f\n",
        frame, st.render_seconds, static_cast<long long>(st.samples),
        static_cast<long long>(st.rays), st.rays / st.render_seconds / 1e6, st.mean_rgb.x,
        st.mean_rgb.y, st.mean_rgb.z);
    if (s.noise_threshold > 0) {
      const double pixels = static_cast<double>(s.RenderArea().area());
      const double mean_spp = static_cast<double>(st.samples) / pixels;
      std::printf("    adaptive sampling: %.1f spp on average, %.0f%% of %d\n", mean_spp,
                  100 * mean_spp / s.samples_per_pixel, s.samples_per_pixel);
    }
    std::printf("    beauty %s\n    png    %s\n    aovs   %s\n    pi     %s\n",
                paths.beauty_exr.c_str(), paths.beauty_png.c_str(), paths.aov_exr.c_str(),
                paths.pi_exr.c_str());
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace rendernode::client
