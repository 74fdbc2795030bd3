#include "renderer/io/resource_manager.h"

#include <tiny_obj_loader.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <istream>
#include <limits>
#include <optional>
#include <system_error>

#include <absl/container/flat_hash_map.h>
#include <absl/strings/str_cat.h>

#include "common/json_text.h"
#include "common/status_macros.h"
#include "common/temp_file.h"
#include "renderer/core/content_hash.h"
#include "renderer/io/obj_reader.h"
#include "renderer/io/oiio_module.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
namespace {

float SrgbToLinear(float c) {
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

// No image side may exceed this, nor an image have more pixels (16384^2), whatever the budget.
constexpr int64_t kMaxImageSide = 65536;
constexpr int64_t kMaxImagePixels = int64_t{1} << 28;

// RESOURCE_EXHAUSTED when decoding a width x height image of `channels` floats (and its linear
// RGB copy) would not fit `budget` bytes; INVALID_ARGUMENT for absurd dimensions.
absl::Status CheckImageSize(
    const std::string& path, int64_t width, int64_t height, int64_t channels, int64_t budget) {
  if (width < 1 || height < 1 || channels < 1 || width > kMaxImageSide || height > kMaxImageSide ||
      channels > 64) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": image of ", width, "x", height, "x",
                                                   channels, " (at most ", kMaxImageSide,
                                                   " pixels a side)"));
  }
  if (width * height > kMaxImagePixels) {
    return absl::ResourceExhaustedError(absl::StrCat(path, ": a ", width, "x", height,
                                                     " image has more than this node's limit of ",
                                                     kMaxImagePixels, " pixels per texture"));
  }
  const int64_t bytes = width * height * (channels + 3) * static_cast<int64_t>(sizeof(float));
  if (bytes > budget) {
    return absl::ResourceExhaustedError(
        absl::StrCat(path, ": a ", width, "x", height, " image needs ", bytes >> 20,
                     " MiB to decode; the job's budget is ", budget >> 20, " MiB"));
  }
  return absl::OkStatus();
}

// PNG chunks whose declared length runs past the end of the file: libpng allocates a chunk's
// declared length before reading it (a 400-byte file claimed a 2 GB tEXt chunk; found by
// fuzzing), so they are refused before the decoder sees them.
absl::Status CheckPngChunks(std::string_view bytes, const std::string& path) {
  constexpr std::string_view kSignature("\x89PNG\r\n\x1a\n", 8);
  if (bytes.substr(0, kSignature.size()) != kSignature) {
    return absl::OkStatus();  // not a PNG: its own reader decides
  }
  for (size_t at = kSignature.size(); at + 8 <= bytes.size();) {
    const auto u = [&](size_t i) {
      return static_cast<uint32_t>(static_cast<unsigned char>(bytes[i]));
    };
    const uint64_t length = (u(at) << 24) | (u(at + 1) << 16) | (u(at + 2) << 8) | u(at + 3);
    if (length > bytes.size() - at - 8) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": corrupt PNG: a chunk at byte ", at,
                                                     " claims ", length, " bytes of ",
                                                     bytes.size() - at - 8, " left"));
    }
    if (bytes.substr(at + 4, 4) == "IEND") {
      break;
    }
    at += 12 + length;
  }
  return absl::OkStatus();
}

int64_t TextureBytes(const Texture& t) {
  return static_cast<int64_t>(t.texels.size() * sizeof(Vec3));
}

// Values beyond this are refused in geometry: Embree's float arithmetic means nothing there.
constexpr float kMaxCoordinate = 1e15f;
// Faces with more corners are refused before triangulation (which is quadratic in them).
constexpr int kMaxFaceCorners = 4096;

bool Finite(const std::vector<float>& values, size_t* bad) {
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i]) || std::abs(values[i]) > kMaxCoordinate) {
      *bad = i;
      return false;
    }
  }
  return true;
}

// Every vertex, normal and uv finite; named by its OBJ statement and 1-based number.
absl::Status CheckFinite(const tinyobj::attrib_t& attrib, const std::string& file) {
  size_t bad = 0;
  if (!Finite(attrib.vertices, &bad)) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": v ", bad / 3 + 1, ": coordinate is not finite or beyond +-", kMaxCoordinate));
  }
  if (!Finite(attrib.normals, &bad)) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": vn ", bad / 3 + 1, ": component is not finite"));
  }
  if (!Finite(attrib.texcoords, &bad)) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": vt ", bad / 2 + 1, ": component is not finite"));
  }
  return absl::OkStatus();
}

// Faces of more than kMaxFaceCorners corners, found by one pass over the text.
absl::Status CheckFaceSizes(std::string_view text, const std::string& file) {
  int64_t line = 1;
  for (size_t at = 0; at < text.size(); ++line) {
    size_t end = text.find('\n', at);
    end = end == std::string_view::npos ? text.size() : end;
    const std::string_view l = text.substr(at, end - at);
    if (l.size() > 2 && l[0] == 'f' && (l[1] == ' ' || l[1] == '\t')) {
      int corners = 0;
      bool in_token = false;
      for (const char c : l.substr(1)) {
        const bool space = c == ' ' || c == '\t' || c == '\r';
        corners += !space && !in_token ? 1 : 0;
        in_token = !space;
      }
      if (corners > kMaxFaceCorners) {
        return absl::InvalidArgumentError(absl::StrCat(file, ": line ", line, ": a face of ",
                                                       corners, " corners (at most ",
                                                       kMaxFaceCorners, ")"));
      }
    }
    at = end + 1;
  }
  return absl::OkStatus();
}

// One shape of a tinyobj result as an indexed mesh, sharing vertices with identical
// position/normal/uv index triples. Every index is checked against its array: tinyobj turns
// relative (negative) and out-of-range indices into numbers it does not check.
absl::StatusOr<std::shared_ptr<Mesh>> ConvertShape(const tinyobj::attrib_t& attrib,
                                                   const tinyobj::shape_t& shape,
                                                   const std::string& file) {
  const auto count = [](const std::vector<float>& v, size_t n) {
    return static_cast<int64_t>(v.size() / n);
  };
  const int64_t vertices = count(attrib.vertices, 3), normals = count(attrib.normals, 3),
                texcoords = count(attrib.texcoords, 2);
  auto mesh = std::make_shared<Mesh>();
  bool has_normals = true;
  bool has_uvs = true;
  for (const tinyobj::index_t& idx : shape.mesh.indices) {
    if (idx.vertex_index < 0 || idx.vertex_index >= vertices || idx.normal_index >= normals ||
        idx.texcoord_index >= texcoords) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": shape \"", Snippet(shape.name), "\": a face refers to vertex ",
                       idx.vertex_index + 1, ", uv ", idx.texcoord_index + 1, ", normal ",
                       idx.normal_index + 1, " of ", vertices, ", ", texcoords, ", ", normals));
    }
    has_normals = has_normals && idx.normal_index >= 0;
    has_uvs = has_uvs && idx.texcoord_index >= 0;
  }
  // One mesh vertex per distinct (position, normal, uv) corner, numbered in the order corners
  // first appear. Most positions come with one normal and uv: the first corner of each position
  // is found by its index, the rest (seams) by a hash map.
  constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();
  struct First {
    uint32_t vertex = kNone;
    int normal = -1;
    int uv = -1;
  };
  std::vector<First> first(static_cast<size_t>(vertices));
  absl::flat_hash_map<std::tuple<int, int, int>, uint32_t> seams;
  std::vector<uint32_t> corners;
  corners.reserve(shape.mesh.indices.size());
  for (const tinyobj::index_t& idx : shape.mesh.indices) {
    const int normal = has_normals ? idx.normal_index : -1;
    const int uv = has_uvs ? idx.texcoord_index : -1;
    First& f = first[static_cast<size_t>(idx.vertex_index)];
    uint32_t* slot = &f.vertex;
    if (f.vertex == kNone) {
      f.normal = normal;
      f.uv = uv;
    } else if (f.normal != normal || f.uv != uv) {
      slot = &seams.try_emplace({idx.vertex_index, normal, uv}, kNone).first->second;
    }
    if (*slot == kNone) {
      *slot = static_cast<uint32_t>(mesh->positions.size());
      const size_t v = static_cast<size_t>(idx.vertex_index);
      mesh->positions.push_back(
          {attrib.vertices[3 * v], attrib.vertices[3 * v + 1], attrib.vertices[3 * v + 2]});
      if (has_normals) {
        const size_t n = static_cast<size_t>(normal);
        mesh->normals.push_back(Normalize(
            {attrib.normals[3 * n], attrib.normals[3 * n + 1], attrib.normals[3 * n + 2]}));
      }
      if (has_uvs) {
        const size_t t = static_cast<size_t>(uv);
        mesh->uvs.push_back({attrib.texcoords[2 * t], attrib.texcoords[2 * t + 1]});
      }
    }
    corners.push_back(*slot);
  }
  for (size_t i = 0; i + 2 < corners.size(); i += 3) {
    mesh->triangles.push_back({corners[i], corners[i + 1], corners[i + 2]});
  }
  return mesh;
}

// An input stream over bytes already in memory (std::istringstream would copy them).
class MemoryStreamBuf final : public std::streambuf {
 public:
  explicit MemoryStreamBuf(std::string_view bytes) {
    char* begin = const_cast<char*>(bytes.data());
    setg(begin, begin, begin + bytes.size());
  }
};

// `mtllib` files read through the job's gate, relative to the OBJ's directory; the files read
// are remembered so a cached OBJ is checked again for the next job.
class GatedMaterialReader final : public tinyobj::MaterialReader {
 public:
  GatedMaterialReader(fs::path dir, const FileGate& gate) : dir_(std::move(dir)), gate_(gate) {}

  bool operator()(const std::string& name,
                  std::vector<tinyobj::material_t>* materials,
                  std::map<std::string, int>* names,
                  std::string* warn,
                  std::string* err) override {
    const fs::path file = fs::path(name).is_absolute() ? fs::path(name) : dir_ / name;
    absl::StatusOr<std::string> text = gate_.Read(file.string());
    if (!text.ok()) {
      if (!absl::IsNotFound(text.status())) {
        status_ = text.status();
      }
      // A missing MTL is a warning in tinyobj (the materials fall back to defaults).
      return false;
    }
    files_.push_back(file.string());
    MemoryStreamBuf buffer(*text);
    std::istream in(&buffer);
    tinyobj::LoadMtl(names, materials, &in, warn, err);
    return true;
  }
  const absl::Status& status() const { return status_; }
  const std::vector<std::string>& files() const { return files_; }

 private:
  const fs::path dir_;
  const FileGate& gate_;
  absl::Status status_;
  std::vector<std::string> files_;
};

}  // namespace

std::shared_ptr<const Mesh> ObjFile::Find(const std::string& name) const {
  for (const auto& [shape_name, mesh] : shapes) {
    if (shape_name == name) {
      return mesh;
    }
  }
  return nullptr;
}

std::shared_ptr<const Mesh> ObjFile::Merged() const {
  auto merged = std::make_shared<Mesh>();
  const bool normals = std::all_of(shapes.begin(), shapes.end(),
                                   [](const auto& s) { return !s.second->normals.empty(); });
  const bool uvs = std::all_of(shapes.begin(), shapes.end(),
                               [](const auto& s) { return !s.second->uvs.empty(); });
  for (const auto& [name, mesh] : shapes) {
    const auto base = static_cast<uint32_t>(merged->positions.size());
    merged->positions.insert(merged->positions.end(), mesh->positions.begin(),
                             mesh->positions.end());
    if (normals) {
      merged->normals.insert(merged->normals.end(), mesh->normals.begin(), mesh->normals.end());
    }
    if (uvs) {
      merged->uvs.insert(merged->uvs.end(), mesh->uvs.begin(), mesh->uvs.end());
    }
    for (const auto& tri : mesh->triangles) {
      merged->triangles.push_back({tri[0] + base, tri[1] + base, tri[2] + base});
    }
  }
  return merged;
}

namespace {

struct ParsedObj {
  tinyobj::attrib_t attrib;
  std::vector<tinyobj::shape_t> shapes;
  std::vector<tinyobj::material_t> materials;
  std::vector<std::string> mtl_files;
};

// An OBJ's text as tinyobjloader reads it (triangulated): by the fast reader, or by
// tinyobjloader itself for what that declines (which also says what is wrong with a bad file).
absl::Status ParseObj(const std::string& text,
                      const std::string& path,
                      const fs::path& dir,
                      const FileGate& gate,
                      ParsedObj* out) {
  std::optional<GatedMaterialReader> mtl(std::in_place, dir, gate);
  bool parsed = ReadObjFast(text, *mtl, &out->attrib, &out->shapes, &out->materials);
  std::string warn, err;
  if (!parsed) {
    *out = ParsedObj();
    mtl.emplace(dir, gate);
    MemoryStreamBuf buffer(text);
    std::istream in(&buffer);
    parsed = tinyobj::LoadObj(&out->attrib, &out->shapes, &out->materials, &warn, &err, &in, &*mtl,
                              /*triangulate=*/true, /*default_vcols_fallback=*/false);
  }
  if (!mtl->status().ok()) {
    return absl::Status(mtl->status().code(),
                        absl::StrCat(path, ": mtllib: ", mtl->status().message()));
  }
  if (!parsed) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot parse OBJ: ", Snippet(err, 200)));
  }
  out->mtl_files = mtl->files();
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ResourceManager::Key> ResourceManager::KeyFor(const std::string& path) const {
  std::error_code ec;
  const fs::path canonical = fs::canonical(path, ec);
  if (ec || !fs::is_regular_file(canonical, ec)) {
    return absl::NotFoundError(absl::StrCat("asset file not found: ", path));
  }
  Key key;
  key.path = canonical.string();
  key.size = fs::file_size(canonical, ec);
  key.mtime_ns = static_cast<int64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                          fs::last_write_time(canonical, ec).time_since_epoch())
                                          .count());
  return key;
}

absl::StatusOr<std::shared_ptr<const ObjFile>> ResourceManager::LoadObj(const std::string& path,
                                                                        const FileGate& gate) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = objs_.find(key); it != objs_.end()) {
      // Loaded for another job: its MTL files must pass this job's check too.
      for (const std::string& mtl : it->second->mtl_files) {
        RN_RETURN_IF_ERROR(gate.Allow(mtl));
      }
      return it->second;
    }
  }
  RN_ASSIGN_OR_RETURN(const std::string text, gate.Read(path));
  // The scene's content hash needs this file's: taken from these bytes on a second core while
  // they are parsed, rather than from a second read later (for 80 MB, 0.15 s saved).
  std::future<std::string> hash;
  try {
    hash = std::async(std::launch::async, [&text] { return Sha256Hex(text); });
  } catch (const std::system_error&) {
    // No thread to spare: hashed below, after the parse.
  }
  RN_RETURN_IF_ERROR(CheckFaceSizes(text, path));
  ParsedObj parsed;
  RN_RETURN_IF_ERROR(ParseObj(text, path, fs::path(key.path).parent_path(), gate, &parsed));
  RN_RETURN_IF_ERROR(CheckFinite(parsed.attrib, path));
  auto obj = std::make_shared<ObjFile>();
  obj->mtl_files = parsed.mtl_files;
  for (const tinyobj::shape_t& shape : parsed.shapes) {
    RN_ASSIGN_OR_RETURN(std::shared_ptr<Mesh> mesh, ConvertShape(parsed.attrib, shape, path));
    obj->shapes.emplace_back(shape.name, std::move(mesh));
    obj->shape_material.push_back(shape.mesh.material_ids.empty() ? -1
                                                                  : shape.mesh.material_ids[0]);
  }
  for (const tinyobj::material_t& m : parsed.materials) {
    ObjMaterial out;
    out.name = m.name;
    out.kd = Vec3(m.diffuse[0], m.diffuse[1], m.diffuse[2]);
    out.ks = Vec3(m.specular[0], m.specular[1], m.specular[2]);
    out.ke = Vec3(m.emission[0], m.emission[1], m.emission[2]);
    out.ns = m.shininess;
    out.ni = m.ior;
    out.d = m.dissolve;
    out.illum = m.illum;
    out.map_kd = m.diffuse_texname;
    obj->materials.push_back(std::move(out));
  }
  if (obj->shapes.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": OBJ file holds no faces"));
  }
  std::string digest = hash.valid() ? hash.get() : Sha256Hex(text);
  std::lock_guard lock(mu_);
  ++disk_loads_;
  hashes_.try_emplace(key, std::move(digest));
  return objs_.try_emplace(key, std::move(obj)).first->second;
}

ResourceManager::ResourceManager(std::string cache_dir) : cache_dir_(std::move(cache_dir)) {
  if (cache_dir_.empty()) {
    cache_dir_ = (fs::temp_directory_path() / absl::StrCat("rendernode-cache-", getuid())).string();
  }
}

ResourceManager::~ResourceManager() = default;

absl::StatusOr<std::shared_ptr<const Texture>> ResourceManager::LoadTexture(const std::string& path,
                                                                            TextureColorSpace color,
                                                                            const FileGate& gate) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = textures_.find({key, color}); it != textures_.end()) {
      RN_RETURN_IF_ERROR(gate.Allow(key.path));
      RN_RETURN_IF_ERROR(gate.Charge(TextureBytes(*it->second), path, key.path));
      return it->second;
    }
  }
  // Decoded from the bytes read through the gate (the name picks the format), and only after
  // its header's dimensions fit the job's budget: a small file can claim a huge image.
  RN_ASSIGN_OR_RETURN(std::string bytes, gate.Read(key.path));
  RN_RETURN_IF_ERROR(CheckPngChunks(bytes, path));
  RN_ASSIGN_OR_RETURN(OiioModule * oiio, LoadOiioModule());
  RN_ASSIGN_OR_RETURN(const DecodedTexels decoded,
                      oiio->Decode(key.path, bytes, [&](int width, int height, int channels) {
                        return CheckImageSize(path, width, height, channels, gate.budget());
                      }));
  const int channels = decoded.channels;
  const std::vector<float>& pixels = decoded.pixels;
  const bool srgb =
      color == TextureColorSpace::kSrgb ||
      (color == TextureColorSpace::kAuto &&
       (decoded.colorspace == "sRGB" || (decoded.colorspace.empty() && decoded.eight_bit)));
  auto texture = std::make_shared<Texture>();
  texture->width = decoded.width;
  texture->height = decoded.height;
  texture->texels.resize(static_cast<size_t>(decoded.width) * decoded.height);
  for (size_t i = 0; i < texture->texels.size(); ++i) {
    const float* p = &pixels[i * channels];
    Vec3 c = channels >= 3 ? Vec3(p[0], p[1], p[2]) : Vec3(p[0]);
    if (srgb) {
      c = {SrgbToLinear(c.x), SrgbToLinear(c.y), SrgbToLinear(c.z)};
    }
    texture->texels[i] = c;
  }
  RN_RETURN_IF_ERROR(gate.Charge(TextureBytes(*texture), path, key.path));
  std::lock_guard lock(mu_);
  ++disk_loads_;
  return textures_.try_emplace({key, color}, std::move(texture)).first->second;
}

absl::StatusOr<std::shared_ptr<const MipTexture>> ResourceManager::LoadMipTexture(
    const std::string& path, TextureColorSpace color, const FileGate& gate) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = mip_textures_.find({key, color}); it != mip_textures_.end()) {
      RN_RETURN_IF_ERROR(gate.Allow(key.path));
      RN_RETURN_IF_ERROR(
          CheckImageSize(path, it->second->width(), it->second->height(), 3, gate.budget()));
      return it->second;
    }
  }
  RN_ASSIGN_OR_RETURN(const std::string hash, FileHash(path, gate));
  RN_ASSIGN_OR_RETURN(OiioModule * oiio, LoadOiioModule());
  const fs::path dir = fs::path(cache_dir_) / "textures";
  const fs::path file = dir / absl::StrCat(hash.substr(0, 32), "-", ColorSpaceName(color), ".exr");
  std::error_code ec;
  if (!fs::exists(file, ec)) {
    RN_ASSIGN_OR_RETURN(const std::shared_ptr<const Texture> image, LoadTexture(path, color, gate));
    fs::create_directories(dir, ec);
    if (ec) {
      return absl::UnavailableError(
          absl::StrCat("cannot create the texture cache ", dir.string(), ": ", ec.message()));
    }
    // Written beside its final name and renamed, so a crash leaves no half-written texture.
    const fs::path temp = TemporaryPathFor(file.string());
    if (absl::Status s =
            oiio->MakeTexture(image->texels, image->width, image->height, temp.string());
        !s.ok()) {
      fs::remove(temp, ec);
      return absl::ResourceExhaustedError(absl::StrCat(path, ": ", s.message()));
    }
    fs::rename(temp, file, ec);
    if (ec) {
      fs::remove(temp, ec);
      return absl::UnavailableError(
          absl::StrCat("cannot store ", file.string(), ": ", ec.message()));
    }
  }
  absl::StatusOr<OpenedTexture> opened = oiio->OpenTexture(file.string());
  if (!opened.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", opened.status().message()));
  }
  int levels = 1;
  for (int w = std::max(opened->width, opened->height); w > 1; w = (w + 1) / 2) {
    ++levels;
  }
  std::lock_guard lock(mu_);
  auto texture = std::make_shared<MipTexture>();
  texture->sampler_ = oiio;
  texture->handle_ = opened->handle;
  texture->width_ = opened->width;
  texture->height_ = opened->height;
  texture->levels_ = levels;
  texture->cache_file_ = file.string();
  ++disk_loads_;
  return mip_textures_.try_emplace({key, color}, std::move(texture)).first->second;
}

absl::StatusOr<std::string> ResourceManager::FileHash(const std::string& path,
                                                      const FileGate& gate) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = hashes_.find(key); it != hashes_.end()) {
      RN_RETURN_IF_ERROR(gate.Allow(key.path));
      return it->second;
    }
  }
  RN_ASSIGN_OR_RETURN(const std::string bytes, gate.Read(key.path));
  std::string hash = Sha256Hex(bytes);
  std::lock_guard lock(mu_);
  return hashes_.try_emplace(key, std::move(hash)).first->second;
}

int64_t ResourceManager::disk_loads() const {
  std::lock_guard lock(mu_);
  return disk_loads_;
}

}  // namespace rendernode::renderer
