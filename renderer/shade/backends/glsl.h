// Runs the GLSL backend of a shade tree on the rasteriser (OSMesa): every input point becomes
// one fragment of a full-screen draw whose outputs land in four RGBA32F targets. Used to test
// the GLSL backend against the bytecode, and the base of the rasterising technique.
#ifndef RENDERNODE_RENDERER_SHADE_BACKENDS_GLSL_H_
#define RENDERNODE_RENDERER_SHADE_BACKENDS_GLSL_H_

#include <memory>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/scene/scene.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

class GlContext;

class GlslShadeRunner {
 public:
  // One context for up to `max_points` points per Eval.
  static absl::StatusOr<std::unique_ptr<GlslShadeRunner>> Create(int max_points);
  ~GlslShadeRunner();
  GlslShadeRunner(const GlslShadeRunner&) = delete;
  GlslShadeRunner& operator=(const GlslShadeRunner&) = delete;

  // textures[k] is program.textures[k] as linear RGB (uploaded with MIP levels).
  absl::StatusOr<std::vector<ShadeOutputs>> Eval(const ShadeProgram& program,
                                                 const std::vector<ShadeInputs>& points,
                                                 const std::vector<const Texture*>& textures);

 private:
  GlslShadeRunner() = default;
  std::unique_ptr<GlContext> context_;
  int width_ = 0, height_ = 0;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SHADE_BACKENDS_GLSL_H_
