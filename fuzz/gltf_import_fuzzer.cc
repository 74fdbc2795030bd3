// Feeds arbitrary bytes to the glTF importer, as a .gltf (JSON) or, when the bytes start with
// the binary magic, a .glb. External files resolve only inside a scratch directory holding the
// courtyard's buffer and textures. Invariant: the importer returns a status or an import; it never
// crashes, leaks or reads outside the directory.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <absl/strings/str_cat.h>

#include "renderer/io/gltf_import.h"
#include "renderer/io/resource_manager.h"

namespace {

namespace fs = std::filesystem;

const fs::path& Dir() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / "rendernode-fuzz-gltf";
    fs::create_directories(d);
    const char* source = std::getenv("RENDERNODE_SOURCE_DIR");
    std::error_code ec;
    for (const char* name : {"tiles.png", "stone_mr.png", "courtyard.bin"}) {
      fs::copy_file(fs::path(source != nullptr ? source : ".") / "scenes/gltf" / name, d / name,
                    fs::copy_options::overwrite_existing, ec);
    }
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path& dir = Dir();
  const bool binary = size >= 4 && std::string(reinterpret_cast<const char*>(data), 4) == "glTF";
  const fs::path file = dir / (binary ? "input.glb" : "input.gltf");
  {
    std::ofstream out(file, std::ios::binary);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  static rendernode::renderer::ResourceManager resources((dir / "cache").string());
  rendernode::renderer::GltfImportOptions options;
  options.name = "fuzz";
  options.resolve = [&](const std::string& path) -> absl::StatusOr<std::string> {
    const fs::path p = fs::weakly_canonical(path);
    if (p.parent_path() != fs::weakly_canonical(dir) || !fs::is_regular_file(p)) {
      return absl::PermissionDeniedError(absl::StrCat(path, " is outside the fuzz directory"));
    }
    return p.string();
  };
  (void)rendernode::renderer::ImportGltf(file.string(), options, resources);
  return 0;
}
