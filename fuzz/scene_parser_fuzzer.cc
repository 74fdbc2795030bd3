// Feeds arbitrary bytes to the scene parser. Assets resolve against a directory holding a
// texture and a mesh, and the asset check confines reads to it (a path like /dev/zero must
// never be opened). Invariant: the parser returns a status or a scene; it never crashes, leaks
// or reads outside the directory.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace {

namespace fs = std::filesystem;

const std::string& AssetDir() {
  static const std::string dir = [] {
    const fs::path d = fs::temp_directory_path() / "rendernode-fuzz-assets";
    fs::create_directories(d);
    std::ofstream(d / "tri.obj") << "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1\n";
    const char* source = std::getenv("RENDERNODE_SOURCE_DIR");
    std::error_code ec;
    fs::copy_file(fs::path(source != nullptr ? source : ".") / "scenes/materials/checker.png",
                  d / "checker.png", fs::copy_options::overwrite_existing, ec);
    return d.string();
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& dir = AssetDir();
  // Graphs asking for the native backend must not start a C++ compiler per input: a compiler
  // that cannot run makes them fall back to the bytecode (still compiled and checked).
  setenv("RENDERNODE_CXX", "/nonexistent/c++", 1);
  static const std::string cache = (fs::path(dir) / "cache").string();
  rendernode::renderer::ResourceManager resources(cache);
  const rendernode::renderer::AssetCheck inside = [&](const std::string& path) {
    const fs::path p = fs::weakly_canonical(path);
    const std::string s = p.string();
    if (s.rfind(dir + "/", 0) != 0) {
      return absl::PermissionDeniedError("outside the fuzz asset directory");
    }
    return absl::OkStatus();
  };
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  (void)rendernode::renderer::ParseScene(text, "fuzz.json", dir, resources, inside);
  return 0;
}
