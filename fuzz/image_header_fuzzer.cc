// Feeds arbitrary bytes to the texture loader as a PNG, JPEG, TGA, HDR or EXR file (the first
// byte picks the extension), with a 64 MiB budget. Invariant: an image whose header claims more
// than the budget is refused before its pixels are decoded (the process never grows by more
// than the budget: libFuzzer's -rss_limit_mb catches it), and nothing crashes or leaks.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "renderer/io/resource_manager.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace fs = std::filesystem;
  if (size < 1) {
    return 0;
  }
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / "rendernode-fuzz-images";
    fs::create_directories(d);
    return d;
  }();
  static const char* const kExtensions[] = {".png", ".jpg", ".tga", ".hdr", ".exr"};
  static int serial = 0;
  const fs::path file = dir / ("input" + std::to_string(serial++ % 8) + kExtensions[data[0] % 5]);
  std::ofstream(file, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  rendernode::renderer::ResourceManager resources((dir / "cache").string());
  const rendernode::renderer::FileGate gate(nullptr, int64_t{64} << 20);
  (void)resources.LoadTexture(file.string(), rendernode::renderer::TextureColorSpace::kAuto, gate);
  return 0;
}
