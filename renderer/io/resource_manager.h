// Loads scene assets (OBJ meshes, textures) once and shares them between scenes and jobs.
// Thread-safe. An asset is keyed by its canonical path, size and modification time, so an edited
// file is loaded again while unchanged ones are reused.
#ifndef RENDERNODE_RENDERER_IO_RESOURCE_MANAGER_H_
#define RENDERNODE_RENDERER_IO_RESOURCE_MANAGER_H_

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/io/file_gate.h"
#include "renderer/scene/mip_texture.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// The shapes ("o"/"g" groups) of one OBJ file, in file order, triangulated.
// A material of the OBJ's MTL file, as written there.
struct ObjMaterial {
  std::string name;
  Vec3 kd{0.8f, 0.8f, 0.8f}, ks{0, 0, 0}, ke{0, 0, 0};
  float ns = 0;        // specular exponent
  float ni = 1;        // index of refraction
  float d = 1;         // dissolve (1 = opaque)
  int illum = 2;       // illumination model
  std::string map_kd;  // diffuse texture, as written (relative to the OBJ)
};

struct ObjFile {
  std::vector<std::pair<std::string, std::shared_ptr<const Mesh>>> shapes;
  std::vector<ObjMaterial> materials;
  std::vector<int> shape_material;     // per shape: index into materials of its first face, or -1
  std::vector<std::string> mtl_files;  // the MTL files read with it

  std::shared_ptr<const Mesh> Find(const std::string& name) const;
  // All shapes merged into one mesh.
  std::shared_ptr<const Mesh> Merged() const;
};

class ResourceManager {
 public:
  // `cache_dir` holds converted textures and compiled shaders; empty: a directory under the
  // system's temporary directory, per user.
  explicit ResourceManager(std::string cache_dir = {});
  ~ResourceManager();
  ResourceManager(const ResourceManager&) = delete;
  ResourceManager& operator=(const ResourceManager&) = delete;

  // NOT_FOUND if the file is missing, INVALID_ARGUMENT if it cannot be parsed.
  // Every file is read through `gate` (the OBJ, its MTL files); a face index outside its array,
  // a non-finite vertex, normal or uv and a face of more than 4096 corners are INVALID_ARGUMENT.
  absl::StatusOr<std::shared_ptr<const ObjFile>> LoadObj(const std::string& path,
                                                         const FileGate& gate = {});
  // Textures are converted to linear RGB: 8-bit and sRGB-tagged images are linearised. The
  // file is read through `gate`; an image whose header claims more pixels than the gate's
  // budget allows is RESOURCE_EXHAUSTED before any pixel is decoded.
  absl::StatusOr<std::shared_ptr<const Texture>> LoadTexture(
      const std::string& path,
      TextureColorSpace color = TextureColorSpace::kAuto,
      const FileGate& gate = {});
  // The same image as a MIP-mapped texture for the TextureSystem (converted into the cache
  // directory once per source content and colour space).
  absl::StatusOr<std::shared_ptr<const MipTexture>> LoadMipTexture(
      const std::string& path,
      TextureColorSpace color = TextureColorSpace::kAuto,
      const FileGate& gate = {});
  const std::string& cache_dir() const { return cache_dir_; }
  // SHA-256 (hex) of a file's bytes, cached like the assets.
  absl::StatusOr<std::string> FileHash(const std::string& path, const FileGate& gate = {});

  // How many times a file was actually read from disk (for tests and statistics).
  int64_t disk_loads() const;

 private:
  struct Key {
    std::string path;
    uint64_t size = 0;
    int64_t mtime_ns = 0;
    auto operator<=>(const Key&) const = default;
  };
  absl::StatusOr<Key> KeyFor(const std::string& path) const;

  mutable std::mutex mu_;
  std::map<Key, std::shared_ptr<const ObjFile>> objs_;
  std::map<std::pair<Key, TextureColorSpace>, std::shared_ptr<const Texture>> textures_;
  std::map<std::pair<Key, TextureColorSpace>, std::shared_ptr<const MipTexture>> mip_textures_;
  std::string cache_dir_;
  std::map<Key, std::string> hashes_;
  int64_t disk_loads_ = 0;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_RESOURCE_MANAGER_H_
