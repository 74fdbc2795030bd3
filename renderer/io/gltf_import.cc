#include "renderer/io/gltf_import.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include <absl/strings/str_cat.h>
#include <nlohmann/json.hpp>

#include "common/json_text.h"
#include "common/status_macros.h"
#include "common/temp_file.h"
#include "renderer/core/content_hash.h"
#include "renderer/io/material_loader.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Column-major 4x4, as glTF writes matrices.
using Mat4d = std::array<double, 16>;

Mat4d Identity() {
  return {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
}

Mat4d Multiply(const Mat4d& a, const Mat4d& b) {
  Mat4d c{};
  for (int col = 0; col < 4; ++col) {
    for (int row = 0; row < 4; ++row) {
      double s = 0;
      for (int k = 0; k < 4; ++k) {
        s += a[static_cast<size_t>(k * 4 + row)] * b[static_cast<size_t>(col * 4 + k)];
      }
      c[static_cast<size_t>(col * 4 + row)] = s;
    }
  }
  return c;
}

struct Trs {
  std::array<double, 3> t{0, 0, 0};
  std::array<double, 4> r{0, 0, 0, 1};  // x y z w
  std::array<double, 3> s{1, 1, 1};
};

Mat4d FromTrs(const Trs& p) {
  const double x = p.r[0], y = p.r[1], z = p.r[2], w = p.r[3];
  const double r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w),     2 * (x * z - y * w),
                       2 * (x * y - z * w),     1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                       2 * (x * z + y * w),     2 * (y * z - x * w),     1 - 2 * (x * x + y * y)};
  Mat4d m = Identity();
  for (int col = 0; col < 3; ++col) {
    for (int row = 0; row < 3; ++row) {
      m[static_cast<size_t>(col * 4 + row)] = r[col * 3 + row] * p.s[static_cast<size_t>(col)];
    }
  }
  m[12] = p.t[0];
  m[13] = p.t[1];
  m[14] = p.t[2];
  return m;
}

// Translation, rotation and scale of an affine matrix without shear (a mirror goes into x).
RigidKey Decompose(const Mat4d& m, float frame) {
  RigidKey key;
  key.frame = frame;
  key.translate =
      Vec3(static_cast<float>(m[12]), static_cast<float>(m[13]), static_cast<float>(m[14]));
  std::array<std::array<double, 3>, 3> c;
  std::array<double, 3> s;
  for (size_t i = 0; i < 3; ++i) {
    c[i] = {m[i * 4], m[i * 4 + 1], m[i * 4 + 2]};
    s[i] = std::sqrt(c[i][0] * c[i][0] + c[i][1] * c[i][1] + c[i][2] * c[i][2]);
  }
  const double det = c[0][0] * (c[1][1] * c[2][2] - c[1][2] * c[2][1]) -
                     c[1][0] * (c[0][1] * c[2][2] - c[0][2] * c[2][1]) +
                     c[2][0] * (c[0][1] * c[1][2] - c[0][2] * c[1][1]);
  if (det < 0) {
    s[0] = -s[0];
  }
  for (size_t i = 0; i < 3; ++i) {
    for (double& v : c[i]) {
      v = s[i] != 0 ? v / s[i] : 0;
    }
  }
  // Rotation matrix (columns c) to a quaternion (Shepperd's method).
  const double m00 = c[0][0], m11 = c[1][1], m22 = c[2][2];
  const double trace = m00 + m11 + m22;
  double qx, qy, qz, qw;
  if (trace > 0) {
    const double k = 0.5 / std::sqrt(trace + 1);
    qw = 0.25 / k;
    qx = (c[1][2] - c[2][1]) * k;
    qy = (c[2][0] - c[0][2]) * k;
    qz = (c[0][1] - c[1][0]) * k;
  } else if (m00 > m11 && m00 > m22) {
    const double k = 2 * std::sqrt(1 + m00 - m11 - m22);
    qw = (c[1][2] - c[2][1]) / k;
    qx = 0.25 * k;
    qy = (c[1][0] + c[0][1]) / k;
    qz = (c[2][0] + c[0][2]) / k;
  } else if (m11 > m22) {
    const double k = 2 * std::sqrt(1 + m11 - m00 - m22);
    qw = (c[2][0] - c[0][2]) / k;
    qx = (c[1][0] + c[0][1]) / k;
    qy = 0.25 * k;
    qz = (c[2][1] + c[1][2]) / k;
  } else {
    const double k = 2 * std::sqrt(1 + m22 - m00 - m11);
    qw = (c[0][1] - c[1][0]) / k;
    qx = (c[2][0] + c[0][2]) / k;
    qy = (c[2][1] + c[1][2]) / k;
    qz = 0.25 * k;
  }
  const double n = std::sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
  key.rotate = Quat{static_cast<float>(qx / n), static_cast<float>(qy / n),
                    static_cast<float>(qz / n), static_cast<float>(qw / n)};
  key.scale = Vec3(static_cast<float>(s[0]), static_cast<float>(s[1]), static_cast<float>(s[2]));
  return key;
}

// A URI's %XX escapes decoded (glTF URIs are percent-encoded).
std::string PercentDecode(const std::string& uri) {
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] == '%' && i + 2 < uri.size() &&
        std::isxdigit(static_cast<unsigned char>(uri[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(uri[i + 2]))) {
      out += static_cast<char>(std::stoi(uri.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      out += uri[i];
    }
  }
  return out;
}

int Components(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return 1;
    case TINYGLTF_TYPE_VEC2:
      return 2;
    case TINYGLTF_TYPE_VEC3:
      return 3;
    case TINYGLTF_TYPE_VEC4:
      return 4;
    default:
      return 0;
  }
}

// Object transforms are sampled at most this often; animations at most this long.
constexpr size_t kMaxSamples = 2000;
constexpr double kMaxFrames = 1e6;
// Node hierarchies are walked recursively; real ones nest a few dozen levels.
constexpr size_t kMaxNodeDepth = 256;

class Importer {
 public:
  Importer(const std::string& file, const GltfImportOptions& options, ResourceManager& resources)
      : file_(file), dir_(fs::path(file).parent_path()), options_(options), resources_(resources) {}

  absl::StatusOr<GltfImport> Run() {
    RN_RETURN_IF_ERROR(Load());
    RN_RETURN_IF_ERROR(CheckExtensions());
    RN_RETURN_IF_ERROR(ReadAnimations());
    materials_.assign(model_.materials.size(), -1);
    std::vector<int> roots;
    if (!model_.scenes.empty()) {
      const int s = model_.defaultScene >= 0 &&
                            static_cast<size_t>(model_.defaultScene) < model_.scenes.size()
                        ? model_.defaultScene
                        : 0;
      roots = model_.scenes[static_cast<size_t>(s)].nodes;
    } else {
      std::vector<bool> child(model_.nodes.size(), false);
      for (const auto& n : model_.nodes) {
        for (int c : n.children) {
          if (c >= 0 && static_cast<size_t>(c) < child.size()) {
            child[static_cast<size_t>(c)] = true;
          }
        }
      }
      for (size_t i = 0; i < model_.nodes.size(); ++i) {
        if (!child[i]) {
          roots.push_back(static_cast<int>(i));
        }
      }
    }
    std::vector<int> path;
    for (int r : roots) {
      RN_RETURN_IF_ERROR(Visit(r, {}, &path));
    }
    if (out_.parts.empty() && !options_.cameras_only) {
      return Error("has no triangle meshes in its scene");
    }
    out_.last_frame = options_.frame_offset + static_cast<float>(end_time_) * options_.fps;
    return std::move(out_);
  }

 private:
  absl::Status Error(const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(file_, ": ", what));
  }
  void Warn(const std::string& what) {
    if (warned_.insert(what).second) {
      out_.warnings.push_back(absl::StrCat(file_, ": ", what));
    }
  }

  static bool KeepEncoded(tinygltf::Image* image,
                          const int,
                          std::string*,
                          std::string*,
                          int,
                          int,
                          const unsigned char* bytes,
                          int size,
                          void*) {
    // Images are decoded by OpenImageIO from their files; only embedded ones are kept here.
    image->as_is = true;
    if (image->uri.empty() || image->uri.rfind("data:", 0) == 0) {
      image->image.assign(bytes, bytes + size);
    }
    return true;
  }

  static bool ReadFile(std::vector<unsigned char>* out,
                       std::string* err,
                       const std::string& path,
                       void* user) {
    auto* self = static_cast<Importer*>(user);
    absl::StatusOr<std::string> resolved = self->options_.resolve != nullptr
                                               ? self->options_.resolve(path)
                                               : absl::StatusOr<std::string>(path);
    if (!resolved.ok()) {
      *err = std::string(resolved.status().message());
      self->refused_ = resolved.status();
      return false;
    }
    self->read_files_.push_back(*resolved);
    absl::StatusOr<std::string> bytes = self->options_.gate.Read(*resolved);
    if (!bytes.ok()) {
      *err = std::string(bytes.status().message());
      self->refused_ = bytes.status();
      return false;
    }
    out->assign(bytes->begin(), bytes->end());
    return true;
  }

  // The JSON of a .gltf, or the first chunk of a .glb (12-byte header, then length, type, data).
  static std::string_view JsonChunk(std::string_view bytes, bool binary) {
    if (!binary) {
      return bytes;
    }
    if (bytes.size() < 20) {
      return {};
    }
    uint32_t length = 0;
    std::memcpy(&length, bytes.data() + 12, sizeof(length));
    return bytes.substr(20, std::min<size_t>(length, bytes.size() - 20));
  }

  absl::Status Load() {
    tinygltf::TinyGLTF loader;
    loader.SetImageLoader(&KeepEncoded, nullptr);
    tinygltf::FsCallbacks fs_callbacks{&tinygltf::FileExists, &tinygltf::ExpandFilePath,
                                       &Importer::ReadFile, &tinygltf::WriteWholeFile, this};
    loader.SetFsCallbacks(fs_callbacks);
    std::string err, warn;
    const std::string ext = fs::path(file_).extension().string();
    absl::StatusOr<std::string> read = options_.gate.Read(file_);
    if (!read.ok()) {
      return read.status();
    }
    const std::string& bytes = *read;
    // tinygltf walks the JSON recursively (extras become nested Values): bound its depth first.
    RN_RETURN_IF_ERROR(CheckJsonDepth(JsonChunk(bytes, ext == ".glb"), file_));
    bool ok = false;
    if (ext == ".glb") {
      ok = loader.LoadBinaryFromMemory(&model_, &err, &warn,
                                       reinterpret_cast<const unsigned char*>(bytes.data()),
                                       static_cast<unsigned int>(bytes.size()), dir_.string());
    } else {
      ok = loader.LoadASCIIFromString(&model_, &err, &warn, bytes.c_str(),
                                      static_cast<unsigned int>(bytes.size()), dir_.string());
    }
    if (!refused_.ok()) {
      return absl::Status(refused_.code(), absl::StrCat(file_, ": ", refused_.message()));
    }
    if (!ok) {
      while (!err.empty() && (err.back() == '\n' || err.back() == '\r')) {
        err.pop_back();
      }
      return Error(absl::StrCat("not a valid glTF 2.0 file: ", err));
    }
    if (!warn.empty()) {
      Warn(absl::StrCat("tinygltf: ", warn));
    }
    return absl::OkStatus();
  }

  absl::Status CheckExtensions() {
    static const std::set<std::string> kKnown = {
        "KHR_lights_punctual",   "KHR_materials_transmission",
        "KHR_materials_ior",     "KHR_materials_emissive_strength",
        "KHR_texture_transform", "KHR_materials_unlit"};
    for (const std::string& e : model_.extensionsRequired) {
      if (!kKnown.contains(e)) {
        return Error(absl::StrCat("requires the extension ", e, ", which is not supported"));
      }
    }
    for (const std::string& e : model_.extensionsUsed) {
      if (!kKnown.contains(e)) {
        Warn(absl::StrCat("uses the extension ", e, ", which is ignored"));
      }
    }
    return absl::OkStatus();
  }

  // An accessor as floats (components per element), bounds-checked.
  absl::StatusOr<std::vector<float>> ReadFloats(int index, int want, const std::string& what) {
    if (index < 0 || static_cast<size_t>(index) >= model_.accessors.size()) {
      return Error(absl::StrCat(what, ": accessor ", index, " does not exist"));
    }
    const tinygltf::Accessor& a = model_.accessors[static_cast<size_t>(index)];
    const int n = Components(a.type);
    if (n != want) {
      return Error(
          absl::StrCat(what, ": accessor ", index, " has ", n, " components, expected ", want));
    }
    if (a.sparse.isSparse) {
      return Error(absl::StrCat(what, ": accessor ", index, " is sparse (not supported)"));
    }
    // Bounded before anything is allocated: an accessor cannot hold more elements than its
    // buffer has bytes (nor, without a buffer, more than the job's budget allows).
    const size_t max_count =
        static_cast<size_t>(options_.gate.budget()) / (4 * static_cast<size_t>(n));
    if (a.count > max_count) {
      return Error(absl::StrCat(what, ": accessor ", index, " claims ", a.count, " elements"));
    }
    std::vector<float> out(a.count * static_cast<size_t>(n), 0.0f);
    if (a.bufferView < 0) {
      return out;  // all zeros, as the specification says
    }
    const int size = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
    if (size <= 0 || static_cast<size_t>(a.bufferView) >= model_.bufferViews.size()) {
      return Error(absl::StrCat(what, ": accessor ", index, " has an invalid layout"));
    }
    const tinygltf::BufferView& v = model_.bufferViews[static_cast<size_t>(a.bufferView)];
    if (v.buffer < 0 || static_cast<size_t>(v.buffer) >= model_.buffers.size()) {
      return Error(absl::StrCat(what, ": buffer view ", a.bufferView, " has no buffer"));
    }
    const std::vector<unsigned char>& data = model_.buffers[static_cast<size_t>(v.buffer)].data;
    const size_t element = static_cast<size_t>(size) * static_cast<size_t>(n);
    const size_t stride = v.byteStride > 0 ? v.byteStride : element;
    const size_t start = v.byteOffset + a.byteOffset;
    // Each term is below the buffer's size before any sum, so the sums cannot wrap around.
    const bool inside = v.byteOffset <= data.size() && a.byteOffset <= data.size() &&
                        stride <= data.size() && element <= data.size() &&
                        v.byteLength <= data.size() && a.count <= data.size();
    if (a.count > 0 && (!inside || start + (a.count - 1) * stride + element > data.size() ||
                        a.byteOffset + (a.count - 1) * stride + element > v.byteLength)) {
      return Error(absl::StrCat(what, ": accessor ", index, " reads past its buffer"));
    }
    for (size_t i = 0; i < a.count; ++i) {
      const unsigned char* p = data.data() + start + i * stride;
      for (int k = 0; k < n; ++k) {
        const unsigned char* c = p + static_cast<size_t>(k * size);
        float f = 0;
        switch (a.componentType) {
          case TINYGLTF_COMPONENT_TYPE_FLOAT:
            std::memcpy(&f, c, 4);
            break;
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
            f = a.normalized ? *c / 255.0f : *c;
            break;
          case TINYGLTF_COMPONENT_TYPE_BYTE: {
            const auto b = static_cast<signed char>(*c);
            f = a.normalized ? std::max(b / 127.0f, -1.0f) : b;
            break;
          }
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            uint16_t u;
            std::memcpy(&u, c, 2);
            f = a.normalized ? u / 65535.0f : u;
            break;
          }
          case TINYGLTF_COMPONENT_TYPE_SHORT: {
            int16_t s;
            std::memcpy(&s, c, 2);
            f = a.normalized ? std::max(s / 32767.0f, -1.0f) : s;
            break;
          }
          case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
            uint32_t u;
            std::memcpy(&u, c, 4);
            f = static_cast<float>(u);
            break;
          }
          default:
            return Error(
                absl::StrCat(what, ": accessor ", index, " has component type ", a.componentType));
        }
        if (!std::isfinite(f)) {
          return Error(absl::StrCat(what, ": accessor ", index, " holds a non-finite value"));
        }
        out[i * static_cast<size_t>(n) + static_cast<size_t>(k)] = f;
      }
    }
    return out;
  }

  absl::StatusOr<std::vector<uint32_t>> ReadIndices(int index, const std::string& what) {
    const tinygltf::Accessor& a = model_.accessors.at(static_cast<size_t>(index));
    if (a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
        a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
        a.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      return Error(absl::StrCat(what, ": indices must be unsigned integers"));
    }
    RN_ASSIGN_OR_RETURN(const std::vector<float> f, ReadFloats(index, 1, what));
    std::vector<uint32_t> out(f.size());
    for (size_t i = 0; i < f.size(); ++i) {
      out[i] = static_cast<uint32_t>(f[i]);  // exact: integers below 2^24 for any real mesh
    }
    if (a.componentType == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT) {
      // Re-read as integers: floats lose precision beyond 2^24 vertices.
      const tinygltf::BufferView& v = model_.bufferViews[static_cast<size_t>(a.bufferView)];
      const auto& data = model_.buffers[static_cast<size_t>(v.buffer)].data;
      const size_t stride = v.byteStride > 0 ? v.byteStride : 4;
      for (size_t i = 0; i < out.size(); ++i) {
        std::memcpy(&out[i], data.data() + v.byteOffset + a.byteOffset + i * stride, 4);
      }
    }
    return out;
  }

  absl::StatusOr<std::shared_ptr<const Mesh>> Primitive(int mesh_index, size_t p) {
    const auto key = std::make_pair(mesh_index, p);
    if (const auto it = meshes_.find(key); it != meshes_.end()) {
      return it->second;
    }
    const tinygltf::Primitive& prim = model_.meshes[static_cast<size_t>(mesh_index)].primitives[p];
    const std::string what = absl::StrCat("meshes[", mesh_index, "].primitives[", p, "]");
    if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) {
      Warn(absl::StrCat(what, ": mode ", prim.mode, " is not triangles; skipped"));
      return std::shared_ptr<const Mesh>();
    }
    if (!prim.targets.empty()) {
      Warn(absl::StrCat(what, ": morph targets are ignored"));
    }
    const auto pos = prim.attributes.find("POSITION");
    if (pos == prim.attributes.end()) {
      return Error(absl::StrCat(what, ": no POSITION attribute"));
    }
    auto mesh = std::make_shared<Mesh>();
    RN_ASSIGN_OR_RETURN(const std::vector<float> positions, ReadFloats(pos->second, 3, what));
    const size_t count = positions.size() / 3;
    for (size_t i = 0; i < count; ++i) {
      mesh->positions.push_back({positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]});
    }
    if (const auto it = prim.attributes.find("NORMAL"); it != prim.attributes.end()) {
      RN_ASSIGN_OR_RETURN(const std::vector<float> n, ReadFloats(it->second, 3, what));
      if (n.size() == positions.size()) {
        for (size_t i = 0; i < count; ++i) {
          mesh->normals.push_back(Normalize(Vec3(n[3 * i], n[3 * i + 1], n[3 * i + 2])));
        }
      }
    }
    if (const auto it = prim.attributes.find("TEXCOORD_0"); it != prim.attributes.end()) {
      RN_ASSIGN_OR_RETURN(const std::vector<float> t, ReadFloats(it->second, 2, what));
      if (t.size() / 2 == count) {
        for (size_t i = 0; i < count; ++i) {
          mesh->uvs.push_back({t[2 * i], 1 - t[2 * i + 1]});  // glTF's v runs down the image
        }
      }
    }
    std::vector<uint32_t> indices;
    if (prim.indices >= 0) {
      RN_ASSIGN_OR_RETURN(indices, ReadIndices(prim.indices, what));
    } else {
      for (size_t i = 0; i < count; ++i) {
        indices.push_back(static_cast<uint32_t>(i));
      }
    }
    for (size_t i = 0; i + 2 < indices.size(); i += 3) {
      if (indices[i] >= count || indices[i + 1] >= count || indices[i + 2] >= count) {
        return Error(absl::StrCat(what, ": index ",
                                  std::max({indices[i], indices[i + 1], indices[i + 2]}),
                                  " is beyond its ", count, " vertices"));
      }
      mesh->triangles.push_back({indices[i], indices[i + 1], indices[i + 2]});
    }
    if (mesh->triangles.empty()) {
      Warn(absl::StrCat(what, ": no triangles; skipped"));
      mesh.reset();
    }
    meshes_[key] = mesh;
    return std::shared_ptr<const Mesh>(mesh);
  }

  // --- Animation ---------------------------------------------------------------------------

  struct Channel {
    std::vector<float> times;
    std::vector<float> values;  // components per key (x3 for CUBICSPLINE: in, value, out)
    int components = 0;
    std::string interpolation;
  };

  absl::Status ReadAnimations() {
    for (size_t a = 0; a < model_.animations.size(); ++a) {
      const tinygltf::Animation& anim = model_.animations[a];
      for (const tinygltf::AnimationChannel& ch : anim.channels) {
        if (ch.target_path == "weights") {
          Warn("morph-target weight animation is ignored");
          continue;
        }
        if (ch.sampler < 0 || static_cast<size_t>(ch.sampler) >= anim.samplers.size() ||
            ch.target_node < 0 || static_cast<size_t>(ch.target_node) >= model_.nodes.size()) {
          return Error(
              absl::StrCat("animations[", a, "]: a channel has an invalid sampler or node"));
        }
        const tinygltf::AnimationSampler& s = anim.samplers[static_cast<size_t>(ch.sampler)];
        const std::string what = absl::StrCat("animations[", a, "]");
        Channel c;
        c.components = ch.target_path == "rotation" ? 4 : 3;
        c.interpolation = s.interpolation;
        RN_ASSIGN_OR_RETURN(c.times, ReadFloats(s.input, 1, what));
        RN_ASSIGN_OR_RETURN(c.values, ReadFloats(s.output, c.components, what));
        const size_t per_key = c.interpolation == "CUBICSPLINE" ? 3 : 1;
        if (c.times.empty() ||
            c.values.size() != c.times.size() * per_key * static_cast<size_t>(c.components)) {
          return Error(absl::StrCat(what, ": sampler input and output counts differ"));
        }
        for (size_t i = 1; i < c.times.size(); ++i) {
          if (!(c.times[i] > c.times[i - 1])) {
            return Error(absl::StrCat(what, ": key times must increase"));
          }
        }
        if (c.interpolation == "CUBICSPLINE") {
          Warn("CUBICSPLINE animation is interpolated linearly between its keys");
        }
        times_.insert(c.times.begin(), c.times.end());
        end_time_ = std::max(end_time_, static_cast<double>(c.times.back()));
        channels_[{ch.target_node, ch.target_path}] = std::move(c);
      }
    }
    if (end_time_ * options_.fps > kMaxFrames) {
      return Error(absl::StrCat("the animation lasts ", end_time_, " s: more than ", kMaxFrames,
                                " frames at ", options_.fps, " fps"));
    }
    if (static_cast<double>(times_.size()) + end_time_ * options_.fps > kMaxSamples) {
      Warn(
          "the animation is longer than 2000 frames and keys; objects are sampled at the first "
          "2000");
    }
    return absl::OkStatus();
  }

  static void Sample(const Channel& c, float t, double* out) {
    const size_t per_key = c.interpolation == "CUBICSPLINE" ? 3 : 1;
    const size_t offset = per_key == 3 ? 1 : 0;  // the value between the tangents
    auto value = [&](size_t key, int k) {
      return static_cast<double>(
          c.values[(key * per_key + offset) * static_cast<size_t>(c.components) +
                   static_cast<size_t>(k)]);
    };
    const auto it = std::upper_bound(c.times.begin(), c.times.end(), t);
    if (it == c.times.begin() || it == c.times.end()) {
      const size_t key = it == c.times.begin() ? 0 : c.times.size() - 1;
      for (int k = 0; k < c.components; ++k) {
        out[k] = value(key, k);
      }
      return;
    }
    const auto hi = static_cast<size_t>(it - c.times.begin());
    const size_t lo = hi - 1;
    double f = (t - c.times[lo]) / (c.times[hi] - c.times[lo]);
    if (c.interpolation == "STEP") {
      f = 0;
    }
    if (c.components == 4) {
      // Normalised lerp of quaternions along the shorter arc (slerp is within 1e-3 here).
      double d = 0;
      for (int k = 0; k < 4; ++k) {
        d += value(lo, k) * value(hi, k);
      }
      const double sign = d < 0 ? -1 : 1;
      double n = 0;
      for (int k = 0; k < 4; ++k) {
        out[k] = (1 - f) * value(lo, k) + f * sign * value(hi, k);
        n += out[k] * out[k];
      }
      for (int k = 0; k < 4; ++k) {
        out[k] /= std::sqrt(n);
      }
      return;
    }
    for (int k = 0; k < c.components; ++k) {
      out[k] = (1 - f) * value(lo, k) + f * value(hi, k);
    }
  }

  bool Animated(int node) const {
    for (const char* path : {"translation", "rotation", "scale"}) {
      if (channels_.contains({node, path})) {
        return true;
      }
    }
    return false;
  }

  Mat4d Local(int index, double time) const {
    const tinygltf::Node& n = model_.nodes[static_cast<size_t>(index)];
    if (n.matrix.size() == 16) {
      Mat4d m;
      std::copy(n.matrix.begin(), n.matrix.end(), m.begin());
      return m;
    }
    Trs p;
    if (n.translation.size() == 3) {
      std::copy(n.translation.begin(), n.translation.end(), p.t.begin());
    }
    if (n.rotation.size() == 4) {
      std::copy(n.rotation.begin(), n.rotation.end(), p.r.begin());
    }
    if (n.scale.size() == 3) {
      std::copy(n.scale.begin(), n.scale.end(), p.s.begin());
    }
    const auto t = static_cast<float>(time);
    if (const auto it = channels_.find({index, "translation"}); it != channels_.end()) {
      Sample(it->second, t, p.t.data());
    }
    if (const auto it = channels_.find({index, "rotation"}); it != channels_.end()) {
      Sample(it->second, t, p.r.data());
    }
    if (const auto it = channels_.find({index, "scale"}); it != channels_.end()) {
      Sample(it->second, t, p.s.data());
    }
    return FromTrs(p);
  }

  Mat4d Placement() const {
    const Transform& x = options_.placement;
    Mat4d m = Identity();
    for (int row = 0; row < 3; ++row) {
      for (int col = 0; col < 4; ++col) {
        m[static_cast<size_t>(col * 4 + row)] = x.m[static_cast<size_t>(row * 4 + col)];
      }
    }
    return m;
  }

  // World transforms of the node at every key time (one key if nothing on its path moves).
  std::vector<RigidKey> Keys(const std::vector<int>& path) const {
    bool animated = false;
    for (int n : path) {
      animated = animated || Animated(n);
    }
    std::vector<double> times = {0};
    if (animated) {
      // The key times and every frame between them: a child turning about its parent's pivot
      // moves on an arc, which the renderer's per-key interpolation of the world transform
      // would cut as a chord.
      std::set<double> all(times_.begin(), times_.end());
      const auto frames = static_cast<int64_t>(end_time_ * options_.fps);  // bounded in Read
      for (int64_t k = 0; k <= frames && all.size() < kMaxSamples; ++k) {
        all.insert(static_cast<double>(k) / options_.fps);
      }
      times.assign(all.begin(), all.end());
      if (times.size() > kMaxSamples) {
        times.resize(kMaxSamples);
      }
    }
    std::vector<RigidKey> keys;
    for (double t : times) {
      Mat4d m = Placement();
      for (int n : path) {
        m = Multiply(m, Local(n, t));
      }
      keys.push_back(Decompose(m, options_.frame_offset + static_cast<float>(t) * options_.fps));
    }
    return keys;
  }

  // --- Materials -----------------------------------------------------------------------------

  absl::StatusOr<std::string> TextureFile(int texture, const std::string& what) {
    if (texture < 0 || static_cast<size_t>(texture) >= model_.textures.size()) {
      return Error(absl::StrCat(what, ": texture ", texture, " does not exist"));
    }
    const tinygltf::Texture& t = model_.textures[static_cast<size_t>(texture)];
    if (t.sampler >= 0 && static_cast<size_t>(t.sampler) < model_.samplers.size()) {
      const tinygltf::Sampler& s = model_.samplers[static_cast<size_t>(t.sampler)];
      if (s.wrapS != TINYGLTF_TEXTURE_WRAP_REPEAT || s.wrapT != TINYGLTF_TEXTURE_WRAP_REPEAT) {
        Warn("texture wrap modes other than REPEAT are rendered as REPEAT");
      }
    }
    if (t.source < 0 || static_cast<size_t>(t.source) >= model_.images.size()) {
      return Error(absl::StrCat(what, ": texture ", texture, " has no image"));
    }
    const tinygltf::Image& image = model_.images[static_cast<size_t>(t.source)];
    if (!image.uri.empty() && image.uri.rfind("data:", 0) != 0) {
      const fs::path p = dir_ / PercentDecode(image.uri);
      if (options_.resolve != nullptr) {
        return options_.resolve(p.string());
      }
      return p.string();
    }
    // Embedded (data URI or a buffer view of a .glb): written once to the cache by content.
    std::vector<unsigned char> bytes = image.image;
    if (bytes.empty() && image.bufferView >= 0 &&
        static_cast<size_t>(image.bufferView) < model_.bufferViews.size()) {
      const tinygltf::BufferView& v = model_.bufferViews[static_cast<size_t>(image.bufferView)];
      const auto& data = model_.buffers.at(static_cast<size_t>(v.buffer)).data;
      if (v.byteOffset > data.size() || v.byteLength > data.size() - v.byteOffset) {
        return Error(absl::StrCat(what, ": image ", t.source, " reads past its buffer"));
      }
      bytes.assign(data.begin() + static_cast<std::ptrdiff_t>(v.byteOffset),
                   data.begin() + static_cast<std::ptrdiff_t>(v.byteOffset + v.byteLength));
    }
    if (bytes.empty()) {
      return Error(absl::StrCat(what, ": image ", t.source, " has no data"));
    }
    const std::string mime = image.mimeType;
    const std::string ext = mime == "image/jpeg" ? ".jpg" : (mime == "image/png" ? ".png" : "");
    const std::string content(bytes.begin(), bytes.end());
    const fs::path out_dir = fs::path(resources_.cache_dir()) / "gltf-images";
    const fs::path out =
        out_dir / absl::StrCat(Sha256Hex(content).substr(0, 32), ext.empty() ? ".png" : ext);
    std::error_code ec;
    if (!fs::exists(out, ec)) {
      fs::create_directories(out_dir, ec);
      const fs::path temp = TemporaryPathFor(out.string());
      std::ofstream f(temp, std::ios::binary);
      f.write(content.data(), static_cast<std::streamsize>(content.size()));
      f.close();
      if (!f || (fs::rename(temp, out, ec), ec)) {
        fs::remove(temp, ec);
        return absl::UnavailableError(absl::StrCat("cannot write ", out.string()));
      }
    }
    return out.string();
  }

  static double Extension(const tinygltf::ExtensionMap& ext,
                          const char* name,
                          const char* field,
                          double fallback) {
    const auto it = ext.find(name);
    if (it == ext.end() || !it->second.Has(field) || !it->second.Get(field).IsNumber()) {
      return fallback;
    }
    return it->second.Get(field).GetNumberAsDouble();
  }

  // The glTF material as a shade tree: base colour, metallic-roughness, emission, transmission
  // and IOR, each a factor times its texture.
  // The nodes of a tangent-space normal map read as "normal_tex" (+x toward increasing u, +y "up"
  // the image, OpenGL convention), x and y scaled by `scale`: normalize(T x + B y + N z), as
  // node "mapped_normal".
  static void AddNormalMapNodes(double scale, json* nodes) {
    auto node = [&](const char* id, const char* op, json inputs) {
      nodes->push_back({{"id", id}, {"op", op}, {"inputs", std::move(inputs)}});
    };
    node("nm2", "mul", {{"a", "normal_tex"}, {"b", 2}});
    node("nm", "sub", {{"a", "nm2"}, {"b", 1}});
    for (int k = 0; k < 3; ++k) {
      nodes->push_back({{"id", std::string("nm") + "xyz"[k]},
                        {"op", "component"},
                        {"index", k},
                        {"inputs", {{"x", "nm"}}}});
    }
    node("sx", "mul", {{"a", "nmx"}, {"b", scale}});
    node("sy", "mul", {{"a", "nmy"}, {"b", scale}});
    nodes->push_back({{"id", "frame_t"}, {"op", "tangent"}});
    nodes->push_back({{"id", "frame_b"}, {"op", "bitangent"}});
    nodes->push_back({{"id", "frame_n"}, {"op", "normal"}});
    node("tx", "mul", {{"a", "frame_t"}, {"b", "sx"}});
    node("by", "mul", {{"a", "frame_b"}, {"b", "sy"}});
    node("nz", "mul", {{"a", "frame_n"}, {"b", "nmz"}});
    node("txby", "add", {{"a", "tx"}, {"b", "by"}});
    node("bent", "add", {{"a", "txby"}, {"b", "nz"}});
    node("mapped_normal", "normalize", {{"x", "bent"}});
  }

  absl::StatusOr<int> MaterialFor(int index) {
    if (index < 0 || static_cast<size_t>(index) >= model_.materials.size()) {
      index = -1;
    } else if (materials_[static_cast<size_t>(index)] >= 0) {
      return materials_[static_cast<size_t>(index)];
    }
    if (index < 0 && default_material_ >= 0) {
      return default_material_;
    }
    const tinygltf::Material* mat =
        index >= 0 ? &model_.materials[static_cast<size_t>(index)] : nullptr;
    const std::string what =
        index >= 0 ? absl::StrCat("materials[", index, "]") : "default material";
    json nodes = json::array();
    json outputs = json::object();
    auto texture = [&](const std::string& id, int tex, int texcoord,
                       const char* colorspace) -> absl::Status {
      if (texcoord != 0) {
        Warn(absl::StrCat(what, ": texCoord ", texcoord, " is read as TEXCOORD_0"));
      }
      RN_ASSIGN_OR_RETURN(const std::string file, TextureFile(tex, what));
      nodes.push_back({{"id", id}, {"op", "texture"}, {"file", file}, {"colorspace", colorspace}});
      return absl::OkStatus();
    };
    std::array<double, 4> base{1, 1, 1, 1};
    double metallic = 1, roughness = 1;
    if (mat != nullptr) {
      const auto& pbr = mat->pbrMetallicRoughness;
      if (pbr.baseColorFactor.size() == 4) {
        std::copy(pbr.baseColorFactor.begin(), pbr.baseColorFactor.end(), base.begin());
      }
      metallic = pbr.metallicFactor;
      roughness = pbr.roughnessFactor;
      nodes.push_back(
          {{"id", "base_factor"}, {"op", "constant"}, {"value", {base[0], base[1], base[2]}}});
      if (pbr.baseColorTexture.index >= 0) {
        RN_RETURN_IF_ERROR(
            texture("base_tex", pbr.baseColorTexture.index, pbr.baseColorTexture.texCoord, "srgb"));
        nodes.push_back(
            {{"id", "base"}, {"op", "mul"}, {"inputs", {{"a", "base_tex"}, {"b", "base_factor"}}}});
        outputs["base_color"] = "base";
      } else {
        outputs["base_color"] = "base_factor";
      }
      if (pbr.metallicRoughnessTexture.index >= 0) {
        RN_RETURN_IF_ERROR(texture("mr", pbr.metallicRoughnessTexture.index,
                                   pbr.metallicRoughnessTexture.texCoord, "linear"));
        nodes.push_back(
            {{"id", "mr_g"}, {"op", "component"}, {"index", 1}, {"inputs", {{"x", "mr"}}}});
        nodes.push_back(
            {{"id", "mr_b"}, {"op", "component"}, {"index", 2}, {"inputs", {{"x", "mr"}}}});
        nodes.push_back(
            {{"id", "roughness"}, {"op", "mul"}, {"inputs", {{"a", "mr_g"}, {"b", roughness}}}});
        nodes.push_back(
            {{"id", "metallic"}, {"op", "mul"}, {"inputs", {{"a", "mr_b"}, {"b", metallic}}}});
        outputs["roughness"] = "roughness";
        outputs["metallic"] = "metallic";
      } else {
        outputs["roughness"] = roughness;
        outputs["metallic"] = metallic;
      }
      const double strength =
          Extension(mat->extensions, "KHR_materials_emissive_strength", "emissiveStrength", 1);
      std::array<double, 3> emissive{0, 0, 0};
      if (mat->emissiveFactor.size() == 3) {
        std::copy(mat->emissiveFactor.begin(), mat->emissiveFactor.end(), emissive.begin());
      }
      for (double& e : emissive) {
        e *= strength;
      }
      if (emissive[0] > 0 || emissive[1] > 0 || emissive[2] > 0) {
        nodes.push_back({{"id", "emissive_factor"},
                         {"op", "constant"},
                         {"value", {emissive[0], emissive[1], emissive[2]}}});
        if (mat->emissiveTexture.index >= 0) {
          RN_RETURN_IF_ERROR(texture("emissive_tex", mat->emissiveTexture.index,
                                     mat->emissiveTexture.texCoord, "srgb"));
          nodes.push_back({{"id", "emission"},
                           {"op", "mul"},
                           {"inputs", {{"a", "emissive_tex"}, {"b", "emissive_factor"}}}});
          outputs["emission"] = "emission";
        } else {
          outputs["emission"] = "emissive_factor";
        }
      }
      const double transmission =
          Extension(mat->extensions, "KHR_materials_transmission", "transmissionFactor", 0);
      if (transmission > 0) {
        outputs["transmission"] = transmission;
      }
      outputs["ior"] = Extension(mat->extensions, "KHR_materials_ior", "ior", 1.5);
      if (mat->normalTexture.index >= 0) {
        // Tangent space (+x toward increasing u, +y "up" the image, OpenGL convention), scaled
        // in x and y by the texture's scale: n = normalize(T x + B y + N z).
        RN_RETURN_IF_ERROR(
            texture("normal_tex", mat->normalTexture.index, mat->normalTexture.texCoord, "linear"));
        AddNormalMapNodes(mat->normalTexture.scale, &nodes);
        outputs["normal"] = "mapped_normal";
      }
      if (mat->occlusionTexture.index >= 0) {
        Warn(absl::StrCat(what,
                          ": occlusionTexture is ignored (the path tracer computes "
                          "occlusion)"));
      }
      if (mat->alphaMode != "OPAQUE" && !mat->alphaMode.empty()) {
        Warn(absl::StrCat(what, ": alphaMode ", mat->alphaMode, " is rendered opaque"));
      }
    } else {
      outputs["base_color"] = json::array({1, 1, 1});
      outputs["roughness"] = 1;
      outputs["metallic"] = 1;
    }
    Material m;
    m.name = absl::StrCat(
        options_.name, "/",
        mat != nullptr && !mat->name.empty() ? mat->name : absl::StrCat("material", index));
    m.guid = NameGuid(absl::StrCat(options_.guid_prefix, ":material:", m.name));
    ShadeCompileOptions compile;
    compile.file = file_;
    compile.where = absl::StrCat(what, " (as a shade tree)");
    const json graph = {{"nodes", nodes}, {"outputs", outputs}};
    RN_ASSIGN_OR_RETURN(ShadeCompileResult compiled, CompileShadeGraph(graph, compile));
    RN_RETURN_IF_ERROR(AttachShadeTree(std::move(compiled.program), ShadeBackend::kBytecode,
                                       resources_, absl::StrCat(file_, ": ", what), &m, nullptr,
                                       options_.gate));
    const int at = static_cast<int>(out_.materials.size());
    out_.materials.push_back(std::move(m));
    if (index >= 0) {
      materials_[static_cast<size_t>(index)] = at;
    } else {
      default_material_ = at;
    }
    return at;
  }

  // --- Nodes -----------------------------------------------------------------------------------

  void Bound(const Mesh& mesh, const Transform& xf) {
    for (const Vec3& p : mesh.positions) {
      const Vec3 w = xf.Point(p);
      if (!has_bounds_) {
        out_.bounds_lo = out_.bounds_hi = w;
        has_bounds_ = true;
      }
      out_.bounds_lo = Min(out_.bounds_lo, w);
      out_.bounds_hi = Max(out_.bounds_hi, w);
    }
  }

  absl::Status Visit(int index, const Mat4d& unused, std::vector<int>* path) {
    (void)unused;
    if (index < 0 || static_cast<size_t>(index) >= model_.nodes.size()) {
      return Error(absl::StrCat("node ", index, " does not exist"));
    }
    if (std::find(path->begin(), path->end(), index) != path->end()) {
      return Error(absl::StrCat("nodes[", index, "] is its own ancestor"));
    }
    if (path->size() >= kMaxNodeDepth) {
      return Error(absl::StrCat("nodes[", index, "]: the node hierarchy nests more than ",
                                kMaxNodeDepth, " levels deep"));
    }
    path->push_back(index);
    const tinygltf::Node& n = model_.nodes[static_cast<size_t>(index)];
    const std::string node_name = n.name.empty() ? absl::StrCat("node", index) : n.name;
    if (n.skin >= 0) {
      Warn(absl::StrCat("nodes[", index, "] (\"", node_name, "\"): skinning is ignored"));
    }
    std::vector<RigidKey> keys;
    if (n.mesh >= 0 || n.camera >= 0 || n.extensions.contains("KHR_lights_punctual")) {
      keys = Keys(*path);
      // Finite values can still compose to infinities (a scale of 1e30 under another).
      for (const RigidKey& k : keys) {
        const float values[] = {k.translate.x, k.translate.y, k.translate.z, k.rotate.x, k.rotate.y,
                                k.rotate.z,    k.rotate.w,    k.scale.x,     k.scale.y,  k.scale.z};
        if (!std::all_of(std::begin(values), std::end(values),
                         [](float v) { return std::isfinite(v) && std::abs(v) <= 1e15f; })) {
          return Error(absl::StrCat("nodes[", index, "] (\"", Snippet(node_name),
                                    "\"): its transform is not finite (or beyond 1e15)"));
        }
      }
    }
    if (n.mesh >= 0 && !options_.cameras_only) {
      if (static_cast<size_t>(n.mesh) >= model_.meshes.size()) {
        return Error(absl::StrCat("nodes[", index, "]: mesh ", n.mesh, " does not exist"));
      }
      const tinygltf::Mesh& mesh = model_.meshes[static_cast<size_t>(n.mesh)];
      for (size_t p = 0; p < mesh.primitives.size(); ++p) {
        RN_ASSIGN_OR_RETURN(const std::shared_ptr<const Mesh> m, Primitive(n.mesh, p));
        if (m == nullptr) {
          continue;
        }
        GltfImport::Part part;
        part.name = absl::StrCat(options_.name, "/", node_name,
                                 mesh.primitives.size() > 1 ? absl::StrCat("/", p) : "");
        part.mesh = m;
        RN_ASSIGN_OR_RETURN(part.material, MaterialFor(mesh.primitives[p].material));
        part.keys = keys;
        Bound(*m, InterpolateRigid(keys, keys.front().frame));
        out_.parts.push_back(std::move(part));
      }
    }
    if (n.camera >= 0 && static_cast<size_t>(n.camera) < model_.cameras.size()) {
      const tinygltf::Camera& c = model_.cameras[static_cast<size_t>(n.camera)];
      if (c.type != "perspective") {
        Warn(absl::StrCat("cameras[", n.camera, "]: ", c.type, " cameras are not supported"));
      } else {
        std::vector<CameraKey> camera_keys;
        for (const RigidKey& k : keys) {
          CameraKey ck;
          ck.frame = k.frame;
          ck.position = k.translate;
          ck.look_at = k.translate + k.rotate.Rotate(Vec3(0, 0, -1));
          ck.up = k.rotate.Rotate(Vec3(0, 1, 0));
          ck.fov_y_degrees = static_cast<float>(c.perspective.yfov * 180 / 3.14159265358979);
          camera_keys.push_back(ck);
        }
        out_.cameras.emplace_back(c.name.empty() ? node_name : c.name, std::move(camera_keys));
      }
    }
    if (const auto it = n.extensions.find("KHR_lights_punctual");
        it != n.extensions.end() && options_.lights && it->second.Has("light")) {
      RN_RETURN_IF_ERROR(AddLight(it->second.Get("light").GetNumberAsInt(), node_name, keys));
    }
    for (int child : n.children) {
      RN_RETURN_IF_ERROR(Visit(child, {}, path));
    }
    path->pop_back();
    return absl::OkStatus();
  }

  // glTF lights are photometric (candela for point and spot, lux for directional); the
  // renderer's units are radiometric: divided by 683 lm/W.
  absl::Status AddLight(int index,
                        const std::string& node_name,
                        const std::vector<RigidKey>& keys) {
    if (index < 0 || static_cast<size_t>(index) >= model_.lights.size()) {
      return Error(absl::StrCat("KHR_lights_punctual: light ", index, " does not exist"));
    }
    const tinygltf::Light& g = model_.lights[static_cast<size_t>(index)];
    if (keys.size() > 1) {
      Warn(absl::StrCat("light \"", g.name, "\" is animated; it stays at its first pose"));
    }
    const RigidKey& k = keys.front();
    Light l;
    l.name = absl::StrCat(options_.name, "/", g.name.empty() ? node_name : g.name);
    l.guid = NameGuid(absl::StrCat(options_.guid_prefix, ":light:", l.name, ":", index));
    Vec3 color(1);
    if (g.color.size() == 3) {
      color = Vec3(static_cast<float>(g.color[0]), static_cast<float>(g.color[1]),
                   static_cast<float>(g.color[2]));
    }
    const Vec3 power = color * static_cast<float>(g.intensity / 683.0);
    const Vec3 forward = Normalize(k.rotate.Rotate(Vec3(0, 0, -1)));
    if (g.type == "directional") {
      l.type = LightType::kDirectional;
      l.direction = forward;
      l.radiance = power;
    } else if (g.type == "point" || g.type == "spot") {
      l.type = LightType::kPoint;
      l.position = k.translate;
      l.intensity = power;
      if (g.type == "spot") {
        const double outer = std::clamp(g.spot.outerConeAngle, 1e-4, 3.14159265358979 / 2);
        const double inner = std::clamp(g.spot.innerConeAngle, 0.0, outer);
        l.spot_direction = forward;
        l.cos_cone_outer = static_cast<float>(std::cos(outer));
        l.cos_cone_inner = static_cast<float>(std::cos(inner));
      }
      if (g.range > 0) {
        Warn(absl::StrCat("light \"", g.name, "\": range is ignored (physical falloff)"));
      }
    } else {
      Warn(absl::StrCat("light \"", g.name, "\": unknown type ", g.type, "; skipped"));
      return absl::OkStatus();
    }
    out_.lights.push_back(std::move(l));
    return absl::OkStatus();
  }

  std::string file_;
  fs::path dir_;
  const GltfImportOptions& options_;
  ResourceManager& resources_;
  tinygltf::Model model_;
  absl::Status refused_;
  std::vector<std::string> read_files_;
  std::map<std::pair<int, size_t>, std::shared_ptr<const Mesh>> meshes_;
  std::map<std::pair<int, std::string>, Channel> channels_;
  std::set<float> times_;
  double end_time_ = 0;
  std::vector<int> materials_;
  int default_material_ = -1;
  bool has_bounds_ = false;
  std::set<std::string> warned_;
  GltfImport out_;
};

}  // namespace

absl::StatusOr<GltfImport> ImportGltf(const std::string& file,
                                      const GltfImportOptions& options,
                                      ResourceManager& resources) {
  try {
    return Importer(file, options, resources).Run();
  } catch (const std::exception& e) {
    // tinygltf's containers throw (at(), bad_alloc) on inputs the checks above did not foresee:
    // a malformed file fails its job, never the process.
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": not a valid glTF 2.0 file: ", Snippet(e.what(), 120)));
  }
}

}  // namespace rendernode::renderer
