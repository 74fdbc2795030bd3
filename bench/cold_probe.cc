// Cold prediction by a probe render, on every bundled scene and two scenes made only for this
// measurement. The probe is the node's own (server/prediction/probe.h): half resolution at 1
// and 4 samples per pixel after a warm-up, every pixel timed through the performance image;
// the time per sample and the time per pixel that does not grow with samples (its AOV ray) come
// from the two renders' difference, and a frame pixel is predicted from the probe pixel it falls
// in. One scale factor, the measured over the predicted frame time of every OTHER scene
// (leave-one-out), calibrates it: what a node that has rendered the other scenes knows. Warm:
// the performance image of the same frame rendered before, as the node uses it. "Measured" is
// the mean of two renders after that one. Prints per scene the frame-time error cold (raw and
// calibrated) and warm, the Spearman rank correlation of 16x16 tile costs, and what the probe cost.
// Usage: cold_probe [--width W] [--spp N]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <string>
#include <vector>

#include "bench/rank_stats.h"
#include "renderer/frame/renderer.h"
#include "renderer/glraster/gl_raster_device.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "server/prediction/probe.h"

namespace rn = rendernode::renderer;
using rendernode::bench::Pearson;
using rendernode::bench::Ranks;

namespace {

// Two scenes no one tuned anything on: a field of metal and plastic balls under an area
// light, and a corridor of glass blocks lit through a doorway.
constexpr char kBallField[] = R"({
  "name": "ball field", "render": {"max_depth": 8},
  "camera": {"position": [0, 3, 9], "look_at": [0, 0.5, 0], "fov_y": 40},
  "materials": [{"name": "ground", "type": "diffuse", "base_color": [0.5, 0.5, 0.45]},
                {"name": "gold", "type": "conductor", "base_color": [1, 0.8, 0.4], "roughness": 0.2},
                {"name": "plastic", "type": "diffuse", "base_color": [0.2, 0.3, 0.8]}],
  "objects": [{"name": "ground", "primitive": {"type": "plane", "size": 30}, "material": "ground"},
BALLS
  ],
  "lights": [{"type": "quad", "corner": [-2, 6, -2], "edge_u": [4, 0, 0], "edge_v": [0, 0, 4],
              "radiance": [12, 12, 12]}]
})";

constexpr char kGlassCorridor[] = R"({
  "name": "glass corridor", "render": {"max_depth": 12},
  "camera": {"position": [0, 1.2, 7], "look_at": [0, 1, 0], "fov_y": 50},
  "materials": [{"name": "wall", "type": "diffuse", "base_color": [0.7, 0.7, 0.7]},
                {"name": "glass", "type": "dielectric", "ior": 1.5}],
  "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 20}, "material": "wall"},
              {"name": "left", "primitive": {"type": "box", "size": 1}, "material": "wall",
               "transform": {"translate": [-2.5, 1.5, 0], "scale": [0.2, 3, 14]}},
              {"name": "right", "primitive": {"type": "box", "size": 1}, "material": "wall",
               "transform": {"translate": [2.5, 1.5, 0], "scale": [0.2, 3, 14]}},
BLOCKS
  ],
  "lights": [{"type": "quad", "corner": [-1, 2.9, -6], "edge_u": [2, 0, 0], "edge_v": [0, 0, 2],
              "radiance": [20, 18, 15]}]
})";

std::string Expand(std::string text, const std::string& key, const std::string& with) {
  text.replace(text.find(key), key.size(), with);
  return text;
}

std::string BallField() {
  std::string balls;
  for (int i = 0; i < 25; ++i) {
    const float x = -4 + 2.0f * (i % 5), z = -4 + 2.0f * (i / 5);
    balls += std::string(i == 0 ? "" : ",\n") + "{\"name\": \"ball" + std::to_string(i) +
             "\", \"primitive\": {\"type\": \"sphere\", \"radius\": 0.6}, \"material\": \"" +
             (i % 3 == 0 ? "plastic" : "gold") + "\", \"transform\": {\"translate\": [" +
             std::to_string(x) + ", 0.6, " + std::to_string(z) + "]}}";
  }
  return Expand(kBallField, "BALLS", balls);
}

std::string GlassCorridor() {
  std::string blocks;
  for (int i = 0; i < 6; ++i) {
    blocks += std::string(i == 0 ? "" : ",\n") + "{\"name\": \"block" + std::to_string(i) +
              "\", \"primitive\": {\"type\": \"box\", \"size\": 0.8}, \"material\": \"glass\", " +
              "\"transform\": {\"translate\": [" + std::to_string(i % 2 == 0 ? -0.9 : 0.9) +
              ", 0.4, " + std::to_string(3 - 1.6 * i) + "]}}";
  }
  return Expand(kGlassCorridor, "BLOCKS", blocks);
}

struct Measured {
  std::string name;
  int width = 0, height = 0;
  std::vector<float> time;   // per pixel, render-thread seconds: the mean of two renders
  std::vector<float> warm;   // the same frame rendered before those two
  std::vector<float> probe;  // predicted per pixel from the probe (uncalibrated)
  double probe_seconds = 0;  // wall time of the two probe renders
  double frame_seconds = 0;  // wall time of the frame
};

double Seconds(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

std::vector<double> TileSums(const std::vector<float>& v, int w, int h, int tile) {
  std::vector<double> sums;
  for (int y0 = 0; y0 < h; y0 += tile) {
    for (int x0 = 0; x0 < w; x0 += tile) {
      double s = 0;
      for (int y = y0; y < std::min(h, y0 + tile); ++y) {
        for (int x = x0; x < std::min(w, x0 + tile); ++x) {
          s += v[static_cast<size_t>(y * w + x)];
        }
      }
      sums.push_back(s);
    }
  }
  return sums;
}

double Sum(const std::vector<float>& v) {
  return std::accumulate(v.begin(), v.end(), 0.0);
}

Measured Measure(
    const std::string& name, const rn::Scene& scene, int width, int spp, rn::Renderer& renderer) {
  Measured m;
  m.name = name;
  rn::RenderSettings s = scene.settings;
  m.width = width;
  m.height = std::max(8, width * s.height / std::max(1, s.width));
  s.width = m.width;
  s.height = m.height;
  s.samples_per_pixel = spp;
  s.capture_performance = true;
  const int frame = s.frame_start;
  // The node's own probe (server/prediction/probe.h), first: it is what a node does with a
  // scene it has never rendered.
  const absl::StatusOr<rendernode::server::ProbeResult> probe =
      rendernode::server::ProbeFrame(renderer, scene, frame, s);
  if (!probe.ok()) {
    std::fprintf(stderr, "%s probe: %s\n", name.c_str(), probe.status().ToString().c_str());
    return m;
  }
  m.probe_seconds = probe->seconds;
  m.probe = probe->cost;
  // The frame rendered before (the warm prediction's performance image), then the frame twice:
  // what it costs is the mean of those two, as one render's pixel times carry the machine's
  // noise (a thread descheduled mid-pixel) and the prediction is of the cost, not of the noise.
  const absl::StatusOr<rn::FrameResult> before =
      renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
  const auto frame_start = std::chrono::steady_clock::now();
  const absl::StatusOr<rn::FrameResult> first =
      renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
  m.frame_seconds = Seconds(frame_start);
  const absl::StatusOr<rn::FrameResult> second =
      renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
  if (!before.ok() || !first.ok() || !second.ok()) {
    return m;
  }
  m.warm = before->performance[rn::PiChannel::kTime];
  m.time = first->performance[rn::PiChannel::kTime];
  const std::vector<float>& again = second->performance[rn::PiChannel::kTime];
  for (size_t i = 0; i < m.time.size(); ++i) {
    m.time[i] = 0.5f * (m.time[i] + again[i]);
  }
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  int width = 256, spp = 32;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--width")) {
      width = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--spp")) {
      spp = std::atoi(argv[++i]);
    }
  }
  rn::RendererOptions options;
  options.raster_device = rn::MakeGlRasterDevice;
  rn::Renderer renderer(options);
  rn::ResourceManager resources;
  std::vector<Measured> all;
  for (const char* dir : {"cornell-box", "materials", "hotspot", "animated", "wave", "spectral",
                          "shaded", "gltf", "lenses", "foggy", "mixed"}) {
    const std::string path = std::string(RENDERNODE_SOURCE_DIR) + "/scenes/" + dir + "/scene.json";
    absl::StatusOr<rn::Scene> scene = rn::LoadScene(path, resources);
    if (!scene.ok()) {
      std::fprintf(stderr, "%s: %s\n", dir, scene.status().ToString().c_str());
      continue;
    }
    all.push_back(Measure(dir, *scene, width, spp, renderer));
  }
  for (const auto& [name, text] : {std::pair<std::string, std::string>{"ball-field", BallField()},
                                   {"glass-corridor", GlassCorridor()}}) {
    absl::StatusOr<rn::Scene> scene = rn::ParseScene(text, name + ".json", ".", resources);
    if (!scene.ok()) {
      std::fprintf(stderr, "%s: %s\n", name.c_str(), scene.status().ToString().c_str());
      continue;
    }
    all.push_back(Measure(name, *scene, width, spp, renderer));
  }
  std::printf("Frame time predicted before rendering, %d px wide, %d spp (render-thread s)\n\n",
              width, spp);
  std::printf(
      "| scene | measured s | cold raw | cold calibrated (leave-one-out) | warm | "
      "Spearman cold 16x16 | Spearman warm | probe cost |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  int within = 0, counted = 0, ranked = 0, warm_within = 0;
  for (size_t i = 0; i < all.size(); ++i) {
    const Measured& m = all[i];
    if (m.time.empty()) {
      continue;
    }
    double others_measured = 0, others_probe = 0;
    for (size_t j = 0; j < all.size(); ++j) {
      if (j != i && !all[j].time.empty()) {
        others_measured += Sum(all[j].time);
        others_probe += Sum(all[j].probe);
      }
    }
    const double k = others_probe > 0 ? others_measured / others_probe : 1;
    const double real = Sum(m.time);
    const double raw = (Sum(m.probe) - real) / real;
    const double calibrated = (k * Sum(m.probe) - real) / real;
    const double warm = (Sum(m.warm) - real) / real;
    const std::vector<double> tr = TileSums(m.time, m.width, m.height, 16);
    const double spearman = Pearson(Ranks(TileSums(m.probe, m.width, m.height, 16)), Ranks(tr));
    const double spearman_warm = Pearson(Ranks(TileSums(m.warm, m.width, m.height, 16)), Ranks(tr));
    ++counted;
    within += std::abs(calibrated) <= 0.15 ? 1 : 0;
    ranked += spearman >= 0.9 ? 1 : 0;
    warm_within += std::abs(warm) <= 0.05 ? 1 : 0;
    std::printf(
        "| %s | %.3f | %+.1f%% | %+.1f%% (k %.3f) | %+.1f%% | %.3f | %.3f | %.1f%% of the "
        "frame's wall time |\n",
        m.name.c_str(), real, 100 * raw, 100 * calibrated, k, 100 * warm, spearman, spearman_warm,
        100 * m.probe_seconds / m.frame_seconds);
  }
  std::printf(
      "\n%d of %d scenes within +-15%% cold (calibrated), %d with a cold Spearman >= 0.9, "
      "%d within +-5%% warm\n",
      within, counted, ranked, warm_within);
  return 0;
}
