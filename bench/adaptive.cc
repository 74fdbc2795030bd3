// Adaptive sampling against uniform sampling on the bundled scenes: the time each needs to
// reach the same error against a high-sample reference.
//
// Per scene: a reference (uniform, --ref-factor x spp, its own seed), a uniform render at spp
// (its MSE is the target), then adaptive renders with at most --max-factor x spp samples per
// pixel and decreasing noise thresholds until one reaches the target MSE. Times are the best of
// two renders with warm geometry. Also printed: relMSE (x - y)^2 / (y^2 + 0.01) of both, and
// the ratio of the adaptive image's mean to the reference's (it must stay 1 up to noise: the
// stopping rule must not bias the image).
//
// Usage: adaptive [--size W] [--spp N] [--ref-factor K] [--max-factor M] [--scene NAME]...
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "renderer/frame/frame_loop.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace {

using rendernode::renderer::FrameImages;
using rendernode::renderer::FrameResult;
using rendernode::renderer::Renderer;
using rendernode::renderer::RenderSettings;
using rendernode::renderer::Scene;
using rendernode::renderer::Vec3;

struct Options {
  int size = 128;
  int spp = 64;
  int ref_factor = 16;
  int max_factor = 4;
  std::vector<std::string> scenes;
};

struct Error {
  double mse = 0, rel_mse = 0;
};

Error ErrorOf(const FrameImages& image, const FrameImages& ref) {
  Error e;
  for (size_t i = 0; i < image.beauty.size(); ++i) {
    for (int c = 0; c < 3; ++c) {
      const double d = image.beauty[i][c] - ref.beauty[i][c];
      e.mse += d * d;
      e.rel_mse += d * d / (ref.beauty[i][c] * ref.beauty[i][c] + 0.01);
    }
  }
  const double n = 3.0 * static_cast<double>(image.beauty.size());
  return {e.mse / n, e.rel_mse / n};
}

struct Timed {
  FrameResult result;
  double seconds = 0;
};

// The best of `runs` renders (the image is the same each time).
bool Render(Renderer& renderer, const Scene& scene, const RenderSettings& s, int runs, Timed* out) {
  out->seconds = 1e30;
  for (int r = 0; r < runs; ++r) {
    const auto start = std::chrono::steady_clock::now();
    absl::StatusOr<FrameResult> result =
        renderer.RenderFrame(scene, s.frame_start, s, nullptr, nullptr);
    const double seconds = rendernode::renderer::SecondsSince(start);
    if (!result.ok()) {
      std::fprintf(stderr, "  %s: %s\n", scene.name.c_str(), result.status().ToString().c_str());
      return false;
    }
    if (seconds < out->seconds) {
      out->seconds = seconds;
      out->result = *std::move(result);
    }
  }
  return true;
}

Options Parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    const char* value = argv[i + 1];
    if (flag == "--size") {
      o.size = std::atoi(value);
    } else if (flag == "--spp") {
      o.spp = std::atoi(value);
    } else if (flag == "--ref-factor") {
      o.ref_factor = std::atoi(value);
    } else if (flag == "--max-factor") {
      o.max_factor = std::atoi(value);
    } else if (flag == "--scene") {
      o.scenes.emplace_back(value);
    } else {
      std::fprintf(stderr, "unknown option %s\n", flag.c_str());
      std::exit(2);
    }
  }
  if (o.scenes.empty()) {
    o.scenes = {"cornell-box", "materials", "hotspot", "animated", "wave", "spectral",
                "shaded",      "gltf",      "lenses",  "foggy",    "mixed"};
  }
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  const Options o = Parse(argc, argv);
  rendernode::renderer::ResourceManager resources;
  std::printf("%-12s %9s %9s %10s | %9s %8s %8s %10s | %8s %8s %8s\n", "scene", "uniform s", "MSE",
              "relMSE", "threshold", "mean spp", "adapt s", "MSE", "speed-up", "relMSE x",
              "mean/ref");
  int reached = 0, rendered = 0;
  struct Diagnostic {
    std::string scene;
    double stopped_share;  // of the adaptive squared error, in pixels that stopped early
    double stopped_ratio;  // adaptive / uniform squared error over those pixels
  };
  std::vector<Diagnostic> diagnostics;
  for (const std::string& name : o.scenes) {
    const std::string path = std::string(RENDERNODE_SOURCE_DIR) + "/scenes/" + name + "/scene.json";
    absl::StatusOr<Scene> scene = rendernode::renderer::LoadScene(path, resources);
    if (!scene.ok()) {
      std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
      continue;
    }
    RenderSettings s = scene->settings;
    s.height = std::max(1, o.size * s.height / std::max(1, s.width));
    s.width = o.size;
    s.frame_end = s.frame_start;
    Renderer renderer;
    Timed ref, uniform;
    s.samples_per_pixel = o.spp * o.ref_factor;
    s.seed = 1000;
    if (!Render(renderer, *scene, s, 1, &ref)) {
      continue;  // e.g. a rasterised technique without OpenGL
    }
    s.samples_per_pixel = o.spp;
    s.seed = 0;
    Render(renderer, *scene, s, 2, &uniform);
    const Error target = ErrorOf(uniform.result.images, ref.result.images);
    ++rendered;
    s.samples_per_pixel = o.spp * o.max_factor;
    Timed adaptive;
    Error got;
    float threshold = 0.6f;
    bool ok = false;
    for (; threshold > 0.002f; threshold *= 0.8f) {
      s.noise_threshold = threshold;
      Render(renderer, *scene, s, 1, &adaptive);
      got = ErrorOf(adaptive.result.images, ref.result.images);
      if (got.mse <= target.mse) {
        ok = true;
        break;
      }
    }
    if (ok) {
      Render(renderer, *scene, s, 1, &adaptive);  // a second run: the best of two
      ++reached;
    }
    // Where the adaptive error is: the pixels that stopped before the most samples, against the
    // uniform render's error on the same pixels.
    double stopped_adaptive = 0, stopped_uniform = 0, all_adaptive = 0;
    const std::vector<float>& taken =
        adaptive.result.performance[rendernode::renderer::PiChannel::kSamples];
    for (size_t i = 0; i < taken.size(); ++i) {
      double ea = 0, eu = 0;
      for (int c = 0; c < 3; ++c) {
        const double da = adaptive.result.images.beauty[i][c] - ref.result.images.beauty[i][c];
        const double du = uniform.result.images.beauty[i][c] - ref.result.images.beauty[i][c];
        ea += da * da;
        eu += du * du;
      }
      all_adaptive += ea;
      if (taken[i] < static_cast<float>(s.samples_per_pixel)) {
        stopped_adaptive += ea;
        stopped_uniform += eu;
      }
    }
    diagnostics.push_back({name, all_adaptive > 0 ? stopped_adaptive / all_adaptive : 0,
                           stopped_uniform > 0 ? stopped_adaptive / stopped_uniform : 0});
    const Vec3 a = adaptive.result.stats.mean_rgb, r = ref.result.stats.mean_rgb;
    const double pixels = static_cast<double>(s.width) * s.height;
    std::printf("%-12s %9.3f %9.3g %10.3g | %9.4f %8.1f %8.3f %10.3g | %7.2fx %8.2f %8.4f%s\n",
                name.c_str(), uniform.seconds, target.mse, target.rel_mse, threshold,
                static_cast<double>(adaptive.result.stats.samples) / pixels, adaptive.seconds,
                got.mse, uniform.seconds / adaptive.seconds, target.rel_mse / got.rel_mse,
                rendernode::renderer::Luminance(a) / rendernode::renderer::Luminance(r),
                ok ? "" : "  (target not reached)");
    std::fflush(stdout);
  }
  std::printf("\n%-12s %22s %22s\n", "scene", "error in stopped px", "stopped px vs uniform");
  for (const Diagnostic& d : diagnostics) {
    std::printf("%-12s %21.1f%% %21.2fx\n", d.scene.c_str(), 100 * d.stopped_share,
                d.stopped_ratio);
  }
  std::printf(
      "%d of %d scenes reached the uniform render's MSE; %d px wide frames, uniform %d spp, "
      "adaptive at most %d spp, reference %d spp\n"
      "speed-up: uniform seconds / adaptive seconds at equal or lower MSE; relMSE x: uniform "
      "relMSE / adaptive relMSE; mean/ref: luminance of the adaptive mean over the reference's\n",
      reached, rendered, o.size, o.spp, o.spp * o.max_factor, o.spp * o.ref_factor);
  return 0;
}
