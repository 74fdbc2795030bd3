// An offscreen OpenGL 4.5 compatibility context through OSMesa (llvmpipe), and GLSL program
// building, shared by the rasterising parts of the renderer. A context must be used from the
// thread that made it current.
#ifndef RENDERNODE_RENDERER_GL_GL_CONTEXT_H_
#define RENDERNODE_RENDERER_GL_GL_CONTEXT_H_

#include <memory>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

namespace rendernode::renderer {

class GlContext {
 public:
  // UNAVAILABLE if no OSMesa context can be made. The default framebuffer is RGBA8 of the
  // given size (the renderer draws into its own framebuffer objects).
  static absl::StatusOr<std::unique_ptr<GlContext>> Create(int width, int height);
  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  bool MakeCurrent();

 private:
  GlContext() = default;
  void* context_ = nullptr;  // OSMesaContext
  std::vector<unsigned char> buffer_;
  int width_ = 0, height_ = 0;
};

// Compiles and links a vertex + fragment shader program; INTERNAL with the info log on error.
absl::StatusOr<unsigned> BuildGlProgram(const std::string& vertex_shader,
                                        const std::string& fragment_shader);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_GL_GL_CONTEXT_H_
