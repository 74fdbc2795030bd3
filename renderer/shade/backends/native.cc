#include "renderer/shade/backends/native.h"

#include <dlfcn.h>
#include <fcntl.h>
#include <spawn.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include <absl/strings/str_cat.h>
#include <sys/wait.h>

#include "common/temp_file.h"
#include "renderer/core/content_hash.h"
#include "renderer/shade/backends/emit.h"

extern char** environ;

namespace rendernode::renderer {
namespace fs = std::filesystem;
namespace {

constexpr const char* kSymbol = "rendernode_shade";

void SampleThunk(const void* sampler, int k, float u, float v, float width, float* rgb) {
  const Vec3 c = static_cast<const ShadeTextureSampler*>(sampler)->Sample(k, u, v, width);
  rgb[0] = c.x;
  rgb[1] = c.y;
  rgb[2] = c.z;
}

// Runs argv, its stdout and stderr going to `log`; the exit status, or -1 if it did not start.
int Run(const std::vector<std::string>& argv, const std::string& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::vector<char*> args;
  for (const std::string& a : argv) {
    args.push_back(const_cast<char*>(a.c_str()));
  }
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    return -1;
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

std::string NativeShader::FindCompiler() {
  if (const char* env = std::getenv("RENDERNODE_CXX"); env != nullptr && *env != '\0') {
    return env;
  }
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "/usr/bin:/bin");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    for (const char* name : {"c++", "g++", "clang++"}) {
      const fs::path candidate = fs::path(dir) / name;
      if (access(candidate.c_str(), X_OK) == 0) {
        return candidate.string();
      }
    }
  }
  return {};
}

absl::StatusOr<std::unique_ptr<NativeShader>> NativeShader::Load(const ShadeProgram& program,
                                                                 const std::string& guid,
                                                                 const std::string& cache_dir) {
  const std::string source = EmitCpp(program, kSymbol);
  std::string safe_guid;
  for (char c : guid) {
    safe_guid += std::isalnum(static_cast<unsigned char>(c)) || c == '-' ? c : '_';
  }
  const fs::path dir = fs::path(cache_dir) / "shaders";
  const fs::path library =
      dir / absl::StrCat(safe_guid, "-", Sha256Hex(source).substr(0, 16), ".so");
  auto shader = std::unique_ptr<NativeShader>(new NativeShader());
  std::error_code ec;
  if (!fs::exists(library, ec)) {
    const std::string compiler = FindCompiler();
    if (compiler.empty()) {
      return absl::UnavailableError("no C++ compiler (c++, g++, clang++ or $RENDERNODE_CXX)");
    }
    fs::create_directories(dir, ec);
    if (ec) {
      return absl::UnavailableError(
          absl::StrCat("cannot create the shader cache ", dir.string(), ": ", ec.message()));
    }
    const std::string stem = TemporaryPathFor(library.string());
    const std::string cc = stem + ".cc", so = stem + ".so", log = stem + ".log";
    {
      std::ofstream out(cc);
      out << source;
      if (!out.good()) {
        return absl::UnavailableError(absl::StrCat("cannot write ", cc));
      }
    }
    const int rc = Run({compiler, "-std=c++17", "-O2", "-fPIC", "-shared", "-fno-fast-math",
                        "-ffp-contract=off", "-o", so, cc},
                       log);
    const std::string messages = ReadAll(log);
    fs::remove(cc, ec);
    fs::remove(log, ec);
    if (rc != 0) {
      fs::remove(so, ec);
      return absl::InternalError(absl::StrCat(compiler, " failed (", rc, ") on the generated ",
                                              "shader: ", messages.substr(0, 2000)));
    }
    fs::rename(so, library, ec);
    if (ec) {
      fs::remove(so, ec);
      return absl::UnavailableError(
          absl::StrCat("cannot store ", library.string(), ": ", ec.message()));
    }
    shader->compiled_now_ = true;
  }
  shader->handle_ = dlopen(library.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (shader->handle_ == nullptr) {
    return absl::InternalError(absl::StrCat("cannot load ", library.string(), ": ", dlerror()));
  }
  shader->entry_ = reinterpret_cast<Entry>(dlsym(shader->handle_, kSymbol));
  if (shader->entry_ == nullptr) {
    return absl::InternalError(absl::StrCat(library.string(), " has no ", kSymbol));
  }
  shader->program_ = &program;
  shader->library_ = library.string();
  return shader;
}

NativeShader::~NativeShader() {
  if (handle_ != nullptr) {
    dlclose(handle_);
  }
}

void NativeShader::Eval(const ShadeInputs& inputs,
                        const ShadeTextureSampler* textures,
                        ShadeOutputs* outputs) const {
  float in[kShadeInputFloats];
  float out[kShadeOutputFloats] = {};
  PackInputs(inputs, in);
  entry_(in, out, textures, textures != nullptr ? &SampleThunk : nullptr);
  UnpackOutputs(*program_, out, outputs);
}

}  // namespace rendernode::renderer
