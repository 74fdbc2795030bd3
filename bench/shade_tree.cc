// Shade-tree materials against equivalent built-in materials (thesis §3.1.7-3.1.8): render time
// of the same frame with the built-in material and with a graph driving the same BSDF inputs,
// variants interleaved in one run (best of N, the machine is noisy). Target: a shade-tree
// material costs < 1.5x the equivalent built-in material in render time.
// Also: the bytecode against the native backend on a heavier graph, and the cost of one
// weighted op in the bytecode against one ray (the cost model's kShadeOpRayCost).
//
// Usage: shade_tree [--quick]
#include "renderer/shade/shade_tree.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include <absl/strings/str_cat.h>

#include "renderer/cost/cost_model.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "renderer/shade/shade_material.h"

namespace {

using namespace rendernode::renderer;

// A ball on a floor; BALL and FLOOR are material definitions named "ball" and "floor".
std::string SceneText(const std::string& floor, const std::string& ball) {
  return absl::StrCat(R"({
    "camera": {"position": [0, 1.4, 4], "look_at": [0, 0.4, 0], "fov_y": 45},
    "shader_blocks": [{"name": "checker", "inputs": {"uv": "vec2", "cells": "float"},
      "nodes": [{"id": "s", "op": "mul", "inputs": {"a": "uv", "b": "cells"}},
                {"id": "f", "op": "floor", "inputs": {"x": "s"}},
                {"id": "sum", "op": "dot", "inputs": {"a": "f", "b": [1, 1]}},
                {"id": "half", "op": "mul", "inputs": {"a": "sum", "b": 0.5}},
                {"id": "parity", "op": "fract", "inputs": {"x": "half"}},
                {"id": "odd", "op": "greater", "inputs": {"a": "parity", "b": 0.25}}],
      "outputs": {"mask": "odd"}}],
    "materials": [)",
                      floor, ",\n", ball, R"(],
    "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 8, "uv_repeat": 4},
                 "material": "floor"},
                {"name": "ball", "primitive": {"type": "sphere", "radius": 0.6, "segments": 64},
                 "material": "ball", "transform": {"translate": [0, 0.6, 0]}}],
    "lights": [{"type": "quad", "corner": [-1, 3, -1], "edge_u": [2, 0, 0], "edge_v": [0, 0, 2],
                "radiance": [6, 6, 6]}, {"type": "environment", "radiance": [0.2, 0.25, 0.3]}]})");
}

struct Variant {
  std::string name;
  std::string floor, ball;
};

struct Case {
  std::string name;
  Variant builtin, graph;
};

const char* kGold = R"({"name": "ball", "type": "conductor", "base_color": [1, 0.78, 0.34],
                        "roughness": 0.3})";
const char* kGoldGraph = R"({"name": "ball", "graph": {"nodes": [], "outputs": {
    "base_color": [1, 0.78, 0.34], "metallic": 1, "roughness": 0.3}}})";

std::vector<Case> Cases() {
  const std::string checker_png =
      absl::StrCat(RENDERNODE_SOURCE_DIR, "/scenes/materials/checker.png");
  return {
      {"constant diffuse + gold",
       {"built-in", R"({"name": "floor", "type": "diffuse", "base_color": [0.7, 0.7, 0.7]})",
        kGold},
       {"graph",
        R"({"name": "floor", "graph": {"nodes": [], "outputs": {"base_color": [0.7, 0.7, 0.7]}}})",
        kGoldGraph}},
      {"textured diffuse",
       {"built-in",
        absl::StrCat(R"({"name": "floor", "type": "diffuse", "base_color_texture": ")", checker_png,
                     R"("})"),
        kGold},
       {"graph",
        absl::StrCat(
            R"({"name": "floor", "graph": {"nodes": [{"id": "t", "op": "texture", "file": ")",
            checker_png, R"("}], "outputs": {"base_color": "t"}}})"),
        kGoldGraph}},
      {"checker: texture vs procedural",
       {"built-in texture",
        absl::StrCat(R"({"name": "floor", "type": "diffuse", "base_color_texture": ")", checker_png,
                     R"("})"),
        kGold},
       {"graph, 12 ops",
        R"({"name": "floor", "graph": {"nodes": [{"id": "uv", "op": "uv"},
            {"id": "c", "op": "block", "block": "checker", "inputs": {"uv": "uv", "cells": 8}},
            {"id": "col", "op": "mix", "inputs": {"a": [0.8, 0.8, 0.8], "b": [0.1, 0.1, 0.1], "t": "c.mask"}},
            {"id": "r", "op": "mix", "inputs": {"a": 0.3, "b": 0.7, "t": "c.mask"}}],
            "outputs": {"base_color": "col", "roughness": "r"}}})",
        kGoldGraph}},
  };
}

// A heavier graph (a 16-octave loop) for bytecode against native.
std::string HeavyBall(const std::string& backend) {
  return absl::StrCat(R"({"name": "ball", "graph": {"backend": ")", backend, R"(", "nodes": [
      {"id": "p", "op": "position"},
      {"id": "x", "op": "component", "index": 1, "inputs": {"x": "p"}},
      {"id": "l", "op": "for", "count": 16, "accumulators": {"sum": 0, "f": 3},
       "body": {"nodes": [{"id": "k", "op": "mul", "inputs": {"a": "x", "b": "f"}},
                          {"id": "s", "op": "sin", "inputs": {"x": "k"}},
                          {"id": "a", "op": "div", "inputs": {"a": "s", "b": "f"}},
                          {"id": "n", "op": "add", "inputs": {"a": "sum", "b": "a"}},
                          {"id": "f2", "op": "mul", "inputs": {"a": "f", "b": 1.9}}],
                "outputs": {"sum": "n", "f": "f2"}}},
      {"id": "m", "op": "smoothstep", "inputs": {"edge0": -0.1, "edge1": 0.1, "x": "l.sum"}},
      {"id": "c", "op": "mix", "inputs": {"a": [0.7, 0.1, 0.1], "b": [1, 0.78, 0.34], "t": "m"}}],
      "outputs": {"base_color": "c", "metallic": "m", "roughness": 0.3}}})");
}

struct Timing {
  double best = 1e30;
  double mrays = 0;
  int64_t rays = 0;
};

void Time(ResourceManager& resources,
          const std::string& text,
          const RenderSettings& s,
          int reps,
          Timing* t) {
  absl::StatusOr<Scene> scene = ParseScene(text, "bench.json", ".", resources);
  if (!scene.ok()) {
    std::fprintf(stderr, "%s\n", std::string(scene.status().message()).c_str());
    std::exit(1);
  }
  for (const std::string& w : scene->warnings) {
    std::fprintf(stderr, "warning: %s\n", w.c_str());
  }
  Renderer renderer(RendererOptions{0});
  for (int i = 0; i < reps; ++i) {
    absl::StatusOr<FrameResult> r = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
    if (!r.ok()) {
      std::fprintf(stderr, "%s\n", std::string(r.status().message()).c_str());
      std::exit(1);
    }
    if (r->stats.render_seconds < t->best) {
      t->best = r->stats.render_seconds;
      t->rays = r->stats.rays;
      t->mrays = static_cast<double>(r->stats.rays) / r->stats.render_seconds / 1e6;
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  ResourceManager resources;
  RenderSettings s;
  s.width = quick ? 64 : 320;
  s.height = quick ? 48 : 240;
  s.samples_per_pixel = quick ? 2 : 32;
  s.max_depth = 6;
  const int rounds = quick ? 1 : 5;
  std::printf("shade_tree: %dx%d, %d spp, best of %d interleaved rounds\n\n", s.width, s.height,
              s.samples_per_pixel, rounds);
  std::printf(
      "| case | built-in s | graph s | graph / built-in | Mrays/s built-in | Mrays/s graph |\n");
  std::printf("|---|---|---|---|---|---|\n");
  double worst = 0;
  for (const Case& c : Cases()) {
    Timing a, b;
    for (int r = 0; r < rounds; ++r) {
      Time(resources, SceneText(c.builtin.floor, c.builtin.ball), s, 1, &a);
      Time(resources, SceneText(c.graph.floor, c.graph.ball), s, 1, &b);
    }
    const double ratio = b.best / a.best;
    worst = std::max(worst, ratio);
    std::printf("| %s (%s vs %s) | %.3f | %.3f | %.3fx | %.2f | %.2f |\n", c.name.c_str(),
                c.builtin.name.c_str(), c.graph.name.c_str(), a.best, b.best, ratio, a.mrays,
                b.mrays);
  }
  std::printf("\nworst graph / built-in: %.3fx (target < 1.5x)\n\n", worst);

  // Bytecode against native on a 16-octave loop (85 weighted ops per shading point).
  const std::string floor =
      R"({"name": "floor", "type": "diffuse", "base_color": [0.7, 0.7, 0.7]})";
  Timing vm, native, plain;
  for (int r = 0; r < rounds; ++r) {
    Time(resources, SceneText(floor, kGold), s, 1, &plain);
    Time(resources, SceneText(floor, HeavyBall("bytecode")), s, 1, &vm);
    Time(resources, SceneText(floor, HeavyBall("native")), s, 1, &native);
  }
  std::printf("| heavy graph (16-octave loop on the ball) | render s | vs built-in gold |\n");
  std::printf("|---|---|---|\n");
  std::printf("| built-in gold | %.3f | 1.000x |\n", plain.best);
  std::printf("| graph, bytecode | %.3f | %.3fx |\n", vm.best, vm.best / plain.best);
  std::printf("| graph, native | %.3f | %.3fx |\n\n", native.best, native.best / plain.best);

  // One weighted op in the bytecode against one ray.
  absl::StatusOr<Scene> heavy =
      ParseScene(SceneText(floor, HeavyBall("bytecode")), "bench.json", ".", resources);
  const ShadeMaterial& m = *heavy->materials[1].shader;
  const int evals = quick ? 20000 : 2000000;
  ShadeInputs in;
  ShadeOutputs out;
  float sink = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < evals; ++i) {
    in.position.y = static_cast<float>(i) * 1e-6f;
    m.Eval(in, &out);
    sink += out.base_color.x;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double ns_per_op = seconds * 1e9 / (evals * m.static_cost());
  // Rays per second per thread of the plain frame: its rays over render time x threads.
  const double ns_per_ray = plain.best * 1e9 * std::max(1u, std::thread::hardware_concurrency()) /
                            static_cast<double>(plain.rays);
  std::printf(
      "| bytecode | weighted ops / evaluation | ns / weighted op | ns / ray (1 thread) | op / ray "
      "| kShadeOpRayCost |\n");
  std::printf("|---|---|---|---|---|---|\n");
  std::printf("| %s | %.0f | %.2f | %.1f | %.4f | %.4f |\n", "16-octave loop", m.static_cost(),
              ns_per_op, ns_per_ray, ns_per_op / ns_per_ray, kShadeOpRayCost);
  return sink == 12345.f ? 1 : 0;
}
