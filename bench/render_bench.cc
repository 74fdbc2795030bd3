// Render throughput of the bundled scenes, 1 thread vs all threads, in one run.
// Usage: render_bench [--quick]
// Prints one table: scene, threads, seconds per frame, Mrays/s, Msamples/s, speed-up.
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace {

using rendernode::renderer::FrameResult;
using rendernode::renderer::LoadScene;
using rendernode::renderer::Renderer;
using rendernode::renderer::RendererOptions;
using rendernode::renderer::RenderSettings;
using rendernode::renderer::ResourceManager;

struct Row {
  std::string scene;
  int threads;
  double seconds;
  double mrays;
  double msamples;
};

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const int repeats = quick ? 1 : 3;
  const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  ResourceManager resources;
  std::vector<Row> rows;
  for (const char* name : {"cornell-box", "materials", "animated"}) {
    const std::string path = std::string(RENDERNODE_SOURCE_DIR) + "/scenes/" + name + "/scene.json";
    absl::StatusOr<rendernode::renderer::Scene> scene = LoadScene(path, resources);
    if (!scene.ok()) {
      std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
      return 1;
    }
    RenderSettings s = scene->settings;
    s.width = quick ? 64 : 256;
    s.height = quick ? 64 : 256;
    s.samples_per_pixel = quick ? 4 : 32;
    for (int threads : {1, hw}) {
      Renderer renderer(RendererOptions{threads});
      double best = 1e30;
      FrameResult kept;
      for (int r = 0; r < repeats; ++r) {
        absl::StatusOr<FrameResult> result =
            renderer.RenderFrame(*scene, s.frame_start, s, nullptr, nullptr);
        if (!result.ok()) {
          std::fprintf(stderr, "%s\n", result.status().ToString().c_str());
          return 1;
        }
        if (result->stats.render_seconds < best) {
          best = result->stats.render_seconds;
          kept = *std::move(result);
        }
      }
      rows.push_back(
          {name, threads, best, kept.stats.rays / best / 1e6, kept.stats.samples / best / 1e6});
    }
  }
  std::printf("%-12s %7s %10s %9s %11s %8s\n", "scene", "threads", "s/frame", "Mrays/s",
              "Msamples/s", "speedup");
  for (size_t i = 0; i < rows.size(); ++i) {
    const Row& r = rows[i];
    const double base = rows[i - (i % 2)].seconds;
    std::printf("%-12s %7d %10.3f %9.2f %11.3f %8.2f\n", r.scene.c_str(), r.threads, r.seconds,
                r.mrays, r.msamples, base / r.seconds);
  }
  std::printf("(best of %d runs, %s, %d hardware threads)\n", repeats,
              quick ? "64x64 at 4 spp" : "256x256 at 32 spp", hw);
  return 0;
}
