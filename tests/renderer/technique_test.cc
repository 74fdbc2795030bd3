// The technique interface and registry: frames dispatch through the technique their settings
// name, unknown names are refused before anything renders, and the frame loop hands a
// technique exactly the camera rays and pixel streams the camera model makes.
#include "renderer/techniques/technique.h"

#include <algorithm>
#include <atomic>
#include <string>
#include <utility>

#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/core/sampling.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"
#include "renderer/techniques/path/path_tracer.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr char kScene[] = R"({
  "camera": {"position": [0, 0, 4], "look_at": [0, 0, 0], "fov_y": 40},
  "materials": [{"name": "m", "type": "diffuse", "base_color": [0.5, 0.5, 0.5]}],
  "objects": [{"name": "ball", "primitive": {"type": "sphere", "radius": 1}, "material": "m"}],
  "lights": [{"type": "environment", "radiance": [1, 1, 1]}]
})";

// Returns the camera ray's direction as a colour, so the image shows which rays it was given,
// and counts its calls.
class DirectionTechnique final : public Technique {
 public:
  explicit DirectionTechnique(std::atomic<int64_t>* calls) : calls_(calls) {}
  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override {
    ++*calls_;
    ++work->rays;
    return Vec3(std::abs(ray.dir.x), std::abs(ray.dir.y), std::abs(ray.dir.z));
  }

 private:
  std::atomic<int64_t>* calls_;
};

TechniqueInfo DirectionInfo(std::atomic<int64_t>* calls) {
  TechniqueInfo info;
  info.name = "direction";
  info.summary = "the camera ray's direction (a test technique)";
  info.create = [calls](const FrameInputs&) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<DirectionTechnique>(calls);
  };
  return info;
}

Scene LoadTestScene(ResourceManager& resources) {
  absl::StatusOr<Scene> scene = ParseScene(kScene, "technique.json", ".", resources);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return scene.ok() ? *std::move(scene) : Scene{};
}

TEST(TechniqueRegistryTest, TheBuiltInsAreListedInRegistrationOrder) {
  const TechniqueRegistry& registry = TechniqueRegistry::BuiltIn();
  EXPECT_THAT(registry.Names(), ElementsAre("path", "vpl", "irradiance_cache", "vrl", "raster",
                                            "raster+irradiance_cache", "raster+vpl"));
  const TechniqueInfo* path = registry.Find("path");
  ASSERT_NE(path, nullptr);
  EXPECT_TRUE(path->unbiased);
  EXPECT_FALSE(path->summary.empty());
  EXPECT_EQ(registry.Find("Path"), nullptr);  // names are exact
}

TEST(TechniqueRegistryTest, RefusesDuplicateAndNamelessTechniques) {
  std::atomic<int64_t> calls{0};
  TechniqueRegistry registry;
  ASSERT_TRUE(registry.Register(DirectionInfo(&calls)).ok());
  EXPECT_TRUE(absl::IsAlreadyExists(registry.Register(DirectionInfo(&calls))));
  TechniqueInfo nameless = DirectionInfo(&calls);
  nameless.name.clear();
  EXPECT_TRUE(absl::IsInvalidArgument(registry.Register(nameless)));
  TechniqueInfo no_factory = DirectionInfo(&calls);
  no_factory.name = "other";
  no_factory.create = nullptr;
  EXPECT_TRUE(absl::IsInvalidArgument(registry.Register(no_factory)));
  EXPECT_THAT(registry.Names(), ElementsAre("direction"));
}

TEST(TechniqueTest, AnUnknownTechniqueFailsTheFrameNamingTheKnownOnes) {
  ResourceManager resources;
  const Scene scene = LoadTestScene(resources);
  RenderSettings settings;
  settings.width = settings.height = 8;
  settings.samples_per_pixel = 1;
  settings.technique = "photon-map";
  Renderer renderer;
  const absl::StatusOr<FrameResult> result =
      renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  ASSERT_TRUE(absl::IsInvalidArgument(result.status())) << result.status();
  EXPECT_THAT(result.status().message(), HasSubstr("\"photon-map\""));
  EXPECT_THAT(result.status().message(), HasSubstr("known: path"));
}

TEST(TechniqueTest, FramesDispatchThroughTheTechniqueTheSettingsName) {
  ResourceManager resources;
  const Scene scene = LoadTestScene(resources);
  std::atomic<int64_t> calls{0};
  TechniqueRegistry registry;
  ASSERT_TRUE(registry.Register(PathTracerInfo()).ok());
  ASSERT_TRUE(registry.Register(DirectionInfo(&calls)).ok());
  RenderSettings settings;
  settings.width = 12;
  settings.height = 8;
  settings.samples_per_pixel = 3;
  settings.technique = "direction";
  Renderer renderer(RendererOptions{.threads = 2, .techniques = &registry});
  const absl::StatusOr<FrameResult> result =
      renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(calls.load(), 12 * 8 * 3);
  // Every pixel is the mean of its rays' directions: near the image centre the camera looks
  // along -z, so the blue channel is close to one and red and green small.
  const Vec3 centre = result->images.beauty[4 * 12 + 6];
  EXPECT_GT(centre.z, 0.98f);
  EXPECT_LT(centre.x, 0.15f);
  EXPECT_LT(centre.y, 0.15f);
  // The technique's work reaches the performance image (one ray per sample here, plus the
  // pixel-centre AOV ray the frame loop traces itself).
  EXPECT_EQ(result->performance[PiChannel::kRays][0], 3 + 1);

  // The same frame by the path tracer through the same registry is a different image.
  settings.technique = "path";
  const absl::StatusOr<FrameResult> path =
      renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  ASSERT_TRUE(path.ok()) << path.status();
  EXPECT_EQ(calls.load(), 12 * 8 * 3);
  EXPECT_NE(path->images.beauty[4 * 12 + 6].z, centre.z);
}

// A scene that exercises every branch of a path: diffuse, smooth and rough glass, a metal, a
// quad light seen directly and by its reflections, the sky, and with `fog` a medium.
// `quads`: two quad lights and no other (next-event estimation then runs four paths at a time in
// SIMD lanes); else a quad light and the sky.
std::string PathScene(bool fog, bool quads) {
  return absl::StrCat(
      R"({
  "camera": {"position": [0, 1, 5], "look_at": [0, 0.6, 0], "fov_y": 45},
  "materials": [
    {"name": "white", "type": "diffuse", "base_color": [0.7, 0.7, 0.7]},
    {"name": "glass", "type": "dielectric", "ior": 1.5},
    {"name": "frosted", "type": "dielectric", "ior": 1.5, "roughness": 0.3},
    {"name": "gold", "type": "conductor", "base_color": [1.0, 0.78, 0.34], "roughness": 0.2}],
  "objects": [
    {"name": "floor", "primitive": {"type": "plane", "size": 8}, "material": "white"},
    {"name": "a", "primitive": {"type": "sphere", "radius": 0.5}, "material": "glass",
     "transform": {"translate": [-1.1, 0.5, 0]}},
    {"name": "b", "primitive": {"type": "sphere", "radius": 0.5}, "material": "frosted",
     "transform": {"translate": [0, 0.5, 0]}},
    {"name": "c", "primitive": {"type": "sphere", "radius": 0.5}, "material": "gold",
     "transform": {"translate": [1.1, 0.5, 0]}}],
  "lights": [
    {"type": "quad", "corner": [-0.5, 2.5, -0.5], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1],
     "radiance": [8, 8, 8]},)",
      quads ? R"(
    {"type": "quad", "corner": [1.5, 2, 0.5], "edge_u": [0.4, -0.2, 0], "edge_v": [0, 0, 0.5],
     "radiance": [6, 4, 2]}])"
            : R"(
    {"type": "environment", "radiance": [0.2, 0.25, 0.3]}])",
      fog ? R"(, "fog": {"sigma_a": [0.01, 0.01, 0.01], "sigma_s": [0.05, 0.05, 0.05]})" : "", "}");
}

// The path tracer without its batches: Li ray by ray, as the frame loop drives any technique.
class OneRayAtATime final : public Technique {
 public:
  explicit OneRayAtATime(const FrameInputs& inputs) : path_(inputs) {}
  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override {
    return path_.Li(ray, rng, work);
  }

 private:
  PathTracer path_;
};

TEST(TechniqueTest, ThePathTracersBatchesGiveTheEstimatesOfItsSingleRays) {
  TechniqueRegistry registry;
  ASSERT_TRUE(registry.Register(PathTracerInfo()).ok());
  TechniqueInfo single;
  single.name = "single";
  single.summary = "the path tracer ray by ray (a test technique)";
  single.media = true;
  single.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<OneRayAtATime>(inputs);
  };
  ASSERT_TRUE(registry.Register(single).ok());
  Renderer renderer(RendererOptions{.threads = 2, .techniques = &registry});
  // (fog, quads): the sky, two quads, fog (whose shadow rays carry its transmittance).
  const std::pair<bool, bool> lights_and_media[] = {{false, false}, {false, true}, {true, false}};
  for (const auto& [fog, quads] : lights_and_media) {
    for (const bool adaptive : {false, true}) {
      SCOPED_TRACE(absl::StrCat("fog ", fog, ", quads ", quads, ", adaptive ", adaptive));
      ResourceManager resources;
      absl::StatusOr<Scene> scene = ParseScene(PathScene(fog, quads), "paths.json", ".", resources);
      ASSERT_TRUE(scene.ok()) << scene.status();
      RenderSettings settings;
      // Tiles of 32 x 32 pixels hold four batches; the edge tiles part of one.
      settings.width = 70;
      settings.height = 40;
      settings.samples_per_pixel = 6;
      settings.max_depth = 6;
      settings.capture_performance = true;
      if (adaptive) {
        settings.samples_per_pixel = 40;
        settings.noise_threshold = 0.2f;
        settings.min_spp = 8;
      }
      settings.technique = "path";
      const absl::StatusOr<FrameResult> batched =
          renderer.RenderFrame(*scene, 1, settings, nullptr, nullptr);
      settings.technique = "single";
      const absl::StatusOr<FrameResult> alone =
          renderer.RenderFrame(*scene, 1, settings, nullptr, nullptr);
      ASSERT_TRUE(batched.ok()) << batched.status();
      ASSERT_TRUE(alone.ok()) << alone.status();
      const auto& a = batched->images.beauty;
      const auto& b = alone->images.beauty;
      ASSERT_EQ(a.size(), b.size());
      size_t lit = 0;
      for (size_t i = 0; i < a.size(); ++i) {
        ASSERT_EQ(a[i].x, b[i].x) << "pixel " << i;
        ASSERT_EQ(a[i].y, b[i].y) << "pixel " << i;
        ASSERT_EQ(a[i].z, b[i].z) << "pixel " << i;
        lit += a[i].x > 0 ? 1 : 0;
      }
      EXPECT_GT(lit, a.size() / 2);
      for (const PiChannel c : {PiChannel::kRays, PiChannel::kSamples, PiChannel::kMaxDepth}) {
        EXPECT_EQ(batched->performance[c], alone->performance[c]) << static_cast<int>(c);
      }
      // The batches' time is shared among their pixels: every pixel that traced gets some.
      const std::vector<float>& time = batched->performance[PiChannel::kTime];
      EXPECT_EQ(std::count_if(time.begin(), time.end(), [](float t) { return t > 0; }),
                static_cast<ptrdiff_t>(time.size()));
    }
  }
}

}  // namespace
}  // namespace rendernode::renderer
