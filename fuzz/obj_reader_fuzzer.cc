// Differential: arbitrary bytes as an OBJ file, read by the fast reader and by tinyobjloader.
// Invariant: wherever the fast reader accepts a file, it gives exactly what tinyobjloader gives
// (positions, normals, uvs bit for bit; shapes, names, corners, materials per triangle;
// materials); it never crashes, leaks or reads past the bytes.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "renderer/io/obj_reader.h"

namespace {

// Any library name reads one fixed MTL file; an empty name reads none.
class FixedMaterials final : public tinyobj::MaterialReader {
 public:
  bool operator()(const std::string& name,
                  std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* ids,
                  std::string* warn,
                  std::string* err) override {
    if (name.empty()) {
      return false;
    }
    std::istringstream in("newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n");
    tinyobj::LoadMtl(ids, materials, &in, warn, err);
    return true;
  }
};

void Check(bool same) {
  if (!same) {
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  tinyobj::attrib_t fast;
  std::vector<tinyobj::shape_t> fast_shapes;
  std::vector<tinyobj::material_t> fast_materials;
  FixedMaterials fast_mtl;
  if (!rendernode::renderer::ReadObjFast(text, fast_mtl, &fast, &fast_shapes, &fast_materials)) {
    return 0;
  }
  tinyobj::attrib_t tiny;
  std::vector<tinyobj::shape_t> tiny_shapes;
  std::vector<tinyobj::material_t> tiny_materials;
  FixedMaterials tiny_mtl;
  std::istringstream in(text);
  std::string warn, err;
  Check(tinyobj::LoadObj(&tiny, &tiny_shapes, &tiny_materials, &warn, &err, &in, &tiny_mtl,
                         /*triangulate=*/true, /*default_vcols_fallback=*/false));
  // Compared as bits: a NaN read the same way is the same.
  const auto same_floats = [](const std::vector<float>& a, const std::vector<float>& b) {
    return a.size() == b.size() &&
           (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
  };
  Check(same_floats(fast.vertices, tiny.vertices));
  Check(same_floats(fast.normals, tiny.normals));
  Check(same_floats(fast.texcoords, tiny.texcoords));
  Check(fast_shapes.size() == tiny_shapes.size());
  for (size_t s = 0; s < fast_shapes.size(); ++s) {
    const tinyobj::mesh_t& a = fast_shapes[s].mesh;
    const tinyobj::mesh_t& b = tiny_shapes[s].mesh;
    Check(fast_shapes[s].name == tiny_shapes[s].name);
    Check(a.indices.size() == b.indices.size() && a.material_ids == b.material_ids);
    for (size_t i = 0; i < a.indices.size(); ++i) {
      Check(a.indices[i].vertex_index == b.indices[i].vertex_index &&
            a.indices[i].normal_index == b.indices[i].normal_index &&
            a.indices[i].texcoord_index == b.indices[i].texcoord_index);
    }
  }
  Check(fast_materials.size() == tiny_materials.size());
  return 0;
}
