// Acceleration-structure reuse across frames (thesis §3.1.6): per-frame BVH time and ray
// throughput when every frame rebuilds every BVH, against the node's policy (static geometry
// built once, animated rigid objects as Embree instances: a frame commits only the top level).
// Two animations: the bundled scenes/animated (rigid motion only), and a heavier synthetic one:
// a 2-million-triangle field deformed by a travelling wave (refitted every frame, rebuilt when
// its throughput degrades) and eight moving 130k-triangle spheres. BVH time includes computing
// the deformed vertices, for both policies.
// Target: >= 5x less BVH time per frame with >= 90% of the fresh-build ray throughput.
//
// Usage: bvh_reuse [--quick]
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <absl/strings/str_cat.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace {

using namespace rendernode::renderer;

std::string HeavyScene(int segments, double amplitude = 0.05, double wavelength = 1.0) {
  std::string objects =
      absl::StrCat(R"({"name": "field", "primitive": {"type": "sphere", "radius": 3, "segments": )",
                   segments * 4, R"(}, "material": "m", "transform": {"translate": [0, -3.2, -4]},
      "deform": {"type": "wave", "amplitude": )",
                   amplitude, R"(, "wavelength": )", wavelength, R"(, "period": 24}})");
  for (int i = 0; i < 8; ++i) {
    const float x = -3.5f + static_cast<float>(i);
    absl::StrAppend(&objects, ",\n", R"({"name": "s)", i,
                    R"(", "primitive": {"type": "sphere", "radius": 0.4, )", R"("segments": )",
                    segments, R"(}, "material": "m", "keyframes": [{"frame": 1, "translate": [)", x,
                    R"(, 0.5, 0]}, {"frame": 24, "translate": [)", x + 0.8f,
                    R"(, 1.5, -1], "rotate": )", R"({"axis": [0, 1, 0], "degrees": 90}}]})");
  }
  return absl::StrCat(R"({"render": {"frames": [1, 24]},
    "camera": {"position": [0, 2, 7], "look_at": [0, 0.5, 0], "fov_y": 50},
    "materials": [{"name": "m", "type": "diffuse", "base_color": [0.6, 0.6, 0.6]}],
    "objects": [)",
                      objects, R"(],
    "lights": [{"type": "quad", "corner": [-2, 5, -2], "edge_u": [4, 0, 0], "edge_v": [0, 0, 4],
                "radiance": [4, 4, 4]}, {"type": "environment", "radiance": [0.2, 0.25, 0.3]}]})");
}

struct Run {
  double bvh_ms = 0;        // mean per frame
  double bvh_max_ms = 0;    // the worst frame (the first, for the reuse policy)
  double mrays = 0;         // mean throughput of the tracing part
  double seconds = 0;       // whole frames
  int rebuilds = 0;         // frames that built (rather than reused or refitted) their BVHs
  int swaps = 0;            // of those, frames that swapped in a tree rebuilt in the background
  double later_max_ms = 0;  // the slowest frame after the first
};

Run RenderAll(
    const Scene& scene, const RenderSettings& s, int frames, bool reuse, bool async = false) {
  Renderer renderer(RendererOptions{0, reuse, async});
  Run run;
  for (int f = 1; f <= frames; ++f) {
    absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, f, s, nullptr, nullptr);
    if (!r.ok()) {
      std::fprintf(stderr, "frame %d: %s\n", f, r.status().ToString().c_str());
      std::exit(1);
    }
    const double bvh = 1000 * r->stats.bvh_seconds;
    run.bvh_ms += bvh / frames;
    run.bvh_max_ms = std::max(run.bvh_max_ms, bvh);
    const double trace = r->stats.render_seconds - r->stats.bvh_seconds;
    run.mrays += static_cast<double>(r->stats.rays) / trace / 1e6 / frames;
    run.rebuilds += r->stats.bvh_rebuilt ? 1 : 0;
    run.swaps += r->stats.bvh_swapped ? 1 : 0;
    if (f > 1) {
      run.later_max_ms = std::max(run.later_max_ms, r->stats.render_seconds * 1000);
    }
    run.seconds += r->stats.render_seconds;
  }
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  ResourceManager resources;
  struct Case {
    std::string name;
    absl::StatusOr<Scene> scene;
  };
  std::vector<Case> cases;
  cases.push_back(
      {"animated",
       LoadScene(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/animated/scene.json", resources)});
  cases.push_back(
      {"heavy", ParseScene(HeavyScene(quick ? 32 : 256), "heavy.json", ".", resources)});
  RenderSettings s;
  s.width = quick ? 64 : 320;
  s.height = quick ? 36 : 180;
  s.samples_per_pixel = quick ? 1 : 4;
  s.max_depth = 4;
  const int frames = quick ? 3 : 24;
  std::printf("bvh_reuse: %d frames at %dx%d, %d spp, all threads\n\n", frames, s.width, s.height,
              s.samples_per_pixel);
  std::printf(
      "| scene | policy | BVH ms/frame (mean) | BVH ms (worst frame) | Mrays/s (tracing) | "
      "frame s (total) | frames that built BVHs |\n|---|---|---|---|---|---|---|\n");
  for (Case& c : cases) {
    if (!c.scene.ok()) {
      std::fprintf(stderr, "%s: %s\n", c.name.c_str(), c.scene.status().ToString().c_str());
      return 1;
    }
    // Interleave the policies (rebuild, reuse, rebuild, reuse) so drift hits both alike.
    Run rebuild, reuse;
    for (int round = 0; round < (quick ? 1 : 2); ++round) {
      const Run a = RenderAll(*c.scene, s, frames, false);
      const Run b = RenderAll(*c.scene, s, frames, true);
      const double w = round == 0 ? 1.0 : 0.5;
      auto blend = [&](Run* into, const Run& x) {
        into->bvh_ms = into->bvh_ms * (1 - w) + x.bvh_ms * w;
        into->bvh_max_ms = std::max(into->bvh_max_ms, x.bvh_max_ms);
        into->mrays = into->mrays * (1 - w) + x.mrays * w;
        into->seconds = into->seconds * (1 - w) + x.seconds * w;
        into->rebuilds = x.rebuilds;
      };
      blend(&rebuild, a);
      blend(&reuse, b);
    }
    for (const auto& [name, r] :
         {std::pair{"rebuild every frame", rebuild}, std::pair{"reuse (instances)", reuse}}) {
      std::printf("| %s | %s | %.2f | %.2f | %.2f | %.2f | %d of %d |\n", c.name.c_str(), name,
                  r.bvh_ms, r.bvh_max_ms, r.mrays, r.seconds, r.rebuilds, frames);
    }
    std::printf("| %s | reuse / rebuild | %.1fx less | | %.1f%% | %.2fx | |\n", c.name.c_str(),
                rebuild.bvh_ms / std::max(1e-6, reuse.bvh_ms), 100 * reuse.mrays / rebuild.mrays,
                rebuild.seconds / reuse.seconds);
  }

  // A deformation violent enough that refitted trees degrade and the policy rebuilds: in place
  // (the frame waits for the SAH build) or in the background (frames keep refitting meanwhile).
  absl::StatusOr<Scene> rough =
      ParseScene(HeavyScene(quick ? 32 : 256, 0.6, 0.3), "rough.json", ".", resources);
  if (!rough.ok()) {
    std::fprintf(stderr, "rough: %s\n", rough.status().ToString().c_str());
    return 1;
  }
  std::printf(
      "\n| violent wave (amplitude 0.6, wavelength 0.3), 24 spp | rebuilds (of them swapped in) | "
      "slowest frame after the first, ms | BVH ms/frame (mean) | Mrays/s | frame s (total) |\n"
      "|---|---|---|---|---|---|\n");
  // Enough samples that every frame traces the policy's minimum of rays.
  RenderSettings dense = s;
  dense.samples_per_pixel = quick ? 1 : 24;
  Run sync_run, async_run;
  for (int round = 0; round < (quick ? 1 : 2); ++round) {
    const Run a = RenderAll(*rough, dense, frames, true, false);
    const Run b = RenderAll(*rough, dense, frames, true, true);
    if (round == 0 || a.seconds < sync_run.seconds) {
      sync_run = a;
    }
    if (round == 0 || b.seconds < async_run.seconds) {
      async_run = b;
    }
  }
  for (const auto& [name, r] : {std::pair{"rebuild in place", sync_run},
                                std::pair{"rebuild in the background", async_run}}) {
    std::printf("| %s | %d (%d) | %.1f | %.2f | %.2f | %.2f |\n", name, r.rebuilds - 1, r.swaps,
                r.later_max_ms, r.bvh_ms, r.mrays, r.seconds);
  }
  return 0;
}
