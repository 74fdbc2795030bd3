// Physics of the path tracer: furnaces, analytic irradiance, independent estimators, and the
// renderer's determinism, cancellation and progress contracts.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/geometry/embree_scene.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

Scene MustParse(const std::string& json, ResourceManager& resources) {
  absl::StatusOr<Scene> scene = ParseScene(json, "test.json", ".", resources);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return scene.ok() ? *std::move(scene) : Scene{};
}

// A bundled scene, e.g. "cornell-box".
Scene MustLoadBundled(const std::string& name, ResourceManager& resources) {
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/" + name + "/scene.json"), resources);
  EXPECT_TRUE(scene.ok()) << scene.status();
  return scene.ok() ? *std::move(scene) : Scene{};
}

FrameResult MustRender(const Scene& scene, const RenderSettings& settings, int threads = 0) {
  Renderer renderer(RendererOptions{threads});
  absl::StatusOr<FrameResult> result = renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  EXPECT_TRUE(result.ok()) << result.status();
  return result.ok() ? *std::move(result) : FrameResult{};
}

double MeanOver(const FrameImages& images, int x0, int y0, int x1, int y1, int channel) {
  double sum = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      sum += images.beauty[static_cast<size_t>(y * images.width + x)][channel];
    }
  }
  return sum / ((x1 - x0) * (y1 - y0));
}

// A closed furnace: whatever the object, if it neither absorbs nor emits, every pixel sees the
// environment's radiance exactly.
std::string FurnaceScene(const std::string& material) {
  return R"({
    "camera": {"position": [0, 0, 4], "look_at": [0, 0, 0], "fov_y": 40},
    "materials": [)" +
         material + R"(],
    "objects": [{"name": "ball", "primitive": {"type": "sphere", "radius": 1, "segments": 96},
                 "material": "m"}],
    "lights": [{"type": "environment", "radiance": [0.5, 0.5, 0.5]}]
  })";
}

TEST(IntegratorTest, WhiteFurnaceDiffuse) {
  ResourceManager resources;
  const Scene scene = MustParse(
      FurnaceScene(R"({"name": "m", "type": "diffuse", "base_color": [1, 1, 1]})"), resources);
  RenderSettings s;
  s.width = s.height = 32;
  s.samples_per_pixel = 64;
  s.max_depth = 64;
  const FrameResult r = MustRender(scene, s);
  EXPECT_NEAR(r.stats.mean_rgb.x, 0.5, 0.005);
  for (const Vec3& c : r.images.beauty) {
    ASSERT_NEAR(c.y, 0.5, 0.06);
  }
}

TEST(IntegratorTest, WhiteFurnaceSmoothGlass) {
  // Refraction in and out: the 1/eta^2 radiance scaling must cancel exactly.
  ResourceManager resources;
  const Scene scene =
      MustParse(FurnaceScene(R"({"name": "m", "type": "dielectric", "ior": 1.5})"), resources);
  RenderSettings s;
  s.width = s.height = 32;
  s.samples_per_pixel = 64;
  s.max_depth = 256;
  const FrameResult r = MustRender(scene, s);
  EXPECT_NEAR(r.stats.mean_rgb.y, 0.5, 0.005);
}

// A closed room (a cube whose faces turn inwards: emission leaves a surface's front) whose walls
// reflect 0.6 and emit 0.4, a smooth glass ball in it, and Russian roulette from the first
// scattering with the given survival scale.
std::string GlowingRoomScene(const std::string& survival_scale) {
  return R"({
    "camera": {"position": [0, 0, 2.5], "look_at": [0, 0, 0], "fov_y": 60},
    "materials": [{"name": "wall", "type": "diffuse", "base_color": [0.6, 0.6, 0.6],
                   "emission": [0.4, 0.4, 0.4]},
                  {"name": "glass", "type": "dielectric", "ior": 1.5}],
    "objects": [{"name": "room", "mesh": "room.obj", "material": "wall",
                 "transform": {"scale": [4, 4, 4]}},
                {"name": "ball", "primitive": {"type": "sphere", "radius": 1, "segments": 64},
                 "material": "glass"}],
    "render": {"rr_start_depth": 1, "rr_survival_scale": )" +
         survival_scale + "}}";
}

constexpr char kInwardCube[] = R"(v -1 -1 -1
v 1 -1 -1
v 1 1 -1
v -1 1 -1
v -1 -1 1
v 1 -1 1
v 1 1 1
v -1 1 1
f 2 3 4 1
f 8 7 6 5
f 5 6 2 1
f 3 7 8 4
f 4 8 5 1
f 6 7 3 2
)";

TEST(IntegratorTest, AGlassBallInAGlowingGreyRoomSeesTheRoomsRadianceThroughTheRoulette) {
  // Inside a closed room whose walls emit Le and reflect a fraction a, the radiance is Le / (1 - a)
  // everywhere and in every direction; a lossless glass ball leaves that field as it is. Paths
  // bounce between the walls for many scatterings, so Russian roulette decides how most of them
  // end, with the larger survival of paths that have met the ball and the scene's own survival
  // scale: the pixels looking at the ball and those looking past it must read
  // Le / (1 - a) = 0.4 / (1 - 0.6) = 1 whatever the scale, and a larger scale traces more rays.
  const testing::TempDir tmp;
  tmp.Write("room.obj", kInwardCube);
  int64_t previous_rays = 0;
  for (const char* scale : {"0.25", "1", "4"}) {
    ResourceManager resources;
    absl::StatusOr<Scene> scene =
        LoadScene(tmp.Write("scene.json", GlowingRoomScene(scale)), resources);
    ASSERT_TRUE(scene.ok()) << scene.status();
    RenderSettings s = scene->settings;
    s.width = s.height = 32;
    s.samples_per_pixel = 256;
    s.max_depth = 128;  // 0.6^128 of the radiance lies beyond: none a float holds
    const FrameResult r = MustRender(*scene, s);
    // The centre pixels look through the ball; the corners past it, at the walls.
    EXPECT_NEAR(MeanOver(r.images, 12, 12, 20, 20, 1), 1.0, 0.02) << scale;
    EXPECT_NEAR(MeanOver(r.images, 0, 0, 6, 6, 1), 1.0, 0.02) << scale;
    EXPECT_NEAR(r.stats.mean_rgb.y, 1.0, 0.01) << scale;
    EXPECT_GT(r.stats.rays, previous_rays * 5 / 4) << scale;
    previous_rays = r.stats.rays;
  }
}

TEST(IntegratorTest, AbsorbingFurnaceIsDarkerByTheAlbedo) {
  // A grey diffuse sphere (albedo a) under a uniform sky, seen from outside: the convex sphere
  // never sees itself, so every point reflects exactly a * L.
  ResourceManager resources;
  const Scene scene =
      MustParse(FurnaceScene(R"({"name": "m", "type": "diffuse", "base_color": [0.3, 0.6, 0.9]})"),
                resources);
  RenderSettings s;
  s.width = s.height = 32;
  s.samples_per_pixel = 64;
  const FrameResult r = MustRender(scene, s);
  // The centre pixels all hit the sphere.
  EXPECT_NEAR(MeanOver(r.images, 12, 12, 20, 20, 0), 0.15, 0.004);
  EXPECT_NEAR(MeanOver(r.images, 12, 12, 20, 20, 1), 0.30, 0.006);
  EXPECT_NEAR(MeanOver(r.images, 12, 12, 20, 20, 2), 0.45, 0.009);
}

// Camera straight down at a diffuse plane; returns the world point seen through (fx, fy).
struct DownCamera {
  float height, tan_half, size;
  Vec3 Hit(float fx, float fy) const {
    const float x = (2 * fx / size - 1) * tan_half;
    const float y = (1 - 2 * fy / size) * tan_half;
    // right = forward x up = (0,-1,0) x (0,0,-1) = (1,0,0); up' = (0,0,-1).
    return {x * height, 0, -y * height};
  }
};

TEST(IntegratorTest, PointLightIrradianceOnAPlaneIsAnalytic) {
  ResourceManager resources;
  const Scene scene = MustParse(R"({
    "camera": {"position": [0, 10, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov_y": 60},
    "materials": [{"name": "grey", "type": "diffuse", "base_color": [0.5, 0.5, 0.5]}],
    "objects": [{"name": "plane", "primitive": {"type": "plane", "size": 100}, "material": "grey"}],
    "lights": [{"type": "point", "position": [1, 2, 0.5], "intensity": [10, 10, 10]}]
  })",
                                resources);
  RenderSettings s;
  s.width = s.height = 48;
  s.samples_per_pixel = 64;
  s.max_depth = 4;
  const FrameResult r = MustRender(scene, s);
  const DownCamera cam{10, std::tan(30 * kPi / 180), 48};
  const Vec3 light(1, 2, 0.5f);
  double worst = 0;
  for (int py = 0; py < 48; py += 3) {
    for (int px = 0; px < 48; px += 3) {
      // L = rho/pi * I cos(theta) / r^2, averaged over the pixel (box filter).
      double expected = 0;
      constexpr int kSub = 8;
      for (int a = 0; a < kSub; ++a) {
        for (int b = 0; b < kSub; ++b) {
          const Vec3 p = cam.Hit(px + (a + 0.5f) / kSub, py + (b + 0.5f) / kSub);
          const Vec3 d = light - p;
          const double r2 = Dot(d, d);
          expected += 0.5 / kPi * 10 * (d.y / std::sqrt(r2)) / r2;
        }
      }
      expected /= kSub * kSub;
      const double got = r.images.beauty[static_cast<size_t>(py * 48 + px)].x;
      worst = std::max(worst, std::abs(got - expected) / expected);
    }
  }
  EXPECT_LT(worst, 0.02);
}

// Irradiance at (x, 0, z) from a Lambertian rectangle [x0,x1] x [z0,z1] at height h facing
// down with radiance L: E = L * pi * F, F from the corner form factor (odd in both arguments).
double RectangleIrradiance(
    double L, double h, double x0, double x1, double z0, double z1, double x, double z) {
  auto corner = [&](double a, double b) {
    const double X = a / h, Y = b / h;
    const double sx = std::sqrt(1 + X * X), sy = std::sqrt(1 + Y * Y);
    return (X / sx * std::atan(Y / sx) + Y / sy * std::atan(X / sy)) / (2 * kPi);
  };
  const double f = corner(x1 - x, z1 - z) - corner(x0 - x, z1 - z) - corner(x1 - x, z0 - z) +
                   corner(x0 - x, z0 - z);
  return L * kPi * f;
}

class AreaLightTest : public ::testing::TestWithParam<LightSampling> {};

TEST_P(AreaLightTest, QuadLightIrradianceIsAnalytic) {
  ResourceManager resources;
  // Camera below the light, looking down obliquely at the floor under it.
  const Scene scene = MustParse(R"({
    "camera": {"position": [0, 0.8, 2.0], "look_at": [0, 0, 0], "fov_y": 20},
    "materials": [{"name": "grey", "type": "diffuse", "base_color": [0.8, 0.8, 0.8]}],
    "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 40}, "material": "grey"}],
    "lights": [{"type": "quad", "corner": [-0.5, 1, -0.4], "edge_u": [1, 0, 0],
                "edge_v": [0, 0, 0.8], "radiance": [4, 4, 4]}]
  })",
                                resources);
  RenderSettings s;
  s.width = s.height = 24;
  s.max_depth = 1;
  s.light_sampling = GetParam();
  s.samples_per_pixel = GetParam() == LightSampling::kBsdfOnly ? 2048 : 256;
  const FrameResult r = MustRender(scene, s);
  // The expected image mean over the central window, from the pixel-centre hit points of the
  // depth AOV (the analytic field is smooth, so the centre stands for the pixel).
  const CameraPose pose = scene.camera.PoseAt(1);
  double expected = 0, got = 0;
  int n = 0;
  for (int y = 8; y < 16; ++y) {
    for (int x = 8; x < 16; ++x) {
      const size_t i = static_cast<size_t>(y * 24 + x);
      const float tx = (2 * (x + 0.5f) / 24 - 1) * pose.tan_half_fov_y;
      const float ty = (1 - 2 * (y + 0.5f) / 24) * pose.tan_half_fov_y;
      const Vec3 dir = Normalize(pose.forward + pose.right * tx + pose.up * ty);
      const float t = -pose.position.y / dir.y;
      const Vec3 p = pose.position + dir * t;
      expected += 0.8 / kPi * RectangleIrradiance(4, 1, -0.5, 0.5, -0.4, 0.4, p.x, p.z);
      got += r.images.beauty[i].x;
      ++n;
    }
  }
  EXPECT_NEAR(got / n, expected / n, 0.015 * expected / n);
}

INSTANTIATE_TEST_SUITE_P(Estimators,
                         AreaLightTest,
                         ::testing::Values(LightSampling::kMultipleImportance,
                                           LightSampling::kBsdfOnly,
                                           LightSampling::kLightOnly));

TEST(IntegratorTest, CornellBoxAgreesWithAnIndependentEstimator) {
  // MIS with next-event estimation and pure BSDF sampling are different estimators of the same
  // integral: region means of the Cornell box must agree. (This caught shadow rays that hit
  // the light they were aimed at, which made next-event estimation lose light.)
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.width = s.height = 32;
  s.samples_per_pixel = 256;
  const FrameResult mis = MustRender(*scene, s);
  s.light_sampling = LightSampling::kBsdfOnly;
  s.samples_per_pixel = 2048;
  const FrameResult bsdf = MustRender(*scene, s);
  struct Region {
    const char* name;
    int x0, y0, x1, y1;
  };
  // Red wall on the left, green on the right, the back wall, the floor (32x32 image).
  for (const Region& region : {Region{"red wall", 1, 8, 4, 24}, Region{"green wall", 28, 8, 31, 24},
                               Region{"back wall", 12, 4, 20, 10}, Region{"whole", 0, 0, 32, 32}}) {
    for (int c = 0; c < 3; ++c) {
      const double a = MeanOver(mis.images, region.x0, region.y0, region.x1, region.y1, c);
      const double b = MeanOver(bsdf.images, region.x0, region.y0, region.x1, region.y1, c);
      // Small regions are noisy in the BSDF-only image: a relative plus an absolute margin.
      const bool whole = std::string(region.name) == "whole";
      const double tolerance = whole ? 0.02 * a : 0.04 * a + 0.002;
      EXPECT_NEAR(a, b, tolerance) << region.name << " channel " << c;
    }
  }
  const double red_r = MeanOver(mis.images, 1, 8, 4, 24, 0);
  const double red_g = MeanOver(mis.images, 1, 8, 4, 24, 1);
  const double green_r = MeanOver(mis.images, 28, 8, 31, 24, 0);
  const double green_g = MeanOver(mis.images, 28, 8, 31, 24, 1);
  EXPECT_GT(red_r, 3 * red_g);
  EXPECT_GT(green_g, 1.5 * green_r);
}

TEST(IntegratorTest, DirectOnlyIsDarkerThanGlobalIllumination) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok());
  RenderSettings s = scene->settings;
  s.width = s.height = 24;
  s.samples_per_pixel = 32;
  s.max_depth = 1;
  const double direct = MustRender(*scene, s).stats.mean_rgb.y;
  s.max_depth = 16;
  const double global = MustRender(*scene, s).stats.mean_rgb.y;
  // Interreflection in a closed white box adds a large fraction of the direct light.
  EXPECT_GT(global, 1.15 * direct);
}

TEST(RendererTest, GaussianFilterReachesAcrossPixelBordersAndBoxDoesNot) {
  // An emitter fills exactly the right half of the image (its edge on a pixel border, x = 8).
  ResourceManager resources;
  const Scene scene = MustParse(R"({
    "camera": {"position": [0, 0, 1], "look_at": [0, 0, 0], "fov_y": 90},
    "materials": [{"name": "m", "type": "diffuse"}],
    "lights": [{"type": "quad", "corner": [0, -5, 0], "edge_u": [5, 0, 0], "edge_v": [0, 10, 0],
                "radiance": [1, 1, 1]}]
  })",
                                resources);
  RenderSettings s;
  s.width = s.height = 16;
  s.samples_per_pixel = 256;
  const FrameResult box = MustRender(scene, s);
  s.filter = PixelFilter::kGaussian;
  const FrameResult gaussian = MustRender(scene, s);
  const size_t left_of_edge = 8 * 16 + 7, right_of_edge = 8 * 16 + 8, far_left = 8 * 16 + 2;
  EXPECT_EQ(box.images.beauty[left_of_edge].x, 0.0f);
  EXPECT_EQ(box.images.beauty[right_of_edge].x, 1.0f);
  // sigma 0.5 px: a pixel centre 0.5 px from the edge sees P(X > 0.5 sigma-units...) ~ 16%.
  EXPECT_NEAR(gaussian.images.beauty[left_of_edge].x, 0.16, 0.05);
  EXPECT_NEAR(gaussian.images.beauty[right_of_edge].x, 0.84, 0.05);
  EXPECT_EQ(gaussian.images.beauty[far_left].x, 0.0f);  // truncated at 1.5 px
}

TEST(RendererTest, SameSeedIsBitIdenticalWhateverTheThreadCount) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/materials/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.width = 48;
  s.height = 27;
  s.samples_per_pixel = 4;
  s.tile_size = 8;
  const FrameResult one = MustRender(*scene, s, 1);
  const FrameResult two = MustRender(*scene, s, 2);
  ASSERT_EQ(one.images.beauty.size(), two.images.beauty.size());
  for (size_t i = 0; i < one.images.beauty.size(); ++i) {
    ASSERT_EQ(one.images.beauty[i].x, two.images.beauty[i].x) << i;
    ASSERT_EQ(one.images.beauty[i].y, two.images.beauty[i].y) << i;
    ASSERT_EQ(one.images.beauty[i].z, two.images.beauty[i].z) << i;
    ASSERT_EQ(one.images.depth[i], two.images.depth[i]);
  }
  EXPECT_EQ(one.stats.rays, two.stats.rays);
  s.seed += 1;
  const FrameResult other = MustRender(*scene, s, 2);
  int different = 0;
  for (size_t i = 0; i < one.images.beauty.size(); ++i) {
    different += one.images.beauty[i].x != other.images.beauty[i].x ? 1 : 0;
  }
  EXPECT_GT(different, static_cast<int>(one.images.beauty.size()) / 2);
}

class CountingSink final : public ProgressSink {
 public:
  explicit CountingSink(CancellationToken* cancel_after_first) : cancel_(cancel_after_first) {}
  void OnFrameStarted(int frame, int tiles_total, int64_t samples_total) override {
    tiles_total_ = tiles_total;
    samples_total_ = samples_total;
  }
  void OnTileDone(const TileProgress& p) override {
    std::lock_guard lock(mu_);
    ++calls_;
    max_tiles_done_ = std::max(max_tiles_done_, p.tiles_done);
    max_samples_done_ = std::max(max_samples_done_, p.samples_done);
    if (cancel_ != nullptr) {
      cancel_->Cancel();
    }
  }
  std::mutex mu_;
  CancellationToken* cancel_;
  int tiles_total_ = 0, calls_ = 0, max_tiles_done_ = 0;
  int64_t samples_total_ = 0, max_samples_done_ = 0;
};

TEST(RendererTest, ReportsEveryTileAndEverySample) {
  ResourceManager resources;
  const Scene scene = MustParse(FurnaceScene(R"({"name": "m", "type": "diffuse"})"), resources);
  RenderSettings s;
  s.width = 40;
  s.height = 24;
  s.samples_per_pixel = 3;
  s.tile_size = 16;
  CountingSink sink(nullptr);
  Renderer renderer;
  ASSERT_TRUE(renderer.RenderFrame(scene, 1, s, &sink, nullptr).ok());
  EXPECT_EQ(sink.tiles_total_, 6);  // 3 x 2 tiles
  EXPECT_EQ(sink.calls_, 6);
  EXPECT_EQ(sink.max_tiles_done_, 6);
  EXPECT_EQ(sink.samples_total_, 40 * 24 * 3);
  EXPECT_EQ(sink.max_samples_done_, 40 * 24 * 3);
}

TEST(RendererTest, CancellationStopsBetweenTiles) {
  ResourceManager resources;
  const Scene scene = MustParse(FurnaceScene(R"({"name": "m", "type": "diffuse"})"), resources);
  RenderSettings s;
  s.width = s.height = 256;
  s.samples_per_pixel = 16;
  s.tile_size = 8;  // 1024 tiles
  CancellationToken cancel;
  CountingSink sink(&cancel);
  Renderer renderer(RendererOptions{1});
  absl::StatusOr<FrameResult> result = renderer.RenderFrame(scene, 1, s, &sink, &cancel);
  EXPECT_TRUE(absl::IsCancelled(result.status())) << result.status();
  EXPECT_LT(sink.calls_, 8);
}

// Keeps a copy of the state after a given pass and stops the render there.
class StopAfterPass final : public ProgressSink {
 public:
  explicit StopAfterPass(int stop_after) : stop_after_(stop_after) {}
  bool OnPassDone(const Accumulation& state) override {
    samples_seen_.push_back(state.samples_done);
    if (static_cast<int>(samples_seen_.size()) == stop_after_) {
      saved_ = state;
      return false;
    }
    return true;
  }
  int PassThreads() override { return 1 + static_cast<int>(samples_seen_.size()) % 2; }
  int stop_after_;
  std::vector<int> samples_seen_;
  Accumulation saved_;
};

void ExpectSameImages(const FrameResult& a, const FrameResult& b) {
  ASSERT_EQ(a.images.beauty.size(), b.images.beauty.size());
  for (size_t i = 0; i < a.images.beauty.size(); ++i) {
    ASSERT_EQ(a.images.beauty[i].x, b.images.beauty[i].x) << i;
    ASSERT_EQ(a.images.beauty[i].y, b.images.beauty[i].y) << i;
    ASSERT_EQ(a.images.beauty[i].z, b.images.beauty[i].z) << i;
    ASSERT_EQ(a.images.depth[i], b.images.depth[i]) << i;
    ASSERT_EQ(a.images.object_id[i], b.images.object_id[i]) << i;
  }
  EXPECT_EQ(a.stats.rays, b.stats.rays);
  for (int c = 0; c < kPiChannelCount; ++c) {
    if (static_cast<PiChannel>(c) == PiChannel::kTime) {
      continue;  // measured, not deterministic
    }
    EXPECT_EQ(a.performance.channels[c], b.performance.channels[c])
        << PiChannelName(static_cast<PiChannel>(c));
  }
}

TEST(RendererTest, SamplePassesGiveTheImageOfASinglePass) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/materials/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.width = 40;
  s.height = 24;
  s.samples_per_pixel = 7;
  s.tile_size = 8;
  s.filter = PixelFilter::kGaussian;  // rejection sampling: a variable number of draws
  const FrameResult whole = MustRender(*scene, s, 2);
  s.samples_per_pass = 3;  // passes of 3, 3, 1 samples
  StopAfterPass never(99);
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> passes = renderer.RenderFrame(*scene, 1, s, &never, nullptr);
  ASSERT_TRUE(passes.ok()) << passes.status();
  EXPECT_EQ(never.samples_seen_, (std::vector<int>{3, 6}));
  ExpectSameImages(whole, *passes);
  EXPECT_EQ(passes->stats.samples, 40 * 24 * 7);
}

TEST(RendererTest, PassesGrowTowardsTheirTimeAtMostFourfoldAndGiveTheSameImage) {
  ResourceManager resources;
  const Scene scene = MustLoadBundled("cornell-box", resources);
  RenderSettings s = scene.settings;
  s.width = 24;
  s.height = 16;
  s.samples_per_pixel = 40;
  const FrameResult whole = MustRender(scene, s, 2);
  Renderer renderer(RendererOptions{2});
  // Passes far shorter than their target: each is four times the one before.
  s.samples_per_pass = 1;
  s.pass_seconds = 1000;
  StopAfterPass growing(99);
  absl::StatusOr<FrameResult> grown = renderer.RenderFrame(scene, 1, s, &growing, nullptr);
  ASSERT_TRUE(grown.ok()) << grown.status();
  EXPECT_EQ(growing.samples_seen_, (std::vector<int>{1, 5, 21}));
  ExpectSameImages(whole, *grown);
  // Passes far longer than their target: never below samples_per_pass.
  s.samples_per_pass = 8;
  s.pass_seconds = 1e-9;
  StopAfterPass fixed(99);
  absl::StatusOr<FrameResult> held = renderer.RenderFrame(scene, 1, s, &fixed, nullptr);
  ASSERT_TRUE(held.ok()) << held.status();
  EXPECT_EQ(fixed.samples_seen_, (std::vector<int>{8, 16, 24, 32}));
  ExpectSameImages(whole, *held);
}

TEST(RendererTest, AFrameStoppedBetweenPassesContinuesToTheSameImage) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.width = 32;
  s.height = 32;
  s.samples_per_pixel = 8;
  s.samples_per_pass = 2;
  const FrameResult whole = MustRender(*scene, s, 2);

  Renderer renderer(RendererOptions{2});
  StopAfterPass stop(2);
  absl::StatusOr<FrameResult> stopped = renderer.RenderFrame(*scene, 1, s, &stop, nullptr);
  ASSERT_TRUE(absl::IsAborted(stopped.status())) << stopped.status();
  ASSERT_EQ(stop.saved_.samples_done, 4);
  // A different pass size after the restart: the image does not depend on it.
  s.samples_per_pass = 3;
  StopAfterPass never(99);
  absl::StatusOr<FrameResult> resumed =
      renderer.RenderFrame(*scene, 1, s, &never, nullptr, &stop.saved_);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ(never.samples_seen_, (std::vector<int>{7}));
  ExpectSameImages(whole, *resumed);

  // A state that does not fit the settings is refused.
  s.width = 16;
  EXPECT_TRUE(absl::IsInvalidArgument(
      renderer.RenderFrame(*scene, 1, s, nullptr, nullptr, &stop.saved_).status()));
  s.width = 32;
  EXPECT_TRUE(absl::IsInvalidArgument(
      renderer.RenderFrame(*scene, 2, s, nullptr, nullptr, &stop.saved_).status()));
  s.samples_per_pixel = 4;  // already done
  EXPECT_TRUE(absl::IsInvalidArgument(
      renderer.RenderFrame(*scene, 1, s, nullptr, nullptr, &stop.saved_).status()));
}

// Adaptive sampling on the Cornell box: the settings of the tests below.
RenderSettings AdaptiveCornell(const Scene& scene) {
  RenderSettings s = scene.settings;
  s.width = 40;
  s.height = 40;
  s.samples_per_pixel = 128;
  s.noise_threshold = 0.1f;
  s.min_spp = 16;
  s.tile_size = 8;
  return s;
}

TEST(RendererTest, AdaptiveSamplingStopsConvergedPixelsAndKeepsTheMean) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = AdaptiveCornell(*scene);
  const FrameResult adaptive = MustRender(*scene, s, 2);
  const std::vector<float>& samples = adaptive.performance[PiChannel::kSamples];
  int64_t total = 0, stopped = 0;
  float fewest = 1e9f, most = 0;
  for (const float n : samples) {
    total += static_cast<int64_t>(n);
    stopped += n < 128 ? 1 : 0;
    fewest = std::min(fewest, n);
    most = std::max(most, n);
  }
  EXPECT_EQ(adaptive.stats.samples, total);  // the PI shows where every sample went
  EXPECT_GE(fewest, 16);                     // none below the minimum
  EXPECT_EQ(most, 128);                      // the noisiest pixels ran to the end
  EXPECT_GT(stopped, 40 * 40 / 4);
  EXPECT_LT(total, 40 * 40 * 128 * 3 / 4);

  // Against a uniform render of twice the samples: the same image up to noise. Per wall, the
  // means of independent seeds differ by a few per cent at most at these sample counts.
  s.noise_threshold = 0;
  s.samples_per_pixel = 256;
  s.seed = 17;
  const FrameResult uniform = MustRender(*scene, s, 2);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(adaptive.stats.mean_rgb[c] / uniform.stats.mean_rgb[c], 1.0, 0.02) << c;
  }
  // The AOVs come from pixel centres: identical whatever the sampling.
  EXPECT_EQ(adaptive.images.depth, uniform.images.depth);
  EXPECT_EQ(adaptive.images.object_id, uniform.images.object_id);
}

TEST(RendererTest, AnAdaptiveFrameIsTheSameImageWhateverItsPassesAndResumes) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = AdaptiveCornell(*scene);
  s.width = 24;
  s.height = 24;
  s.samples_per_pixel = 48;
  s.min_spp = 8;  // checks at 8, 12, 16, ...
  const FrameResult whole = MustRender(*scene, s, 2);
  ASSERT_LT(whole.stats.samples, 24 * 24 * 48);  // some pixels did stop
  // Once pixels stop, tiles are grouped by their active pixels, more groups for more threads:
  // the image does not depend on it.
  ExpectSameImages(whole, MustRender(*scene, s, 1));
  ExpectSameImages(whole, MustRender(*scene, s, 5));

  s.samples_per_pass = 5;  // passes end at 5, 8, 12, 16, 20, ... (5 at most, and every check)
  Renderer renderer(RendererOptions{2});
  StopAfterPass stop(4);
  absl::StatusOr<FrameResult> stopped = renderer.RenderFrame(*scene, 1, s, &stop, nullptr);
  ASSERT_TRUE(absl::IsAborted(stopped.status())) << stopped.status();
  EXPECT_EQ(stop.samples_seen_, (std::vector<int>{5, 8, 12, 16}));
  s.samples_per_pass = 7;
  StopAfterPass never(99);
  absl::StatusOr<FrameResult> resumed =
      renderer.RenderFrame(*scene, 1, s, &never, nullptr, &stop.saved_);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  ExpectSameImages(whole, *resumed);
  EXPECT_EQ(resumed->stats.samples, whole.stats.samples);

  // A non-adaptive state cannot continue an adaptive frame, nor the reverse.
  Accumulation plain = stop.saved_;
  plain.active.clear();
  plain.odd_sum.clear();
  plain.pixel_samples.clear();
  EXPECT_TRUE(absl::IsInvalidArgument(
      renderer.RenderFrame(*scene, 1, s, nullptr, nullptr, &plain).status()));
  s.noise_threshold = 0;
  EXPECT_TRUE(absl::IsInvalidArgument(
      renderer.RenderFrame(*scene, 1, s, nullptr, nullptr, &stop.saved_).status()));
}

TEST(RendererTest, AFrameWhosePixelsAllStopTracesItsAovsAndEndsEarly) {
  // A black ball glowing as bright as the uniform sky around it: every sample of every pixel
  // (its edges too) is 0.5, so every pixel converges at the first check.
  ResourceManager resources;
  const Scene scene = MustParse(FurnaceScene(R"({"name": "m", "type": "diffuse",
                                                 "base_color": [0, 0, 0],
                                                 "emission": [0.5, 0.5, 0.5]})"),
                                resources);
  RenderSettings s;
  s.width = s.height = 16;
  s.samples_per_pixel = 64;
  s.max_depth = 1;
  s.noise_threshold = 0.001f;
  s.min_spp = 4;
  s.samples_per_pass = 2;
  StopAfterPass never(99);
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, 1, s, &never, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->stats.samples, 16 * 16 * 4);
  EXPECT_EQ(never.samples_seen_, (std::vector<int>{2, 4}));
  s.noise_threshold = 0;
  const FrameResult uniform = MustRender(scene, s);
  EXPECT_EQ(r->images.depth, uniform.images.depth);
  EXPECT_EQ(r->images.normal.size(), uniform.images.normal.size());
  EXPECT_NEAR(r->stats.mean_rgb.y, 0.5, 0.01);
}

TEST(RendererTest, ReusedGeometryGivesTheImageOfAFreshBuildAndIsOnlyBuiltOnce) {
  // A static floor, a moving stretched box and a spinning sphere: instances with translation,
  // rotation and non-uniform scale against everything baked into world space.
  ResourceManager resources;
  const Scene scene = MustParse(R"({
    "camera": {"position": [0, 2, 6], "look_at": [0, 0.5, 0], "fov_y": 45},
    "materials": [{"name": "m", "type": "diffuse", "base_color": [0.6, 0.5, 0.4]}],
    "objects": [
      {"name": "floor", "primitive": {"type": "plane", "size": 10}, "material": "m"},
      {"name": "box", "primitive": {"type": "box", "size": 1}, "material": "m",
       "keyframes": [{"frame": 1, "translate": [-1, 0.5, 0], "scale": [2, 1, 1]},
                     {"frame": 3, "translate": [1, 0.5, 0], "scale": [0.5, 1.5, 1],
                      "rotate": {"axis": [0, 1, 0], "degrees": 40}}]},
      {"name": "ball", "primitive": {"type": "sphere", "radius": 0.5}, "material": "m",
       "keyframes": [{"frame": 1, "translate": [0, 1.5, -1]},
                     {"frame": 3, "translate": [0.5, 1.2, -1],
                      "rotate": {"axis": [1, 0, 0], "degrees": 90}}]}
    ],
    "lights": [{"type": "quad", "corner": [-1, 4, -1], "edge_u": [2, 0, 0], "edge_v": [0, 0, 2],
                "radiance": [5, 5, 5]},
               {"type": "environment", "radiance": [0.2, 0.2, 0.2]}]
  })",
                                resources);
  RenderSettings s;
  s.width = 48;
  s.height = 32;
  s.samples_per_pixel = 16;
  Renderer reused(RendererOptions{2, true});
  Renderer fresh(RendererOptions{2, false});
  for (int frame : {1, 2, 3}) {
    absl::StatusOr<FrameResult> a = reused.RenderFrame(scene, frame, s, nullptr, nullptr);
    absl::StatusOr<FrameResult> b = fresh.RenderFrame(scene, frame, s, nullptr, nullptr);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->stats.bvh_rebuilt, frame == 1) << frame;
    EXPECT_TRUE(b->stats.bvh_rebuilt);
    int id_mismatches = 0;
    for (size_t i = 0; i < a->images.object_id.size(); ++i) {
      if (a->images.object_id[i] != b->images.object_id[i]) {
        ++id_mismatches;  // a pixel centre exactly on a silhouette may go either way
        continue;
      }
      if (a->images.object_id[i] != 0) {
        EXPECT_NEAR(a->images.depth[i], b->images.depth[i], 1e-3f) << frame << " " << i;
        EXPECT_GT(Dot(a->images.normal[i], b->images.normal[i]), 0.999f) << frame << " " << i;
      }
    }
    EXPECT_LE(id_mismatches, 2) << frame;
    EXPECT_NEAR(a->stats.mean_rgb.x, b->stats.mean_rgb.x, 0.01f * b->stats.mean_rgb.x);
  }
  // Another scene is built anew.
  const Scene other = MustParse(FurnaceScene(R"({"name": "m", "type": "diffuse"})"), resources);
  absl::StatusOr<FrameResult> c = reused.RenderFrame(other, 1, s, nullptr, nullptr);
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->stats.bvh_rebuilt);
}

constexpr const char* kWavingSheet = R"({
    "camera": {"position": [0, 3, 4], "look_at": [0, 0, 0], "fov_y": 50},
    "materials": [{"name": "m", "type": "diffuse", "base_color": [0.5, 0.6, 0.7]}],
    "objects": [
      {"name": "blob", "primitive": {"type": "sphere", "radius": 1.2, "segments": 64},
       "material": "m",
       "deform": {"type": "wave", "amplitude": 0.15, "wavelength": 0.8, "period": 8,
                  "direction": [1, 0, 1]},
       "keyframes": [{"frame": 1, "translate": [0, 0, 0]},
                     {"frame": 4, "translate": [0.2, 0, 0]}]}
    ],
    "lights": [{"type": "environment", "radiance": [1, 1, 1]}]
  })";

TEST(RendererTest, DeformingMeshesAreRefittedToEachFrameAndMatchAFreshBuild) {
  ResourceManager resources;
  const Scene scene = MustParse(kWavingSheet, resources);
  ASSERT_TRUE(scene.objects[0].deforms());
  RenderSettings s;
  s.width = 40;
  s.height = 30;
  s.samples_per_pixel = 2;
  Renderer reused(RendererOptions{2, true});
  Renderer fresh(RendererOptions{2, false});
  std::vector<float> first_depth;
  for (int frame : {1, 2, 3, 4}) {
    absl::StatusOr<FrameResult> a = reused.RenderFrame(scene, frame, s, nullptr, nullptr);
    absl::StatusOr<FrameResult> b = fresh.RenderFrame(scene, frame, s, nullptr, nullptr);
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->stats.bvh_rebuilt, frame == 1) << frame;
    EXPECT_EQ(a->stats.bvh_refitted, frame != 1) << frame;
    int compared = 0;
    for (size_t i = 0; i < a->images.depth.size(); ++i) {
      if (a->images.object_id[i] != 0 && b->images.object_id[i] != 0) {
        EXPECT_NEAR(a->images.depth[i], b->images.depth[i], 2e-3f) << frame << " " << i;
        EXPECT_GT(Dot(a->images.normal[i], b->images.normal[i]), 0.999f) << frame << " " << i;
        ++compared;
      }
    }
    EXPECT_GT(compared, 150);
    if (frame == 1) {
      first_depth = a->images.depth;
    } else {
      int moved = 0;  // the surface really deforms between frames
      for (size_t i = 0; i < first_depth.size(); ++i) {
        moved += std::abs(first_depth[i] - a->images.depth[i]) > 0.01f ? 1 : 0;
      }
      EXPECT_GT(moved, 100) << frame;
    }
  }
}

// The waving sheet's geometry, built once per test, for driving the rebuild policy by hand.
class DeformingGeometryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<std::shared_ptr<SceneGeometry>> built = SceneGeometry::Build(scene, device);
    ASSERT_TRUE(built.ok()) << built.status();
    geometry = *std::move(built);
  }
  ResourceManager resources;
  const Scene scene = MustParse(kWavingSheet, resources);
  EmbreeDevice device;
  std::shared_ptr<SceneGeometry> geometry;
};

TEST_F(DeformingGeometryTest, ASlowRefittedTreeIsRebuiltAtTheNextFrame) {
  SceneGeometry& g = *geometry;
  EXPECT_FALSE(*g.Deform(scene, 1, device));               // refit
  g.ReportThroughput(100, SceneGeometry::kPolicyMinRays);  // the reference
  EXPECT_FALSE(*g.Deform(scene, 2, device));
  g.ReportThroughput(
      90,
      SceneGeometry::kPolicyMinRays);  // within kRefitTolerance of the reference: keep refitting
  EXPECT_FALSE(*g.Deform(scene, 3, device));
  g.ReportThroughput(60, SceneGeometry::kPolicyMinRays);  // degraded
  EXPECT_TRUE(*g.Deform(scene, 4, device));               // rebuilt
  g.ReportThroughput(70, SceneGeometry::kPolicyMinRays);  // the new reference
  EXPECT_FALSE(*g.Deform(scene, 5, device));              // refit again
  g.ReportThroughput(65, SceneGeometry::kPolicyMinRays);
  EXPECT_FALSE(*g.Deform(scene, 6, device));
  EXPECT_FALSE(*g.Deform(scene, 6, device));                 // the same frame: nothing to do
  g.ReportThroughput(1, SceneGeometry::kPolicyMinRays - 1);  // too short a frame to judge
  EXPECT_FALSE(*g.Deform(scene, 7, device));
}

TEST_F(DeformingGeometryTest, AnAsynchronousRebuildIsSwappedInWhenDoneAndTracesLikeAFreshBuild) {
  SceneGeometry& g = *geometry;
  g.set_async_rebuild(true);
  EXPECT_FALSE(*g.Deform(scene, 1, device));
  g.ReportThroughput(100, SceneGeometry::kPolicyMinRays);
  EXPECT_FALSE(*g.Deform(scene, 2, device));
  g.ReportThroughput(60, SceneGeometry::kPolicyMinRays);  // degraded
  EXPECT_FALSE(*g.Deform(scene, 3, device));  // refitted, while a rebuild starts in the background
  EXPECT_TRUE(g.rebuild_running());
  g.FinishRebuilds();
  EXPECT_TRUE(*g.Deform(scene, 4, device));  // the rebuilt tree, refitted to frame 4
  EXPECT_TRUE(g.last_rebuild_async());
  EXPECT_FALSE(g.rebuild_running());
  EXPECT_FALSE(*g.Deform(scene, 5, device));  // refitting again
  // The swapped tree finds the same surface as a tree built for frame 5 from scratch.
  absl::StatusOr<std::shared_ptr<SceneGeometry>> fresh = SceneGeometry::Build(scene, device, 5.0f);
  ASSERT_TRUE(fresh.ok());
  absl::StatusOr<std::unique_ptr<EmbreeScene>> a = EmbreeScene::Build(scene, 5, device, geometry);
  absl::StatusOr<std::unique_ptr<EmbreeScene>> b = EmbreeScene::Build(scene, 5, device, *fresh);
  ASSERT_TRUE(a.ok() && b.ok());
  const CameraPose pose = scene.camera.PoseAt(5);
  int hits = 0;
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) {
      const Vec3 dir =
          Normalize(pose.forward + pose.right * ((x - 7.5f) / 16) + pose.up * ((y - 7.5f) / 16));
      SurfaceHit ha, hb;
      const bool in_a = (*a)->Intersect(pose.position, dir, 1e30f, &ha, 0);
      ASSERT_EQ(in_a, (*b)->Intersect(pose.position, dir, 1e30f, &hb, 0));
      if (in_a) {
        EXPECT_NEAR(ha.t, hb.t, 1e-4f * hb.t);
        ++hits;
      }
    }
  }
  EXPECT_GT(hits, 50);
}

TEST(RendererTest, RejectsSettingsThatCannotRender) {
  ResourceManager resources;
  const Scene scene = MustParse(FurnaceScene(R"({"name": "m", "type": "diffuse"})"), resources);
  Renderer renderer;
  RenderSettings s;
  s.samples_per_pixel = 0;
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene, 1, s, nullptr, nullptr).status()));
  s = RenderSettings{};
  s.width = 0;
  EXPECT_TRUE(
      absl::IsInvalidArgument(renderer.RenderFrame(scene, 1, s, nullptr, nullptr).status()));
}

}  // namespace
}  // namespace rendernode::renderer
