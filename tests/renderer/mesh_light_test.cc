// Mesh lights: an emitting object lights the scene like the equivalent quad light, and the
// independent estimators agree.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

constexpr const char* kRoom = R"({
    "camera": {"position": [0, 1.2, 4], "look_at": [0, 0.5, 0], "fov_y": 50},
    "materials": [{"name": "grey", "type": "diffuse", "base_color": [0.6, 0.6, 0.6]},
                  {"name": "lamp", "type": "diffuse", "base_color": [0, 0, 0],
                   "emission": [4, 3.5, 3]}],
    "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 8}, "material": "grey"},
                {"name": "ball", "primitive": {"type": "sphere", "radius": 0.4},
                 "material": "grey", "transform": {"translate": [0.3, 0.4, 0]}}
                EMITTER],
    "lights": [LIGHTS]
  })";

std::string Room(const std::string& emitter, const std::string& lights) {
  std::string s = kRoom;
  s.replace(s.find("EMITTER"), 7, emitter);
  s.replace(s.find("LIGHTS"), 6, lights);
  return s;
}

double MeanGreen(const Scene& scene, LightSampling mode, uint64_t seed) {
  RenderSettings s;
  s.width = 40;
  s.height = 30;
  s.samples_per_pixel = 256;
  s.max_depth = 4;
  s.light_sampling = mode;
  s.seed = seed;
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, 1, s, nullptr, nullptr);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? r->stats.mean_rgb.y : 0;
}

TEST(MeshLightTest, AnEmittingPlaneLightsLikeTheSameQuadLight) {
  ResourceManager resources;
  // A 1 x 1 emitting plane at y = 2 facing down (the plane's normal is +y; turned over).
  absl::StatusOr<Scene> mesh = ParseScene(
      Room(R"(, {"name": "panel", "primitive": {"type": "plane", "size": 1}, "material": "lamp",
               "transform": {"translate": [0, 2, 0], "rotate": {"axis": [1, 0, 0], "degrees": 180}}})",
           ""),
      "mesh.json", ".", resources);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->lights.size(), 1u);
  EXPECT_EQ(mesh->lights[0].type, LightType::kMesh);
  // The same square as a quad light facing down: edge_u x edge_v = x x z = -y.
  absl::StatusOr<Scene> quad =
      ParseScene(Room("", R"({"type": "quad", "corner": [-0.5, 2, -0.5], "edge_u": [1, 0, 0],
                   "edge_v": [0, 0, 1], "radiance": [4, 3.5, 3]})"),
                 "quad.json", ".", resources);
  ASSERT_TRUE(quad.ok()) << quad.status();
  const double with_quad = MeanGreen(*quad, LightSampling::kMultipleImportance, 1);
  const double with_mesh = MeanGreen(*mesh, LightSampling::kMultipleImportance, 2);
  // Both light the room alike (the panel is seen only from above, where it is dark: black
  // base colour, no emission from its back).
  EXPECT_NEAR(with_mesh, with_quad, 0.03 * with_quad);
  const double nee = MeanGreen(*mesh, LightSampling::kLightOnly, 3);
  const double bsdf = MeanGreen(*mesh, LightSampling::kBsdfOnly, 4);
  EXPECT_NEAR(nee, with_mesh, 0.03 * with_mesh);
  EXPECT_NEAR(bsdf, with_mesh, 0.05 * with_mesh);
}

TEST(MeshLightTest, EmittersThatDeformOrBlurAreRefused) {
  ResourceManager resources;
  absl::Status deform =
      ParseScene(Room(R"(, {"name": "panel", "primitive": {"type": "sphere"}, "material": "lamp",
                        "deform": {"type": "wave", "amplitude": 0.1}})",
                      ""),
                 "d.json", ".", resources)
          .status();
  EXPECT_TRUE(absl::IsInvalidArgument(deform)) << deform;
  EXPECT_THAT(std::string(deform.message()), HasSubstr("objects[2]"));
  std::string blurred = Room(R"(, {"name": "panel", "primitive": {"type": "sphere"},
                     "material": "lamp", "keyframes": [{"frame": 1, "translate": [0, 1, 0]},
                                                      {"frame": 2, "translate": [1, 1, 0]}]})",
                             "");
  blurred.replace(blurred.find("\"fov_y\": 50"), 11, "\"fov_y\": 50, \"shutter\": [0, 0.5]");
  absl::Status blur = ParseScene(blurred, "b.json", ".", resources).status();
  EXPECT_TRUE(absl::IsInvalidArgument(blur)) << blur;
  EXPECT_THAT(std::string(blur.message()), HasSubstr("shutter"));
}

}  // namespace
}  // namespace rendernode::renderer
