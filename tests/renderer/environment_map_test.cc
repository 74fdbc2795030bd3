// Importance-sampled environment maps: the sampling density matches Pdf and integrates to one,
// the estimators agree, and a constant map is the constant environment.
#include "renderer/lights/environment_map.h"

#include <cmath>

#include <gtest/gtest.h>

#include "renderer/core/sampling.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/image_io.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

// A dim sky with a small bright sun high in the -z half, and a dark band below the horizon.
std::shared_ptr<Texture> SunSky(int w = 64, int h = 32) {
  auto t = std::make_shared<Texture>();
  t->width = w;
  t->height = h;
  t->texels.assign(static_cast<size_t>(w * h), Vec3(0.2f, 0.3f, 0.5f));
  for (int r = h / 2; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      t->texels[static_cast<size_t>(r * w + c)] = Vec3(0.02f);
    }
  }
  for (int r = 6; r < 9; ++r) {
    for (int c = 30; c < 33; ++c) {
      t->texels[static_cast<size_t>(r * w + c)] = Vec3(400, 380, 350);
    }
  }
  return t;
}

TEST(EnvironmentMapTest, SamplesFollowTheirPdfAndTheEstimatorIsUnbiased) {
  const EnvironmentMap map(SunSky(), Vec3(1), 30);
  Pcg32 rng(7, 11);
  constexpr int kSamples = 200000;
  double power = 0;  // E[L(w) / pdf(w)] = ∫ L dΩ
  double one = 0;    // E[1 / pdf] over the directions with radiance = their solid angle
  int mismatches = 0;
  for (int i = 0; i < kSamples; ++i) {
    float pdf = 0;
    const Vec3 dir = map.Sample(rng.Next2D(), &pdf);
    ASSERT_NEAR(Length(dir), 1, 1e-4);
    ASSERT_GT(pdf, 0);
    if (std::abs(map.Pdf(dir) - pdf) > 1e-3f * pdf) {
      ++mismatches;
    }
    power += Luminance(map.Radiance(dir)) / pdf / kSamples;
    one += 1.0 / pdf / kSamples;
  }
  EXPECT_LE(mismatches, kSamples / 1000);  // texel borders only
  EXPECT_NEAR(power, map.PowerIntegral(), 0.01 * map.PowerIntegral());
  EXPECT_NEAR(one, 4 * kPi, 0.03 * 4 * kPi);  // every texel has radiance: the whole sphere
  // The pdf integrates to one over the sphere (uniform directions, E[pdf] * 4 pi).
  double integral = 0;
  for (int i = 0; i < kSamples; ++i) {
    integral += map.Pdf(SampleUniformSphere(rng.Next2D())) * 4 * kPi / kSamples;
  }
  EXPECT_NEAR(integral, 1, 0.03);
  // The sun is where the samples go: most of the power, little of the solid angle.
  float pdf = 0;
  int toward_sun = 0;
  for (int i = 0; i < 1000; ++i) {
    toward_sun += Luminance(map.Radiance(map.Sample(rng.Next2D(), &pdf))) > 100 ? 1 : 0;
  }
  EXPECT_GT(toward_sun, 900);
}

TEST(EnvironmentMapTest, TheMapIsSeenThroughTheSceneFormatAndTheEstimatorsAgree) {
  testing::TempDir dir;
  // Write the sun sky as an EXR and light a grey plane and sphere with it.
  const std::shared_ptr<Texture> sky = SunSky();
  FrameImages image;
  image.width = sky->width;
  image.height = sky->height;
  image.beauty = sky->texels;
  image.depth.assign(sky->texels.size(), 0);
  image.normal.assign(sky->texels.size(), Vec3(0));
  image.albedo = image.normal;
  image.object_id.assign(sky->texels.size(), 0);
  image.velocity.assign(sky->texels.size(), {0, 0});
  FrameOutputPaths paths{dir.File("sky.exr"), dir.File("sky.png"), dir.File("sky.aovs.exr"), ""};
  ASSERT_TRUE(WriteFrameOutputs(image, paths).ok());
  const std::string scene_path = dir.Write("scene.json", R"({
    "camera": {"position": [0, 2, 5], "look_at": [0, 0.5, 0], "fov_y": 45},
    "materials": [{"name": "grey", "type": "diffuse", "base_color": [0.6, 0.6, 0.6]}],
    "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 6}, "material": "grey"},
                {"name": "ball", "primitive": {"type": "sphere", "radius": 0.6}, "material": "grey",
                 "transform": {"translate": [0, 0.6, 0]}}],
    "lights": [{"type": "environment", "map": "sky.exr", "rotation_degrees": 30}]
  })");
  ResourceManager resources;
  absl::StatusOr<Scene> scene = LoadScene(scene_path, resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_NE(scene->lights[0].environment_map, nullptr);
  RenderSettings s;
  s.width = 40;
  s.height = 30;
  s.samples_per_pixel = 256;
  s.max_depth = 3;
  double means[3];
  const LightSampling modes[3] = {LightSampling::kMultipleImportance, LightSampling::kBsdfOnly,
                                  LightSampling::kLightOnly};
  for (int m = 0; m < 3; ++m) {
    s.light_sampling = modes[m];
    s.seed = static_cast<uint64_t>(m + 1);
    Renderer renderer(RendererOptions{2});
    absl::StatusOr<FrameResult> r = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
    ASSERT_TRUE(r.ok()) << r.status();
    means[m] = r->stats.mean_rgb.y;
  }
  // Three independent estimators of the same image (BSDF sampling alone is noisy with a sun).
  EXPECT_NEAR(means[2], means[0], 0.02 * means[0]);
  EXPECT_NEAR(means[1], means[0], 0.06 * means[0]);
}

TEST(EnvironmentMapTest, AConstantMapIsTheConstantEnvironment) {
  auto flat = std::make_shared<Texture>();
  flat->width = 16;
  flat->height = 8;
  flat->texels.assign(128, Vec3(0.5f));
  const EnvironmentMap map(flat, Vec3(1), 0);
  Pcg32 rng(3, 5);
  double mean_pdf = 0;
  for (int i = 0; i < 100000; ++i) {
    const Vec3 d = SampleUniformSphere(rng.Next2D());
    ASSERT_FLOAT_EQ(map.Radiance(d).x, 0.5f);
    mean_pdf += map.Pdf(d) / 100000;
  }
  // On average (over the sphere) the density is the uniform one, 1 / (4 pi).
  EXPECT_NEAR(mean_pdf, 1 / (4 * kPi), 0.02 / (4 * kPi));
  EXPECT_NEAR(map.PowerIntegral(), 0.5 * 4 * kPi, 0.01 * 0.5 * 4 * kPi);
}

}  // namespace
}  // namespace rendernode::renderer
