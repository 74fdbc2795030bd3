// Feeds arbitrary bytes to the OBJ/MTL loader as an OBJ file beside a fixed MTL file and an MTL
// file of the same bytes, through a gate confined to the fuzz directory. Invariant: the loader
// returns a status or a mesh whose every triangle indexes its own vertices and whose every
// vertex is finite; it never crashes, leaks or reads a file outside the directory.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "renderer/io/resource_manager.h"

namespace {

namespace fs = std::filesystem;

const fs::path& Dir() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / "rendernode-fuzz-obj";
    fs::create_directories(d / "inside");
    std::ofstream(d / "inside" / "fixed.mtl") << "newmtl m\nKd 0.5 0.5 0.5\n";
    std::ofstream(d / "outside.mtl") << "newmtl leaked\nKd 1 0 0\n";
    return d / "inside";
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path& dir = Dir();
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  // A new name per input: the resource manager caches by path, size and modification time.
  static int serial = 0;
  const fs::path obj = dir / ("input" + std::to_string(serial++ % 4) + ".obj");
  std::ofstream(obj, std::ios::binary | std::ios::trunc) << "mtllib fixed.mtl fuzz.mtl\n" << bytes;
  std::ofstream(dir / "fuzz.mtl", std::ios::binary | std::ios::trunc) << bytes;
  // Confined as the daemon confines jobs: anything outside the directory is refused, so no
  // material of the MTL file beside it (whose only material is "leaked") may ever be loaded.
  const std::string inside = dir.string() + "/";
  const rendernode::renderer::FileGate gate(
      [&](const std::string& path) {
        return path.rfind(inside, 0) == 0 ? absl::OkStatus()
                                          : absl::PermissionDeniedError("outside");
      },
      int64_t{256} << 20);
  rendernode::renderer::ResourceManager resources((dir / "cache").string());
  auto loaded = resources.LoadObj(obj.string(), gate);
  if (loaded.ok()) {
    for (const auto& m : (*loaded)->materials) {
      if (m.name == "leaked") {
        std::abort();  // a file outside the directory was read
      }
    }
    for (const auto& [name, mesh] : (*loaded)->shapes) {
      for (const auto& t : mesh->triangles) {
        for (uint32_t v : t) {
          if (v >= mesh->positions.size()) {
            std::abort();
          }
        }
      }
      for (const auto& p : mesh->positions) {
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
          std::abort();
        }
      }
    }
  }
  return 0;
}
