// Shade-tree materials in the renderer: a graph that drives the built-in inputs renders exactly
// like the built-in material, blends are unbiased, textures are MIP-filtered through the
// TextureSystem, and scene errors name the file and field.
#include "renderer/shade/shade_material.h"

#include <filesystem>

#include <OpenImageIO/imageio.h>
#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "renderer/cost/cost_model.h"
#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"
#include "renderer/scene/mip_texture.h"

namespace rendernode::renderer {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

const std::string kSource = RENDERNODE_SOURCE_DIR;

float MaxDiff(const Vec3& a, const Vec3& b) {
  return std::max({std::abs(a.x - b.x), std::abs(a.y - b.y), std::abs(a.z - b.z)});
}

// A ball on a textured floor under a quad light; MATERIALS gives "floor" and "ball".
std::string Scene2(const std::string& materials) {
  return absl::StrCat(R"({
    "camera": {"position": [0, 1.2, 3.5], "look_at": [0, 0.4, 0], "fov_y": 45},
    "materials": [)",
                      materials, R"(],
    "objects": [{"name": "floor", "primitive": {"type": "plane", "size": 6, "uv_repeat": 3},
                 "material": "floor"},
                {"name": "ball", "primitive": {"type": "sphere", "radius": 0.5},
                 "material": "ball", "transform": {"translate": [0, 0.5, 0]}}],
    "lights": [{"type": "quad", "corner": [-0.5, 2.5, -0.5], "edge_u": [1, 0, 0],
                "edge_v": [0, 0, 1], "radiance": [8, 8, 8]},
               {"type": "environment", "radiance": [0.2, 0.25, 0.3]}]
  })");
}

FrameResult Render(const Scene& scene, int spp = 8) {
  RenderSettings s;
  s.width = 48;
  s.height = 32;
  s.samples_per_pixel = spp;
  s.max_depth = 6;
  s.seed = 5;
  Renderer renderer(RendererOptions{2});
  absl::StatusOr<FrameResult> r = renderer.RenderFrame(scene, 1, s, nullptr, nullptr);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *std::move(r) : FrameResult{};
}

class ShadeMaterialTest : public ::testing::Test {
 protected:
  absl::StatusOr<Scene> Parse(const std::string& text) {
    return ParseScene(text, "scene.json", kSource + "/scenes/materials", resources_);
  }
  ResourceManager resources_{
      (fs::temp_directory_path() / absl::StrCat("shade-material-test-", getpid())).string()};
};

TEST_F(ShadeMaterialTest, AGraphDrivingTheBuiltinInputsRendersTheSameImage) {
  struct Pair {
    const char* builtin;
    const char* graph;
  };
  const Pair pairs[] = {
      // Textured diffuse floor, coloured diffuse ball.
      {R"({"name": "floor", "type": "diffuse", "base_color_texture": "checker.png"},
          {"name": "ball", "type": "diffuse", "base_color": [0.7, 0.3, 0.2]})",
       R"({"name": "floor", "graph": {"nodes": [{"id": "t", "op": "texture", "file": "checker.png"}],
                                       "outputs": {"base_color": "t"}}},
          {"name": "ball", "graph": {"nodes": [], "outputs": {"base_color": [0.7, 0.3, 0.2]}}})"},
      // Rough gold.
      {R"({"name": "floor", "type": "diffuse"},
          {"name": "ball", "type": "conductor", "base_color": [1, 0.78, 0.34], "roughness": 0.4})",
       R"({"name": "floor", "graph": {"nodes": [], "outputs": {"base_color": [0.8, 0.8, 0.8]}}},
          {"name": "ball", "graph": {"nodes": [], "outputs": {"base_color": [1, 0.78, 0.34],
                                     "metallic": 1, "roughness": 0.4}}})"},
      // Frosted glass.
      {R"({"name": "floor", "type": "diffuse"},
          {"name": "ball", "type": "dielectric", "ior": 1.45, "roughness": 0.3})",
       R"({"name": "floor", "graph": {"nodes": [], "outputs": {"base_color": [0.8, 0.8, 0.8]}}},
          {"name": "ball", "graph": {"nodes": [], "outputs": {"base_color": [1, 1, 1],
                                     "transmission": 1, "ior": 1.45, "roughness": 0.3}}})"},
  };
  for (const Pair& p : pairs) {
    absl::StatusOr<Scene> builtin = Parse(Scene2(p.builtin));
    absl::StatusOr<Scene> graph = Parse(Scene2(p.graph));
    ASSERT_TRUE(builtin.ok()) << builtin.status();
    ASSERT_TRUE(graph.ok()) << graph.status();
    ASSERT_NE(graph->materials[1].shader, nullptr);
    const FrameResult a = Render(*builtin);
    const FrameResult b = Render(*graph);
    ASSERT_EQ(a.images.beauty.size(), b.images.beauty.size());
    size_t differing = 0;
    for (size_t i = 0; i < a.images.beauty.size(); ++i) {
      differing += MaxDiff(a.images.beauty[i], b.images.beauty[i]) > 1e-6f;
    }
    EXPECT_EQ(differing, 0u) << p.graph;
    EXPECT_GT(a.stats.mean_rgb.y, 0.01);
  }
}

TEST_F(ShadeMaterialTest, ABlendRendersAsTheMeanOfItsEnds) {
  // metallic = 0.5 is, in expectation, half the diffuse ball plus half the metal ball.
  auto ball = [](const std::string& metallic) {
    // A black floor, so that the image mean is the ball's.
    return absl::StrCat(R"({"name": "floor", "type": "diffuse", "base_color": [0, 0, 0]},
        {"name": "ball", "graph": {"nodes": [], "outputs": {"base_color": [0.9, 0.6, 0.3],
         "roughness": 0.15, "metallic": )",
                        metallic, "}}}");
  };
  auto render = [&](const std::string& metallic) {
    absl::StatusOr<Scene> s = Parse(Scene2(ball(metallic)));
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? Render(*s, 256) : FrameResult{};
  };
  const FrameResult diffuse = render("0"), metal = render("1"), blend = render("0.5");
  const Vec3 expected = (diffuse.stats.mean_rgb + metal.stats.mean_rgb) * 0.5f;
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(blend.stats.mean_rgb[k], expected[k], 0.02 * expected[k]) << k;
  }
  // The ends look different (highlights against a matte ball), so the check can fail.
  double difference = 0;
  for (size_t i = 0; i < diffuse.images.beauty.size(); ++i) {
    difference += MaxDiff(diffuse.images.beauty[i], metal.images.beauty[i]);
  }
  EXPECT_GT(difference / static_cast<double>(diffuse.images.beauty.size()),
            0.1 * diffuse.stats.mean_rgb.y);
}

TEST_F(ShadeMaterialTest, TexturesAreMipFilteredOverTheFootprint) {
  absl::StatusOr<std::shared_ptr<const MipTexture>> t =
      resources_.LoadMipTexture(kSource + "/scenes/materials/checker.png");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_GT((*t)->levels(), 4);
  EXPECT_TRUE(fs::exists((*t)->cache_file()));
  // The finest level resolves the checks; a footprint as wide as the texture gives their mean.
  float lo = 1e9f, hi = -1e9f;
  Vec3 mean(0);
  constexpr int kN = 64;
  for (int i = 0; i < kN; ++i) {
    const float u = (static_cast<float>(i) + 0.5f) / kN;
    const float y = (*t)->Sample(u, 0.37f, 0).y;
    lo = std::min(lo, y);
    hi = std::max(hi, y);
    mean += (*t)->Sample(u, 0.37f, 0) / static_cast<float>(kN);
  }
  EXPECT_GT(hi - lo, 0.3f);
  const Vec3 blurred = (*t)->Sample(0.3f, 0.37f, 1.0f);
  EXPECT_NEAR(blurred.y, mean.y, 0.1f * mean.y);
  EXPECT_LT(std::abs(blurred.y - (*t)->Sample(0.8f, 0.9f, 1.0f).y), 0.02f);
  // 8-bit textures are sRGB: linearised like the built-in path.
  absl::StatusOr<std::shared_ptr<const Texture>> plain =
      resources_.LoadTexture(kSource + "/scenes/materials/checker.png");
  ASSERT_TRUE(plain.ok());
  const Vec3 texel = (*plain)->texels[0];  // top-left texel: u ~ 0, v ~ 1
  const Vec3 fine = (*t)->Sample(0.5f / static_cast<float>((*plain)->width),
                                 1 - 0.5f / static_cast<float>((*plain)->height), 0);
  EXPECT_NEAR(fine.y, texel.y, 2e-3f);  // half-float texels
  // Loaded again: the same texture from the cache.
  EXPECT_EQ(resources_.LoadMipTexture(kSource + "/scenes/materials/checker.png")->get(), t->get());
}

TEST_F(ShadeMaterialTest, EveryTextureFormatGoesThroughTheTextureSystemLinearised) {
  // One mid-grey texel value per format: 8-bit formats are sRGB-encoded (0.5 -> 0.214), float
  // formats linear. Written with OpenImageIO, read back through MIP-mapped lookups.
  struct Format {
    const char* ext;
    bool srgb;
    float tolerance;
  };
  const Format formats[] = {{"png", true, 3e-3f},
                            {"tga", true, 3e-3f},
                            {"jpg", true, 0.02f},
                            {"exr", false, 2e-3f},
                            {"hdr", false, 0.01f}};
  const fs::path dir = fs::temp_directory_path() / absl::StrCat("texture-formats-", getpid());
  fs::create_directories(dir);
  for (const Format& f : formats) {
    const std::string file = (dir / absl::StrCat("grey.", f.ext)).string();
    std::vector<float> texels(8 * 8 * 3, 0.5f);
    auto out = OIIO::ImageOutput::create(file);
    ASSERT_TRUE(out != nullptr) << f.ext;
    const OIIO::TypeDesc type = f.srgb ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::FLOAT;
    ASSERT_TRUE(out->open(file, OIIO::ImageSpec(8, 8, 3, type))) << f.ext;
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::FLOAT, texels.data())) << f.ext;
    out->close();
    absl::StatusOr<std::shared_ptr<const MipTexture>> t = resources_.LoadMipTexture(file);
    ASSERT_TRUE(t.ok()) << f.ext << ": " << t.status();
    const float expected = f.srgb ? 0.2140f : 0.5f;  // sRGB 128/255 decoded, or as stored
    EXPECT_NEAR((*t)->Sample(0.3f, 0.6f, 0).y, expected, f.tolerance) << f.ext;
    EXPECT_NEAR((*t)->Sample(0.3f, 0.6f, 0.5f).y, expected, f.tolerance) << f.ext;
    // Asked to take the texels as data, an 8-bit file is not decoded.
    if (f.srgb) {
      absl::StatusOr<std::shared_ptr<const MipTexture>> data =
          resources_.LoadMipTexture(file, TextureColorSpace::kLinear);
      ASSERT_TRUE(data.ok());
      EXPECT_NEAR((*data)->Sample(0.3f, 0.6f, 0).y, 128.0f / 255, f.tolerance) << f.ext;
    }
  }
  fs::remove_all(dir);
}

TEST_F(ShadeMaterialTest, SceneErrorsNameTheFileAndField) {
  auto error = [&](const std::string& materials) {
    absl::StatusOr<Scene> s = Parse(Scene2(materials));
    EXPECT_FALSE(s.ok());
    return std::string(s.status().message());
  };
  const std::string floor = R"({"name": "floor", "type": "diffuse"}, )";
  EXPECT_THAT(error(floor + R"({"name": "ball", "type": "diffuse", "graph": {}})"),
              HasSubstr("materials[1].type: a material has a type or a graph"));
  EXPECT_THAT(error(floor + R"({"name": "ball", "graph": {"nodes": [
                  {"id": "a", "op": "add", "inputs": {"a": [1, 2], "b": [1, 2, 3]}}],
                  "outputs": {"base_color": "a"}}})"),
              HasSubstr("scene.json: materials[1].graph.nodes[0] (\"a\").inputs.b: type mismatch"));
  EXPECT_THAT(error(floor + R"({"name": "ball", "graph": {"nodes": [
                  {"id": "t", "op": "texture", "file": "missing.png"}],
                  "outputs": {"base_color": "t"}}})"),
              HasSubstr("materials[1].graph.nodes[0] (\"t\").file: asset file not found"));
  EXPECT_THAT(error(floor + R"({"name": "ball", "graph": {"backend": "gpu", "nodes": [],
                  "outputs": {"base_color": 1}}})"),
              HasSubstr("materials[1].graph.backend: expected \"bytecode\" or \"native\""));
}

TEST_F(ShadeMaterialTest, TheCostModelChargesAGraphByItsOpsAndFetches) {
  auto cost = [&](const std::string& nodes, const std::string& color) {
    absl::StatusOr<Scene> s = Parse(Scene2(absl::StrCat(
        R"({"name": "floor", "type": "diffuse"}, {"name": "ball", "graph": {"nodes": [)", nodes,
        R"(], "outputs": {"base_color": )", color, "}}}")));
    EXPECT_TRUE(s.ok()) << s.status();
    RenderSettings settings;
    settings.samples_per_pixel = 4;
    return s.ok() ? BuiltinMaterialCost().Cost(s->materials[1], *s, settings) : 0.0;
  };
  const double constant = cost("", "[0.5, 0.5, 0.5]");
  const double arithmetic = cost(R"({"id": "n", "op": "normal"},
      {"id": "a", "op": "abs", "inputs": {"x": "n"}}, {"id": "s", "op": "sin", "inputs": {"x": "a"}})",
                                 R"("s")");
  const double fetch = cost(R"({"id": "t", "op": "texture", "file": "checker.png"})", R"("t")");
  const double built_in = [&] {
    absl::StatusOr<Scene> s = Parse(Scene2(R"({"name": "floor", "type": "diffuse"},
        {"name": "ball", "type": "diffuse", "base_color": [0.5, 0.5, 0.5]})"));
    RenderSettings settings;
    settings.samples_per_pixel = 4;
    return BuiltinMaterialCost().Cost(s->materials[1], *s, settings);
  }();
  EXPECT_DOUBLE_EQ(constant, built_in);  // a graph folded to constants costs nothing extra
  EXPECT_GT(arithmetic, constant);
  EXPECT_GT(fetch, arithmetic);
}

TEST_F(ShadeMaterialTest, TheNativeBackendRendersLikeTheBytecode) {
  const std::string graph = R"({"name": "floor", "type": "diffuse"},
      {"name": "ball", "graph": {"backend": "BACKEND", "nodes": [
        {"id": "p", "op": "position"}, {"id": "k", "op": "mul", "inputs": {"a": "p", "b": 12}},
        {"id": "s", "op": "sin", "inputs": {"x": "k"}}, {"id": "a", "op": "abs", "inputs": {"x": "s"}}],
        "outputs": {"base_color": "a", "roughness": 0.3}}})";
  auto with = [&](const std::string& backend) {
    std::string s = graph;
    s.replace(s.find("BACKEND"), 7, backend);
    return Parse(Scene2(s));
  };
  absl::StatusOr<Scene> bytecode = with("bytecode");
  absl::StatusOr<Scene> native = with("native");
  ASSERT_TRUE(bytecode.ok() && native.ok());
  EXPECT_EQ(bytecode->materials[1].shader->backend(), ShadeBackend::kBytecode);
  if (native->materials[1].shader->backend() != ShadeBackend::kNative) {
    ASSERT_FALSE(native->warnings.empty());
    GTEST_SKIP() << native->warnings[0];
  }
  const FrameResult a = Render(*bytecode);
  const FrameResult b = Render(*native);
  double worst = 0;
  for (size_t i = 0; i < a.images.beauty.size(); ++i) {
    worst = std::max(worst, static_cast<double>(MaxDiff(a.images.beauty[i], b.images.beauty[i])));
  }
  EXPECT_LT(worst, 1e-4);
}

TEST_F(ShadeMaterialTest, ABrokenCompilerFallsBackToTheBytecodeWithAWarning) {
  const std::string cache =
      (fs::temp_directory_path() / absl::StrCat("shade-fallback-", getpid())).string();
  ResourceManager fresh(cache);
  setenv("RENDERNODE_CXX", "/nonexistent/c++", 1);
  absl::StatusOr<Scene> s = ParseScene(Scene2(R"({"name": "floor", "type": "diffuse"},
                {"name": "ball", "graph": {"backend": "native", "nodes": [{"id": "n", "op": "normal"}],
                 "outputs": {"base_color": "n"}}})"),
                                       "scene.json", ".", fresh);
  unsetenv("RENDERNODE_CXX");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->materials[1].shader->backend(), ShadeBackend::kBytecode);
  ASSERT_EQ(s->warnings.size(), 1u);
  EXPECT_THAT(s->warnings[0], HasSubstr("materials[1].graph: native backend unavailable"));
  fs::remove_all(cache);
}

}  // namespace
}  // namespace rendernode::renderer
