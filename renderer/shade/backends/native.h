// The native backend of the shade-tree compiler (the thesis' DLL path): the program emitted as
// C++ (shade_emit.h), compiled by the system C++ compiler into a shared library and loaded with
// dlopen. Libraries are cached in <cache>/shaders by material GUID and a hash of the source, so
// an unchanged material is compiled once per machine. Without a compiler, Load is UNAVAILABLE
// and callers use the bytecode.
#ifndef RENDERNODE_RENDERER_SHADE_BACKENDS_NATIVE_H_
#define RENDERNODE_RENDERER_SHADE_BACKENDS_NATIVE_H_

#include <memory>
#include <string>

#include <absl/status/statusor.h>

#include "renderer/shade/backends/vm.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

class NativeShader {
 public:
  // The compiler: $RENDERNODE_CXX, else c++ on the PATH; empty if there is none.
  static std::string FindCompiler();

  static absl::StatusOr<std::unique_ptr<NativeShader>> Load(const ShadeProgram& program,
                                                            const std::string& guid,
                                                            const std::string& cache_dir);
  ~NativeShader();
  NativeShader(const NativeShader&) = delete;
  NativeShader& operator=(const NativeShader&) = delete;

  void Eval(const ShadeInputs& inputs,
            const ShadeTextureSampler* textures,
            ShadeOutputs* outputs) const;

  const std::string& library() const { return library_; }
  bool compiled_now() const { return compiled_now_; }  // false: taken from the cache

 private:
  using Entry = void (*)(const float*,
                         float*,
                         const void*,
                         void (*)(const void*, int, float, float, float, float*));
  NativeShader() = default;
  const ShadeProgram* program_ = nullptr;
  void* handle_ = nullptr;
  Entry entry_ = nullptr;
  std::string library_;
  bool compiled_now_ = false;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_BACKENDS_NATIVE_H_
