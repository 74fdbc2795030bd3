// Hostile scene input, one regression per way it once crashed, hung or leaked: deep JSON,
// out-of-range and non-finite OBJ data, MTL files outside the allowed directory, images whose
// headers claim more memory than the job has, and files that are not files.
#include <zlib.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <string>

#include <absl/strings/str_cat.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/stat.h>

#include "common/json_text.h"
#include "renderer/io/file_gate.h"
#include "renderer/io/gltf_import.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

// A gate that allows only files under `root` (as the daemon's confinement does).
FileGate Inside(const std::string& root, int64_t budget = 0) {
  const std::string prefix = fs::canonical(root).string() + "/";
  return FileGate(
      [prefix](const std::string& path) {
        return fs::weakly_canonical(path).string().rfind(prefix, 0) == 0
                   ? absl::OkStatus()
                   : absl::PermissionDeniedError(absl::StrCat(path, " is outside the root"));
      },
      budget);
}

std::string SceneWithMesh(const std::string& mesh) {
  return absl::StrCat(R"({"camera": {"position": [0, 0, 3], "look_at": [0, 0, 0], "fov_y": 40},
    "materials": [{"name": "m", "type": "diffuse"}],
    "objects": [{"name": "o", "mesh": ")",
                      mesh, R"(", "material": "m"}]})");
}

class HostileInputTest : public ::testing::Test {
 protected:
  absl::Status LoadMesh(const std::string& obj_text) {
    dir_.Write("root/mesh.obj", obj_text);
    const std::string scene = dir_.Write("root/scene.json", SceneWithMesh("mesh.obj"));
    return LoadScene(scene, resources_, Inside(dir_.File("root"))).status();
  }

  testing::TempDir dir_;
  ResourceManager resources_{dir_.File("cache")};
};

TEST_F(HostileInputTest, DeeplyNestedJsonIsRefusedWithItsLocation) {
  // ~120 KB nested 60,000 levels deep once overflowed the stack (printing it in an error).
  const std::string deep =
      absl::StrCat(R"({"name": )", std::string(60000, '['), std::string(60000, ']'), "}");
  const std::string scene = dir_.Write("deep.json", deep);
  const absl::Status s = LoadScene(scene, resources_).status();
  EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("deep.json: line 1, column"));
  EXPECT_THAT(std::string(s.message()), HasSubstr("nest more than 128 levels"));
  // Brackets inside strings do not count.
  nlohmann::json parsed;
  EXPECT_TRUE(
      ParseJsonText(absl::StrCat("[\"", std::string(1000, '['), "\"]"), "s.json", &parsed).ok());
  // Nesting at the limit is fine.
  EXPECT_TRUE(ParseJsonText(std::string(kMaxJsonDepth, '[') + std::string(kMaxJsonDepth, ']'),
                            "ok.json", &parsed)
                  .ok());
}

TEST_F(HostileInputTest, ShownValuesAreShortWhateverTheirDepth) {
  nlohmann::json deep = nlohmann::json::array();
  for (int i = 0; i < 100000; ++i) {
    deep = nlohmann::json::array({std::move(deep)});
  }
  const std::string shown = ShowJson(deep);
  EXPECT_LE(shown.size(), 60u);
  EXPECT_THAT(shown, HasSubstr("[...]"));
  EXPECT_EQ(ShowJson(nlohmann::json("a\nb")), "\"a\\nb\"");
  EXPECT_EQ(Snippet("line\n\x01 end", 40), "line\\x0a\\x01 end");
}

TEST_F(HostileInputTest, MalformedJsonQuotesNothingOfTheFile) {
  // A file that is not a scene (say /etc/passwd) must not come back in the error.
  const std::string passwd = dir_.Write("passwd.json", "root:x:0:0:root:/root:/bin/bash\n");
  const absl::Status s = LoadScene(passwd, resources_).status();
  EXPECT_TRUE(absl::IsInvalidArgument(s));
  EXPECT_THAT(std::string(s.message()), HasSubstr("line 1, column"));
  EXPECT_THAT(std::string(s.message()), Not(HasSubstr("last read")));
  EXPECT_THAT(std::string(s.message()), Not(HasSubstr("root")));
}

TEST_F(HostileInputTest, ObjFaceIndicesOutsideTheirArraysAreRefused) {
  const std::string header = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
  for (const char* face : {"f 1 2 999999999", "f 1 2 -7", "f 1/1 2/1 3/5", "f 1//1 2//1 3//9",
                           "f 1/9/1 2/1/1 3/1/1"}) {
    const absl::Status s = LoadMesh(header + face + "\n");
    EXPECT_TRUE(absl::IsInvalidArgument(s)) << face << ": " << s;
    EXPECT_THAT(std::string(s.message()), HasSubstr("mesh.obj")) << face;
  }
  EXPECT_TRUE(LoadMesh(header + "f -3/1/1 -2/1/1 -1/1/1\n").ok());  // relative, in range
}

TEST_F(HostileInputTest, NonFiniteObjGeometryIsRefusedNamingTheElement) {
  absl::Status s = LoadMesh("v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("mesh.obj: v 2"));
  s = LoadMesh("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1e39\nf 1//1 2//1 3//1\n");
  EXPECT_THAT(std::string(s.message()), HasSubstr("vn 1"));
  s = LoadMesh("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 1e39 0\nf 1/1 2/1 3/1\n");
  EXPECT_THAT(std::string(s.message()), HasSubstr("vt 1"));
}

TEST_F(HostileInputTest, HugeFacesAreRefusedBeforeTriangulation) {
  std::string obj;
  std::string face = "f";
  for (int i = 1; i <= 5000; ++i) {
    absl::StrAppend(&obj, "v ", std::cos(i * 1e-3), " ", std::sin(i * 1e-3), " 0\n");
    absl::StrAppend(&face, " ", i);
  }
  const absl::Status s = LoadMesh(obj + face + "\n");
  EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("line 5001: a face of 5000 corners"));
}

TEST_F(HostileInputTest, MtlFilesOutsideTheRootAreNotRead) {
  dir_.Write("outside/secret.mtl", "newmtl topsecret\nKd 0.1 0.2 0.3\nmap_Kd hidden-name.png\n");
  const absl::Status s = LoadMesh(
      "mtllib ../outside/secret.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl topsecret\n"
      "f 1 2 3\n");
  EXPECT_TRUE(absl::IsPermissionDenied(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("mtllib"));
  EXPECT_THAT(std::string(s.message()), Not(HasSubstr("topsecret")));
  EXPECT_THAT(std::string(s.message()), Not(HasSubstr("hidden-name")));
  // Reached through a symlink inside the root: the same.
  fs::create_symlink(dir_.File("outside/secret.mtl"), dir_.File("root/link.mtl"));
  EXPECT_TRUE(
      absl::IsPermissionDenied(LoadMesh("mtllib link.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")));
  // Inside the root it is read.
  dir_.Write("root/fine.mtl", "newmtl red\nKd 1 0 0\n");
  EXPECT_TRUE(LoadMesh("mtllib fine.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl red\nf 1 2 3\n").ok());
}

TEST_F(HostileInputTest, TheGateChecksTheFileItOpenedNotItsName) {
  dir_.Write("outside/secret.txt", "secret");
  dir_.Write("root/plain.txt", "plain");
  fs::create_symlink(dir_.File("outside/secret.txt"), dir_.File("root/link.txt"));
  const FileGate gate = Inside(dir_.File("root"));
  EXPECT_EQ(*gate.Read(dir_.File("root/plain.txt")), "plain");
  EXPECT_TRUE(absl::IsPermissionDenied(gate.Read(dir_.File("root/link.txt")).status()));
  // A FIFO would block the reader forever; a directory is not a file either.
  ASSERT_EQ(mkfifo(dir_.File("root/fifo").c_str(), 0600), 0);
  EXPECT_TRUE(absl::IsInvalidArgument(gate.Read(dir_.File("root/fifo")).status()));
  fs::create_directories(dir_.File("root/sub"));
  EXPECT_TRUE(absl::IsInvalidArgument(gate.Read(dir_.File("root/sub")).status()));
  // Beyond the budget nothing is read.
  dir_.Write("root/big.txt", std::string(4096, 'x'));
  EXPECT_TRUE(absl::IsResourceExhausted(
      Inside(dir_.File("root"), 1024).Read(dir_.File("root/big.txt")).status()));
}

// A PNG of `width` x `height` RGB pixels whose data is a few bytes: most of it missing.
std::string PngClaiming(uint32_t width, uint32_t height) {
  auto chunk = [](const std::string& type, const std::string& data) {
    std::string out(4, '\0');
    const uint32_t n = static_cast<uint32_t>(data.size());
    out = {static_cast<char>(n >> 24), static_cast<char>(n >> 16), static_cast<char>(n >> 8),
           static_cast<char>(n)};
    const std::string body = type + data;
    const uLong crc = crc32(0, reinterpret_cast<const Bytef*>(body.data()), body.size());
    out += body;
    for (int shift = 24; shift >= 0; shift -= 8) {
      out.push_back(static_cast<char>((crc >> shift) & 0xff));
    }
    return out;
  };
  std::string ihdr;
  for (uint32_t v : {width, height}) {
    for (int shift = 24; shift >= 0; shift -= 8) {
      ihdr.push_back(static_cast<char>((v >> shift) & 0xff));
    }
  }
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);
  return std::string("\x89PNG\r\n\x1a\n", 8) + chunk("IHDR", ihdr) +
         chunk("IDAT", std::string("\x78\x9c\x03\x00\x00\x00\x00\x01", 8)) + chunk("IEND", "");
}

TEST_F(HostileInputTest, ImagesLargerThanTheBudgetAreRefusedFromTheirHeader) {
  const std::string png = dir_.Write("root/claims.png", PngClaiming(8000, 8000));
  EXPECT_LT(fs::file_size(png), 200u);
  const absl::Status s =
      resources_.LoadTexture(png, TextureColorSpace::kAuto, Inside(dir_.File("root"), 64 << 20))
          .status();
  EXPECT_TRUE(absl::IsResourceExhausted(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("8000x8000"));
  const std::string absurd = dir_.Write("root/absurd.png", PngClaiming(100000, 100000));
  EXPECT_TRUE(absl::IsInvalidArgument(
      resources_.LoadTexture(absurd, TextureColorSpace::kAuto, FileGate()).status()));
  // A real texture under the same budget loads.
  EXPECT_TRUE(resources_
                  .LoadTexture(testing::SourcePath("scenes/materials/checker.png"),
                               TextureColorSpace::kAuto, FileGate(nullptr, 64 << 20))
                  .ok());
}

TEST_F(HostileInputTest, TexturesAndMeshesCountAgainstOneBudgetPerScene) {
  const FileGate gate(nullptr, 100);
  EXPECT_TRUE(gate.Charge(60, "a.png", "/a.png").ok());
  EXPECT_TRUE(gate.Charge(60, "a.png again", "/a.png").ok());  // one file is charged once
  const FileGate copy = gate;                                  // copies share the count
  EXPECT_TRUE(absl::IsResourceExhausted(copy.Charge(60, "b.png", "/b.png")));
  // A scene of fine spheres: each within the range, together beyond a 64 MiB job.
  std::string objects;
  for (int i = 0; i < 4; ++i) {
    absl::StrAppend(&objects, i ? "," : "", R"({"name": "s)", i,
                    R"(", "material": "m", "primitive": {"type": "sphere", "segments": 1024}})");
  }
  const std::string scene = dir_.Write(
      "root/spheres.json",
      absl::StrCat(R"({"camera": {"position": [0, 0, 3], "look_at": [0, 0, 0], "fov_y": 40},
        "materials": [{"name": "m", "type": "diffuse"}], "objects": [)",
                   objects, "]}"));
  const absl::Status s = LoadScene(scene, resources_, Inside(dir_.File("root"), 64 << 20)).status();
  EXPECT_TRUE(absl::IsResourceExhausted(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("objects[1].primitive.segments"));
  EXPECT_TRUE(LoadScene(scene, resources_).ok());  // the default budget holds them
}

TEST_F(HostileInputTest, GltfWithDeepJsonOrAbsurdAccessorsIsRefused) {
  const std::string deep = dir_.Write(
      "root/deep.gltf", absl::StrCat(R"({"asset": {"version": "2.0"}, "extras": )",
                                     std::string(50000, '['), std::string(50000, ']'), "}"));
  GltfImportOptions options;
  options.gate = Inside(dir_.File("root"));
  absl::Status s = ImportGltf(deep, options, resources_).status();
  EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("nest more than"));
  // An accessor claiming 10^12 elements of a 12-byte buffer.
  const std::string huge = dir_.Write("root/huge.gltf", R"({
    "asset": {"version": "2.0"},
    "buffers": [{"byteLength": 12, "uri": "data:application/octet-stream;base64,AAAAAAAAAAAAAAAA"}],
    "bufferViews": [{"buffer": 0, "byteLength": 12}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1000000000000, "type": "VEC3"}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
    "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}]})");
  s = ImportGltf(huge, options, resources_).status();
  EXPECT_TRUE(absl::IsInvalidArgument(s)) << s;
}

}  // namespace
}  // namespace rendernode::renderer
