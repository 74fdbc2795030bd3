// Load balance of cost-driven subdivision (thesis §3.1.4), from measured performance images.
//
// For each bundled scene a frame is rendered with performance-image capture; its per-pixel times
// are the ground truth. Schedules are planned on a cost map — the frame's own PI ("oracle"), or,
// for the animated scene, the previous frame's PI without motion compensation ("prev frame") —
// and their makespan is simulated for P workers from the true per-pixel times. P = 2 is also
// measured for real. Prints parallel efficiency = total work / (P x makespan), prediction quality
// of the previous-frame map, and the overhead of capturing the PI.
//
// Usage: load_balance [--quick]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

#include "bench/rank_stats.h"
#include "renderer/cost/cost_model.h"
#include "renderer/cost/performance_warp.h"
#include "renderer/frame/cost_partition.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace {

using namespace rendernode::renderer;  // NOLINT: a benchmark program
using rendernode::bench::Pearson;
using rendernode::bench::Ranks;

struct Case {
  std::string name;
  std::string scene;
  int frame;
  int width, height, spp;
};

FrameResult Render(Renderer& renderer, const Scene& scene, int frame, const RenderSettings& s) {
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
  if (!r.ok()) {
    std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
    std::exit(1);
  }
  return *std::move(r);
}

double Sum(const std::vector<float>& v) {
  return std::accumulate(v.begin(), v.end(), 0.0);
}

// Makespan of pixels dealt in descending order of `predicted`, costing `actual`.
double SortedPixels(const std::vector<float>& predicted, const std::vector<float>& actual, int p) {
  std::vector<size_t> order(actual.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t a, size_t b) { return predicted[a] > predicted[b]; });
  std::vector<double> costs;
  costs.reserve(order.size());
  for (size_t i : order)
    costs.push_back(actual[i]);
  return DynamicQueueMakespan(costs, p);
}

struct Efficiencies {
  double fixed64_scan, fixed32_lpt, quadtree_lpt, kdtree_lpt, kdtree_static, sorted_pixels;
};

Efficiencies Simulate(
    int w, int h, const std::vector<float>& predicted, const std::vector<float>& actual, int p) {
  const SummedAreaTable pred(w, h, predicted);
  const SummedAreaTable real(w, h, actual);
  const TileRect frame{0, 0, w, h};
  const double total = real.Total();
  Efficiencies e;
  e.fixed64_scan =
      Efficiency(total, p, DynamicQueueMakespan(TileCosts(real, FixedTiles(frame, 64)), p));
  std::vector<TileRect> t32 = FixedTiles(frame, 32);
  SortByDescendingCost(pred, &t32);
  e.fixed32_lpt = Efficiency(total, p, DynamicQueueMakespan(TileCosts(real, t32), p));
  std::vector<TileRect> quad = QuadTreePartition(pred, frame, pred.Total() / (8.0 * p), 8);
  SortByDescendingCost(pred, &quad);
  e.quadtree_lpt = Efficiency(total, p, DynamicQueueMakespan(TileCosts(real, quad), p));
  std::vector<TileRect> kd = KdTreePartition(pred, frame, 8 * p);
  SortByDescendingCost(pred, &kd);
  e.kdtree_lpt = Efficiency(total, p, DynamicQueueMakespan(TileCosts(real, kd), p));
  e.kdtree_static =
      Efficiency(total, p, StaticMakespan(TileCosts(real, KdTreePartition(pred, frame, p)), p));
  e.sorted_pixels = Efficiency(total, p, SortedPixels(predicted, actual, p));
  return e;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  const int scale = quick ? 4 : 1;
  const std::vector<Case> cases = {
      {"cornell-box", "cornell-box", 1, 512 / scale, 512 / scale, 16 / scale},
      {"materials", "materials", 1, 640 / scale, 360 / scale, 16 / scale},
      {"animated", "animated", 12, 640 / scale, 360 / scale, 16 / scale},
      {"hotspot", "hotspot", 1, 640 / scale, 360 / scale, 16 / scale},
  };
  ResourceManager resources;
  Renderer renderer(RendererOptions{2});
  std::printf("Parallel efficiency (1.00 = perfect); simulated from measured per-pixel times\n");
  std::printf("%-12s %-11s %5s %10s %11s %10s %10s %10s %10s\n", "scene", "cost map", "P",
              "fixed64", "fixed32+LPT", "quad+LPT", "kd+LPT", "kd static", "px sorted");
  struct Measured {
    std::string name;
    double fixed, quad;
  };
  std::vector<Measured> measured;
  struct Split {
    std::string name;
    double k4, k16;
  };
  std::vector<Split> splits;
  std::vector<std::string> prediction_rows;
  struct ColdData {
    std::string name;
    ComplexityFeatures features;
    std::vector<float> measured;
  };
  std::vector<ColdData> cold;
  BuiltinMaterialCost material_costs;
  double overhead_with = 0, overhead_without = 0;

  for (const Case& c : cases) {
    absl::StatusOr<Scene> scene = LoadScene(
        std::string(RENDERNODE_SOURCE_DIR) + "/scenes/" + c.scene + "/scene.json", resources);
    if (!scene.ok()) {
      std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
      return 1;
    }
    RenderSettings s = scene->settings;
    s.width = c.width;
    s.height = c.height;
    s.samples_per_pixel = std::max(1, c.spp);
    s.tile_size = 64;
    const FrameResult truth = Render(renderer, *scene, c.frame, s);
    const std::vector<float>& actual = truth.performance[PiChannel::kTime];

    std::vector<std::pair<std::string, std::vector<float>>> maps = {{"oracle", actual}};
    absl::StatusOr<ComplexityFeatures> features =
        ComputeComplexity(*scene, c.frame, s, material_costs);
    if (!features.ok()) {
      std::fprintf(stderr, "%s\n", features.status().ToString().c_str());
      return 1;
    }
    cold.push_back({c.name, *std::move(features), actual});
    if (c.name == "animated") {
      const FrameResult prev = Render(renderer, *scene, c.frame - 1, s);
      maps.emplace_back("prev frame", prev.performance[PiChannel::kTime]);
      // Eq. 7: the previous PI carried along this frame's velocity, from a cheap AOV preview.
      RenderSettings preview = s;
      preview.aovs_only = true;
      const FrameResult aovs = Render(renderer, *scene, c.frame, preview);
      const WarpedChannel warped =
          WarpBackward(prev.performance[PiChannel::kTime], prev.images.object_id, aovs.images);
      maps.emplace_back("prev warped", warped.values);
      // The ceiling any prediction can reach: the same frame rendered again with another seed
      // (Monte Carlo and timer noise).
      RenderSettings reseeded = s;
      reseeded.seed += 1;
      maps.emplace_back("same, reseed",
                        Render(renderer, *scene, c.frame, reseeded).performance[PiChannel::kTime]);
      char note[200];
      std::snprintf(note, sizeof(note),
                    "%-12s warp: %.1f%% of pixels valid; AOV preview %.3f s vs frame %.3f s",
                    c.name.c_str(), 100 * warped.valid_fraction, aovs.stats.render_seconds,
                    truth.stats.render_seconds);
      prediction_rows.emplace_back(note);
      for (size_t m = 1; m < maps.size(); ++m) {
        // Prediction quality per 32x32 tile.
        const SummedAreaTable pred(s.width, s.height, maps[m].second);
        const SummedAreaTable real(s.width, s.height, actual);
        const auto tiles = FixedTiles({0, 0, s.width, s.height}, 32);
        const std::vector<double> a = TileCosts(pred, tiles), b = TileCosts(real, tiles);
        char row[256];
        std::snprintf(row, sizeof(row),
                      "%-12s warm, %-12s Spearman %.3f  Pearson %.3f  frame-time error %+.1f%%",
                      c.name.c_str(), maps[m].first.c_str(), Pearson(Ranks(a), Ranks(b)),
                      Pearson(a, b), 100 * (pred.Total() - real.Total()) / real.Total());
        prediction_rows.emplace_back(row);
      }
    }
    for (const auto& [map_name, predicted] : maps) {
      for (int p : {2, 24, 64, 128}) {
        const Efficiencies e = Simulate(s.width, s.height, predicted, actual, p);
        std::printf("%-12s %-11s %5d %10.3f %11.3f %10.3f %10.3f %10.3f %10.3f\n", c.name.c_str(),
                    map_name.c_str(), p, e.fixed64_scan, e.fixed32_lpt, e.quadtree_lpt,
                    e.kdtree_lpt, e.kdtree_static, e.sorted_pixels);
      }
      if (map_name == "oracle") {
        const SummedAreaTable pred(s.width, s.height, predicted);
        const SummedAreaTable real(s.width, s.height, actual);
        auto k_split = [&](int k) {
          const auto parts = KdTreePartition(pred, {0, 0, s.width, s.height}, k);
          const auto costs = TileCosts(real, parts);
          return Efficiency(real.Total(), k, *std::max_element(costs.begin(), costs.end()));
        };
        splits.push_back({c.name, k_split(4), k_split(16)});
      }
    }

    // Measured on this machine's 2 threads: fixed 64x64 scan vs quad-tree + LPT on the oracle.
    RenderSettings quad = s;
    quad.subdivision = Subdivision::kQuadTree;
    quad.tile_order = TileOrder::kCostDescending;
    quad.cost_map = std::make_shared<std::vector<float>>(actual);
    // Each run is judged by its own PI: the work it did over the time its two threads had.
    auto measured_efficiency = [&](const RenderSettings& settings) {
      double best = 0;
      for (int r = 0; r < (quick ? 1 : 3); ++r) {
        const FrameResult f = Render(renderer, *scene, c.frame, settings);
        const double wall = f.stats.render_seconds - f.stats.bvh_seconds;
        best = std::max(best, Sum(f.performance[PiChannel::kTime]) / (2 * wall));
      }
      return best;
    };
    measured.push_back({c.name, measured_efficiency(s), measured_efficiency(quad)});

    // Capture overhead: the same render with and without the PI.
    RenderSettings off = s;
    off.capture_performance = false;
    double with = 1e30, without = 1e30;
    for (int r = 0; r < (quick ? 1 : 3); ++r) {
      with = std::min(with, Render(renderer, *scene, c.frame, s).stats.render_seconds);
      without = std::min(without, Render(renderer, *scene, c.frame, off).stats.render_seconds);
    }
    overhead_with += with;
    overhead_without += without;
  }

  std::printf(
      "\nMeasured on 2 threads (efficiency = the run's summed PI time / (2 x its wall time),"
      " best of runs)\n");
  std::printf("%-12s %14s %18s\n", "scene", "fixed64 scan", "quad-tree + LPT");
  for (const Measured& m : measured) {
    std::printf("%-12s %14.3f %18.3f\n", m.name.c_str(), m.fixed, m.quad);
  }
  std::printf(
      "\nStatic K-node split (kd-tree, oracle map): efficiency = total / (K x max region)\n");
  std::printf("%-12s %8s %8s\n", "scene", "K=4", "K=16");
  for (const Split& sp : splits) {
    std::printf("%-12s %8.3f %8.3f\n", sp.name.c_str(), sp.k4, sp.k16);
  }
  std::printf("\nPrediction quality (per 32x32 tile)\n");
  for (const std::string& row : prediction_rows) {
    std::printf("%s\n", row.c_str());
  }
  prediction_rows.clear();
  // Cold: c0 from geometry and materials, constants fitted (NNLS, 16x16 tiles) on the OTHER
  // scenes of this run (leave-one-out: per-machine calibration, nothing known of this scene).
  auto leave_one_out = [&](size_t held_out) {
    std::vector<std::vector<double>> rows;
    std::vector<double> b;
    for (size_t j = 0; j < cold.size(); ++j) {
      if (j != held_out) {
        TileFeatureRows(cold[j].features, cold[j].measured, 16, &rows, &b);
      }
    }
    return ConstantsFromCoefficients(NonNegativeLeastSquares(rows, b));
  };
  for (size_t held_out = 0; held_out < cold.size(); ++held_out) {
    const CostConstants k = leave_one_out(held_out);
    const ColdData& d = cold[held_out];
    const std::vector<float> predicted = PredictCost(d.features, k);
    const SummedAreaTable pred(d.features.width, d.features.height, predicted);
    const SummedAreaTable real(d.features.width, d.features.height, d.measured);
    const auto tiles = FixedTiles({0, 0, d.features.width, d.features.height}, 32);
    const std::vector<double> a = TileCosts(pred, tiles), r = TileCosts(real, tiles);
    char row[320];
    std::snprintf(row, sizeof(row),
                  "%-12s cold, leave-one-out Spearman %.3f  Pearson %.3f  frame-time error %+.1f%%"
                  "  (features %.3f s, %d leaves; t_t %.3g, t_a %.3g, k_mat %.3g, t_sample %.3g s)",
                  d.name.c_str(), Pearson(Ranks(a), Ranks(r)), Pearson(a, r),
                  100 * (pred.Total() - real.Total()) / real.Total(), d.features.seconds,
                  d.features.leaves, k.t_t, k.t_a, k.k_mat, k.t_sample);
    prediction_rows.emplace_back(row);
  }
  for (const std::string& row : prediction_rows) {
    if (row.find("cold") != std::string::npos) {
      std::printf("%s\n", row.c_str());
    }
  }
  // Schedules planned on the cold, leave-one-out prediction (what a node knows of a new scene).
  std::printf("\nParallel efficiency with the cold leave-one-out prediction as the cost map\n");
  std::printf("%-12s %5s %10s %11s %10s %10s %10s %10s\n", "scene", "P", "fixed64", "fixed32+LPT",
              "quad+LPT", "kd+LPT", "kd static", "px sorted");
  for (size_t held_out = 0; held_out < cold.size(); ++held_out) {
    const CostConstants k = leave_one_out(held_out);
    const ColdData& d = cold[held_out];
    const std::vector<float> predicted = PredictCost(d.features, k);
    for (int p : {2, 24, 64, 128}) {
      const Efficiencies e =
          Simulate(d.features.width, d.features.height, predicted, d.measured, p);
      std::printf("%-12s %5d %10.3f %11.3f %10.3f %10.3f %10.3f %10.3f\n", d.name.c_str(), p,
                  e.fixed64_scan, e.fixed32_lpt, e.quadtree_lpt, e.kdtree_lpt, e.kdtree_static,
                  e.sorted_pixels);
    }
  }
  std::printf(
      "\nPI capture overhead (all scenes, best of %d): %.3f s with, %.3f s without: %+.1f%%\n",
      quick ? 1 : 3, overhead_with, overhead_without,
      100 * (overhead_with - overhead_without) / overhead_without);
  return 0;
}
