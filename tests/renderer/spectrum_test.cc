// Spectral emission: the CIE 1931 fit, Planck's law, measured spectra from CSV, and spot and
// spectral lights through the scene format and the renderer.
#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"
#include "renderer/io/spectrum_file.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

// CIE xy chromaticity of a spectral power distribution.
std::pair<double, double> Chromaticity(const std::function<double(double)>& spd) {
  double x = 0, y = 0, z = 0;
  for (int nm = 360; nm <= 830; ++nm) {
    const Vec3 m = CieXyzMatching(static_cast<float>(nm));
    x += spd(nm) * m.x;
    y += spd(nm) * m.y;
    z += spd(nm) * m.z;
  }
  return {x / (x + y + z), y / (x + y + z)};
}

double Planck(double nm, double kelvin) {
  constexpr double h = 6.62607015e-34, c = 2.99792458e8, k = 1.380649e-23;
  const double l = nm * 1e-9;
  return 2 * h * c * c / (std::pow(l, 5) * (std::exp(h * c / (l * k * kelvin)) - 1));
}

TEST(SpectrumTest, TheMatchingFunctionFitHasTheCieShape) {
  double y_integral = 0;
  for (int nm = 360; nm <= 830; ++nm) {
    y_integral += CieXyzMatching(static_cast<float>(nm)).y;
  }
  EXPECT_NEAR(y_integral, 106.857, 1.5);  // tabulated CIE 1931: 106.857 (1 nm steps)
  EXPECT_NEAR(CieXyzMatching(555).y, 1.0, 0.02);
  EXPECT_NEAR(CieXyzMatching(600).x, 1.062, 0.03);
  EXPECT_NEAR(CieXyzMatching(445).z, 1.78, 0.05);
  // Equal energy (illuminant E) is achromatic: x = y = 1/3.
  const auto [ex, ey] = Chromaticity([](double) { return 1.0; });
  EXPECT_NEAR(ex, 1.0 / 3, 0.004);
  EXPECT_NEAR(ey, 1.0 / 3, 0.004);
}

TEST(SpectrumTest, BlackbodiesFallOnThePlanckianLocus) {
  // Illuminant A (2856 K) x, y = 0.4476, 0.4074; 6500 K: 0.3135, 0.3236.
  const auto [ax, ay] = Chromaticity([](double nm) { return Planck(nm, 2856); });
  EXPECT_NEAR(ax, 0.4476, 0.003);
  EXPECT_NEAR(ay, 0.4074, 0.003);
  const auto [bx, by] = Chromaticity([](double nm) { return Planck(nm, 6500); });
  EXPECT_NEAR(bx, 0.3135, 0.003);
  EXPECT_NEAR(by, 0.3236, 0.003);
  const Vec3 warm = BlackbodyRgb(2000);
  EXPECT_GT(warm.x, warm.y);
  EXPECT_GT(warm.y, warm.z);
  const Vec3 cool = BlackbodyRgb(12000);
  EXPECT_GT(cool.z, cool.x);
  EXPECT_NEAR(Luminance(warm), 1, 0.01);
  // Near D65 the colour is nearly the working space's white.
  const Vec3 d65ish = BlackbodyRgb(6504);
  EXPECT_NEAR(d65ish.x, 1, 0.08);
  EXPECT_NEAR(d65ish.y, 1, 0.08);
  EXPECT_NEAR(d65ish.z, 1, 0.12);
}

TEST(SpectrumTest, CsvSpectraAreReadStrictly) {
  testing::TempDir dir;
  const std::string good = dir.Write("e.csv", "wavelength_nm,value\n# flat\n380,1\n780, 1\n");
  absl::StatusOr<SampledSpectrum> flat = ReadSpectrumCsv(good);
  ASSERT_TRUE(flat.ok()) << flat.status();
  EXPECT_EQ(flat->size(), 2u);
  EXPECT_DOUBLE_EQ(Evaluate(*flat, 500), 1);
  EXPECT_DOUBLE_EQ(Evaluate(*flat, 900), 0);
  const Vec3 e = SpectrumToRgb([&](double nm) { return Evaluate(*flat, nm); });
  EXPECT_GT(e.x, e.z);  // illuminant E is warmer than D65
  EXPECT_TRUE(absl::IsNotFound(ReadSpectrumCsv(dir.File("missing.csv")).status()));
  for (const auto& [text, fragment] : std::vector<std::pair<std::string, std::string>>{
           {"400,1\n390,2\n", ":2: wavelengths must increase"},
           {"400,1\n500,x\n", ":2: expected"},
           {"400,1\n500,-1\n", ":2: wavelength must be positive and value non-negative"},
           {"400,1\n", "at least two samples"},
           {"1000,1\n1100,1\n", "no energy in the visible range"},
       }) {
    const std::string path = dir.Write("bad.csv", text);
    const absl::Status s = ReadSpectrumCsv(path).status();
    EXPECT_TRUE(absl::IsInvalidArgument(s)) << text << ": " << s;
    EXPECT_THAT(std::string(s.message()), HasSubstr(fragment)) << text;
    EXPECT_THAT(std::string(s.message()), HasSubstr(path));
  }
}

TEST(SpectrumTest, LightsTakeRgbBlackbodyD65OrACsvSpectrum) {
  testing::TempDir dir;
  dir.Write("sodium.csv", "585,0\n589,10\n593,0\n");
  const std::string scene = dir.Write("scene.json", R"({
    "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y": 40},
    "materials": [{"name": "m", "type": "diffuse"}],
    "lights": [
      {"type": "point", "position": [0, 1, 0], "intensity": {"blackbody": 3200, "luminance": 20}},
      {"type": "spot", "position": [0, 2, 0], "direction": [0, -1, 0], "cone_degrees": 30,
       "intensity": {"spectrum": "sodium.csv", "luminance": 5}},
      {"type": "quad", "corner": [0, 3, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1],
       "radiance": {"d65": true, "luminance": 2}},
      {"type": "environment", "radiance": [0.1, 0.2, 0.3]}
    ]})");
  ResourceManager resources;
  absl::StatusOr<Scene> s = LoadScene(scene, resources);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NEAR(Luminance(s->lights[0].intensity), 20, 0.2);
  EXPECT_GT(s->lights[0].intensity.x, s->lights[0].intensity.z);  // warm
  EXPECT_NEAR(Luminance(s->lights[1].intensity), 5, 0.05);
  EXPECT_GT(s->lights[1].intensity.x, 5 * s->lights[1].intensity.z);  // sodium orange
  EXPECT_FLOAT_EQ(s->lights[2].radiance.x, 2);
  EXPECT_FLOAT_EQ(s->lights[2].radiance.z, 2);
  EXPECT_NEAR(s->lights[1].cos_cone_outer, std::cos(30 * kPi / 180), 1e-6);

  auto error = [&](const std::string& light) {
    return LoadScene(dir.Write("bad.json", R"({
      "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y": 40},
      "materials": [{"name": "m", "type": "diffuse"}], "lights": [)" +
                                               light + "]}"),
                     resources)
        .status();
  };
  EXPECT_THAT(std::string(error(R"({"type": "point", "position": [0, 0, 0],
      "intensity": {"blackbody": 3000, "d65": true, "luminance": 1}})")
                              .message()),
              HasSubstr("exactly one of blackbody, spectrum, d65"));
  EXPECT_THAT(std::string(error(R"({"type": "point", "position": [0, 0, 0],
      "intensity": {"blackbody": 3000}})")
                              .message()),
              HasSubstr("lights[0].intensity.luminance"));
  EXPECT_THAT(std::string(error(R"({"type": "point", "position": [0, 0, 0],
      "intensity": {"blackbody": 100, "luminance": 1}})")
                              .message()),
              HasSubstr("lights[0].intensity.blackbody"));
  absl::Status missing = error(R"({"type": "quad", "corner": [0, 0, 0], "edge_u": [1, 0, 0],
      "edge_v": [0, 1, 0], "radiance": {"spectrum": "nope.csv", "luminance": 1}})");
  EXPECT_TRUE(absl::IsNotFound(missing)) << missing;
  EXPECT_THAT(std::string(error(R"({"type": "spot", "position": [0, 0, 0],
      "direction": [0, -1, 0], "cone_degrees": 10, "edge_degrees": 20, "intensity": [1, 1, 1]})")
                              .message()),
              HasSubstr("lights[0].edge_degrees"));
}

TEST(SpectrumTest, ASpotLightsOnlyItsConeWithTheIrradianceOfAPointLight) {
  // Looking down at a grey plane lit by a spot 2 above it, cone 20 degrees, no soft edge.
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(R"({
    "camera": {"position": [0, 10, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov_y": 60},
    "materials": [{"name": "grey", "type": "diffuse", "base_color": [0.5, 0.5, 0.5]}],
    "objects": [{"name": "plane", "primitive": {"type": "plane", "size": 100}, "material": "grey"}],
    "lights": [{"type": "spot", "position": [0, 2, 0], "direction": [0, -1, 0],
                "cone_degrees": 20, "edge_degrees": 0, "intensity": [10, 10, 10]}]
  })",
                                           "spot.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s;
  s.width = s.height = 48;
  s.samples_per_pixel = 4;
  s.max_depth = 1;
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(r.ok()) << r.status();
  // The centre pixel: L = rho/pi * I / h^2 (directly below the light).
  const size_t centre = 24 * 48 + 24;
  EXPECT_NEAR(r->images.beauty[centre].x, 0.5 / kPi * 10 / 4, 0.01);
  // The cone's footprint has radius 2 tan(20°) = 0.73, about 3 pixels (the view is 11.5 wide):
  // far outside it there is no light at all.
  EXPECT_EQ(r->images.beauty[24 * 48 + 40].x, 0.0f);
  EXPECT_EQ(r->images.beauty[5 * 48 + 24].x, 0.0f);
}

}  // namespace
}  // namespace rendernode::renderer
