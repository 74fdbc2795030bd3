#include "renderer/glraster/gl_raster_device.h"

#define GL_GLEXT_PROTOTYPES 1
#include <algorithm>
#include <limits>

#include <GL/gl.h>
#include <GL/glext.h>
#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "renderer/gl/gl_context.h"
#include "renderer/shade/backends/glsl.h"

namespace rendernode::renderer {
namespace {

constexpr const char* kVertexShader = R"(#version 450 compatibility
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 uv;
layout(location = 3) in float object;
uniform mat4 view_projection;
out vec3 v_position;
out vec3 v_normal;
out vec2 v_uv;
flat out float v_object;
void main() {
  gl_Position = view_projection * vec4(position, 1.0);
  v_position = position;
  v_normal = normal;
  v_uv = uv;
  v_object = object;
}
)";

// Target 0: (depth, object, u, v); 1: position; 2: normal.
constexpr const char* kFragmentShader = R"(#version 450 compatibility
in vec3 v_position;
in vec3 v_normal;
in vec2 v_uv;
flat in float v_object;
uniform vec3 origin;
uniform vec3 axis;
layout(location = 0) out vec4 out0;
layout(location = 1) out vec4 out1;
layout(location = 2) out vec4 out2;
void main() {
  vec3 d = v_position - origin;
  float depth = dot(axis, axis) > 0.0 ? dot(d, axis) : length(d);
  out0 = vec4(depth, v_object, v_uv);
  out1 = vec4(v_position, 1.0);
  out2 = vec4(v_normal, 0.0);
}
)";

constexpr int kTargets = 3;
// Object ids travel as floats: exact up to 2^24.
constexpr uint32_t kMaxObjects = 1u << 24;

class GlRasterDevice final : public RasterDevice {
 public:
  ~GlRasterDevice() override {
    if (context_ != nullptr && context_->MakeCurrent()) {
      ReleaseTargets();
      glDeleteBuffers(1, &vbo_);
      glDeleteVertexArrays(1, &vao_);
      glDeleteProgram(program_);
    }
  }

  absl::Status Init() {
    absl::StatusOr<std::unique_ptr<GlContext>> context = GlContext::Create(16, 16);
    if (!context.ok()) {
      return context.status();
    }
    context_ = std::move(*context);
    absl::StatusOr<unsigned> program = BuildGlProgram(kVertexShader, kFragmentShader);
    if (!program.ok()) {
      return program.status();
    }
    program_ = *program;
    glGenVertexArrays(1, &vao_);
    glGenBuffers(1, &vbo_);
    glGetIntegerv(GL_MAX_TEXTURE_SIZE, &max_size_);
    return glGetError() == GL_NO_ERROR
               ? absl::OkStatus()
               : absl::InternalError("OpenGL error while setting up the rasteriser");
  }

  absl::Status Upload(const RasterMesh& mesh) override {
    if (!context_->MakeCurrent()) {
      return absl::InternalError("cannot make the OSMesa context current");
    }
    std::vector<float> v;
    v.reserve(mesh.positions.size() * 9);
    for (size_t i = 0; i < mesh.positions.size(); ++i) {
      const Vec3& p = mesh.positions[i];
      const Vec3& n = mesh.normals[i];
      const uint32_t object = mesh.objects[i / 3];
      if (object >= kMaxObjects) {
        return absl::ResourceExhaustedError(
            absl::StrCat("the rasteriser tells at most ", kMaxObjects, " objects apart"));
      }
      v.insert(v.end(), {p.x, p.y, p.z, n.x, n.y, n.z, mesh.uvs[i][0], mesh.uvs[i][1],
                         static_cast<float>(object)});
    }
    glBindVertexArray(vao_);
    glBindBuffer(GL_ARRAY_BUFFER, vbo_);
    glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(v.size() * sizeof(float)), v.data(),
                 GL_STATIC_DRAW);
    constexpr GLsizei kStride = 9 * sizeof(float);
    const int sizes[4] = {3, 3, 2, 1};
    size_t offset = 0;
    for (GLuint a = 0; a < 4; ++a) {
      glEnableVertexAttribArray(a);
      glVertexAttribPointer(a, sizes[a], GL_FLOAT, GL_FALSE, kStride,
                            reinterpret_cast<const void*>(offset * sizeof(float)));
      offset += static_cast<size_t>(sizes[a]);
    }
    vertices_ = static_cast<GLsizei>(mesh.positions.size());
    return glGetError() == GL_NO_ERROR
               ? absl::OkStatus()
               : absl::ResourceExhaustedError("OpenGL could not take the frame's triangles");
  }

  absl::StatusOr<RasterSurfaces> Draw(const Mat4& view_projection,
                                      int width,
                                      int height,
                                      const Vec3& origin,
                                      const Vec3& axis,
                                      bool surfaces) override {
    if (width < 1 || height < 1 || width > max_size_ || height > max_size_) {
      return absl::InvalidArgumentError(absl::StrCat(
          "a ", width, "x", height, " view exceeds the rasteriser's ", max_size_, " pixels"));
    }
    if (!context_->MakeCurrent()) {
      return absl::InternalError("cannot make the OSMesa context current");
    }
    RN_RETURN_IF_ERROR(Targets(width, height));
    glBindFramebuffer(GL_FRAMEBUFFER, framebuffer_);
    glViewport(0, 0, width, height);
    const float clear[4] = {std::numeric_limits<float>::infinity(), 0, 0, 0};
    const float zero[4] = {0, 0, 0, 0};
    glClearBufferfv(GL_COLOR, 0, clear);
    glClearBufferfv(GL_COLOR, 1, zero);
    glClearBufferfv(GL_COLOR, 2, zero);
    glClear(GL_DEPTH_BUFFER_BIT);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDisable(GL_BLEND);
    glDisable(GL_CULL_FACE);
    glUseProgram(program_);
    glUniformMatrix4fv(glGetUniformLocation(program_, "view_projection"), 1, GL_FALSE,
                       view_projection.data());
    glUniform3f(glGetUniformLocation(program_, "origin"), origin.x, origin.y, origin.z);
    glUniform3f(glGetUniformLocation(program_, "axis"), axis.x, axis.y, axis.z);
    glBindVertexArray(vao_);
    glDrawArrays(GL_TRIANGLES, 0, vertices_);
    RasterSurfaces out;
    out.width = width;
    out.height = height;
    const size_t n = static_cast<size_t>(width) * static_cast<size_t>(height);
    std::vector<float> buffer(n * 4);
    auto read = [&](int target) {
      glReadBuffer(GL_COLOR_ATTACHMENT0 + static_cast<GLenum>(target));
      glReadPixels(0, 0, width, height, GL_RGBA, GL_FLOAT, buffer.data());
    };
    // GL's rows are bottom first.
    auto texel = [&](size_t top_index) {
      const size_t x = top_index % static_cast<size_t>(width);
      const size_t y = top_index / static_cast<size_t>(width);
      return &buffer[((static_cast<size_t>(height) - 1 - y) * static_cast<size_t>(width) + x) * 4];
    };
    read(0);
    out.object.resize(n);
    out.depth.resize(n);
    if (surfaces) {
      out.uv.resize(n);
    }
    for (size_t i = 0; i < n; ++i) {
      const float* t = texel(i);
      out.object[i] = static_cast<uint32_t>(t[1]);
      out.depth[i] = out.object[i] == 0 ? std::numeric_limits<float>::infinity() : t[0];
      if (surfaces) {
        out.uv[i] = {t[2], t[3]};
      }
    }
    if (surfaces) {
      for (int target = 1; target <= 2; ++target) {
        read(target);
        std::vector<Vec3>& dst = target == 1 ? out.position : out.normal;
        dst.resize(n);
        for (size_t i = 0; i < n; ++i) {
          const float* t = texel(i);
          dst[i] = Vec3(t[0], t[1], t[2]);
        }
      }
    }
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
      return absl::InternalError(absl::StrCat("OpenGL error ", err, " while rasterising"));
    }
    return out;
  }

  absl::StatusOr<std::vector<ShadeOutputs>> EvalMaterial(
      const ShadeProgram& program, const std::vector<ShadeInputs>& points) override {
    RN_ASSIGN_OR_RETURN(std::unique_ptr<GlslShadeRunner> runner,
                        GlslShadeRunner::Create(static_cast<int>(points.size())));
    return runner->Eval(program, points, {});
  }

 private:
  // Render targets of this size (made again when the size changes).
  absl::Status Targets(int width, int height) {
    if (width == width_ && height == height_) {
      return absl::OkStatus();
    }
    ReleaseTargets();
    glGenFramebuffers(1, &framebuffer_);
    glBindFramebuffer(GL_FRAMEBUFFER, framebuffer_);
    glGenTextures(kTargets, textures_);
    GLenum buffers[kTargets];
    for (int k = 0; k < kTargets; ++k) {
      glBindTexture(GL_TEXTURE_2D, textures_[k]);
      glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA32F, width, height, 0, GL_RGBA, GL_FLOAT, nullptr);
      glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
      glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
      glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0 + static_cast<GLenum>(k),
                             GL_TEXTURE_2D, textures_[k], 0);
      buffers[k] = GL_COLOR_ATTACHMENT0 + static_cast<GLenum>(k);
    }
    glDrawBuffers(kTargets, buffers);
    glGenRenderbuffers(1, &depth_);
    glBindRenderbuffer(GL_RENDERBUFFER, depth_);
    glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT32F, width, height);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_);
    const bool complete = glCheckFramebufferStatus(GL_FRAMEBUFFER) == GL_FRAMEBUFFER_COMPLETE;
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    if (!complete) {
      ReleaseTargets();
      return absl::UnavailableError("RGBA32F render targets are not supported by OSMesa here");
    }
    width_ = width;
    height_ = height;
    return absl::OkStatus();
  }

  void ReleaseTargets() {
    if (framebuffer_ != 0) {
      glDeleteFramebuffers(1, &framebuffer_);
      glDeleteTextures(kTargets, textures_);
      glDeleteRenderbuffers(1, &depth_);
    }
    framebuffer_ = 0;
    width_ = height_ = 0;
  }

  std::unique_ptr<GlContext> context_;
  GLuint program_ = 0, vao_ = 0, vbo_ = 0;
  GLuint framebuffer_ = 0, depth_ = 0;
  GLuint textures_[kTargets] = {};
  GLint max_size_ = 0;
  GLsizei vertices_ = 0;
  int width_ = 0, height_ = 0;
};

}  // namespace

absl::StatusOr<std::unique_ptr<RasterDevice>> MakeGlRasterDevice() {
  auto device = std::make_unique<GlRasterDevice>();
  if (absl::Status s = device->Init(); !s.ok()) {
    return s;
  }
  return device;
}

}  // namespace rendernode::renderer
