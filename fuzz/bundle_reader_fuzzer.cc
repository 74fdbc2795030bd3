// Feeds arbitrary bytes to the bundle (zip) reader and extracts what it accepts. Invariants:
// no crash; whatever is extracted lies inside the destination and holds only regular files
// and directories (no symlink, no `..` escape); nothing is written outside it.
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include "server/bundles/bundle_store.h"

namespace fs = std::filesystem;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const fs::path work =
      fs::temp_directory_path() / ("rendernode-fuzz-bundle-" + std::to_string(getpid()));
  fs::create_directories(work / "area");
  const fs::path archive = work / "input.zip";
  {
    std::ofstream out(archive, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  rendernode::server::BundleLimits limits;
  limits.max_archive_bytes = 1 << 20;
  limits.max_unpacked_bytes = 8 << 20;
  limits.max_files = 256;
  const fs::path dest = work / "area" / "bundle";
  std::error_code ec;
  fs::remove_all(dest, ec);
  (void)rendernode::server::InspectBundle(archive.string(), limits);
  if (rendernode::server::ExtractBundle(archive.string(), dest.string(), limits).ok()) {
    for (auto it = fs::recursive_directory_iterator(dest, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      const fs::file_status st = fs::symlink_status(it->path());
      if (!fs::is_regular_file(st) && !fs::is_directory(st)) {
        std::fprintf(stderr, "extracted a non-regular file: %s\n", it->path().c_str());
        std::abort();
      }
    }
  }
  // Only the bundle may appear in the area, and only the area and the input beside it (no
  // escape, no leftover temporaries).
  for (const auto& [dir, allowed] :
       {std::pair{work / "area", std::vector<fs::path>{dest}},
        std::pair{work, std::vector<fs::path>{work / "area", archive}}}) {
    for (const auto& e : fs::directory_iterator(dir)) {
      if (std::find(allowed.begin(), allowed.end(), e.path()) == allowed.end()) {
        std::fprintf(stderr, "wrote outside the destination: %s\n", e.path().c_str());
        std::abort();
      }
    }
  }
  fs::remove_all(dest, ec);
  return 0;
}
