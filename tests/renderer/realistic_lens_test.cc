// Realistic (traced) lenses: the design's focal length, focusing, the film-centre normalisation
// and vignetting, image orientation, and scene errors.
#include "renderer/camera/realistic_lens.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/core/sampling.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

const std::string kLens = std::string(RENDERNODE_SOURCE_DIR) + "/scenes/lenses/dgauss.50mm.dat";

std::vector<LensElement> DoubleGauss() {
  std::ifstream in(kLens);
  std::ostringstream text;
  text << in.rdbuf();
  absl::StatusOr<std::vector<LensElement>> e = RealisticLens::Parse(text.str(), kLens);
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : std::vector<LensElement>{};
}

TEST(RealisticLensTest, TheDoubleGaussHasItsDesignFocalLength) {
  absl::StatusOr<std::shared_ptr<const RealisticLens>> lens =
      RealisticLens::Create(DoubleGauss(), 17.1f, 3.0f, 0.024f);
  ASSERT_TRUE(lens.ok()) << lens.status();
  EXPECT_NEAR((*lens)->focal_length(), 0.050, 0.001);  // a 50 mm lens
  EXPECT_NEAR((*lens)->fov_y_degrees(), 2 * std::atan(12 / 50.0) * 180 / kPi, 0.6);
}

TEST(RealisticLensTest, ASingletFollowsTheLensmakersEquation) {
  // Biconvex, R1 = 50 mm, R2 = -50 mm, 5 mm of n = 1.5:
  // 1/f = (n - 1)(1/R1 - 1/R2 + (n - 1) d / (n R1 R2)).
  const std::vector<LensElement> singlet = {{50, 5, 1.5f, 20}, {-50, 2, 0, 20}, {0, 40, 0, 12}};
  absl::StatusOr<std::shared_ptr<const RealisticLens>> lens =
      RealisticLens::Create(singlet, 12, 5.0f, 0.024f);
  ASSERT_TRUE(lens.ok()) << lens.status();
  const double f = 1 / (0.5 * (2 / 50.0 - 0.5 * 5 / (1.5 * 50 * 50)));
  EXPECT_NEAR((*lens)->focal_length() * 1000, f, 0.01 * f);
}

// Where a film point's rays cross the plane at distance z: mean and RMS spread.
void Spread(const RealisticLens& lens, float film_x, float z, Vec3* mean, double* rms) {
  Pcg32 rng(7, 8);
  std::vector<Vec3> hits;
  for (int i = 0; i < 4000; ++i) {
    Vec3 o, d;
    float w;
    if (lens.GenerateRay(film_x, 0, rng.Next2D(), &o, &d, &w)) {
      hits.push_back(o + d * ((z - o.z) / d.z));
    }
  }
  ASSERT_GT(hits.size(), 1000u);
  Vec3 m(0);
  for (const Vec3& h : hits) {
    m += h / static_cast<float>(hits.size());
  }
  double s = 0;
  for (const Vec3& h : hits) {
    s += Dot(h - m, h - m) / static_cast<double>(hits.size());
  }
  *mean = m;
  *rms = std::sqrt(s);
}

TEST(RealisticLensTest, RaysFromAFilmPointMeetAtTheFocusDistance) {
  // Stopped down to f/8 so that spherical aberration stays small.
  absl::StatusOr<std::shared_ptr<const RealisticLens>> lens =
      RealisticLens::Create(DoubleGauss(), 6.25f, 2.0f, 0.024f);
  ASSERT_TRUE(lens.ok()) << lens.status();
  Vec3 mean;
  double at_focus = 0, nearer = 0, farther = 0;
  Spread(**lens, 0.004f, 2.0f, &mean, &at_focus);
  EXPECT_LT(mean.x, 0);  // the lens inverts the image
  EXPECT_NEAR(mean.x / 0.004f, -(2.0f - (*lens)->front_z()) / 0.05f, 3);  // magnification
  Spread(**lens, 0.004f, 1.0f, &mean, &nearer);
  Spread(**lens, 0.004f, 4.0f, &mean, &farther);
  EXPECT_LT(at_focus, 0.001);  // under a millimetre at 2 m
  EXPECT_GT(nearer, 5 * at_focus);
  EXPECT_GT(farther, 5 * at_focus);
}

TEST(RealisticLensTest, WeightsAreOneAtTheFilmCentreAndFallOffToTheCorners) {
  absl::StatusOr<std::shared_ptr<const RealisticLens>> lens =
      RealisticLens::Create(DoubleGauss(), 17.1f, 2.0f, 0.024f);
  ASSERT_TRUE(lens.ok()) << lens.status();
  auto mean_weight = [&](float x, float y) {
    Pcg32 rng(11, 12);
    double sum = 0;
    constexpr int kN = 40000;
    for (int i = 0; i < kN; ++i) {
      Vec3 o, d;
      float w = 0;
      if ((*lens)->GenerateRay(x, y, rng.Next2D(), &o, &d, &w)) {
        sum += w;
      }
    }
    return sum / kN;
  };
  EXPECT_NEAR(mean_weight(0, 0), 1.0, 0.02);
  const double edge = mean_weight(0.012f, 0.0f);
  const double corner = mean_weight(0.018f, 0.012f);
  EXPECT_LT(edge, 0.9);
  EXPECT_LT(corner, edge);
  EXPECT_GT(corner, 0.01);
  // Rotational symmetry: the same radius in another direction, the same weight.
  EXPECT_NEAR(mean_weight(0, -0.012f), edge, 0.03);
}

TEST(RealisticLensTest, ASkySeenThroughTheLensIsOneAtTheCentre) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene =
      ParseScene(absl::StrCat(R"({"camera": {"type": "realistic", "lens": ")", kLens, R"(",
        "position": [0, 0, 0], "look_at": [0, 0, -1], "focus_distance": 10},
        "materials": [], "lights": [{"type": "environment", "radiance": [1, 1, 1]}]})"),
                 "sky.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_NEAR(scene->camera.keys[0].fov_y_degrees, 2 * std::atan(12 / 50.0) * 180 / kPi, 0.6);
  RenderSettings s;
  s.width = 36;
  s.height = 24;
  s.samples_per_pixel = 2048;
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  auto at = [&](int x, int y) { return r->images.beauty[static_cast<size_t>(y * 36 + x)].y; };
  const float centre = (at(17, 11) + at(18, 11) + at(17, 12) + at(18, 12)) / 4;
  EXPECT_NEAR(centre, 1.0f, 0.03f);
  EXPECT_LT(at(0, 0), 0.8f * centre);  // vignetting
}

TEST(RealisticLensTest, LensErrorsNameTheFileAndLine) {
  EXPECT_THAT(
      std::string(RealisticLens::Parse("10 1 1.5 5\nten 1 1.5 5\n", "x.dat").status().message()),
      HasSubstr("x.dat: line 2: expected \"radius thickness ior aperture\""));
  EXPECT_THAT(
      std::string(RealisticLens::Parse("10 1 1.5 5\n-10 1 0 5\n", "x.dat").status().message()),
      HasSubstr("no aperture stop"));
  EXPECT_THAT(std::string(RealisticLens::Parse("2 1 1.5 5\n0 1 0 4\n", "x.dat").status().message()),
              HasSubstr("line 1: the aperture is wider than the surface's sphere"));
  ResourceManager resources;
  auto error = [&](const std::string& extra) {
    absl::StatusOr<Scene> s = ParseScene(
        absl::StrCat(R"({"camera": {"type": "realistic", "lens": ")", kLens, R"(", )", extra,
                     R"("position": [0, 0, 0], "look_at": [0, 0, -1]},
          "materials": [], "lights": [{"type": "environment", "radiance": [1, 1, 1]}]})"),
        "scene.json", ".", resources);
    EXPECT_FALSE(s.ok());
    return std::string(s.status().message());
  };
  EXPECT_THAT(error(R"("fov_y": 40, )"), HasSubstr("camera.fov_y"));
  EXPECT_THAT(error(R"("aperture_diameter_mm": 30, )"), HasSubstr("camera.aperture_diameter_mm"));
  EXPECT_THAT(error(R"("focus_distance": 0.01, )"), HasSubstr("cannot focus"));
}

}  // namespace
}  // namespace rendernode::renderer
