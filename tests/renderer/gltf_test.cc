// glTF 2.0 import: hierarchy, animation, materials as shade trees, lights, cameras, embedded
// data, and errors that name the file.
#include <tiny_gltf.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <OpenImageIO/imageio.h>
#include <absl/strings/escaping.h>
#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "renderer/frame/renderer.h"
#include "renderer/io/gltf_import.h"
#include "renderer/io/scene_loader.h"
#include "renderer/shade/shade_material.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

const std::string kCourtyard = std::string(RENDERNODE_SOURCE_DIR) + "/scenes/gltf/courtyard.gltf";

class GltfTest : public ::testing::Test {
 protected:
  absl::StatusOr<GltfImport> Import(const std::string& file, GltfImportOptions options = {}) {
    if (options.name.empty()) {
      options.name = "c";
    }
    return ImportGltf(file, options, resources_);
  }
  // A one-triangle glTF with its buffer as a data URI; `patch` edits the JSON text.
  std::string Triangle(const std::string& extra_top = "",
                       int index_beyond = 0,
                       int accessor_count = 3) {
    const float p[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const uint16_t idx[3] = {0, 1, static_cast<uint16_t>(2 + index_beyond)};
    std::string bytes(reinterpret_cast<const char*>(p), sizeof p);
    bytes.append(reinterpret_cast<const char*>(idx), sizeof idx);
    return absl::StrCat(R"({"asset": {"version": "2.0"}, )", extra_top,
                        R"("scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
      "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
      "accessors": [{"bufferView": 0, "componentType": 5126, "count": )",
                        accessor_count, R"(, "type": "VEC3"},
                    {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
      "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                      {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
      "buffers": [{"byteLength": 42, "uri": "data:application/octet-stream;base64,)",
                        absl::Base64Escape(bytes), R"("}]})");
  }
  testing::TempDir dir_;
  ResourceManager resources_{dir_.File("cache")};
};

Vec3 PositionAt(const GltfImport& g, const std::string& name, float frame) {
  for (const auto& p : g.parts) {
    if (p.name == name) {
      return InterpolateRigid(p.keys, frame).Point(Vec3(0, 0, 0));
    }
  }
  ADD_FAILURE() << "no part " << name;
  return Vec3(0);
}

TEST_F(GltfTest, ImportsHierarchyMaterialsLightsCameraAndAnimation) {
  absl::StatusOr<GltfImport> g = Import(kCourtyard);
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_TRUE(g->warnings.empty()) << g->warnings[0];
  ASSERT_EQ(g->parts.size(), 5u);
  EXPECT_EQ(g->materials.size(), 5u);
  // The orb is a child of the turntable (at y 0.5): world (0.45, 0.9, 0) at time 0; the
  // turntable turns 180 degrees in one second (24 frames).
  const Vec3 start = PositionAt(*g, "c/orb", 1);
  EXPECT_NEAR(start.x, 0.45f, 1e-5);
  EXPECT_NEAR(start.y, 0.9f, 1e-5);
  const Vec3 half = PositionAt(*g, "c/orb", 25);
  EXPECT_NEAR(half.x, -0.45f, 1e-3);
  EXPECT_NEAR(half.y, 0.9f, 1e-5);
  EXPECT_NEAR(g->last_frame, 49, 1e-4);
  // The static pedestal has one key.
  for (const auto& p : g->parts) {
    if (p.name == "c/pedestal") {
      EXPECT_EQ(p.keys.size(), 1u);
    }
  }
  // Materials are shade trees with the glTF factors; the glass transmits, the lamp emits.
  auto material = [&](const std::string& name) -> const Material& {
    for (const Material& m : g->materials) {
      if (m.name == name) {
        return m;
      }
    }
    ADD_FAILURE() << name;
    return g->materials[0];
  };
  std::array<float, 3> v;
  ASSERT_NE(material("c/glass").shader, nullptr);
  ASSERT_TRUE(material("c/glass").shader->program().ConstantOutput(ShadeOutput::kTransmission, &v));
  EXPECT_EQ(v[0], 1);
  EXPECT_NEAR(material("c/lamp").emission.x, 6.0f, 1e-5);  // factor x emissive strength
  EXPECT_NEAR(material("c/lamp").emission.y, 3.6f, 1e-5);
  EXPECT_EQ(material("c/tiles").shader->textures().size(), 1u);
  EXPECT_EQ(material("c/stone").shader->textures().size(), 1u);  // metallic-roughness
  EXPECT_EQ(material("c/gold").type, MaterialType::kConductor);
  // KHR_lights_punctual: a sun (lux / 683 = W/m^2) and a spot.
  ASSERT_EQ(g->lights.size(), 2u);
  EXPECT_EQ(g->lights[0].type, LightType::kDirectional);
  EXPECT_NEAR(g->lights[0].radiance.x, 1500.0f / 683, 1e-4);
  EXPECT_LT(g->lights[0].direction.y, -0.5f);  // shining down
  EXPECT_EQ(g->lights[1].type, LightType::kPoint);
  EXPECT_GT(g->lights[1].cos_cone_outer, 0.85f);
  // The camera looks from (0, 2.2, 5.5) at (0, 0.6, 0).
  ASSERT_EQ(g->cameras.size(), 1u);
  const CameraKey& c = g->cameras[0].second.front();
  EXPECT_NEAR(c.position.z, 5.5f, 1e-5);
  const Vec3 forward = Normalize(c.look_at - c.position);
  const Vec3 expected = Normalize(Vec3(0, 0.6f, 0) - c.position);
  EXPECT_GT(Dot(forward, expected), 0.9999f);
  EXPECT_NEAR(c.fov_y_degrees, 0.62 * 180 / 3.14159265, 1e-3);
}

TEST_F(GltfTest, ABinaryFileWithEmbeddedImagesImportsTheSame) {
  tinygltf::TinyGLTF io;
  tinygltf::Model model;
  std::string err, warn;
  ASSERT_TRUE(io.LoadASCIIFromFile(&model, &err, &warn, kCourtyard)) << err;
  const std::string glb = dir_.File("courtyard.glb");
  ASSERT_TRUE(io.WriteGltfSceneToFile(&model, glb, /*embedImages=*/true, /*embedBuffers=*/true,
                                      /*prettyPrint=*/false, /*writeBinary=*/true));
  absl::StatusOr<GltfImport> g = Import(glb);
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->parts.size(), 5u);
  EXPECT_EQ(g->lights.size(), 2u);
  // Embedded images were written once to the cache and loaded from there.
  int images = 0;
  for (const auto& e : fs::directory_iterator(fs::path(dir_.File("cache")) / "gltf-images")) {
    images += e.path().extension() == ".png";
  }
  EXPECT_EQ(images, 2);
  const Vec3 half = PositionAt(*g, "c/orb", 25);
  EXPECT_NEAR(half.x, -0.45f, 1e-3);
}

TEST_F(GltfTest, ErrorsNameTheFile) {
  auto error = [&](const std::string& text) {
    const std::string file = dir_.Write("bad.gltf", text);
    absl::StatusOr<GltfImport> g = Import(file);
    EXPECT_FALSE(g.ok()) << text;
    EXPECT_THAT(std::string(g.status().message()), HasSubstr(file));
    return std::string(g.status().message());
  };
  ASSERT_TRUE(Import(dir_.Write("ok.gltf", Triangle())).ok());
  EXPECT_THAT(error("{ not json"), HasSubstr("not a valid glTF 2.0 file"));
  EXPECT_THAT(error(Triangle(R"("extensionsRequired": ["KHR_draco_mesh_compression"],
                                 "extensionsUsed": ["KHR_draco_mesh_compression"], )")),
              HasSubstr("requires the extension KHR_draco_mesh_compression"));
  EXPECT_THAT(error(Triangle("", 5)), HasSubstr("index 7 is beyond its 3 vertices"));
  EXPECT_THAT(error(Triangle("", 0, 4)), HasSubstr("reads past its buffer"));
  // A missing external buffer.
  std::string missing = Triangle();
  missing.replace(missing.find("data:"), missing.find("\"}]}") - missing.find("data:"), "nope.bin");
  EXPECT_THAT(error(missing), HasSubstr("nope.bin"));
}

TEST_F(GltfTest, AnEndlessAnimationIsRefusedNotSampledForever) {
  // Found by fuzzing: key times up to 1e9 s made the importer sample 2.4e10 frames.
  const float keys[8] = {0, 1e9f, 0, 0, 0, 1, 0, 0};  // times, then two translations
  const std::string bytes(reinterpret_cast<const char*>(keys), sizeof keys);
  nlohmann::json doc = nlohmann::json::parse(Triangle());
  doc["buffers"].push_back(
      {{"byteLength", 32},
       {"uri", "data:application/octet-stream;base64," + absl::Base64Escape(bytes)}});
  doc["bufferViews"].push_back({{"buffer", 1}, {"byteOffset", 0}, {"byteLength", 8}});
  doc["bufferViews"].push_back({{"buffer", 1}, {"byteOffset", 8}, {"byteLength", 24}});
  doc["accessors"].push_back(
      {{"bufferView", 2}, {"componentType", 5126}, {"count", 2}, {"type", "SCALAR"}});
  doc["accessors"].push_back(
      {{"bufferView", 3}, {"componentType", 5126}, {"count", 2}, {"type", "VEC3"}});
  doc["animations"] = {
      {{"samplers", {{{"input", 2}, {"output", 3}}}},
       {"channels", {{{"sampler", 0}, {"target", {{"node", 0}, {"path", "translation"}}}}}}}};
  const std::string text = doc.dump();
  absl::StatusOr<GltfImport> g = Import(dir_.Write("endless.gltf", text));
  ASSERT_FALSE(g.ok());
  EXPECT_THAT(std::string(g.status().message()),
              HasSubstr("the animation lasts 1e+09 s: more than 1e+06 frames"));
}

// A 2 x 2 m floor quad (uv 0..1, normal +y) whose material may have a normal map, lit by a
// 683 lux (1 W/m^2) sun straight down and seen from above.
std::string Floor(const std::string& normal_map,
                  std::vector<double> sun = {-0.7071068, 0, 0, 0.7071068}) {
  const float p[12] = {-1, 0, -1, 1, 0, -1, 1, 0, 1, -1, 0, 1};
  const float n[12] = {0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1, 0};
  const float t[8] = {0, 0, 1, 0, 1, 1, 0, 1};
  const uint16_t idx[6] = {0, 2, 1, 0, 3, 2};
  std::string bytes;
  for (const auto& [ptr, size] : std::vector<std::pair<const void*, size_t>>{
           {p, sizeof p}, {n, sizeof n}, {t, sizeof t}, {idx, sizeof idx}}) {
    bytes.append(static_cast<const char*>(ptr), size);
  }
  nlohmann::json material = {
      {"pbrMetallicRoughness", {{"baseColorFactor", {0.5, 0.5, 0.5, 1}}, {"metallicFactor", 0}}}};
  nlohmann::json doc = {
      {"asset", {{"version", "2.0"}}},
      {"extensionsUsed", {"KHR_lights_punctual"}},
      {"scenes", {{{"nodes", {0, 1, 2}}}}},
      {"nodes",
       {{{"mesh", 0}},
        {{"camera", 0}, {"translation", {0, 3, 0}}, {"rotation", {-0.7071068, 0, 0, 0.7071068}}},
        {{"rotation", sun}, {"extensions", {{"KHR_lights_punctual", {{"light", 0}}}}}}}},
      {"cameras", {{{"type", "perspective"}, {"perspective", {{"yfov", 0.3}, {"znear", 0.1}}}}}},
      {"extensions",
       {{"KHR_lights_punctual", {{"lights", {{{"type", "directional"}, {"intensity", 683}}}}}}}},
      {"meshes",
       {{{"primitives",
          {{{"attributes", {{"POSITION", 0}, {"NORMAL", 1}, {"TEXCOORD_0", 2}}},
            {"indices", 3},
            {"material", 0}}}}}}},
      {"materials", {material}},
      {"accessors",
       {{{"bufferView", 0}, {"componentType", 5126}, {"count", 4}, {"type", "VEC3"}},
        {{"bufferView", 1}, {"componentType", 5126}, {"count", 4}, {"type", "VEC3"}},
        {{"bufferView", 2}, {"componentType", 5126}, {"count", 4}, {"type", "VEC2"}},
        {{"bufferView", 3}, {"componentType", 5123}, {"count", 6}, {"type", "SCALAR"}}}},
      {"bufferViews",
       {{{"buffer", 0}, {"byteOffset", 0}, {"byteLength", 48}},
        {{"buffer", 0}, {"byteOffset", 48}, {"byteLength", 48}},
        {{"buffer", 0}, {"byteOffset", 96}, {"byteLength", 32}},
        {{"buffer", 0}, {"byteOffset", 128}, {"byteLength", 12}}}},
      {"buffers",
       {{{"byteLength", bytes.size()},
         {"uri", "data:application/octet-stream;base64," + absl::Base64Escape(bytes)}}}}};
  if (!normal_map.empty()) {
    doc["materials"][0]["normalTexture"] = {{"index", 0}};
    doc["textures"] = {{{"source", 0}}};
    doc["images"] = {{{"uri", normal_map}}};
  }
  return doc.dump();
}

TEST_F(GltfTest, NormalMapsTiltTheShadingNormalInTheTangentFrame) {
  // A constant tangent-space normal (0.6, 0, 0.8): tilted toward +u.
  const std::string map = dir_.File("tilt.exr");
  {
    std::vector<float> texels(4 * 4 * 3);
    for (size_t i = 0; i < 16; ++i) {
      texels[3 * i] = 0.8f;  // (n + 1) / 2
      texels[3 * i + 1] = 0.5f;
      texels[3 * i + 2] = 0.9f;
    }
    auto out = OIIO::ImageOutput::create(map);
    ASSERT_TRUE(out && out->open(map, OIIO::ImageSpec(4, 4, 3, OIIO::TypeDesc::FLOAT)));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, texels.data()));
    out->close();
  }
  absl::StatusOr<GltfImport> g = Import(dir_.Write("mapped.gltf", Floor("tilt.exr")));
  ASSERT_TRUE(g.ok()) << g.status();
  ASSERT_TRUE(g->warnings.empty()) << g->warnings[0];
  const ShadeMaterial& m = *g->materials[0].shader;
  ShadeInputs in;
  in.normal = Vec3(0, 1, 0);
  in.tangent = Vec3(1, 0, 0);
  in.bitangent = Vec3(0, 0, -1);
  ShadeOutputs out;
  m.Eval(in, &out);
  EXPECT_NEAR(out.normal.x, 0.6f, 2e-3);  // half-float texels
  EXPECT_NEAR(out.normal.y, 0.8f, 2e-3);
  EXPECT_NEAR(out.normal.z, 0.0f, 2e-3);
  // Rendered: under a sun straight down the floor is cos = 0.8 as bright as without the map.
  auto mean = [&](const std::string& file) {
    absl::StatusOr<Scene> s = LoadScene(file, resources_);
    EXPECT_TRUE(s.ok()) << s.status();
    RenderSettings settings;
    settings.width = settings.height = 16;
    settings.samples_per_pixel = 4;
    settings.max_depth = 1;
    Renderer renderer(RendererOptions{2});
    absl::StatusOr<FrameResult> r = renderer.RenderFrame(*s, 1, settings, nullptr, nullptr);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? r->stats.mean_rgb.y : 0.0f;
  };
  const float flat = mean(dir_.Write("flat.gltf", Floor("")));
  const float tilted = mean(dir_.File("mapped.gltf"));
  EXPECT_NEAR(flat, 0.5f / kPi, 0.01f);  // albedo / pi x 1 W/m^2
  EXPECT_NEAR(tilted / flat, 0.8f, 0.01f);
  // A sun 45 degrees from +x: the map tilts the floor toward it (cos 0.99 against 0.707), so
  // the tangent frame follows u across the surface.
  const std::vector<double> from_x = {-0.65328, 0.27060, -0.27060, 0.65328};
  const float flat45 = mean(dir_.Write("flat45.gltf", Floor("", from_x)));
  const float toward = mean(dir_.Write("mapped45.gltf", Floor("tilt.exr", from_x)));
  EXPECT_NEAR(flat45 / flat, 0.7071f, 0.01f);
  EXPECT_NEAR(toward / flat45, (0.6f + 0.8f) * 0.7071f / 0.7071f, 0.02f);
}

TEST_F(GltfTest, TheResolverDecidesWhichExternalFilesAreRead) {
  GltfImportOptions options;
  options.resolve = [](const std::string& path) -> absl::StatusOr<std::string> {
    return absl::PermissionDeniedError(absl::StrCat(path, " is outside the allowed roots"));
  };
  absl::StatusOr<GltfImport> g = Import(kCourtyard, options);
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(g.status().message()), HasSubstr("courtyard.bin is outside"));
}

TEST_F(GltfTest, AGltfFileIsAScene) {
  absl::StatusOr<Scene> s = LoadScene(kCourtyard, resources_);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->objects.size(), 5u);
  EXPECT_EQ(s->settings.frame_end, 49);  // the animation's length
  EXPECT_NEAR(s->camera.keys.front().position.y, 2.2f, 1e-5);
  // The lamp's constant emission made it a mesh light; the file's lights are there.
  int mesh_lights = 0;
  for (const Light& l : s->lights) {
    mesh_lights += l.type == LightType::kMesh;
  }
  EXPECT_EQ(mesh_lights, 1);
  EXPECT_EQ(s->lights.size(), 3u);
  // A bare triangle: framed from the front, lit by a default sky, both said.
  absl::StatusOr<Scene> bare = LoadScene(dir_.Write("tri.gltf", Triangle()), resources_);
  ASSERT_TRUE(bare.ok()) << bare.status();
  ASSERT_EQ(bare->lights.size(), 1u);
  EXPECT_EQ(bare->lights[0].type, LightType::kEnvironment);
  ASSERT_EQ(bare->warnings.size(), 2u);
  EXPECT_THAT(bare->warnings[0], HasSubstr("has no camera"));
  EXPECT_THAT(bare->warnings[1], HasSubstr("no lights"));
  const Vec3 look = bare->camera.keys[0].look_at;
  EXPECT_NEAR(look.x, 0.5f, 1e-5);
  EXPECT_NEAR(look.y, 0.5f, 1e-5);
}

TEST_F(GltfTest, ASceneFileImportsAGltfAndNamesItsErrors) {
  const std::string scene =
      absl::StrCat(R"({"camera": {"gltf": ")", kCourtyard, R"(", "camera": "nope"},
      "materials": [], "objects": [{"name": "c", "gltf": ")",
                   kCourtyard, R"("}]})");
  absl::StatusOr<Scene> s = ParseScene(scene, "scene.json", ".", resources_);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()),
              HasSubstr("scene.json: camera.camera: no camera \"nope\""));
  const std::string with_material = absl::StrCat(R"({"camera": {"gltf": ")", kCourtyard, R"("},
      "materials": [{"name": "m", "type": "diffuse"}],
      "objects": [{"name": "c", "gltf": ")",
                                                 kCourtyard, R"(", "material": "m"}]})");
  s = ParseScene(with_material, "scene.json", ".", resources_);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("objects[0].material: not with gltf"));
}

}  // namespace
}  // namespace rendernode::renderer
