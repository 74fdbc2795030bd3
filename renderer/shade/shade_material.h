// A material's compiled shade tree with its textures bound: what the path tracer evaluates at
// each shading point. Immutable and shared between threads.
#ifndef RENDERNODE_RENDERER_SHADE_SHADE_MATERIAL_H_
#define RENDERNODE_RENDERER_SHADE_SHADE_MATERIAL_H_

#include <memory>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/scene/mip_texture.h"
#include "renderer/scene/scene.h"
#include "renderer/shade/backends/vm.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

class NativeShader;

enum class ShadeBackend { kBytecode, kNative };
const char* BackendName(ShadeBackend b);

class ShadeMaterial final : public ShadeTextureSampler {
 public:
  // `textures[k]` is program.textures[k] loaded. With kNative the program is compiled to a
  // shared library (cached under cache_dir by `guid`); if that fails the bytecode is used and
  // *warning says why.
  static std::shared_ptr<const ShadeMaterial> Create(
      ShadeProgram program,
      std::vector<std::shared_ptr<const MipTexture>> textures,
      ShadeBackend requested,
      const std::string& guid,
      const std::string& cache_dir,
      std::string* warning);
  ~ShadeMaterial() override;

  void Eval(const ShadeInputs& inputs, ShadeOutputs* outputs) const;
  Vec3 Sample(int texture, float u, float v, float width) const override;

  const ShadeProgram& program() const { return *program_; }
  ShadeBackend backend() const {
    return native_ != nullptr ? ShadeBackend::kNative : ShadeBackend::kBytecode;
  }
  double static_cost() const { return static_cost_; }
  double texture_fetches() const { return texture_fetches_; }
  // Whether the graph reads the tangent or bitangent input (the caller may skip the frame).
  bool uses_tangent_frame() const { return uses_tangent_frame_; }
  int64_t texture_bytes() const;
  const std::vector<std::shared_ptr<const MipTexture>>& textures() const { return textures_; }

 private:
  ShadeMaterial(ShadeProgram program, std::vector<std::shared_ptr<const MipTexture>> textures);
  std::unique_ptr<const ShadeProgram> program_;  // stable address for the native shader
  ShadeBytecode bytecode_;
  std::unique_ptr<NativeShader> native_;
  std::vector<std::shared_ptr<const MipTexture>> textures_;
  double static_cost_ = 0;
  double texture_fetches_ = 0;
  bool uses_tangent_frame_ = false;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_SHADE_MATERIAL_H_
