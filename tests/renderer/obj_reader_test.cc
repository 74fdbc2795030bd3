#include "renderer/io/obj_reader.h"

#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <absl/strings/str_cat.h>
#include <gtest/gtest.h>

namespace rendernode::renderer {
namespace {

namespace fs = std::filesystem;

// MTL files by name, from memory.
class MemoryMaterials final : public tinyobj::MaterialReader {
 public:
  explicit MemoryMaterials(std::map<std::string, std::string> files) : files_(std::move(files)) {}
  bool operator()(const std::string& name,
                  std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* ids,
                  std::string* warn,
                  std::string* err) override {
    const auto it = files_.find(name);
    if (it == files_.end()) {
      return false;
    }
    std::istringstream in(it->second);
    tinyobj::LoadMtl(ids, materials, &in, warn, err);
    return true;
  }

 private:
  std::map<std::string, std::string> files_;
};

const std::map<std::string, std::string> kMtl = {
    {"a.mtl", "newmtl red\nKd 1 0 0\nnewmtl green\nKd 0 1 0\n"},
    {"b c.mtl", "newmtl blue\nKd 0 0 1\n"},
};

struct Parsed {
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
};

bool Fast(const std::string& text, Parsed* out) {
  MemoryMaterials mtl(kMtl);
  return ReadObjFast(text, mtl, &out->attrib, &out->shapes, &out->materials);
}

Parsed Tiny(const std::string& text) {
  Parsed out;
  MemoryMaterials mtl(kMtl);
  std::istringstream in(text);
  std::string warn, err;
  EXPECT_TRUE(tinyobj::LoadObj(&out.attrib, &out.shapes, &out.materials, &warn, &err, &in, &mtl,
                               /*triangulate=*/true, /*default_vcols_fallback=*/false))
      << err;
  return out;
}

// Bit for bit: the floats compared as floats (NaN never occurs here), the indices exactly.
void ExpectSame(const Parsed& fast, const Parsed& tiny, const std::string& text) {
  SCOPED_TRACE(text.size() < 2000 ? text : text.substr(0, 2000));
  EXPECT_EQ(fast.attrib.vertices, tiny.attrib.vertices);
  EXPECT_EQ(fast.attrib.normals, tiny.attrib.normals);
  EXPECT_EQ(fast.attrib.texcoords, tiny.attrib.texcoords);
  ASSERT_EQ(fast.shapes.size(), tiny.shapes.size());
  for (size_t s = 0; s < fast.shapes.size(); ++s) {
    const tinyobj::mesh_t& a = fast.shapes[s].mesh;
    const tinyobj::mesh_t& b = tiny.shapes[s].mesh;
    EXPECT_EQ(fast.shapes[s].name, tiny.shapes[s].name) << "shape " << s;
    ASSERT_EQ(a.indices.size(), b.indices.size()) << "shape " << s;
    for (size_t i = 0; i < a.indices.size(); ++i) {
      EXPECT_EQ(a.indices[i].vertex_index, b.indices[i].vertex_index) << s << " " << i;
      EXPECT_EQ(a.indices[i].normal_index, b.indices[i].normal_index) << s << " " << i;
      EXPECT_EQ(a.indices[i].texcoord_index, b.indices[i].texcoord_index) << s << " " << i;
    }
    EXPECT_EQ(a.material_ids, b.material_ids) << "shape " << s;
  }
  ASSERT_EQ(fast.materials.size(), tiny.materials.size());
  for (size_t m = 0; m < fast.materials.size(); ++m) {
    EXPECT_EQ(fast.materials[m].name, tiny.materials[m].name);
  }
}

void ExpectReadAsTinyobjReadsIt(const std::string& text) {
  Parsed fast;
  ASSERT_TRUE(Fast(text, &fast)) << text;
  ExpectSame(fast, Tiny(text), text);
}

TEST(ObjReaderTest, ReadsWhatExportersWriteAsTinyobjDoes) {
  // Quads split either way, every corner form, relative indices, shapes by o and g, materials
  // changing within a shape, and the three line endings.
  ExpectReadAsTinyobjReadsIt(
      "# a comment\n"
      "mtllib a.mtl\n"
      "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
      "v 0 0 1\nv 4 0 1\nv 5 3 1\nv 0 0.5 1\n"
      "v 0 0 2\nv 1 0 2\nv 1 1 2\nv -3 4 2\n"
      "vt 0 0\nvt 1 0 0\nvt 1 1\n"
      "vn 0 0 1\nvn 0 1 0\n"
      "o first one  \n"
      "usemtl red\n"
      "f 1 2 3 4\n"
      "f 5/1 6/2 7/3 8/1\n"
      "f 9 10 11 12\n"
      "usemtl green\n"
      "f 1//1 2//2 3//1\n"
      "s off\n"
      "f -4/-3/-2 -3/-2/-1 -2/-1/-2\n"
      "usemtl nosuch\n"
      "f 1/1/1 3/3/2 4/2/1\r\n"
      "g  left\tright \r"
      "f 2 3 4\n"
      "g\n"
      "g \n"
      "f 1 2 4\n"
      "  \t usemtl red\n"
      "\tf\t1\t3\t4\n"
      "o\tlast\n"
      "vp 1 2\n"
      "cstype bezier\n"
      "f 1 2 3");
}

TEST(ObjReaderTest, ReadsNumbersToTheSameFloatsAsTinyobj) {
  // tinyobj does not round correctly: these must come out as it computes them, not as
  // from_chars would.
  std::string text;
  for (const char* number :
       {"0.1", "-.5", "+2.", "1e-3", "1E+2", "-0", "3.14159265358979", "0.123456789012345",
        "16777217", "1.000000059604644775390625", "123456.789e-3", "5e-40", "7.0E10",
        "0.30000000000000004", "111.74482E6", "179.40633E5", "196.44624E7"}) {
    absl::StrAppend(&text, "v ", number, " ", number, " ", number, "\nvn 1 ", number, " 0\nvt ",
                    number, " 1\n");
  }
  absl::StrAppend(&text, "f 1/1/1 2/2/2 3/3/3\n");
  ExpectReadAsTinyobjReadsIt(text);
}

TEST(ObjReaderTest, FindsMaterialLibrariesAsTinyobjDoes) {
  ExpectReadAsTinyobjReadsIt(
      "mtllib missing.mtl b\\ c.mtl a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\n"
      "usemtl blue\nf 1 2 3\nusemtl red\nf 1 2 3\nmtllib a.mtl\nusemtl green\nf 3 2 1\n");
}

TEST(ObjReaderTest, DeclinesWhatItLeavesToTinyobj) {
  const std::string triangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 2 2 0\n";
  for (const std::string& statement : {std::string("f 1 2 3 4 5\n"),
                                       std::string("f 1 2\n"),
                                       std::string("f 0 1 2\n"),
                                       std::string("f 1 2 9\n"),
                                       std::string("f 1 2 -9\n"),
                                       std::string("f 1/ 2 3\n"),
                                       std::string("f 1// 2 3\n"),
                                       std::string("f 1/1 2 3\n"),
                                       std::string("f 1.5 2 3\n"),
                                       std::string("l 1 2\n"),
                                       std::string("p 1\n"),
                                       std::string("t crease 1/0/0 1\n"),
                                       std::string("vw 1 0 1.0\n"),
                                       std::string("v 1 2 3 0.5 0.5 0.5\n"),
                                       std::string("v 1 2\n"),
                                       std::string("v 1.5abc 2 3\n"),
                                       std::string("vn 1 2 3 4\n"),
                                       std::string("v 1e 2 3\n"),
                                       std::string("v . 2 3\n"),
                                       std::string("f 1 2 3\0 4\n", 14),
                                       std::string("f 1 2 1234567890\n")}) {
    Parsed fast;
    EXPECT_FALSE(Fast(triangle + statement, &fast)) << statement;
  }
}

// Random files of the statements the reader knows, with random spacing, numbers and indices:
// it reads every one and gives what tinyobj gives.
TEST(ObjReaderTest, RandomFilesGiveWhatTinyobjGives) {
  std::mt19937 rng(20261219);
  const auto pick = [&](int n) { return static_cast<int>(rng() % static_cast<unsigned>(n)); };
  const auto number = [&] {
    const std::string i = absl::StrCat(pick(1000)), f = absl::StrCat(pick(100000)),
                      e = absl::StrCat(pick(12));
    switch (pick(7)) {
      case 0:
        return i;
      case 1:
        return absl::StrCat(i, ".", f);
      case 2:
        return absl::StrCat("-", i, ".", f);
      case 3:
        return absl::StrCat(".", f);
      case 4:
        return absl::StrCat(i, ".", f, "e-", e);
      case 5:
        return absl::StrCat(i, ".", f, "E", e);
      default:
        return absl::StrCat("+", i);
    }
  };
  const auto space = [&] { return std::string(pick(4) == 0 ? " \t " : " "); };
  int accepted = 0;
  constexpr int kFiles = 300;
  for (int file = 0; file < kFiles; ++file) {
    std::string text;
    int v = 0, vt = 0, vn = 0;
    for (int line = 0; line < 60; ++line) {
      const int kind = pick(10);
      if (kind <= 2 || v < 3) {
        absl::StrAppend(&text, "v", space(), number(), space(), number(), space(), number(), "\n");
        ++v;
      } else if (kind == 3) {
        absl::StrAppend(&text, "vt ", number(), " ", number(), "\n");
        ++vt;
      } else if (kind == 4) {
        absl::StrAppend(&text, "vn ", number(), " ", number(), " ", number(), "\n");
        ++vn;
      } else if (kind <= 7) {
        const int form = pick(4);
        const int corners = 3 + pick(2);
        std::string face = "f";
        for (int c = 0; c < corners; ++c) {
          const auto index = [&](int count) {
            const int i = 1 + pick(count);
            return pick(3) == 0 ? absl::StrCat(-i) : absl::StrCat(i);
          };
          absl::StrAppend(&face, space(), index(v));
          if (form == 1 && vt > 0) {
            absl::StrAppend(&face, "/", index(vt));
          } else if (form == 2 && vn > 0) {
            absl::StrAppend(&face, "//", index(vn));
          } else if (form == 3 && vt > 0 && vn > 0) {
            absl::StrAppend(&face, "/", index(vt), "/", index(vn));
          }
        }
        absl::StrAppend(&text, face, pick(5) == 0 ? "\r\n" : "\n");
      } else if (kind == 8) {
        static const char* kNames[] = {"usemtl red",   "usemtl green",     "usemtl blue",
                                       "mtllib a.mtl", "mtllib b\\ c.mtl", "s 1"};
        absl::StrAppend(&text, kNames[pick(6)], "\n");
      } else {
        absl::StrAppend(&text, pick(2) == 0 ? "o " : "g ", "part", pick(3), pick(2) ? " x" : "",
                        "\n");
      }
    }
    Parsed fast;
    if (Fast(text, &fast)) {
      ++accepted;
      ExpectSame(fast, Tiny(text), text);
    }
  }
  // Everything generated here is in what it reads.
  EXPECT_EQ(accepted, kFiles);
}

TEST(ObjReaderTest, ReadsTheBundledMeshesAsTinyobjDoes) {
  int files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(RENDERNODE_SOURCE_DIR "/scenes")) {
    if (entry.path().extension() != ".obj") {
      continue;
    }
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    SCOPED_TRACE(entry.path().string());
    ExpectReadAsTinyobjReadsIt(text);
    ++files;
  }
  EXPECT_GT(files, 0);
}

}  // namespace
}  // namespace rendernode::renderer
