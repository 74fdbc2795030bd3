#include "renderer/resource_manager.h"

#include <tiny_obj_loader.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/texture.h>
#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "renderer/content_hash.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
namespace {

float SrgbToLinear(float c) {
  return c <= 0.04045f ? c / 12.92f : std::pow((c + 0.055f) / 1.055f, 2.4f);
}

// One shape of a tinyobj result as an indexed mesh, sharing vertices with identical
// position/normal/uv index triples.
std::shared_ptr<Mesh> ConvertShape(const tinyobj::attrib_t& attrib, const tinyobj::shape_t& shape) {
  auto mesh = std::make_shared<Mesh>();
  std::map<std::tuple<int, int, int>, uint32_t> remap;
  bool has_normals = true;
  bool has_uvs = true;
  for (const tinyobj::index_t& idx : shape.mesh.indices) {
    has_normals = has_normals && idx.normal_index >= 0;
    has_uvs = has_uvs && idx.texcoord_index >= 0;
  }
  std::vector<uint32_t> corners;
  corners.reserve(shape.mesh.indices.size());
  for (const tinyobj::index_t& idx : shape.mesh.indices) {
    const auto key = std::make_tuple(idx.vertex_index, has_normals ? idx.normal_index : -1,
                                     has_uvs ? idx.texcoord_index : -1);
    auto [it, inserted] = remap.try_emplace(key, static_cast<uint32_t>(mesh->positions.size()));
    if (inserted) {
      const size_t v = static_cast<size_t>(idx.vertex_index);
      mesh->positions.push_back(
          {attrib.vertices[3 * v], attrib.vertices[3 * v + 1], attrib.vertices[3 * v + 2]});
      if (has_normals) {
        const size_t n = static_cast<size_t>(idx.normal_index);
        mesh->normals.push_back(Normalize(
            {attrib.normals[3 * n], attrib.normals[3 * n + 1], attrib.normals[3 * n + 2]}));
      }
      if (has_uvs) {
        const size_t t = static_cast<size_t>(idx.texcoord_index);
        mesh->uvs.push_back({attrib.texcoords[2 * t], attrib.texcoords[2 * t + 1]});
      }
    }
    corners.push_back(it->second);
  }
  for (size_t i = 0; i + 2 < corners.size(); i += 3) {
    mesh->triangles.push_back({corners[i], corners[i + 1], corners[i + 2]});
  }
  return mesh;
}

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

absl::StatusOr<std::shared_ptr<const ObjFile>> ResourceManager::LoadObj(const std::string& path) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = objs_.find(key); it != objs_.end()) {
      return it->second;
    }
  }
  tinyobj::ObjReaderConfig config;
  config.triangulate = true;
  config.vertex_color = false;
  config.mtl_search_path = fs::path(key.path).parent_path().string();
  tinyobj::ObjReader reader;
  if (!reader.ParseFromFile(key.path, config)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot parse OBJ: ", reader.Error()));
  }
  auto obj = std::make_shared<ObjFile>();
  for (const tinyobj::shape_t& shape : reader.GetShapes()) {
    obj->shapes.emplace_back(shape.name, ConvertShape(reader.GetAttrib(), shape));
    obj->shape_material.push_back(shape.mesh.material_ids.empty() ? -1
                                                                  : shape.mesh.material_ids[0]);
  }
  for (const tinyobj::material_t& m : reader.GetMaterials()) {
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
  std::lock_guard lock(mu_);
  ++disk_loads_;
  return objs_.try_emplace(key, std::move(obj)).first->second;
}

ResourceManager::ResourceManager(std::string cache_dir) : cache_dir_(std::move(cache_dir)) {
  if (cache_dir_.empty()) {
    cache_dir_ = (fs::temp_directory_path() / absl::StrCat("rendernode-cache-", getuid())).string();
  }
}

ResourceManager::~ResourceManager() = default;

absl::StatusOr<std::shared_ptr<const Texture>> ResourceManager::LoadTexture(
    const std::string& path, TextureColorSpace color) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = textures_.find({key, color}); it != textures_.end()) {
      return it->second;
    }
  }
  auto input = OIIO::ImageInput::open(key.path);
  if (!input) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read image: ", OIIO::geterror()));
  }
  const OIIO::ImageSpec& spec = input->spec();
  const int channels = spec.nchannels;
  std::vector<float> pixels(static_cast<size_t>(spec.width) * spec.height * channels);
  if (!input->read_image(0, 0, 0, channels, OIIO::TypeDesc::FLOAT, pixels.data())) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot decode image: ", input->geterror()));
  }
  const std::string colorspace = spec.get_string_attribute("oiio:ColorSpace");
  const bool srgb = color == TextureColorSpace::kSrgb ||
                    (color == TextureColorSpace::kAuto &&
                     (colorspace == "sRGB" ||
                      (colorspace.empty() && spec.format.basetype == OIIO::TypeDesc::UINT8)));
  auto texture = std::make_shared<Texture>();
  texture->width = spec.width;
  texture->height = spec.height;
  texture->texels.resize(static_cast<size_t>(spec.width) * spec.height);
  for (size_t i = 0; i < texture->texels.size(); ++i) {
    const float* p = &pixels[i * channels];
    Vec3 c = channels >= 3 ? Vec3(p[0], p[1], p[2]) : Vec3(p[0]);
    if (srgb) {
      c = {SrgbToLinear(c.x), SrgbToLinear(c.y), SrgbToLinear(c.z)};
    }
    texture->texels[i] = c;
  }
  std::lock_guard lock(mu_);
  ++disk_loads_;
  return textures_.try_emplace({key, color}, std::move(texture)).first->second;
}

absl::StatusOr<std::shared_ptr<const MipTexture>> ResourceManager::LoadMipTexture(
    const std::string& path, TextureColorSpace color) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = mip_textures_.find({key, color}); it != mip_textures_.end()) {
      return it->second;
    }
  }
  RN_ASSIGN_OR_RETURN(const std::string hash, FileHash(path));
  const fs::path dir = fs::path(cache_dir_) / "textures";
  const fs::path file = dir / absl::StrCat(hash.substr(0, 32), "-", ColorSpaceName(color), ".exr");
  std::error_code ec;
  if (!fs::exists(file, ec)) {
    RN_ASSIGN_OR_RETURN(const std::shared_ptr<const Texture> image, LoadTexture(path, color));
    fs::create_directories(dir, ec);
    if (ec) {
      return absl::UnavailableError(
          absl::StrCat("cannot create the texture cache ", dir.string(), ": ", ec.message()));
    }
    OIIO::ImageSpec spec(image->width, image->height, 3, OIIO::TypeDesc::FLOAT);
    OIIO::ImageBuf source(spec, const_cast<Vec3*>(image->texels.data()));
    OIIO::ImageSpec config;
    config.tile_width = config.tile_height = 64;
    config.format = OIIO::TypeDesc::HALF;
    config.attribute("compression", "zip");
    config.attribute("maketx:filtername", "box");
    config.attribute("maketx:fixnan", "box3");
    // Written beside its final name and renamed, so a crash leaves no half-written texture.
    static std::atomic<int> serial{0};
    const fs::path temp =
        file.string() + absl::StrCat(".tmp-", getpid(), "-", serial.fetch_add(1), ".exr");
    std::stringstream log;
    if (!OIIO::ImageBufAlgo::make_texture(OIIO::ImageBufAlgo::MakeTxTexture, source, temp.string(),
                                          config, &log)) {
      fs::remove(temp, ec);
      return absl::ResourceExhaustedError(
          absl::StrCat(path, ": cannot write its MIP-mapped texture ", temp.string(), ": ",
                       OIIO::geterror(), log.str()));
    }
    fs::rename(temp, file, ec);
    if (ec) {
      fs::remove(temp, ec);
      return absl::UnavailableError(
          absl::StrCat("cannot store ", file.string(), ": ", ec.message()));
    }
  }
  std::lock_guard lock(mu_);
  if (texture_system_ == nullptr) {
    // The process-wide TextureSystem (files are named by content, so managers can share it).
    // It is never destroyed: OIIO 2.4's TextureSystem::destroy deletes through the base class
    // (AddressSanitizer reports a new/delete type mismatch), and the shared one lives until exit.
    OIIO::TextureSystem* ts = OIIO::TextureSystem::create(/*shared=*/true);
    ts->attribute("max_memory_MB", 1024.0f);
    texture_system_ = std::shared_ptr<void>(ts, [](void*) {});
  }
  auto* ts = static_cast<OIIO::TextureSystem*>(texture_system_.get());
  auto* handle = ts->get_texture_handle(OIIO::ustring(file.string()));
  int resolution[2] = {0, 0};
  int levels = 1;
  if (handle == nullptr ||
      !ts->get_texture_info(handle, nullptr, 0, OIIO::ustring("resolution"),
                            OIIO::TypeDesc(OIIO::TypeDesc::INT, 2), resolution)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": the TextureSystem cannot open ",
                                                   file.string(), ": ", ts->geterror()));
  }
  OIIO::ImageSpec spec;
  ts->get_imagespec(handle, nullptr, 0, spec);
  for (int w = std::max(resolution[0], resolution[1]); w > 1; w = (w + 1) / 2) {
    ++levels;
  }
  auto texture = std::make_shared<MipTexture>();
  texture->system_owner_ = texture_system_;
  texture->system_ = ts;
  texture->handle_ = handle;
  texture->width_ = resolution[0];
  texture->height_ = resolution[1];
  texture->levels_ = levels;
  texture->cache_file_ = file.string();
  ++disk_loads_;
  return mip_textures_.try_emplace({key, color}, std::move(texture)).first->second;
}

absl::StatusOr<std::string> ResourceManager::FileHash(const std::string& path) {
  RN_ASSIGN_OR_RETURN(const Key key, KeyFor(path));
  {
    std::lock_guard lock(mu_);
    if (auto it = hashes_.find(key); it != hashes_.end()) {
      return it->second;
    }
  }
  std::ifstream in(key.path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("cannot open ", path));
  }
  std::ostringstream bytes;
  bytes << in.rdbuf();
  std::string hash = Sha256Hex(bytes.str());
  std::lock_guard lock(mu_);
  return hashes_.try_emplace(key, std::move(hash)).first->second;
}

int64_t ResourceManager::disk_loads() const {
  std::lock_guard lock(mu_);
  return disk_loads_;
}

}  // namespace rendernode::renderer
