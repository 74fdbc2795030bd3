// Output files (EXR beauty, PNG, AOV channels) and the AOVs' meaning, velocity included.
#include <cmath>
#include <filesystem>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/image_io.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

// A box moving +0.5 along x per frame in front of a static camera (and a static floor).
constexpr const char* kMovingBox = R"({
  "render": {"frames": [1, 3]},
  "camera": {"position": [0, 0, 10], "look_at": [0, 0, 0], "fov_y": 30},
  "materials": [{"name": "m", "type": "diffuse", "base_color": [0.2, 0.4, 0.6]}],
  "objects": [
    {"name": "wall", "primitive": {"type": "plane", "size": 50}, "material": "m",
     "transform": {"translate": [0, 0, -5], "rotate": {"axis": [1, 0, 0], "degrees": 90}}},
    {"name": "box", "primitive": {"type": "box", "size": 1}, "material": "m",
     "keyframes": [{"frame": 1, "translate": [0, 0, 0]}, {"frame": 3, "translate": [1, 0, 0]}]}
  ],
  "lights": [{"type": "environment", "radiance": [1, 1, 1]}]
})";

TEST(OutputsTest, AovsDescribeThePixelCentreHit) {
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(kMovingBox, "moving.json", ".", resources);
  ASSERT_TRUE(scene.ok()) << scene.status();
  RenderSettings s = scene->settings;
  s.width = s.height = 65;
  s.samples_per_pixel = 2;
  Renderer renderer;
  absl::StatusOr<FrameResult> frame2 = renderer.RenderFrame(*scene, 2, s, nullptr, nullptr);
  ASSERT_TRUE(frame2.ok()) << frame2.status();
  const FrameImages& img = frame2->images;
  // At frame 2 the box is at x = 0.5; find its front face's centre pixel.
  const float tan_half = std::tan(15 * kPi / 180);
  const float pixels_per_unit_at_front = 65 / (2 * 9.5f * tan_half);  // front face at z = 0.5
  const int cx = static_cast<int>(32.5f + 0.5f * pixels_per_unit_at_front);
  const size_t box = static_cast<size_t>(32 * 65 + cx);
  EXPECT_EQ(img.object_id[box], 2u);
  EXPECT_NEAR(img.depth[box], 9.5f, 0.01f);
  EXPECT_NEAR(img.normal[box].z, 1, 1e-4f);
  EXPECT_NEAR(img.albedo[box].y, 0.4f, 1e-6f);
  // Screen-space motion since frame 1: the box moved 0.5 units right, the image x grows right.
  EXPECT_NEAR(img.velocity[box][0], 0.5f * pixels_per_unit_at_front, 0.05f);
  EXPECT_NEAR(img.velocity[box][1], 0, 1e-3f);
  // The wall is static.
  const size_t wall = static_cast<size_t>(3 * 65 + 3);
  EXPECT_EQ(img.object_id[wall], 1u);
  EXPECT_NEAR(img.velocity[wall][0], 0, 1e-3f);
  EXPECT_NEAR(img.depth[wall], 15, 0.5f);
}

TEST(OutputsTest, WritesDecodableExrPngAndAovChannels) {
  testing::TempDir dir;
  ResourceManager resources;
  absl::StatusOr<Scene> scene = ParseScene(kMovingBox, "moving.json", ".", resources);
  ASSERT_TRUE(scene.ok());
  RenderSettings s = scene->settings;
  s.width = 20;
  s.height = 10;
  s.samples_per_pixel = 2;
  Renderer renderer;
  absl::StatusOr<FrameResult> frame = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
  ASSERT_TRUE(frame.ok());
  const FrameOutputPaths paths = OutputPathsFor(dir.File("out/nested"), "shot", 7);
  EXPECT_EQ(std::filesystem::path(paths.beauty_exr).filename(), "shot.0007.exr");
  ASSERT_TRUE(WriteFrameOutputs(frame->images, paths).ok());

  absl::StatusOr<DecodedImage> exr = ReadImage(paths.beauty_exr);
  ASSERT_TRUE(exr.ok()) << exr.status();
  EXPECT_EQ(exr->width, 20);
  EXPECT_EQ(exr->height, 10);
  ASSERT_EQ(exr->channel_names.size(), 4u);
  EXPECT_FLOAT_EQ(exr->pixels[4 * 13], frame->images.beauty[13].x);  // float, lossless

  absl::StatusOr<DecodedImage> png = ReadImage(paths.beauty_png);
  ASSERT_TRUE(png.ok());
  EXPECT_NEAR(png->pixels[3 * 13], LinearToSrgb(frame->images.beauty[13].x), 1.0f / 255);

  absl::StatusOr<DecodedImage> aov = ReadImage(paths.aov_exr);
  ASSERT_TRUE(aov.ok());
  const std::vector<std::string> expected = {"Z",          "N.x",        "N.y",      "N.z",
                                             "albedo.R",   "albedo.G",   "albedo.B", "id",
                                             "velocity.x", "velocity.y", "technique"};
  // OpenEXR keeps channels sorted by name, so look them up by name.
  EXPECT_THAT(aov->channel_names, ::testing::UnorderedElementsAreArray(expected));
  const auto channel = [&](const std::string& name) {
    const auto it = std::find(aov->channel_names.begin(), aov->channel_names.end(), name);
    return static_cast<size_t>(it - aov->channel_names.begin());
  };
  const size_t n = aov->channel_names.size();
  const size_t pixel = 5 * 20 + 10;
  EXPECT_FLOAT_EQ(aov->pixels[pixel * n + channel("Z")], frame->images.depth[pixel]);
  EXPECT_FLOAT_EQ(aov->pixels[pixel * n + channel("id")],
                  static_cast<float>(frame->images.object_id[pixel]));
  EXPECT_FLOAT_EQ(aov->pixels[pixel * n + channel("N.z")], frame->images.normal[pixel].z);
  EXPECT_FLOAT_EQ(aov->pixels[pixel * n + channel("technique")], 0);  // "path", the only one
  EXPECT_EQ(frame->images.technique_names, std::vector<std::string>{"path"});
  // No temporary files are left behind.
  int files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir.File("out/nested"))) {
    EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos);
    ++files;
  }
  EXPECT_EQ(files, 3);
}

TEST(OutputsTest, UnwritableOutputIsAnError) {
  FrameImages images;
  images.width = images.height = 1;
  images.beauty = {Vec3(1)};
  images.depth = {1};
  images.normal = images.albedo = {Vec3(0)};
  images.object_id = {0};
  images.velocity = {{0, 0}};
  const absl::Status s = WriteFrameOutputs(images, OutputPathsFor("/proc/rendernode-no", "x", 1));
  EXPECT_FALSE(s.ok());
  EXPECT_TRUE(absl::IsUnavailable(s)) << s;
}

TEST(OutputsTest, SrgbTransferFunction) {
  EXPECT_FLOAT_EQ(LinearToSrgb(0), 0);
  EXPECT_FLOAT_EQ(LinearToSrgb(1), 1);
  EXPECT_FLOAT_EQ(LinearToSrgb(5), 1);
  EXPECT_NEAR(LinearToSrgb(0.18f), 0.4613f, 1e-3f);
}

}  // namespace
}  // namespace rendernode::renderer
