// Adaptive sampling against uniform sampling on the bundled scenes: the time each needs to
// reach the same error against a high-sample reference.
//
// Per scene: a reference (uniform, --ref-factor x spp, its own seed) and a uniform render at spp,
// whose errors are the targets. Two errors, two targets: MSE, which is what the stopping rule
// minimises for the samples it spends, and relMSE (x - y)^2 / (y^2 + 0.01), which weighs dark
// pixels up as the eye does. For each, adaptive renders with at most --max-factor x spp samples
// per pixel and decreasing noise thresholds (then a few bisections) find the largest threshold
// that reaches it. Each found setting is then timed in --runs pairs of renders with warm
// geometry (default 5), uniform then adaptive, so a drift of the machine's speed moves both: the
// speed-up is the median of the pairs' ratios. The rays both traced are counted too, a measure of
// their work that the machine's noise does not move. Also printed: the ratio of the MSE-matched
// adaptive image's mean to the reference's (it must stay 1 up to noise: the stopping rule must
// not bias the image).
//
// Usage: adaptive [--size W] [--spp N] [--ref-factor K] [--max-factor M] [--runs R]
//                 [--min-spp N] [--scene NAME]...
#include <algorithm>
#include <chrono>
#include <cmath>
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
  int runs = 5;
  int min_spp = 0;  // 0: the scene's, else chosen from the sample count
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

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : (v[(v.size() - 1) / 2] + v[v.size() / 2]) / 2;
}

// One render and its wall time; false (said on stderr) when the frame failed.
bool Render(Renderer& renderer,
            const Scene& scene,
            const RenderSettings& s,
            FrameResult* out,
            double* seconds) {
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<FrameResult> result =
      renderer.RenderFrame(scene, s.frame_start, s, nullptr, nullptr);
  *seconds = rendernode::renderer::SecondsSince(start);
  if (!result.ok()) {
    std::fprintf(stderr, "  %s: %s\n", scene.name.c_str(), result.status().ToString().c_str());
    return false;
  }
  *out = *std::move(result);
  return true;
}

// What the search for one target found.
struct Found {
  bool reached = false;
  float threshold = 0;
  FrameResult result;
  Error error;
  double speed_up = 0;  // median of the pairs' uniform / adaptive seconds
  double rays = 0;      // uniform rays / adaptive rays
};

struct Job {
  Renderer* renderer;
  const Scene* scene;
  RenderSettings uniform;   // the uniform render
  RenderSettings adaptive;  // the adaptive renders, but for the threshold
  const FrameResult* ref;
  const FrameResult* uniform_result;
  Error target;  // the uniform render's errors against the reference
  int runs;
};

// The largest threshold whose adaptive render's error (by `metric`) is at most the uniform
// render's: down by a fifth from 1 until one reaches it, then four bisections in log scale
// between the last miss and the first hit. Then timed in pairs against the uniform render.
Found Search(const Job& job, double Error::*metric) {
  const double target = job.target.*metric;
  RenderSettings s = job.adaptive;
  Found f;
  double seconds = 0;
  const auto reaches = [&](float threshold, FrameResult* out, Error* error) {
    s.noise_threshold = threshold;
    if (!Render(*job.renderer, *job.scene, s, out, &seconds)) {
      return false;
    }
    *error = ErrorOf(out->images, job.ref->images);
    return error->*metric <= target;
  };
  float miss = 0;
  for (float t = 1.0f; t > 0.0005f && !f.reached; t *= 0.8f) {
    if (reaches(t, &f.result, &f.error)) {
      f.reached = true;
      f.threshold = t;
    } else {
      miss = t;
    }
  }
  if (!f.reached) {
    return f;
  }
  for (int k = 0; k < 4 && miss > 0; ++k) {
    const float t = std::sqrt(f.threshold * miss);
    FrameResult r;
    Error e;
    if (reaches(t, &r, &e)) {
      f.threshold = t;
      f.result = std::move(r);
      f.error = e;
    } else {
      miss = t;
    }
  }
  s.noise_threshold = f.threshold;
  std::vector<double> ratios;
  for (int r = 0; r < job.runs; ++r) {
    FrameResult discard;
    double uniform_seconds = 0, adaptive_seconds = 0;
    Render(*job.renderer, *job.scene, job.uniform, &discard, &uniform_seconds);
    Render(*job.renderer, *job.scene, s, &discard, &adaptive_seconds);
    ratios.push_back(uniform_seconds / adaptive_seconds);
  }
  f.speed_up = Median(ratios);
  f.rays = static_cast<double>(job.uniform_result->stats.rays) /
           static_cast<double>(std::max<int64_t>(1, f.result.stats.rays));
  return f;
}

void PrintFound(const Found& f, double pixels) {
  if (!f.reached) {
    std::printf(" | %9s %8s %8s %8s", "-", "-", "-", "-");
    return;
  }
  std::printf(" | %9.4f %8.1f %7.2fx %7.2fx", f.threshold,
              static_cast<double>(f.result.stats.samples) / pixels, f.speed_up, f.rays);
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
    } else if (flag == "--min-spp") {
      o.min_spp = std::max(0, std::atoi(value));
    } else if (flag == "--runs") {
      o.runs = std::max(1, std::atoi(value));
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
  std::printf("%-12s %9s %9s %9s | %-36s | %-36s | %8s\n", "", "uniform", "", "",
              "to the uniform MSE", "to the uniform relMSE", "");
  std::printf("%-12s %9s %9s %9s | %9s %8s %8s %8s | %9s %8s %8s %8s | %8s\n", "scene", "seconds",
              "MSE", "relMSE", "threshold", "mean spp", "speed-up", "rays x", "threshold",
              "mean spp", "speed-up", "rays x", "mean/ref");
  int rendered = 0, reached = 0;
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
    FrameResult ref, uniform;
    double seconds = 0;
    s.samples_per_pixel = o.spp * o.ref_factor;
    s.seed = 1000;
    if (!Render(renderer, *scene, s, &ref, &seconds)) {
      continue;  // e.g. a rasterised technique without OpenGL
    }
    s.samples_per_pixel = o.spp;
    s.seed = 0;
    Render(renderer, *scene, s, &uniform, &seconds);
    ++rendered;
    const Error target = ErrorOf(uniform.images, ref.images);
    Job job{&renderer, &*scene, s, s, &ref, &uniform, target, o.runs};
    job.adaptive.samples_per_pixel = o.spp * o.max_factor;
    if (o.min_spp > 0) {
      job.adaptive.min_spp = o.min_spp;
    }
    const Found by_mse = Search(job, &Error::mse);
    const Found by_rel = Search(job, &Error::rel_mse);
    reached += (by_mse.reached ? 1 : 0) + (by_rel.reached ? 1 : 0);
    const double pixels = static_cast<double>(s.width) * s.height;
    std::printf("%-12s %9.3f %9.3g %9.3g", name.c_str(), seconds, target.mse, target.rel_mse);
    PrintFound(by_mse, pixels);
    PrintFound(by_rel, pixels);
    const Vec3 a = by_mse.result.stats.mean_rgb, r = ref.stats.mean_rgb;
    std::printf(" | %8.4f\n", by_mse.reached ? rendernode::renderer::Luminance(a) /
                                                   rendernode::renderer::Luminance(r)
                                             : 0.0);
    std::fflush(stdout);
  }
  std::printf(
      "%d of %d targets reached; %d px wide frames, uniform %d spp, adaptive at most %d spp, "
      "reference %d spp, %d timed pairs\n"
      "speed-up: uniform seconds / adaptive seconds at equal or lower error (median of the "
      "pairs); rays x: the same for the rays traced; mean/ref: luminance of the MSE-matched "
      "adaptive mean over the reference's\n",
      reached, 2 * rendered, o.size, o.spp, o.spp * o.max_factor, o.spp * o.ref_factor, o.runs);
  return 0;
}
