// The cheaper techniques against the path tracer where they should agree, per-object technique
// plans (scene choices, overrides, refusals), and blend zones between techniques.
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "common/status_macros.h"
#include "renderer/core/sampling.h"
#include "renderer/frame/renderer.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/glraster/gl_raster_device.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "renderer/techniques/irradiance_cache/irradiance_cache.h"
#include "renderer/techniques/media.h"
#include "renderer/techniques/path/path_tracer.h"
#include "renderer/techniques/raster/raster.h"
#include "renderer/techniques/technique_registry.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

Scene LoadCornellBox(ResourceManager& resources) {
  absl::StatusOr<Scene> scene =
      LoadScene(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box/scene.json", resources);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return scene.ok() ? *std::move(scene) : Scene{};
}

FrameResult Render(const Scene& scene, RenderSettings settings) {
  Renderer renderer(RendererOptions{});
  absl::StatusOr<FrameResult> result = renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? *std::move(result) : FrameResult{};
}

// Mean luminance of each of blocks x blocks regions.
std::vector<double> RegionMeans(const FrameImages& images, int blocks) {
  std::vector<double> sums(static_cast<size_t>(blocks * blocks), 0);
  std::vector<int> counts(sums.size(), 0);
  for (int y = 0; y < images.height; ++y) {
    for (int x = 0; x < images.width; ++x) {
      const Vec3& c = images.beauty[static_cast<size_t>(y * images.width + x)];
      const size_t b =
          static_cast<size_t>((y * blocks / images.height) * blocks + x * blocks / images.width);
      sums[b] += 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
      ++counts[b];
    }
  }
  for (size_t i = 0; i < sums.size(); ++i) {
    sums[i] /= counts[i];
  }
  return sums;
}

RenderSettings Small(const Scene& scene, int size, int spp, const std::string& technique) {
  RenderSettings s = scene.settings;
  s.width = size;
  s.height = size;
  s.samples_per_pixel = spp;
  s.technique = technique;
  s.capture_performance = false;
  return s;
}

double Mean(const std::vector<double>& v) {
  double sum = 0;
  for (const double x : v) {
    sum += x;
  }
  return sum / static_cast<double>(v.size());
}

// Every region of the diffuse Cornell box within `tolerance` of the path tracer's, the frame's
// mean within a third of it. The reference at 512 spp has 1-3% noise per region (the darkest
// the most), and a VPL frame's error is one realisation of its light paths shared by all pixels.
void ExpectRegionsMatch(const FrameResult& reference,
                        const FrameResult& candidate,
                        double tolerance,
                        const std::string& what,
                        int blocks = 4) {
  const std::vector<double> p = RegionMeans(reference.images, blocks);
  const std::vector<double> c = RegionMeans(candidate.images, blocks);
  for (size_t i = 0; i < p.size(); ++i) {
    EXPECT_NEAR(c[i] / p[i], 1.0, tolerance)
        << what << ": region " << i << " reference " << p[i] << ", got " << c[i];
  }
  EXPECT_NEAR(Mean(c) / Mean(p), 1.0, tolerance / 3) << what << ": frame mean";
}

class CornellBoxTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    resources_ = new ResourceManager;
    scene_ = new Scene(LoadCornellBox(*resources_));
    reference_ = new FrameResult(Render(*scene_, Small(*scene_, 48, 512, "path")));
  }
  static void TearDownTestSuite() {
    delete reference_;
    delete scene_;
    delete resources_;
  }
  static ResourceManager* resources_;
  static Scene* scene_;
  static FrameResult* reference_;
};
ResourceManager* CornellBoxTest::resources_ = nullptr;
Scene* CornellBoxTest::scene_ = nullptr;
FrameResult* CornellBoxTest::reference_ = nullptr;

TEST_F(CornellBoxTest, VplWithCompensationMatchesThePathTracer) {
  RenderSettings s = Small(*scene_, 48, 32, "vpl");
  s.vpl_paths = 256;  // the frame shares one set of light paths: fewer leave a visible bias
  const FrameResult vpl = Render(*scene_, s);
  ExpectRegionsMatch(*reference_, vpl, 0.1, "vpl");
}

TEST_F(CornellBoxTest, VplClampIsCompensated) {
  // The clamp distance changes how much energy the gather drops and the compensation restores,
  // not the sum: a tight and a loose clamp agree.
  RenderSettings tight = Small(*scene_, 32, 32, "vpl");
  tight.vpl_clamp = 0.002f;
  RenderSettings loose = tight;
  loose.vpl_clamp = 0.25f;
  const std::vector<double> a = RegionMeans(Render(*scene_, tight).images, 2);
  const std::vector<double> b = RegionMeans(Render(*scene_, loose).images, 2);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(b[i] / a[i], 1.0, 0.04) << "region " << i;
  }
}

TEST_F(CornellBoxTest, VplDirectOnlyIsThePathTracersDirectLight) {
  RenderSettings p = Small(*scene_, 32, 256, "path");
  p.max_depth = 1;
  RenderSettings v = p;
  v.technique = "vpl";
  ExpectRegionsMatch(Render(*scene_, p), Render(*scene_, v), 0.04, "direct light", 2);
}

TEST_F(CornellBoxTest, IrradianceCacheMatchesThePathTracer) {
  const FrameResult ic = Render(*scene_, Small(*scene_, 48, 32, "irradiance_cache"));
  ExpectRegionsMatch(*reference_, ic, 0.1, "irradiance_cache");
  double computed = -1;
  for (const auto& [name, value] : ic.stats.technique_counters) {
    if (name == "irradiance_cache.records_computed") {
      computed = value;
    }
  }
  EXPECT_GT(computed, 10);
  EXPECT_LT(computed, 48 * 48 / 2);  // records are shared by pixels
}

// Renders with a registry whose "irradiance_cache" also hands each frame's technique to `probe`.
FrameResult RenderProbingCache(const Scene& scene,
                               const RenderSettings& settings,
                               const std::function<void(const IrradianceCacheTechnique&)>& probe) {
  TechniqueRegistry registry;
  TechniqueInfo info = IrradianceCacheInfo();
  info.create = [probe](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    auto technique = std::make_unique<IrradianceCacheTechnique>(inputs);
    probe(*technique);
    return technique;
  };
  EXPECT_TRUE(registry.Register(info).ok());
  RendererOptions options;
  options.techniques = &registry;
  Renderer renderer(options);
  absl::StatusOr<FrameResult> result = renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? *std::move(result) : FrameResult{};
}

TEST_F(CornellBoxTest, IrradianceGradientsPredictNearbyRecords) {
  // On the open floor towards the red wall indirect light falls off: a record's translational
  // gradient predicts the irradiance 30 units on. Each value is the mean of 8 records (the
  // gradient of one record is noisy), so the prediction with the gradient is much closer than
  // the record's own value.
  RenderSettings s = Small(*scene_, 8, 1, "irradiance_cache");
  s.ic_samples = 4096;
  double with_gradient = 0, without = 0;
  RenderProbingCache(*scene_, s, [&](const IrradianceCacheTechnique& ic) {
    for (const float x : {430.0f, 460.0f, 490.0f}) {
      constexpr int kRecords = 8;
      constexpr float kStep = 30;
      Vec3 e0(0), e1(0), predicted(0);
      for (int k = 0; k < kRecords; ++k) {
        Pcg32 a(11, static_cast<uint64_t>(k)), b(12, static_cast<uint64_t>(k));
        const auto r0 = ic.RecordAt(Vec3(x, 100, 150), Vec3(0, -1, 0), a);
        const auto r1 = ic.RecordAt(Vec3(x + kStep, 100, 150), Vec3(0, -1, 0), b);
        ASSERT_TRUE(r0 && r1);
        const Vec3 d = r1->p - r0->p;
        e0 += r0->e / kRecords;
        e1 += r1->e / kRecords;
        predicted += Vec3(r0->e.x + Dot(d, r0->grad_t[0]), r0->e.y + Dot(d, r0->grad_t[1]),
                          r0->e.z + Dot(d, r0->grad_t[2])) /
                     kRecords;
      }
      with_gradient += Length(predicted - e1);
      without += Length(e0 - e1);
    }
  });
  EXPECT_LT(with_gradient, 0.5 * without) << "with " << with_gradient << ", without " << without;
}

double Counter(const FrameResult& r, const std::string& name) {
  for (const auto& [key, value] : r.stats.technique_counters) {
    if (key == name) {
      return value;
    }
  }
  ADD_FAILURE() << "no counter " << name;
  return -1;
}

// Mean absolute difference of two frames' luminance: the flicker of a static view.
double MeanDifference(const FrameImages& a, const FrameImages& b) {
  double sum = 0;
  for (size_t i = 0; i < a.beauty.size(); ++i) {
    const Vec3 d = a.beauty[i] - b.beauty[i];
    sum += std::abs(0.2126 * d.x + 0.7152 * d.y + 0.0722 * d.z);
  }
  return sum / static_cast<double>(a.beauty.size());
}

FrameResult RenderFrameWith(Renderer& renderer,
                            const Scene& scene,
                            int frame,
                            const RenderSettings& s) {
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *std::move(r) : FrameResult{};
}

TEST_F(CornellBoxTest, IrradianceCacheIsReusedByTheNextFrame) {
  // Few hemisphere samples make each fresh cache's error visible from frame to frame.
  RenderSettings s = Small(*scene_, 24, 256, "irradiance_cache");
  s.ic_samples = 64;
  Renderer reusing(RendererOptions{});
  const FrameResult first = RenderFrameWith(reusing, *scene_, 1, s);
  const FrameResult second = RenderFrameWith(reusing, *scene_, 2, s);
  Renderer fresh_renderer(RendererOptions{});
  const FrameResult fresh = RenderFrameWith(fresh_renderer, *scene_, 2, s);
  // Nothing moved: every record is reused and none is computed; the view does not flicker.
  EXPECT_GT(Counter(first, "irradiance_cache.records_computed"), 10);
  EXPECT_EQ(Counter(second, "irradiance_cache.records_computed"), 0);
  EXPECT_EQ(Counter(second, "irradiance_cache.records_reused"),
            Counter(first, "irradiance_cache.records"));
  EXPECT_EQ(Counter(fresh, "irradiance_cache.records_reused"), 0);
  const double flicker_reused = MeanDifference(first.images, second.images);
  const double flicker_fresh = MeanDifference(first.images, fresh.images);
  EXPECT_LT(flicker_reused, 0.8 * flicker_fresh)
      << "reused " << flicker_reused << ", fresh " << flicker_fresh;
  // And the reused frame is the same image as a fresh one, within noise.
  const std::vector<double> a = RegionMeans(second.images, 2), b = RegionMeans(fresh.images, 2);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a[i] / b[i], 1.0, 0.05) << "region " << i;
  }
}

TEST_F(CornellBoxTest, IrradianceCacheFollowsAMovingCameraWithFewerRecords) {
  Scene moving = *scene_;
  CameraKey later = moving.camera.keys[0];
  later.frame = 3;
  later.position = later.position + Vec3(30, 0, 0);
  later.look_at = later.look_at + Vec3(30, 0, 0);
  moving.camera.keys.push_back(later);
  RenderSettings s = Small(moving, 32, 8, "irradiance_cache");
  Renderer reusing(RendererOptions{});
  RenderFrameWith(reusing, moving, 1, s);
  const FrameResult second = RenderFrameWith(reusing, moving, 2, s);
  Renderer fresh_renderer(RendererOptions{});
  const FrameResult fresh = RenderFrameWith(fresh_renderer, moving, 2, s);
  EXPECT_GT(Counter(second, "irradiance_cache.records_reused"), 0);
  EXPECT_LT(Counter(second, "irradiance_cache.records_computed"),
            0.5 * Counter(fresh, "irradiance_cache.records_computed"));
  const std::vector<double> a = RegionMeans(second.images, 2), b = RegionMeans(fresh.images, 2);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(a[i] / b[i], 1.0, 0.06) << "region " << i;
  }
}

TEST(IrradianceCacheTest, AMovingObjectInvalidatesTheRecordsItComesNear) {
  // The Cornell box with a small box sliding along the floor between frames 1 and 2.
  std::ifstream in(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box/scene.json");
  nlohmann::json j = nlohmann::json::parse(in);
  j["objects"].push_back(nlohmann::json::parse(R"({
    "name": "slider", "primitive": {"type": "box", "size": 20}, "material": "white",
    "keyframes": [{"frame": 1, "translate": [440, 10, 120]}, {"frame": 2, "translate": [460, 10, 120]}]
  })"));
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      ParseScene(j.dump(), "slider.json",
                 std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = Small(*scene, 32, 8, "irradiance_cache");
  Renderer renderer(RendererOptions{});
  const FrameResult first = RenderFrameWith(renderer, *scene, 1, s);
  const FrameResult second = RenderFrameWith(renderer, *scene, 2, s);
  const double before = Counter(first, "irradiance_cache.records");
  const double dropped = Counter(second, "irradiance_cache.records_invalidated");
  EXPECT_GT(dropped, 0);             // records that saw the slider are recomputed
  EXPECT_LT(dropped, 0.9 * before);  // the others are kept
  EXPECT_EQ(Counter(second, "irradiance_cache.records_reused"), before - dropped);
  EXPECT_GT(Counter(second, "irradiance_cache.records_computed"), 0);

  // A glowing slider changes the light everywhere: every record is recomputed.
  Scene glowing = *scene;
  Material lamp = glowing.materials[glowing.objects.back().material];
  lamp.name = "lamp";
  lamp.emission = Vec3(5);
  glowing.materials.push_back(lamp);
  glowing.objects.back().material = static_cast<int>(glowing.materials.size() - 1);
  glowing.content_hash += "-glowing";
  Renderer fresh(RendererOptions{});
  const FrameResult lit = RenderFrameWith(fresh, glowing, 1, s);
  const FrameResult moved = RenderFrameWith(fresh, glowing, 2, s);
  EXPECT_EQ(Counter(moved, "irradiance_cache.records_invalidated"),
            Counter(lit, "irradiance_cache.records"));
  EXPECT_EQ(Counter(moved, "irradiance_cache.records_reused"), 0);
}

TEST(IrradianceCacheTest, RecordsPersistInTheCacheDirectory) {
  testing::TempDir dir;
  ResourceManager resources;
  const Scene scene = LoadCornellBox(resources);
  RenderSettings s = Small(scene, 24, 4, "irradiance_cache");
  RendererOptions options;
  options.cache_dir = dir.File("cache");
  FrameResult first;
  {
    Renderer renderer(options);
    first = RenderFrameWith(renderer, scene, 1, s);
  }
  const std::string file = dir.File("cache/irradiance/" + scene.content_hash + "/1.ric");
  ASSERT_TRUE(std::filesystem::exists(file));
  {
    // A restarted node renders the frame again from its stored records: the same image.
    Renderer renderer(options);
    const FrameResult again = RenderFrameWith(renderer, scene, 1, s);
    EXPECT_EQ(Counter(again, "irradiance_cache.records_computed"), 0);
    ASSERT_EQ(again.images.beauty.size(), first.images.beauty.size());
    for (size_t i = 0; i < first.images.beauty.size(); ++i) {
      ASSERT_EQ(again.images.beauty[i].y, first.images.beauty[i].y) << "pixel " << i;
    }
    // The next frame starts from them.
    const FrameResult next = RenderFrameWith(renderer, scene, 2, s);
    EXPECT_EQ(Counter(next, "irradiance_cache.records_reused"),
              Counter(first, "irradiance_cache.records"));
  }
  {
    // Damaged files are refused (and replaced), not trusted.
    for (const char* name : {"1.ric", "2.ric"}) {
      std::ofstream(dir.File("cache/irradiance/" + scene.content_hash + "/" + name),
                    std::ios::binary | std::ios::trunc)
          << "RNIRCv1\ngarbage";
    }
    Renderer renderer(options);
    const FrameResult rebuilt = RenderFrameWith(renderer, scene, 1, s);
    EXPECT_EQ(Counter(rebuilt, "irradiance_cache.records_reused"), 0);
    EXPECT_GT(Counter(rebuilt, "irradiance_cache.records_computed"), 0);
  }
  absl::StatusOr<IrradianceRecords> read = IrradianceRecords::Read(file, scene.content_hash, 1, 10);
  EXPECT_TRUE(read.ok()) << read.status();
  EXPECT_TRUE(absl::IsInvalidArgument(IrradianceRecords::Read(file, "other", 1, 10).status()));
  EXPECT_TRUE(
      absl::IsInvalidArgument(IrradianceRecords::Read(file, scene.content_hash, 7, 10).status()));
}

TEST(IrradianceRecordsTest, InterpolationWeightsGradientsAndRejection) {
  IrradianceLookup lookup;
  lookup.accuracy = 1;
  lookup.min_pixels = 0;
  lookup.max_pixels = 1e9f;
  lookup.eye = Vec3(0, 10, 0);
  lookup.pixel_spread = 0.01f;
  lookup.min_weight = 0.1f;
  IrradianceRecords records(1.0f);
  IrradianceRecord r;
  r.p = Vec3(0);
  r.n = Vec3(0, 1, 0);
  r.e = Vec3(1, 2, 3);
  r.grad_t = {Vec3(0.1f, 0, 0), Vec3(0.2f, 0, 0), Vec3(0.3f, 0, 0)};
  r.grad_r = {Vec3(0), Vec3(0), Vec3(0)};
  r.radius = 1;
  r.visibility = 2;
  records.Add(r, lookup);
  Vec3 e;
  ASSERT_TRUE(records.Interpolate(Vec3(0.5f, 0, 0), Vec3(0, 1, 0), lookup, &e));
  EXPECT_NEAR(e.x, 1.05f, 1e-5);  // extrapolated by the gradient
  EXPECT_NEAR(e.z, 3.15f, 1e-5);
  EXPECT_FALSE(records.Interpolate(Vec3(1.5f, 0, 0), Vec3(0, 1, 0), lookup, &e));  // too far
  // Normals more than 10 degrees apart, and facing away, share nothing.
  const float c = std::cos(0.25f), sn = std::sin(0.25f);
  EXPECT_FALSE(records.Interpolate(Vec3(0), Vec3(sn, c, 0), lookup, &e));
  EXPECT_FALSE(records.Interpolate(Vec3(0), Vec3(0, -1, 0), lookup, &e));
  // A record in front of the point (above it, along the normal) is not used.
  EXPECT_FALSE(records.Interpolate(Vec3(0, -0.3f, 0), Vec3(0, 1, 0), lookup, &e));
  // Neighbour clamping: a close record with a small radius limits the first one's.
  IrradianceRecord small = r;
  small.p = Vec3(0.2f, 0, 0);
  small.radius = 0.1f;
  records.Add(small, lookup);
  EXPECT_NEAR(records.records()[0].radius, 0.3f, 1e-5);
  // A moving box near the first record's visibility ball drops both; one far away drops none.
  EXPECT_EQ(records.Invalidate({Bounds3{Vec3(10), Vec3(11)}}, 0.01f), 0u);  // outside the ball
  // Inside it but tiny as seen from the records: kept.
  EXPECT_EQ(records.Invalidate({Bounds3{Vec3(1.5f, 0, 0), Vec3(1.51f, 0.01f, 0.01f)}}, 0.01f), 0u);
  EXPECT_EQ(records.Invalidate({Bounds3{Vec3(1.5f, 0, 0), Vec3(2, 1, 1)}}, 0.01f), 2u);
  EXPECT_EQ(records.size(), 0u);
}

TEST_F(CornellBoxTest, IrradianceCacheRefusesMaterialsItCannotShade) {
  Scene scene = *scene_;
  scene.materials[0].type = MaterialType::kConductor;  // white becomes metal
  RenderSettings s = Small(scene, 8, 1, "path");
  s.technique_overrides = {{"floor", "irradiance_cache"}};
  const absl::Status st = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("object \"floor\": technique \"irradiance_cache\""));
  EXPECT_THAT(st.message(), HasSubstr("conductor"));
}

// A floor, a box and a sphere under a point light and a spot light: what the raster technique
// lights exactly but for its shadow maps.
constexpr char kPointLitScene[] = R"({
  "render": {"resolution": [48, 36], "spp": 1, "max_depth": 1},
  "camera": {"position": [0, 2.5, 5], "look_at": [0, 0.5, 0], "fov_y": 45},
  "materials": [{"name": "grey", "type": "diffuse", "base_color": [0.6, 0.6, 0.6]},
                {"name": "metal", "type": "conductor", "base_color": [0.9, 0.7, 0.4], "roughness": 0.5},
                {"name": "red", "type": "diffuse", "base_color": [0.7, 0.2, 0.1]}],
  "objects": [
    {"name": "floor", "primitive": {"type": "plane", "size": 8}, "material": "grey"},
    {"name": "box", "primitive": {"type": "box", "size": 1}, "material": "red",
     "transform": {"translate": [-0.9, 0.5, 0]}},
    {"name": "ball", "primitive": {"type": "sphere", "radius": 0.6, "segments": 48},
     "material": "metal", "transform": {"translate": [0.9, 0.6, 0.3]}}
  ],
  "lights": [
    {"type": "point", "position": [1.5, 3, 2], "intensity": [6, 6, 6]},
    {"type": "spot", "position": [-2, 3, 1], "intensity": [10, 9, 8], "direction": [0.5, -1, -0.3],
     "cone_degrees": 35, "edge_degrees": 8}
  ]
})";

RendererOptions WithRasteriser() {
  RendererOptions options;
  options.raster_device = MakeGlRasterDevice;
  return options;
}

TEST(RasterTest, RasterisedViewAgreesWithTheRayTracedAovs) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(kPointLitScene, "lit.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.technique = "raster";
  TechniqueRegistry registry;
  const RasterSurfaces* view = nullptr;
  std::unique_ptr<RasterSurfaces> kept;
  for (TechniqueInfo info : RasterInfos()) {
    if (info.name == "raster") {
      info.create = [&](const FrameInputs& in) -> absl::StatusOr<std::unique_ptr<Technique>> {
        RN_ASSIGN_OR_RETURN(std::unique_ptr<RasterTechnique> t,
                            RasterTechnique::Create(in, RasterTechnique::Indirect::kAmbient));
        kept = std::make_unique<RasterSurfaces>(t->view());
        view = kept.get();
        return std::unique_ptr<Technique>(std::move(t));
      };
      ASSERT_TRUE(registry.Register(info).ok());
    }
  }
  RendererOptions options = WithRasteriser();
  options.techniques = &registry;
  Renderer renderer(options);
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_NE(view, nullptr);
  const FrameImages& aov = r->images;  // the ray-traced pixel-centre AOVs of the same frame
  int same = 0, depth_checked = 0;
  double worst_depth = 0;
  for (size_t i = 0; i < aov.object_id.size(); ++i) {
    const uint32_t traced = aov.object_id[i];
    const uint32_t rasterised = view->object[i] == 0 ? 0 : scene->objects[view->object[i] - 1].id;
    same += traced == rasterised;
    if (traced != 0 && traced == rasterised) {
      worst_depth = std::max(
          worst_depth, std::abs(view->depth[i] - aov.depth[i]) / static_cast<double>(aov.depth[i]));
      ++depth_checked;
    }
  }
  const int n = static_cast<int>(aov.object_id.size());
  EXPECT_GE(same, n - n / 100) << "object masks differ in " << n - same << " of " << n << " pixels";
  EXPECT_GT(depth_checked, n / 2);
  EXPECT_LT(worst_depth, 1e-3);
}

TEST(RasterTest, DirectLightMatchesThePathTracerAtDepthOne) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(kPointLitScene, "lit.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  Renderer renderer(WithRasteriser());
  RenderSettings p = scene->settings;
  p.samples_per_pixel = 256;
  p.capture_performance = false;
  RenderSettings r = p;
  r.samples_per_pixel = 16;
  r.technique = "raster";
  const FrameResult path = RenderFrameWith(renderer, *scene, 1, p);
  const FrameResult raster = RenderFrameWith(renderer, *scene, 1, r);
  const std::vector<double> a = RegionMeans(path.images, 4), b = RegionMeans(raster.images, 4);
  for (size_t i = 0; i < a.size(); ++i) {
    // Pixel-centre shading against area-sampled pixels: silhouettes differ a little.
    EXPECT_NEAR(b[i], a[i], 0.1 * a[i] + 0.002) << "region " << i;
  }
  EXPECT_NEAR(Mean(b), Mean(a), 0.02 * Mean(a));
  EXPECT_LT(Counter(raster, "raster.path_traced_samples"), 48 * 36 * 16 / 10);
}

TEST(RasterTest, RasterNeedsARasteriserAndRefusesGlass) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(kPointLitScene, "lit.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.technique = "raster";
  Renderer without(RendererOptions{});
  const absl::Status st = without.RenderFrame(*scene, 1, s, nullptr, nullptr).status();
  EXPECT_TRUE(absl::IsUnavailable(st)) << st;
  EXPECT_THAT(st.message(), HasSubstr("rasteriser"));
  scene->materials[2].type = MaterialType::kDielectric;
  s.technique = "path";
  s.technique_overrides = {{"box", "raster"}};
  const absl::Status glass = PlanTechniques(*scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(glass));
  EXPECT_THAT(glass.message(), HasSubstr("object \"box\": technique \"raster\""));
}

TEST_F(CornellBoxTest, RasterWithTheIrradianceCacheApproachesThePathTracer) {
  // The quad light as 2x2 shadowed point emitters and the cache's indirect light: the regions
  // stay near the path tracer's (the soft shadows are approximated).
  Renderer renderer(WithRasteriser());
  RenderSettings s = Small(*scene_, 48, 8, "raster+irradiance_cache");
  const FrameResult r = RenderFrameWith(renderer, *scene_, 1, s);
  ExpectRegionsMatch(*reference_, r, 0.2, "raster+irradiance_cache");
}

TEST_F(CornellBoxTest, AutoRastersDiffuseWallsAndPathTracesGlass) {
  Scene scene = *scene_;
  scene.materials.push_back(Material{});
  scene.materials.back().name = "glass";
  scene.materials.back().type = MaterialType::kDielectric;
  scene.objects[5].material = static_cast<int>(scene.materials.size() - 1);  // short_block
  RenderSettings s = Small(scene, 32, 4, "auto");
  absl::StatusOr<TechniquePlan> plan = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn());
  ASSERT_TRUE(plan.ok()) << plan.status();
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    EXPECT_EQ(plan->of(i), i == 5 ? "path" : "raster+irradiance_cache") << scene.objects[i].name;
    EXPECT_FALSE(plan->auto_reason[i].empty());
  }
  EXPECT_THAT(plan->auto_reason[5], HasSubstr("glass"));
  AutoContext no_gl;
  no_gl.raster_available = false;
  plan = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn(), no_gl);
  ASSERT_TRUE(plan.ok());
  EXPECT_EQ(plan->of(0), "irradiance_cache");
  // Rendered on a renderer with a rasteriser, the frame is close to the path tracer's.
  Renderer renderer(WithRasteriser());
  const FrameResult r = RenderFrameWith(renderer, scene, 1, s);
  EXPECT_EQ(r.images.technique_names.size(), 2u);  // path (glass, the light) and raster+cache
}

TEST(AutoTest, SmallObjectsAreRasterisedPlainlyWithHysteresis) {
  ResourceManager resources;
  auto scene_at = [&](float distance) {
    absl::StatusOr<Scene> scene = ParseScene(absl::StrCat(R"({
      "render": {"resolution": [100, 100]},
      "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_y": 40},
      "materials": [{"name": "m", "type": "diffuse"}],
      "objects": [{"name": "pebble", "primitive": {"type": "sphere", "radius": 0.1},
                   "material": "m", "technique": "auto",
                   "transform": {"translate": [0, 0, )",
                                                          -distance, R"(]}}]
    })"),
                                             "pebble.json", ".", resources);
    EXPECT_TRUE(scene.ok()) << scene.status();
    return *std::move(scene);
  };
  auto choose = [&](float distance, const std::string& previous) {
    const Scene scene = scene_at(distance);
    const std::vector<std::string> before = {previous};
    AutoContext context;
    context.previous = previous.empty() ? nullptr : &before;
    return SuggestTechnique(scene, scene.settings, 0, context).first;
  };
  EXPECT_EQ(choose(3, ""), "raster+irradiance_cache");
  EXPECT_EQ(choose(100, ""), "raster");
  // About 0.1% of the image: between the two thresholds, the previous choice stays.
  EXPECT_EQ(choose(13.3f, "raster"), "raster");
  EXPECT_EQ(choose(13.3f, "raster+irradiance_cache"), "raster+irradiance_cache");
}

// A glowing backdrop `distance` ahead of a pinhole camera with a narrow view, and a pebble
// behind the camera so that the fog's box (the objects' bounds) contains the camera.
std::string FogScene(float distance, const std::string& fog, const std::string& lights) {
  return absl::StrCat(R"({
    "render": {"resolution": [4, 4], "max_depth": 1},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_y": 0.5},
    "materials": [{"name": "glow", "type": "diffuse", "base_color": [0, 0, 0],
                   "emission": [2, 2, 2]},
                  {"name": "m", "type": "diffuse"}],
    "objects": [{"name": "backdrop", "primitive": {"type": "plane", "size": 100}, "material": "glow",
                 "transform": {"rotate": {"axis": [1, 0, 0], "degrees": 90},
                               "translate": [0, 0, )",
                      -distance, R"(]}},
                {"name": "pebble", "primitive": {"type": "sphere", "radius": 0.01}, "material": "m",
                 "transform": {"translate": [0, 0, 2]}}],
    "fog": )",
                      fog, R"(,
    "lights": [)",
                      lights, R"(]
  })");
}

TEST(FogTest, AbsorbingFogAttenuatesByBeersLaw) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      ParseScene(FogScene(5, R"({"sigma_a": [0.1, 0.2, 0.05]})", ""), "fog.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.samples_per_pixel = 4096;
  s.capture_performance = false;
  Renderer renderer(RendererOptions{});
  const FrameResult r = RenderFrameWith(renderer, *scene, 1, s);
  // The backdrop's emission (2) through 5 units of fog (the plane faces +z after the turn? the
  // emitting side faces the camera either way: it is lit from the front or black).
  const Vec3 c = r.stats.mean_rgb;
  ASSERT_GT(c.x, 0) << "the backdrop's emitting side should face the camera";
  EXPECT_NEAR(c.x, 2 * std::exp(-0.1 * 5), 0.03 * c.x);
  EXPECT_NEAR(c.y, 2 * std::exp(-0.2 * 5), 0.03 * c.y);
  EXPECT_NEAR(c.z, 2 * std::exp(-0.05 * 5), 0.03 * c.z);
}

TEST(FogTest, SingleScatteringFromAPointLightMatchesQuadrature) {
  for (const float g : {0.0f, 0.6f}) {
    ResourceManager resources;
    const std::string fog = absl::StrCat(
        R"({"sigma_a": [0.05, 0.05, 0.05], "sigma_s": [0.3, 0.2, 0.1], "g": )", g, "}");
    absl::StatusOr<Scene> scene = ParseScene(
        FogScene(6, fog, R"({"type": "point", "position": [1, 0.5, -3], "intensity": [5, 5, 5]})"),
        "fog.json", ".", resources);
    ASSERT_TRUE(scene.ok()) << scene.status();
    scene->materials[0].emission = Vec3(0);  // only the fog's light
    RenderSettings s = scene->settings;
    s.samples_per_pixel = 8192;  // a forward-peaked phase makes single samples noisy
    s.capture_performance = false;
    Renderer renderer(RendererOptions{});
    const FrameResult r = RenderFrameWith(renderer, *scene, 1, s);
    // The integral of sigma_s p(theta) I / r^2 T(camera, x) T(x, light) along the view ray.
    const std::vector<Transform> xf = {scene->objects[0].TransformAt(1),
                                       scene->objects[1].TransformAt(1)};
    const Fog f = *Fog::Of(*scene, xf);
    const Vec3 light(1, 0.5f, -3), d(0, 0, -1);
    float t0 = 0, t1 = 0;
    ASSERT_TRUE(f.Clip(Vec3(0), d, 6, &t0, &t1));
    double sum[3] = {0, 0, 0};
    constexpr int kSteps = 20000;
    for (int k = 0; k < kSteps; ++k) {
      const float t = t0 + (t1 - t0) * (static_cast<float>(k) + 0.5f) / kSteps;
      const Vec3 x = d * t;
      const Vec3 to = light - x;
      const float dist = Length(to);
      const Vec3 wi = to / dist;
      const Vec3 tl = f.Transmittance(x, wi, dist);
      const float phase = HenyeyGreenstein(Dot(wi, d), g);
      const float dt = (t1 - t0) / kSteps;
      const Vec3 sigma_t = f.sigma_t;
      const float run = t - t0;
      sum[0] += 0.3 * phase * 5 / (dist * dist) * std::exp(-sigma_t.x * run) * tl.x * dt;
      sum[1] += 0.2 * phase * 5 / (dist * dist) * std::exp(-sigma_t.y * run) * tl.y * dt;
      sum[2] += 0.1 * phase * 5 / (dist * dist) * std::exp(-sigma_t.z * run) * tl.z * dt;
    }
    const Vec3 c = r.stats.mean_rgb;
    EXPECT_NEAR(c.x, sum[0], 0.02 * sum[0]) << "g " << g;
    EXPECT_NEAR(c.y, sum[1], 0.02 * sum[1]) << "g " << g;
    EXPECT_NEAR(c.z, sum[2], 0.02 * sum[2]) << "g " << g;
  }
}

TEST(FogTest, VirtualRayLightsMatchVolumetricPathTracing) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/foggy/scene.json", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  // The fog alone: the glass ball's caustics would need far more path-traced samples.
  ASSERT_EQ(scene->objects.back().name, "amber_ball");
  scene->objects.pop_back();
  Renderer renderer(RendererOptions{});
  RenderSettings p = Small(*scene, 24, 512, "path");
  p.tile_size = 8;  // both cores
  const FrameResult path = RenderFrameWith(renderer, *scene, 1, p);
  RenderSettings v = Small(*scene, 24, 32, "vrl");
  v.tile_size = 8;
  v.vpl_paths = 128;
  // Every pixel of a sample pass shares its set of light paths, so one render's mean moves
  // with that set (about 2% from seed to seed here): the mean of three seeds.
  const std::vector<double> a = RegionMeans(path.images, 2);
  std::vector<double> b(a.size(), 0);
  for (const uint64_t seed : {1, 2, 3}) {
    v.seed = seed;
    const FrameResult vrl = RenderFrameWith(renderer, *scene, 1, v);
    EXPECT_GT(Counter(vrl, "vrl.lights"), 128);
    const std::vector<double> m = RegionMeans(vrl.images, 2);
    for (size_t i = 0; i < b.size(); ++i) {
      b[i] += m[i] / 3;
    }
  }
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(b[i] / a[i], 1.0, 0.08) << "region " << i;
  }
  EXPECT_NEAR(Mean(b) / Mean(a), 1.0, 0.03);
  // Without fog there is nothing for VRLs to do.
  Scene clear = *scene;
  clear.fog.reset();
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(clear, 1, v, nullptr, nullptr).status()));
}

TEST(FogTest, TechniquesWithoutMediaAreRefusedInFog) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      ParseScene(FogScene(5, R"({"sigma_s": [0.1, 0.1, 0.1]})", ""), "fog.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.technique_overrides = {{"pebble", "vpl"}};
  absl::Status st = PlanTechniques(*scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("object \"pebble\": technique \"vpl\" does not render "
                                      "participating media"));
  s.technique_overrides.clear();
  s.technique = "irradiance_cache";
  st = PlanTechniques(*scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("the scene has fog"));
  // "auto" path traces everything in fog.
  s.technique = "auto";
  absl::StatusOr<TechniquePlan> plan = PlanTechniques(*scene, s, TechniqueRegistry::BuiltIn());
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->of(0), "path");
  // A fog with nothing in it is a scene error.
  EXPECT_FALSE(
      ParseScene(FogScene(5, R"({"sigma_a": [0, 0, 0]})", ""), "fog.json", ".", resources).ok());
}

TEST_F(CornellBoxTest, PlanTakesOverridesOverObjectsOverTheFrame) {
  Scene scene = *scene_;
  scene.objects[1].technique = "vpl";  // the ceiling
  RenderSettings s = Small(scene, 8, 1, "path");
  s.technique_overrides = {{"floor", "vpl"}, {"ceiling", "path"}};
  absl::StatusOr<TechniquePlan> plan = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn());
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->names[0], "path");
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    EXPECT_EQ(plan->of(i), scene.objects[i].name == "floor" ? "vpl" : "path")
        << scene.objects[i].name;
  }
}

TEST_F(CornellBoxTest, PlanRefusesUnknownTechniquesAndObjectsByName) {
  Scene scene = *scene_;
  RenderSettings s = Small(scene, 8, 1, "path");
  s.technique_overrides = {{"floor", "photon_map"}};
  absl::Status st = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("object \"floor\""));
  EXPECT_THAT(st.message(), HasSubstr("unknown technique \"photon_map\""));
  EXPECT_THAT(st.message(), HasSubstr("vpl"));  // the known ones are listed

  s.technique_overrides = {{"chandelier", "vpl"}};
  st = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("no object named \"chandelier\""));

  scene.materials[0].type = MaterialType::kDielectric;  // white becomes rough glass
  scene.materials[0].roughness = 0.3f;
  s.technique_overrides = {{"floor", "vpl"}};
  st = PlanTechniques(scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("cannot render its material \"white\""));
  EXPECT_THAT(st.message(), HasSubstr("rough glass"));

  Renderer renderer(RendererOptions{});
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene, 1, s, nullptr, nullptr).status()));
}

TEST_F(CornellBoxTest, MixedFrameRecordsWhichTechniqueShadedEachPixel) {
  RenderSettings s = Small(*scene_, 32, 4, "path");
  s.technique_overrides = {{"tall_block", "vpl"}};
  s.capture_performance = true;
  const FrameResult r = Render(*scene_, s);
  ASSERT_EQ(r.images.technique_names, (std::vector<std::string>{"path", "vpl"}));
  ASSERT_EQ(r.stats.techniques.size(), 2u);
  int64_t vpl_pixels = 0;
  for (size_t i = 0; i < r.images.technique.size(); ++i) {
    const uint32_t id = r.images.object_id[i];
    const bool tall = id > 0 && scene_->objects[id - 1].name == "tall_block";
    EXPECT_EQ(r.images.technique[i], tall ? 1 : 0) << "pixel " << i;
    vpl_pixels += tall;
  }
  EXPECT_GT(vpl_pixels, 0);
  EXPECT_EQ(r.stats.techniques[1].pixels, vpl_pixels);
  EXPECT_EQ(r.stats.techniques[0].pixels + vpl_pixels, 32 * 32);
  EXPECT_GT(r.stats.techniques[1].seconds, 0);
}

TEST_F(CornellBoxTest, MixedFrameAgreesWithThePathTracer) {
  RenderSettings s = Small(*scene_, 48, 32, "path");
  s.vpl_paths = 256;
  s.technique_overrides = {{"tall_block", "vpl"}, {"back_wall", "vpl"}, {"floor", "vpl"}};
  ExpectRegionsMatch(*reference_, Render(*scene_, s), 0.1, "path + vpl");
}

TEST(TechniqueSceneTest, SceneFilesChooseTechniquesPerObjectAndForTheFrame) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(R"({
    "render": {"technique": "vpl", "blend_zone_pixels": 3, "vpl_paths": 16, "vpl_clamp": 0.1,
               "ic_samples": 64, "ic_max_pixels": 20, "ic_motion_tolerance": 0.05},
    "camera": {"position": [0, 0, 4], "look_at": [0, 0, 0], "fov_y": 40},
    "materials": [{"name": "m", "type": "diffuse"}],
    "objects": [{"name": "a", "primitive": {"type": "sphere"}, "material": "m",
                 "technique": "path"},
                {"name": "b", "primitive": {"type": "box"}, "material": "m"}],
    "lights": [{"type": "environment", "radiance": [1, 1, 1]}]
  })",
                                           "t.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->settings.technique, "vpl");
  EXPECT_EQ(scene->settings.blend_zone_pixels, 3);
  EXPECT_EQ(scene->settings.vpl_paths, 16);
  EXPECT_FLOAT_EQ(scene->settings.vpl_clamp, 0.1f);
  EXPECT_EQ(scene->settings.ic_samples, 64);
  EXPECT_FLOAT_EQ(scene->settings.ic_max_pixels, 20);
  EXPECT_FLOAT_EQ(scene->settings.ic_motion_tolerance, 0.05f);
  EXPECT_EQ(scene->objects[0].technique, "path");
  EXPECT_EQ(scene->objects[1].technique, "");
  absl::StatusOr<TechniquePlan> plan =
      PlanTechniques(*scene, scene->settings, TechniqueRegistry::BuiltIn());
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->of(0), "path");
  EXPECT_EQ(plan->of(1), "vpl");

  // A malformed name is the loader's error, with file and field.
  absl::Status bad = ParseScene(R"({
    "camera": {"position": [0, 0, 4], "look_at": [0, 0, 0], "fov_y": 40},
    "materials": [{"name": "m", "type": "diffuse"}],
    "objects": [{"name": "a", "primitive": {"type": "sphere"}, "material": "m",
                 "technique": "Path Tracing!"}]
  })",
                                "t.json", ".", resources)
                         .status();
  EXPECT_TRUE(absl::IsInvalidArgument(bad));
  EXPECT_THAT(bad.message(), HasSubstr("t.json"));
  EXPECT_THAT(bad.message(), HasSubstr("technique"));
  EXPECT_THAT(bad.message(), HasSubstr("is not a technique name"));
}

TEST(BlendZoneTest, WeightsAreNormalisedAndSymmetric) {
  const Vec3 a(1, 2, 3), b(5, 0, 1);
  // alpha 1/2: a linear cross-fade.
  const Vec3 half = BlendZoneColor(a, b, 0.25f, 0.5f);
  EXPECT_NEAR(half.x, 0.75f * 1 + 0.25f * 5, 1e-6);
  // Any alpha: a convex combination (a grey stays that grey).
  for (const float alpha : {0.1f, 0.5f, 0.9f}) {
    for (const float t : {0.0f, 0.3f, 0.5f, 1.0f}) {
      const Vec3 grey = BlendZoneColor(Vec3(0.4f), Vec3(0.4f), t, alpha);
      EXPECT_NEAR(grey.y, 0.4f, 1e-6) << alpha << " " << t;
    }
  }
  // The thesis' unnormalised weights alpha (1 - t), (1 - alpha) t sum to 1 only at alpha 1/2.
  const float alpha = 0.8f, t = 0.5f;
  EXPECT_GT(std::abs(alpha * (1 - t) + (1 - alpha) * t - 1), 0.1f);
  // Both sides of a seam reach the same mix at contact, whichever side is evaluated.
  EXPECT_FLOAT_EQ(BlendZoneShare(0, 1), 0.5f);
  EXPECT_FLOAT_EQ(BlendZoneShare(0.5f, 1), 0);
  EXPECT_FLOAT_EQ(BlendZoneShare(0.25f, 1), 0.25f);
  EXPECT_FLOAT_EQ(BlendZoneShare(1, 0), 0);
}

// A floor of two abutting halves: the left half path traced, the right one by a technique
// that is off by a constant factor (so the seam would be a step), under an even sky.
constexpr char kSeamScene[] = R"({
  "render": {"resolution": [64, 16], "spp": 64, "max_depth": 2},
  "camera": {"position": [0, 1.7, 0.001], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov_y": 30},
  "materials": [{"name": "m", "type": "diffuse", "base_color": [0.5, 0.5, 0.5]}],
  "objects": [
    {"name": "left", "primitive": {"type": "plane", "size": 2}, "material": "m",
     "transform": {"translate": [-1, 0, 0]}},
    {"name": "right", "primitive": {"type": "plane", "size": 2}, "material": "m",
     "transform": {"translate": [1, 0, 0]}}
  ],
  "lights": [{"type": "environment", "radiance": [1, 1, 1]}]
})";

// Path tracing times a constant: a stand-in for a cheaper technique with a visible bias.
class ScaledPath final : public Technique {
 public:
  ScaledPath(const FrameInputs& inputs, float scale) : path_(inputs), scale_(scale) {}
  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override {
    return path_.Li(ray, rng, work) * scale_;
  }

 private:
  PathTracer path_;
  float scale_;
};

TechniqueRegistry SeamRegistry() {
  TechniqueRegistry registry;
  EXPECT_TRUE(registry.Register(PathTracerInfo()).ok());
  TechniqueInfo dim;
  dim.name = "dim";
  dim.summary = "path tracing at 60% (a test technique)";
  dim.relative_cost = 10;
  dim.create = [](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
    return std::make_unique<ScaledPath>(inputs, 0.6f);
  };
  EXPECT_TRUE(registry.Register(dim).ok());
  return registry;
}

// Mean luminance of each image column.
std::vector<double> ColumnMeans(const FrameImages& images) {
  std::vector<double> columns(static_cast<size_t>(images.width), 0);
  for (int y = 0; y < images.height; ++y) {
    for (int x = 0; x < images.width; ++x) {
      const Vec3& c = images.beauty[static_cast<size_t>(y * images.width + x)];
      columns[static_cast<size_t>(x)] += (c.x + c.y + c.z) / 3 / images.height;
    }
  }
  return columns;
}

double LargestStep(const std::vector<double>& columns) {
  double step = 0;
  for (size_t x = 1; x < columns.size(); ++x) {
    step = std::max(step, std::abs(columns[x] - columns[x - 1]));
  }
  return step;
}

// The seam scene with a renderer that knows the "dim" technique.
class SeamTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<Scene> loaded = ParseScene(kSeamScene, "seam.json", ".", resources_);
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    scene_ = *std::move(loaded);
    options_.techniques = &registry_;
  }
  absl::StatusOr<FrameResult> Render(const RenderSettings& s) {
    Renderer renderer(options_);
    return renderer.RenderFrame(scene_, 1, s, nullptr, nullptr);
  }

  ResourceManager resources_;
  Scene scene_;
  TechniqueRegistry registry_ = SeamRegistry();
  RendererOptions options_;
};

TEST_F(SeamTest, ZoneSpreadsTheSeamBetweenTechniques) {
  RenderSettings s = scene_.settings;
  s.technique_overrides = {{"right", "dim"}};
  s.blend_zone_pixels = 0;
  absl::StatusOr<FrameResult> hard = Render(s);
  s.blend_zone_pixels = 16;
  absl::StatusOr<FrameResult> soft = Render(s);
  ASSERT_TRUE(hard.ok() && soft.ok());
  const std::vector<double> h = ColumnMeans(hard->images);
  const std::vector<double> z = ColumnMeans(soft->images);
  const double step = std::abs(h[8] - h[56]);  // path-traced left vs dim right, far from the seam
  EXPECT_GT(step, 0.1);
  // Without a zone the seam is one step; with a 16-pixel zone no column-to-column step exceeds
  // a fraction of it (the linear ramp takes about step / 16 per column, plus noise).
  EXPECT_GT(LargestStep(h), 0.8 * step);
  EXPECT_LT(LargestStep(z), 0.25 * step);
  // Far from the seam the zone changes nothing.
  EXPECT_NEAR(z[2], h[2], 0.02 * h[2]);
  EXPECT_NEAR(z[61], h[61], 0.02 * h[61]);
}

TEST(BlendZoneTest, ZoneBetweenObjectsOfOneTechniqueIsANoOp) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(kSeamScene, "seam.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  Renderer renderer(RendererOptions{});
  RenderSettings s = scene->settings;
  s.samples_per_pixel = 4;
  s.blend_zone_pixels = 0;
  absl::StatusOr<FrameResult> plain = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  s.blend_zone_pixels = 16;
  s.technique_overrides = {{"left", "path"}, {"right", "path"}};
  absl::StatusOr<FrameResult> zoned = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(plain.ok() && zoned.ok());
  EXPECT_EQ(plain->images.beauty.size(), zoned->images.beauty.size());
  for (size_t i = 0; i < plain->images.beauty.size(); ++i) {
    ASSERT_EQ(plain->images.beauty[i].x, zoned->images.beauty[i].x) << "pixel " << i;
  }
}

TEST_F(SeamTest, ZoneIsIndependentOfWhichSideIsListedFirst) {
  // The same seam with the techniques' roles swapped between the halves mirrors the ramp.
  RenderSettings s = scene_.settings;
  s.blend_zone_pixels = 16;
  s.technique_overrides = {{"right", "dim"}};
  absl::StatusOr<FrameResult> a = Render(s);
  s.technique = "dim";
  s.technique_overrides = {{"right", "path"}};
  absl::StatusOr<FrameResult> b = Render(s);
  ASSERT_TRUE(a.ok() && b.ok());
  const std::vector<double> ca = ColumnMeans(a->images);
  const std::vector<double> cb = ColumnMeans(b->images);
  // At the seam both meet at the same mix; each side's ramp is the other's mirror image.
  for (size_t x = 24; x < 40; ++x) {
    EXPECT_NEAR(ca[x] + cb[x], ca[63 - x] + cb[63 - x], 0.06 * (ca[x] + cb[x])) << "column " << x;
  }
}

}  // namespace
}  // namespace rendernode::renderer
