// Finds and opens librendernode_oiio.so (oiio_module.h).
#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <mutex>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_join.h>

#include "renderer/io/oiio_module.h"

namespace rendernode::renderer {
namespace {
namespace fs = std::filesystem;

constexpr const char* kModuleName = "librendernode_oiio.so";

}  // namespace
}  // namespace rendernode::renderer

// Defined when oiio_module.cc is linked into the program itself (the sanitised fuzz builds):
// then no module is opened.
extern "C" __attribute__((weak)) rendernode::renderer::OiioModule* rendernode_oiio_module();

namespace rendernode::renderer {
namespace {

constexpr const char* kEntryPoint = "rendernode_oiio_module";

std::vector<std::string> Candidates() {
  std::vector<std::string> paths;
  if (const char* env = std::getenv("RENDERNODE_OIIO_MODULE"); env != nullptr && *env != '\0') {
    paths.emplace_back(env);
  }
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    paths.push_back((exe.parent_path() / kModuleName).string());
    paths.push_back((exe.parent_path() / ".." / "lib" / "rendernode" / kModuleName).string());
  }
#ifdef RENDERNODE_OIIO_MODULE_BUILD_PATH
  paths.emplace_back(RENDERNODE_OIIO_MODULE_BUILD_PATH);
#endif
  return paths;
}

absl::StatusOr<OiioModule*> Open() {
  if (rendernode_oiio_module != nullptr) {
    return rendernode_oiio_module();
  }
  std::vector<std::string> tried;
  for (const std::string& path : Candidates()) {
    std::error_code ec;
    if (!fs::exists(path, ec)) {
      tried.push_back(path + " (missing)");
      continue;
    }
    // Local: OpenImageIO's libraries stay out of the process's global symbol scope.
    void* library = dlopen(path.c_str(), RTLD_LAZY | RTLD_LOCAL);
    if (library == nullptr) {
      tried.push_back(absl::StrCat(path, " (", dlerror(), ")"));
      continue;
    }
    using Entry = OiioModule* (*)();
    auto entry = reinterpret_cast<Entry>(dlsym(library, kEntryPoint));
    if (entry == nullptr) {
      tried.push_back(path + " (not a rendernode OpenImageIO module)");
      dlclose(library);
      continue;
    }
    return entry();  // the library stays open until exit
  }
  return absl::UnavailableError(
      absl::StrCat("textures and images other than EXR need ", kModuleName,
                   " (OpenImageIO); install it beside the executable or in ../lib/rendernode, or "
                   "set RENDERNODE_OIIO_MODULE. Tried: ",
                   absl::StrJoin(tried, "; ")));
}

}  // namespace

absl::StatusOr<OiioModule*> LoadOiioModule() {
  static const absl::StatusOr<OiioModule*> module = Open();
  return module;
}

}  // namespace rendernode::renderer
