// The physical camera: thin-lens depth of field, shutter motion blur, photographic exposure.
#include <cmath>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

absl::StatusOr<Scene> Parse(const std::string& json, ResourceManager& resources) {
  return ParseScene(json, "camera.json", ".", resources);
}

FrameResult Render(const Scene& scene, const RenderSettings& s, int frame = 1) {
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *std::move(r) : FrameResult{};
}

// An emitter fills the right half of the view at distance 0.1 (its edge on the column border
// x = 16 of a 32-pixel image); a thin lens of 12 mm at f/0.5 (6 mm radius) focused at `focus`.
std::string EdgeScene(double focus) {
  return R"({
    "camera": {"type": "thin_lens", "position": [0, 0, 0.1], "look_at": [0, 0, 0],
               "focal_length_mm": 12, "f_number": 0.5, "sensor_mm": [24, 24],
               "focus_distance": )" +
         std::to_string(focus) + R"(},
    "materials": [{"name": "m", "type": "diffuse"}],
    "lights": [{"type": "quad", "corner": [0, -1, 0], "edge_u": [1, 0, 0], "edge_v": [0, 2, 0],
                "radiance": [1, 1, 1]}]
  })";
}

TEST(CameraTest, ThinLensParametersFollowFromFocalLengthSensorAndFNumber) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = Parse(R"({
    "camera": {"type": "thin_lens", "position": [0, 0, 5], "look_at": [0, 0, 0],
               "focal_length_mm": 50, "f_number": 2.8},
    "materials": [{"name": "m", "type": "diffuse"}],
    "lights": [{"type": "environment", "radiance": [1, 1, 1]}]})",
                                      resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  const Camera& c = scene->camera;
  EXPECT_NEAR(c.keys[0].fov_y_degrees, 2 * std::atan(12.0 / 50.0) * 180 / M_PI, 1e-4);
  EXPECT_NEAR(c.aperture_radius, 0.050 / (2 * 2.8), 1e-7);
  EXPECT_FLOAT_EQ(c.focus_distance, 5);  // the look_at distance by default
  EXPECT_FALSE(c.motion_blur());

  for (const auto& [json, fragment] : std::vector<std::pair<std::string, std::string>>{
           {R"("type": "thin_lens", "focal_length_mm": 50, "f_number": 2, "fov_y": 30)",
            "camera.fov_y"},
           {R"("type": "thin_lens", "f_number": 2)", "camera.focal_length_mm"},
           {R"("type": "thin_lens", "focal_length_mm": 50, "f_number": 0.1)", "camera.f_number"},
           {R"("type": "fisheye", "fov_y": 30)", "camera.type"},
           {R"("fov_y": 30, "shutter": [0.5, -0.5])", "closes before it opens"},
           {R"("fov_y": 30, "shutter": [0, 2])", "camera.shutter"},
           {R"("fov_y": 30, "exposure": {"iso": 100})", "camera.exposure.shutter_seconds"},
           {R"("fov_y": 30, "exposure": {"shutter_seconds": 0.01})", "camera.exposure.f_number"},
       }) {
    absl::Status bad = Parse(R"({"camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], )" + json +
                                 R"(}, "lights": [{"type": "environment", "radiance": [1, 1, 1]}],
                                 "materials": [{"name": "m", "type": "diffuse"}]})",
                             resources)
                           .status();
    EXPECT_TRUE(absl::IsInvalidArgument(bad)) << json << ": " << bad;
    EXPECT_THAT(std::string(bad.message()), HasSubstr(fragment)) << json;
  }
}

TEST(CameraTest, ThinLensIsSharpAtTheFocusDistanceAndBlursElsewhere) {
  ResourceManager resources;
  RenderSettings s;
  s.width = s.height = 32;
  s.samples_per_pixel = 256;
  s.max_depth = 1;
  const size_t row = 16 * 32, left = row + 14, right = row + 17;  // two pixels each side
  absl::StatusOr<Scene> sharp = Parse(EdgeScene(0.1), resources);
  ASSERT_TRUE(sharp.ok()) << sharp.status();
  const FrameResult in_focus = Render(*sharp, s);
  EXPECT_LT(in_focus.images.beauty[left].x, 0.02);
  EXPECT_GT(in_focus.images.beauty[right].x, 0.98);
  // Focused at a quarter of the distance, a point on the emitter spreads over a disk of radius
  // 6 mm * (0.1 - 0.025) / 0.025 = 18 mm = 2.9 pixels: the edge blurs, the light is conserved.
  absl::StatusOr<Scene> near = Parse(EdgeScene(0.025), resources);
  ASSERT_TRUE(near.ok());
  const FrameResult blurred = Render(*near, s);
  EXPECT_GT(blurred.images.beauty[left].x, 0.05);
  EXPECT_LT(blurred.images.beauty[right].x, 0.95);
  EXPECT_NEAR(blurred.stats.mean_rgb.x, in_focus.stats.mean_rgb.x, 0.02);
}

TEST(CameraTest, AnOpenShutterBlursMotionAndAveragesTheInstants) {
  // A black box moving +x in front of a white environment.
  const std::string scene_json = R"({
    "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y": 30,
               "shutter": [-0.5, 0.5]},
    "materials": [{"name": "black", "type": "diffuse", "base_color": [0, 0, 0]}],
    "objects": [{"name": "box", "primitive": {"type": "box", "size": 0.8}, "material": "black",
                 "keyframes": [{"frame": 0, "translate": [-0.8, 0, 0]},
                               {"frame": 2, "translate": [0.8, 0, 0]}]}],
    "lights": [{"type": "environment", "radiance": [1, 1, 1]}]
  })";
  ResourceManager resources;
  absl::StatusOr<Scene> blurred_scene = Parse(scene_json, resources);
  ASSERT_TRUE(blurred_scene.ok()) << blurred_scene.status();
  ASSERT_TRUE(blurred_scene->camera.motion_blur());
  Scene instant = *blurred_scene;
  instant.camera.shutter_open = instant.camera.shutter_close = 0;
  RenderSettings s;
  s.width = 48;
  s.height = 24;
  s.samples_per_pixel = 128;
  s.max_depth = 1;
  const FrameResult blurred = Render(*blurred_scene, s);
  auto partial = [](const FrameResult& r) {
    int n = 0;
    for (const Vec3& c : r.images.beauty) {
      n += c.x > 0.1f && c.x < 0.9f ? 1 : 0;
    }
    return n;
  };
  const FrameResult still = Render(instant, s);
  EXPECT_GT(partial(blurred), 4 * std::max(1, partial(still)));
  // The blurred frame is the average of the instants in the shutter interval.
  double mean = 0;
  const int steps = 8;
  for (int i = 0; i < steps; ++i) {
    Scene at = instant;
    const float t = 0.5f + (i + 0.5f) / steps;
    for (RigidKey& k : at.objects[0].keys) {
      k.frame -= t - 1;  // moving the keys back renders frame 1 as the instant t
    }
    mean += Render(at, s).stats.mean_rgb.x / steps;
  }
  EXPECT_NEAR(blurred.stats.mean_rgb.x, mean, 0.01);
  // The AOVs show the frame itself: the box at its frame-1 position, unblurred.
  for (size_t i = 0; i < still.images.object_id.size(); ++i) {
    EXPECT_EQ(blurred.images.object_id[i], still.images.object_id[i]) << i;
  }
}

TEST(CameraTest, ExposureScalesRadianceByTheSaturationBasedFormula) {
  const std::string base = R"({
    "camera": {"position": [0, 0, 4], "look_at": [0, 0, 0], "fov_y": 40 EXPOSURE},
    "materials": [{"name": "m", "type": "diffuse", "base_color": [0.7, 0.5, 0.3]}],
    "objects": [{"name": "ball", "primitive": {"type": "sphere", "radius": 1}, "material": "m"}],
    "lights": [{"type": "environment", "radiance": [2, 2, 2]}]
  })";
  auto with = [&](const std::string& exposure) {
    std::string s = base;
    s.replace(s.find("EXPOSURE"), 8, exposure);
    return s;
  };
  ResourceManager resources;
  absl::StatusOr<Scene> plain = Parse(with(""), resources);
  absl::StatusOr<Scene> exposed = Parse(
      with(R"(, "exposure": {"iso": 400, "shutter_seconds": 0.02, "f_number": 4})"), resources);
  ASSERT_TRUE(plain.ok() && exposed.ok()) << exposed.status();
  const double factor = 0.65 * 400 * 0.02 / (78 * 4 * 4);
  EXPECT_NEAR(exposed->camera.exposure, factor, 1e-9);
  RenderSettings s;
  s.width = s.height = 16;
  s.samples_per_pixel = 8;
  const FrameResult a = Render(*plain, s);
  const FrameResult b = Render(*exposed, s);
  for (size_t i = 0; i < a.images.beauty.size(); ++i) {
    EXPECT_NEAR(b.images.beauty[i].y, a.images.beauty[i].y * factor,
                1e-5 * a.images.beauty[i].y + 1e-9)
        << i;
  }
}

}  // namespace
}  // namespace rendernode::renderer
