// Objects' interior media: closed boundaries, which interiors a point is in, Beer's law through
// interfaces and glass, single scattering against quadrature, virtual ray lights against the
// path tracer, and the scene errors.
#include "renderer/techniques/media.h"

#include <cmath>
#include <string>
#include <vector>

#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "renderer/scene/primitives.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

// A glowing backdrop 8 units ahead of a pinhole camera with a narrow view, `objects` (JSON
// object entries, comma-separated) between them, `lights` (JSON light entries).
std::string InteriorScene(const std::string& objects, const std::string& lights = "") {
  return absl::StrCat(R"({
    "render": {"resolution": [4, 4], "max_depth": 1},
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_y": 0.5},
    "materials": [{"name": "glow", "type": "diffuse", "base_color": [0, 0, 0],
                   "emission": [2, 2, 2]},
                  {"name": "boundary", "type": "interface"},
                  {"name": "glass", "type": "dielectric", "ior": 1.5},
                  {"name": "white", "type": "diffuse"}],
    "objects": [{"name": "backdrop", "primitive": {"type": "plane", "size": 100},
                 "material": "glow",
                 "transform": {"rotate": {"axis": [1, 0, 0], "degrees": 90},
                               "translate": [0, 0, -8]}})",
                      objects.empty() ? "" : ", ", objects, R"(],
    "lights": [)",
                      lights, R"(]
  })");
}

absl::StatusOr<Scene> Parse(const std::string& text) {
  ResourceManager resources;
  return ParseScene(text, "media.json", ".", resources);
}

Vec3 MeanColour(const Scene& scene, int spp, const std::string& technique = "path") {
  RenderSettings s = scene.settings;
  s.samples_per_pixel = spp;
  s.technique = technique;
  s.capture_performance = false;
  Renderer renderer(RendererOptions{});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, 1, s, nullptr, nullptr);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? r->stats.mean_rgb : Vec3(-1);
}

// A box of side 2 centred at (0, 0, -3): the camera's rays cross 2 units of it.
constexpr char kSmokeBox[] =
    R"({"name": "smoke", "primitive": {"type": "box", "size": 2}, "material": "boundary",
        "transform": {"translate": [0, 0, -3]}, "interior": )";

TEST(OpenEdgesTest, ClosedPrimitivesHaveNoneAndAPlaneHasItsRim) {
  EXPECT_EQ(OpenEdges(*MakeSphere(1, 24)), 0);  // the seam and the poles are welded
  EXPECT_EQ(OpenEdges(*MakeBox(2)), 0);         // 24 vertices, welded by position
  EXPECT_EQ(OpenEdges(*MakePlane(1, 1)), 4);
  Mesh open = *MakeBox(2);
  open.triangles.pop_back();
  EXPECT_EQ(OpenEdges(open), 3);
}

TEST(MediumStackTest, CrossingEntersAndLeavesInAnyOrder) {
  MediumStack s;
  s.Cross(3);
  s.Cross(5);
  EXPECT_EQ(s.innermost(), 5);
  s.Cross(3);  // overlapping interiors: leaving the outer one first
  EXPECT_EQ(s.size, 1);
  EXPECT_EQ(s.innermost(), 5);
  s.Cross(5);
  EXPECT_EQ(s.innermost(), -1);
  for (int i = 0; i < MediumStack::kDepth + 2; ++i) {
    s.Cross(10 + i);  // deeper than kDepth: bounded
  }
  EXPECT_EQ(s.size, MediumStack::kDepth);
}

TEST(InteriorTest, PointsKnowWhichNestedInteriorsTheyAreIn) {
  absl::StatusOr<Scene> scene = Parse(InteriorScene(absl::StrCat(
      R"({"name": "outer", "primitive": {"type": "box", "size": 4}, "material": "boundary",
          "transform": {"translate": [0, 0, -3]}, "interior": {"sigma_a": [1, 1, 1]}},
         {"name": "inner", "primitive": {"type": "sphere", "radius": 0.5}, "material": "glass",
          "transform": {"translate": [0, 0, -3]}, "interior": {"sigma_a": [2, 2, 2]}})")));
  ASSERT_TRUE(scene.ok()) << scene.status();
  EmbreeDevice device;
  absl::StatusOr<std::unique_ptr<EmbreeScene>> geometry = EmbreeScene::Build(*scene, 1, device);
  ASSERT_TRUE(geometry.ok()) << geometry.status();
  const SceneMedia media(*scene, **geometry);
  ASSERT_TRUE(media.has_interiors());
  EXPECT_FALSE(media.fog());
  EXPECT_TRUE(media.IsInterface(1));
  EXPECT_FALSE(media.IsInterface(2));
  EXPECT_TRUE(media.Bounds(2));
  EXPECT_FALSE(media.Bounds(0));
  const MediumStack outside = media.StackAt(Vec3(0, 0, 0), 0);
  EXPECT_EQ(outside.size, 0);
  const MediumStack in_outer = media.StackAt(Vec3(0, 1.5f, -3), 0);
  ASSERT_EQ(in_outer.size, 1);
  EXPECT_EQ(in_outer.innermost(), 1);
  const MediumStack in_both = media.StackAt(Vec3(0.1f, 0, -3), 0);
  ASSERT_EQ(in_both.size, 2);
  EXPECT_EQ(in_both.objects[0], 1);
  EXPECT_EQ(in_both.innermost(), 2);
  // Shadow rays: through the interface, 0.5 units of the box's medium; the glass blocks.
  WorkCounters work;
  const Vec3 through = media.Visibility(in_outer, Vec3(0, 1.5f, -3), Vec3(0, 1, 0), 10, 0, &work);
  EXPECT_NEAR(through.x, std::exp(-0.5), 1e-3);
  EXPECT_EQ(work.rays, 1);  // the one past the interface
  EXPECT_TRUE(IsBlack(media.Visibility(in_both, Vec3(0.1f, 0, -3), Vec3(0, 1, 0), 10, 0, &work)));
}

TEST(InteriorTest, AbsorbingInteriorBehindAnInterfaceFollowsBeersLaw) {
  absl::StatusOr<Scene> scene =
      Parse(InteriorScene(absl::StrCat(kSmokeBox, R"({"sigma_a": [0.1, 0.3, 0.6]}})")));
  ASSERT_TRUE(scene.ok()) << scene.status();
  const Vec3 c = MeanColour(*scene, 4096);  // free flights: every sample survives or not
  EXPECT_NEAR(c.x, 2 * std::exp(-0.1 * 2), 0.02 * c.x);
  EXPECT_NEAR(c.y, 2 * std::exp(-0.3 * 2), 0.02 * c.y);
  EXPECT_NEAR(c.z, 2 * std::exp(-0.6 * 2), 0.02 * c.z);
}

TEST(InteriorTest, CameraInsideAnInteriorStartsInIt) {
  absl::StatusOr<Scene> scene = Parse(InteriorScene(
      R"({"name": "room", "primitive": {"type": "box", "size": 20}, "material": "boundary",
          "interior": {"sigma_a": [0.05, 0.1, 0.2]}})"));
  ASSERT_TRUE(scene.ok()) << scene.status();
  const Vec3 c = MeanColour(*scene, 4096);  // 8 units of the room's medium to the backdrop
  EXPECT_NEAR(c.x, 2 * std::exp(-0.05 * 8), 0.02 * c.x);
  EXPECT_NEAR(c.y, 2 * std::exp(-0.1 * 8), 0.02 * c.y);
  EXPECT_NEAR(c.z, 2 * std::exp(-0.2 * 8), 0.02 * c.z);
}

TEST(InteriorTest, GlassWithAnAbsorbingInteriorDarkensByItsChord) {
  // A glass sphere of radius 1 on the axis: the camera's nearly axial rays cross 2 units of it.
  const std::string sphere =
      R"({"name": "ball", "primitive": {"type": "sphere", "radius": 1, "segments": 256},
          "material": "glass", "transform": {"translate": [0, 0, -3]})";
  absl::StatusOr<Scene> clear = Parse(InteriorScene(sphere + "}"));
  absl::StatusOr<Scene> tinted =
      Parse(InteriorScene(sphere + R"(, "interior": {"sigma_a": [0.2, 0.5, 1.0]}})"));
  ASSERT_TRUE(clear.ok()) << clear.status();
  ASSERT_TRUE(tinted.ok()) << tinted.status();
  clear->settings.max_depth = tinted->settings.max_depth = 8;
  const Vec3 a = MeanColour(*clear, 4096), b = MeanColour(*tinted, 4096);
  ASSERT_GT(a.x, 1.0f) << "the backdrop should be seen through the glass";
  EXPECT_NEAR(b.x / a.x, std::exp(-0.2 * 2), 0.02 * std::exp(-0.2 * 2));
  EXPECT_NEAR(b.y / a.y, std::exp(-0.5 * 2), 0.02 * std::exp(-0.5 * 2));
  EXPECT_NEAR(b.z / a.z, std::exp(-1.0 * 2), 0.03 * std::exp(-1.0 * 2));
}

TEST(InteriorTest, SingleScatteringFromAPointLightMatchesQuadrature) {
  absl::StatusOr<Scene> scene = Parse(InteriorScene(
      absl::StrCat(kSmokeBox, R"({"sigma_a": [0.1, 0.1, 0.1], "sigma_s": [0.6, 0.4, 0.2],
                                  "g": 0.3}})"),
      R"({"type": "point", "position": [2.5, 0.5, -3], "intensity": [5, 5, 5]})"));
  ASSERT_TRUE(scene.ok()) << scene.status();
  scene->materials[0].emission = Vec3(0);  // only the medium's light
  const Vec3 c = MeanColour(*scene, 8192);
  // sigma_s p(theta) I / r^2 T(camera, x) T(x, light) along the view ray; the box [-1, 1]^2 x
  // [-4, -2] holds the medium (Fog::Clip measures a segment's part in it).
  Fog box;
  box.box = Bounds3{Vec3(-1, -1, -4), Vec3(1, 1, -2)};
  const Vec3 sigma_s(0.6f, 0.4f, 0.2f), sigma_t(0.7f, 0.5f, 0.3f);
  const Vec3 light(2.5f, 0.5f, -3), d(0, 0, -1);
  double sum[3] = {0, 0, 0};
  constexpr int kSteps = 20000;
  for (int k = 0; k < kSteps; ++k) {
    const float t = 2 + 2 * (static_cast<float>(k) + 0.5f) / kSteps;
    const Vec3 x = d * t;
    const float dist = Length(light - x);
    const Vec3 wi = (light - x) / dist;
    float a = 0, b = 0;
    ASSERT_TRUE(box.Clip(x, wi, dist, &a, &b));
    const double phase = HenyeyGreenstein(Dot(wi, d), 0.3f) * 5 / (dist * dist) * 2.0 / kSteps;
    const float in = (t - 2) + (b - a);
    sum[0] += sigma_s.x * phase * std::exp(-sigma_t.x * in);
    sum[1] += sigma_s.y * phase * std::exp(-sigma_t.y * in);
    sum[2] += sigma_s.z * phase * std::exp(-sigma_t.z * in);
  }
  EXPECT_NEAR(c.x, sum[0], 0.02 * sum[0]);
  EXPECT_NEAR(c.y, sum[1], 0.02 * sum[1]);
  EXPECT_NEAR(c.z, sum[2], 0.02 * sum[2]);
}

// A smoke box standing on a floor under a point light, seen from the front at an angle.
constexpr char kLitSmoke[] = R"({
  "render": {"resolution": [24, 24], "max_depth": 6},
  "camera": {"position": [0, 2, 6], "look_at": [0, 0.8, 0], "fov_y": 40},
  "materials": [{"name": "floor", "type": "diffuse", "base_color": [0.7, 0.7, 0.7]},
                {"name": "boundary", "type": "interface"}],
  "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 12}, "material": "floor"},
              {"name": "smoke", "primitive": {"type": "box", "size": 2}, "material": "boundary",
               "transform": {"translate": [0, 1.01, 0]},
               "interior": {"sigma_a": [0.1, 0.1, 0.1], "sigma_s": [0.8, 0.6, 0.4], "g": 0.2}}],
  "lights": [{"type": "point", "position": [1.5, 4, 1.5], "intensity": [40, 40, 40]}]
})";

std::vector<double> Quadrants(const FrameImages& images) {
  std::vector<double> q(4, 0);
  for (int y = 0; y < images.height; ++y) {
    for (int x = 0; x < images.width; ++x) {
      const Vec3& c = images.beauty[static_cast<size_t>(y * images.width + x)];
      q[static_cast<size_t>((2 * y / images.height) * 2 + 2 * x / images.width)] +=
          0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    }
  }
  return q;
}

TEST(InteriorTest, VirtualRayLightsMatchVolumetricPathTracing) {
  absl::StatusOr<Scene> scene = Parse(kLitSmoke);
  ASSERT_TRUE(scene.ok()) << scene.status();
  Renderer renderer(RendererOptions{});
  RenderSettings p = scene->settings;
  p.samples_per_pixel = 512;
  p.tile_size = 8;
  p.capture_performance = false;
  absl::StatusOr<FrameResult> path = renderer.RenderFrame(*scene, 1, p, nullptr, nullptr);
  ASSERT_TRUE(path.ok()) << path.status();
  RenderSettings v = p;
  v.technique = "vrl";
  v.samples_per_pixel = 32;
  v.vpl_paths = 256;
  absl::StatusOr<FrameResult> vrl = renderer.RenderFrame(*scene, 1, v, nullptr, nullptr);
  ASSERT_TRUE(vrl.ok()) << vrl.status();
  const std::vector<double> a = Quadrants(path->images), b = Quadrants(vrl->images);
  double sa = 0, sb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_NEAR(b[i] / a[i], 1.0, 0.08) << "quadrant " << i;
    sa += a[i];
    sb += b[i];
  }
  EXPECT_NEAR(sb / sa, 1.0, 0.03);
}

TEST(InteriorTest, SceneErrorsNameTheObjectAndWhy) {
  const auto error = [](const std::string& objects) {
    const absl::StatusOr<Scene> s = Parse(InteriorScene(objects));
    EXPECT_TRUE(absl::IsInvalidArgument(s.status())) << objects;
    return std::string(s.status().message());
  };
  EXPECT_THAT(error(R"({"name": "ghost", "primitive": {"type": "box"}, "material": "boundary"})"),
              HasSubstr("\"boundary\" is an interface: it only bounds a medium"));
  EXPECT_THAT(error(R"({"name": "wall", "primitive": {"type": "box"}, "material": "white",
                        "interior": {"sigma_a": [1, 1, 1]}})"),
              HasSubstr("objects[1].interior: light cannot enter through the material \"white\""));
  EXPECT_THAT(error(R"({"name": "sheet", "primitive": {"type": "plane"}, "material": "glass",
                        "interior": {"sigma_a": [1, 1, 1]}})"),
              HasSubstr("the mesh is not closed (4 edges"));
  EXPECT_THAT(error(absl::StrCat(kSmokeBox, R"({"sigma_s": [0, 0, 0]}})")),
              HasSubstr("objects[1].interior: sigma_a and sigma_s are all zero"));
  EXPECT_THAT(error(absl::StrCat(kSmokeBox, R"({"sigma_s": [1, 1, 1], "density": 2}})")),
              HasSubstr("density"));
}

TEST(InteriorTest, TechniquesWithoutMediaAreRefused) {
  absl::StatusOr<Scene> scene =
      Parse(InteriorScene(absl::StrCat(kSmokeBox, R"({"sigma_s": [1, 1, 1]}})")));
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.technique_overrides = {{"backdrop", "vpl"}};
  const absl::Status st = PlanTechniques(*scene, s, TechniqueRegistry::BuiltIn()).status();
  EXPECT_TRUE(absl::IsInvalidArgument(st));
  EXPECT_THAT(st.message(), HasSubstr("object \"backdrop\": technique \"vpl\" does not render "
                                      "participating media, and the scene has an object with an "
                                      "interior medium"));
  s.technique_overrides.clear();
  s.technique = "vrl";
  EXPECT_TRUE(PlanTechniques(*scene, s, TechniqueRegistry::BuiltIn()).ok());
}

}  // namespace
}  // namespace rendernode::renderer
