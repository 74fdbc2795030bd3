#include "renderer/io/scene_loader.h"

#include <cmath>
#include <set>
#include <string>

#include <OpenImageIO/imageio.h>
#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

using ::testing::HasSubstr;

constexpr const char* kMinimal = R"({
  "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y": 45},
  "materials": [{"name": "m", "type": "diffuse"}],
  "objects": [{"name": "o", "primitive": {"type": "sphere"}, "material": "m"}]
})";

class SceneLoaderTest : public ::testing::Test {
 protected:
  // Writes `json` as scene.json in a temporary directory (with a small OBJ and a texture
  // beside it) and loads it.
  absl::StatusOr<Scene> Load(const std::string& json) {
    const std::string path = dir_.Write("scene.json", json);
    return LoadScene(path, resources_);
  }
  void SetUp() override {
    dir_.Write("tri.obj",
               "o first\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\no second\nv 0 0 1\nv 1 0 1\nv 0 1 "
               "1\nf 4 5 6\n");
    std::filesystem::copy_file(testing::SourcePath("scenes/materials/checker.png"),
                               dir_.File("tex.png"));
  }
  // Expects `json` to fail with `code` and a message containing every fragment.
  void ExpectError(const std::string& json,
                   absl::StatusCode code,
                   std::initializer_list<std::string> fragments) {
    absl::StatusOr<Scene> scene = Load(json);
    ASSERT_FALSE(scene.ok()) << json;
    EXPECT_EQ(scene.status().code(), code) << scene.status();
    for (const std::string& f : fragments) {
      EXPECT_THAT(std::string(scene.status().message()), HasSubstr(f));
    }
  }
  std::string With(const std::string& from, const std::string& to) {
    std::string json = kMinimal;
    const size_t at = json.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return json.replace(at, from.size(), to);
  }

  testing::TempDir dir_;
  ResourceManager resources_;
};

TEST_F(SceneLoaderTest, LoadsTheMinimalSceneWithDefaults) {
  absl::StatusOr<Scene> scene = Load(kMinimal);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->settings.max_depth, 16);
  EXPECT_EQ(scene->settings.filter, PixelFilter::kBox);
  EXPECT_EQ(scene->objects.size(), 1u);
  EXPECT_EQ(scene->objects[0].id, 1u);
  EXPECT_EQ(scene->content_hash.size(), 64u);
}

TEST_F(SceneLoaderTest, BundledScenesLoad) {
  for (const char* name : {"cornell-box", "materials", "animated", "hotspot", "wave", "spectral"}) {
    absl::StatusOr<Scene> scene =
        LoadScene(testing::SourcePath(std::string("scenes/") + name + "/scene.json"), resources_);
    EXPECT_TRUE(scene.ok()) << name << ": " << scene.status();
  }
}

TEST_F(SceneLoaderTest, CornellBoxUsesTheMeasuredData) {
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/cornell-box/scene.json"), resources_);
  ASSERT_TRUE(scene.ok()) << scene.status();
  ASSERT_EQ(scene->lights.size(), 1u);
  const Light& light = scene->lights[0];
  EXPECT_FLOAT_EQ(light.radiance.x, 17);
  EXPECT_FLOAT_EQ(light.radiance.y, 12);
  EXPECT_FLOAT_EQ(light.radiance.z, 4);
  // Emits downward, along the winding normal of the OBJ's light quad.
  EXPECT_LT(Cross(light.edge_u, light.edge_v).y, 0);
  EXPECT_FLOAT_EQ(scene->materials[1].base_color.x, 0.63f);
  EXPECT_FLOAT_EQ(scene->camera.keys[0].fov_y_degrees, 39.3077f);
  EXPECT_EQ(scene->objects.size(), 7u);
}

TEST_F(SceneLoaderTest, EveryElementHasADistinctGuid) {
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/materials/scene.json"), resources_);
  ASSERT_TRUE(scene.ok());
  std::set<std::string> guids = {scene->guid, scene->camera.guid};
  for (const auto& m : scene->materials)
    guids.insert(m.guid);
  for (const auto& o : scene->objects)
    guids.insert(o.guid);
  for (const auto& l : scene->lights)
    guids.insert(l.guid);
  EXPECT_EQ(guids.size(),
            2 + scene->materials.size() + scene->objects.size() + scene->lights.size());
  for (const std::string& g : guids) {
    EXPECT_EQ(g.size(), 36u) << g;
  }
}

TEST_F(SceneLoaderTest, MissingSceneFileIsNotFound) {
  absl::StatusOr<Scene> scene = LoadScene(dir_.File("nope.json"), resources_);
  EXPECT_TRUE(absl::IsNotFound(scene.status()));
  EXPECT_THAT(std::string(scene.status().message()), HasSubstr("nope.json"));
}

TEST_F(SceneLoaderTest, MalformedJsonNamesTheFile) {
  ExpectError("{\"camera\": ", absl::StatusCode::kInvalidArgument,
              {"scene.json", "malformed JSON"});
  // A number beyond double used to throw out of the parser (found by fuzz_scene_parser).
  ExpectError("{\"camera\": {\"fov_y\": 1e999999}}", absl::StatusCode::kInvalidArgument,
              {"scene.json", "malformed JSON", "number overflow"});
}

TEST_F(SceneLoaderTest, UnknownKeysAreNamedWithTheirPath) {
  ExpectError(With("\"materials\"", "\"colour\": 1, \"materials\""),
              absl::StatusCode::kInvalidArgument, {"colour", "unknown key"});
  ExpectError(With("\"type\": \"diffuse\"", "\"type\": \"diffuse\", \"roughnes\": 0.2"),
              absl::StatusCode::kInvalidArgument, {"materials[0].roughnes", "unknown key"});
  ExpectError(With("\"fov_y\": 45", "\"fov_y\": 45, \"fov\": 3"),
              absl::StatusCode::kInvalidArgument, {"camera.fov", "unknown key"});
  ExpectError(With("{\"type\": \"sphere\"}", "{\"type\": \"sphere\", \"radius\": 1, \"segs\": 3}"),
              absl::StatusCode::kInvalidArgument, {"objects[0].primitive.segs"});
}

TEST_F(SceneLoaderTest, DeformationsAreParsedAndCheckedStrictly) {
  const std::string sphere = "\"primitive\": {\"type\": \"sphere\"}";
  absl::StatusOr<Scene> scene = Load(With(
      sphere, sphere + ", \"deform\": {\"type\": \"wave\", \"amplitude\": 0.1, \"period\": 12}"));
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_TRUE(scene->objects[0].deforms());
  EXPECT_FLOAT_EQ(scene->objects[0].deform.period, 12);
  EXPECT_FLOAT_EQ(scene->objects[0].deform.wavelength, 1);  // the default
  ExpectError(With(sphere, sphere + ", \"deform\": {\"type\": \"twist\", \"amplitude\": 1}"),
              absl::StatusCode::kInvalidArgument, {"objects[0].deform.type", "twist"});
  ExpectError(With(sphere, sphere + ", \"deform\": {\"type\": \"wave\"}"),
              absl::StatusCode::kInvalidArgument, {"objects[0].deform.amplitude"});
  ExpectError(With(sphere, sphere + ", \"deform\": {\"type\": \"wave\", \"amplitude\": 1, "
                                    "\"direction\": [0, 0, 0]}"),
              absl::StatusCode::kInvalidArgument, {"objects[0].deform.direction", "zero"});
  ExpectError(With(sphere, sphere + ", \"deform\": {\"type\": \"wave\", \"amplitude\": 1, "
                                    "\"speed\": 2}"),
              absl::StatusCode::kInvalidArgument, {"objects[0].deform.speed", "unknown key"});
}

TEST_F(SceneLoaderTest, AnObjWithoutAMaterialTakesItsMtlMaterials) {
  testing::TempDir dir;
  dir.Write("model.mtl", R"(newmtl red
Kd 0.8 0.1 0.1
newmtl metal
illum 3
Kd 0.1 0.1 0.1
Ks 0.9 0.8 0.6
Ns 200
newmtl glass
illum 7
Ni 1.45
newmtl lamp
Kd 0 0 0
Ke 5 4 3
)");
  std::string obj = "mtllib model.mtl\n";
  const char* groups[] = {"red", "metal", "glass", "lamp"};
  for (int g = 0; g < 4; ++g) {
    const float x = static_cast<float>(g);
    obj += absl::StrCat("v ", x, " 0 0\nv ", x + 1, " 0 0\nv ", x, " 1 0\n");
    obj += absl::StrCat("g part_", groups[g], "\nusemtl ", groups[g], "\nf ", 3 * g + 1, " ",
                        3 * g + 2, " ", 3 * g + 3, "\n");
  }
  dir.Write("model.obj", obj);
  const std::string scene = dir.Write("scene.json", R"({
    "camera": {"position": [2, 0.5, 5], "look_at": [2, 0.5, 0], "fov_y": 40},
    "materials": [],
    "objects": [{"name": "model", "mesh": "model.obj"},
                {"name": "one", "mesh": "model.obj", "shape": "part_red"}]
  })");
  absl::StatusOr<Scene> s = LoadScene(scene, resources_);
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_EQ(s->objects.size(), 5u);  // four shapes, and the one chosen by "shape"
  EXPECT_EQ(s->objects[0].name, "model/part_red");
  EXPECT_EQ(s->objects[4].name, "one");
  auto material = [&](size_t object) -> const Material& {
    return s->materials[static_cast<size_t>(s->objects[object].material)];
  };
  EXPECT_EQ(material(0).type, MaterialType::kDiffuse);
  EXPECT_FLOAT_EQ(material(0).base_color.x, 0.8f);
  EXPECT_EQ(material(1).type, MaterialType::kConductor);
  EXPECT_FLOAT_EQ(material(1).base_color.y, 0.8f);
  EXPECT_NEAR(material(1).roughness, std::pow(2.0 / 202.0, 0.25), 1e-6);
  EXPECT_EQ(material(2).type, MaterialType::kDielectric);
  EXPECT_FLOAT_EQ(material(2).ior, 1.45f);
  EXPECT_FLOAT_EQ(material(3).emission.x, 5);
  EXPECT_EQ(s->objects[4].material, s->objects[0].material);  // one material per MTL entry
  ASSERT_EQ(s->lights.size(), 1u);                            // the lamp shape is a mesh light
  EXPECT_EQ(s->lights[0].type, LightType::kMesh);
  EXPECT_EQ(s->lights[0].object, 3);

  // Without an MTL material the object must name one.
  dir.Write("bare.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const std::string bare = dir.Write("bare.json", R"({
    "camera": {"position": [0, 0, 5], "look_at": [0, 0, 0], "fov_y": 40},
    "materials": [], "objects": [{"name": "b", "mesh": "bare.obj"}]})");
  const absl::Status missing = LoadScene(bare, resources_).status();
  EXPECT_TRUE(absl::IsInvalidArgument(missing)) << missing;
  EXPECT_THAT(std::string(missing.message()), HasSubstr("objects[0].material"));
}

TEST_F(SceneLoaderTest, WrongTypesAndRangesNameFieldAndValue) {
  ExpectError(With("\"fov_y\": 45", "\"fov_y\": \"wide\""), absl::StatusCode::kInvalidArgument,
              {"camera.fov_y", "expected a number", "\"wide\""});
  ExpectError(With("\"fov_y\": 45", "\"fov_y\": 190"), absl::StatusCode::kInvalidArgument,
              {"camera.fov_y", "190"});
  ExpectError(With("\"type\": \"diffuse\"", "\"type\": \"diffuse\", \"base_color\": [1, 2, 0]"),
              absl::StatusCode::kInvalidArgument, {"materials[0].base_color", "2"});
  ExpectError(With("\"type\": \"diffuse\"", "\"type\": \"plastic\""),
              absl::StatusCode::kInvalidArgument, {"materials[0].type", "plastic"});
  ExpectError(With("\"camera\"", "\"render\": {\"spp\": 0}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.spp", "0"});
  ExpectError(With("\"camera\"", "\"render\": {\"resolution\": [0, 10]}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.resolution"});
  ExpectError(With("\"camera\"", "\"render\": {\"frames\": [5, 2]}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.frames"});
  ExpectError(With("\"camera\"", "\"render\": {\"filter\": \"mitchell\"}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.filter", "mitchell"});
  ExpectError(With("\"look_at\": [0, 0, 0]", "\"look_at\": [0, 0, 5]"),
              absl::StatusCode::kInvalidArgument, {"camera.look_at"});
}

TEST_F(SceneLoaderTest, SamplingKeysAreReadAndChecked) {
  absl::StatusOr<Scene> scene =
      Load(With("\"camera\"",
                "\"render\": {\"noise_threshold\": 0.02, \"min_spp\": 24, "
                "\"rr_start_depth\": 5, \"rr_survival_scale\": 2}, \"camera\""));
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_FLOAT_EQ(scene->settings.noise_threshold, 0.02f);
  EXPECT_EQ(scene->settings.min_spp, 24);
  EXPECT_EQ(scene->settings.rr_start_depth, 5);
  EXPECT_FLOAT_EQ(scene->settings.rr_survival_scale, 2.0f);
  ExpectError(With("\"camera\"", "\"render\": {\"noise_threshold\": 1.5}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.noise_threshold", "1.5"});
  ExpectError(With("\"camera\"", "\"render\": {\"min_spp\": -1}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.min_spp", "-1"});
  ExpectError(With("\"camera\"", "\"render\": {\"rr_start_depth\": 0}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.rr_start_depth", "0"});
  ExpectError(With("\"camera\"", "\"render\": {\"rr_survival_scale\": 0.1}, \"camera\""),
              absl::StatusCode::kInvalidArgument, {"render.rr_survival_scale", "0.1"});
}

TEST_F(SceneLoaderTest, MissingFieldsAreNamed) {
  ExpectError(R"({"materials": [], "objects": []})", absl::StatusCode::kInvalidArgument,
              {"camera", "missing"});
  ExpectError(With("\"fov_y\": 45", "\"up\": [0, 1, 0]"), absl::StatusCode::kInvalidArgument,
              {"camera.fov_y", "missing"});
  ExpectError(With("\"material\": \"m\"", "\"material\": \"steel\""),
              absl::StatusCode::kInvalidArgument, {"objects[0].material", "steel"});
  ExpectError(
      With("{\"name\": \"m\", \"type\": \"diffuse\"}",
           "{\"name\": \"m\", \"type\": \"diffuse\"}, {\"name\": \"m\", \"type\": \"diffuse\"}"),
      absl::StatusCode::kInvalidArgument, {"materials[1].name", "duplicate"});
}

TEST_F(SceneLoaderTest, MissingAssetsAreNotFound) {
  ExpectError(With("\"primitive\": {\"type\": \"sphere\"}", "\"mesh\": \"missing.obj\""),
              absl::StatusCode::kNotFound, {"objects[0].mesh", "missing.obj"});
  ExpectError(
      With("\"type\": \"diffuse\"", "\"type\": \"diffuse\", \"base_color_texture\": \"no.png\""),
      absl::StatusCode::kNotFound, {"materials[0].base_color_texture", "no.png"});
  ExpectError(
      With("\"primitive\": {\"type\": \"sphere\"}", "\"mesh\": \"tri.obj\", \"shape\": \"third\""),
      absl::StatusCode::kNotFound, {"objects[0].shape", "third", "first, second"});
}

TEST_F(SceneLoaderTest, CorruptAssetsAreInvalid) {
  dir_.Write("bad.png", "this is not a png");
  ExpectError(
      With("\"type\": \"diffuse\"", "\"type\": \"diffuse\", \"base_color_texture\": \"bad.png\""),
      absl::StatusCode::kInvalidArgument, {"bad.png"});
}

TEST_F(SceneLoaderTest, KeyframesMustIncrease) {
  ExpectError(With("\"material\": \"m\"",
                   "\"material\": \"m\", \"keyframes\": [{\"frame\": 5}, {\"frame\": 3}]"),
              absl::StatusCode::kInvalidArgument, {"objects[0].keyframes[1].frame", "increasing"});
}

TEST_F(SceneLoaderTest, ObjShapesAndTexturesAreLoadedOnce) {
  const std::string json = With(
      "\"objects\": [{\"name\": \"o\", \"primitive\": {\"type\": \"sphere\"}, \"material\": "
      "\"m\"}]",
      R"("objects": [{"name": "a", "mesh": "tri.obj", "shape": "first", "material": "t"},
                                  {"name": "b", "mesh": "tri.obj", "shape": "second", "material": "t"},
                                  {"name": "c", "mesh": "tri.obj", "material": "t"}])");
  const std::string with_texture =
      json.substr(0, json.find("\"materials\": [")) +
      R"("materials": [{"name": "m", "type": "diffuse"}, {"name": "t", "type": "diffuse", "base_color_texture": "tex.png"}],)" +
      json.substr(json.find("\"objects\""));
  absl::StatusOr<Scene> first = Load(with_texture);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_EQ(first->objects[2].mesh->triangles.size(), 2u);  // no shape: all shapes merged
  const int64_t loads = resources_.disk_loads();
  EXPECT_EQ(loads, 2);  // one OBJ, one texture
  absl::StatusOr<Scene> second = Load(with_texture);
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(resources_.disk_loads(), loads);
  EXPECT_EQ(first->objects[0].mesh.get(), second->objects[0].mesh.get());
  EXPECT_EQ(first->materials[1].base_color_texture.get(),
            second->materials[1].base_color_texture.get());
}

TEST_F(SceneLoaderTest, TexturesAreLinearised) {
  // The checker's light squares are 8-bit sRGB 0.9 -> linear ~0.79.
  absl::StatusOr<std::shared_ptr<const Texture>> tex = resources_.LoadTexture(dir_.File("tex.png"));
  ASSERT_TRUE(tex.ok());
  float max_value = 0;
  for (const Vec3& t : (*tex)->texels)
    max_value = std::max(max_value, t.x);
  EXPECT_NEAR(max_value, std::pow((0.9f + 0.055f) / 1.055f, 2.4f), 0.01f);
}

TEST_F(SceneLoaderTest, TexturesLoadFromEveryFormat) {
  // The same 16x8 image (left half red, right half blue) written as EXR (linear float), TGA,
  // JPEG and PNG.
  for (const char* ext : {"exr", "tga", "jpg", "png"}) {
    const std::string path = dir_.File(std::string("two.") + ext);
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out) << ext;
    const bool is_float = std::string(ext) == "exr";
    OIIO::ImageSpec spec(16, 8, 3, is_float ? OIIO::TypeDesc::FLOAT : OIIO::TypeDesc::UINT8);
    std::vector<float> pixels(16 * 8 * 3, 0.0f);
    for (int i = 0; i < 16 * 8; ++i) {
      pixels[3 * i + ((i % 16) < 8 ? 0 : 2)] = 1;
    }
    ASSERT_TRUE(out->open(path, spec));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()));
    ASSERT_TRUE(out->close());
    absl::StatusOr<std::shared_ptr<const Texture>> tex = resources_.LoadTexture(path);
    ASSERT_TRUE(tex.ok()) << ext << ": " << tex.status();
    EXPECT_EQ((*tex)->width, 16);
    EXPECT_EQ((*tex)->height, 8);
    const float tolerance = std::string(ext) == "jpg" ? 0.1f : 1e-3f;  // JPEG is lossy
    const Vec3 red = (*tex)->texels[4 * 16 + 3];
    const Vec3 blue = (*tex)->texels[4 * 16 + 12];
    EXPECT_NEAR(red.x, 1, tolerance) << ext;
    EXPECT_NEAR(red.z, 0, tolerance) << ext;
    EXPECT_NEAR(blue.z, 1, tolerance) << ext;
    EXPECT_NEAR(blue.x, 0, tolerance) << ext;
  }
}

TEST(AnimationTest, RigidKeysInterpolateLinearlyAndBySlerp) {
  std::vector<RigidKey> keys(2);
  keys[0].frame = 1;
  keys[1].frame = 3;
  keys[1].translate = Vec3(4, 0, 0);
  keys[1].rotate = Quat::FromAxisAngle(Vec3(0, 1, 0), kPi / 2);
  const Transform mid = InterpolateRigid(keys, 2);
  // Halfway: translated by 2, rotated 45 degrees about y.
  const Vec3 p = mid.Point(Vec3(1, 0, 0));
  EXPECT_NEAR(p.x, 2 + std::cos(kPi / 4), 1e-5f);
  EXPECT_NEAR(p.z, -std::sin(kPi / 4), 1e-5f);
  // Clamped outside the keyed range.
  EXPECT_NEAR(InterpolateRigid(keys, -5).Point(Vec3(0)).x, 0, 1e-6f);
  EXPECT_NEAR(InterpolateRigid(keys, 10).Point(Vec3(0)).x, 4, 1e-6f);
  // Inverse really inverts.
  const Vec3 back = mid.Inverse().Point(mid.Point(Vec3(0.3f, -2, 7)));
  EXPECT_NEAR(back.x, 0.3f, 1e-4f);
  EXPECT_NEAR(back.y, -2, 1e-4f);
  EXPECT_NEAR(back.z, 7, 1e-4f);
}

TEST_F(SceneLoaderTest, FrameNOfAnAnimatedSceneIsWellDefined) {
  absl::StatusOr<Scene> scene =
      LoadScene(testing::SourcePath("scenes/animated/scene.json"), resources_);
  ASSERT_TRUE(scene.ok()) << scene.status();
  EXPECT_EQ(scene->settings.frame_start, 1);
  EXPECT_EQ(scene->settings.frame_end, 24);
  const CameraPose first = scene->camera.PoseAt(1);
  const CameraPose last = scene->camera.PoseAt(24);
  EXPECT_NEAR(first.position.x, -3, 1e-5f);
  EXPECT_NEAR(last.position.x, 3, 1e-5f);
  const Object& ball = scene->objects[1];
  EXPECT_NEAR(ball.TransformAt(1).Point(Vec3(0)).x, -2, 1e-5f);
  EXPECT_NEAR(ball.TransformAt(24).Point(Vec3(0)).x, 2, 1e-5f);
  EXPECT_NEAR(ball.TransformAt(12.5f).Point(Vec3(0)).x, 0, 1e-5f);
}

}  // namespace
}  // namespace rendernode::renderer
