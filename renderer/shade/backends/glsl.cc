#include "renderer/shade/backends/glsl.h"

#define GL_GLEXT_PROTOTYPES 1
#include <algorithm>
#include <array>

#include <GL/gl.h>
#include <GL/glext.h>
#include <absl/strings/str_cat.h>

#include "renderer/gl/gl_context.h"
#include "renderer/shade/backends/emit.h"
#include "renderer/shade/backends/vm.h"

namespace rendernode::renderer {
namespace {

constexpr const char* kVertexShader = R"(#version 450 compatibility
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)";

constexpr int kPackedIn = 5;  // RGBA32F textures of inputs (19 floats)
constexpr int kPacked = 4;    // RGBA32F targets of outputs (14 floats)

// Reads the 19 packed inputs from five textures, writes the 14 packed outputs to four targets,
// starting from the ShadeOutputs defaults.
std::string FragmentShader(const ShadeProgram& program) {
  const ShadeOutputs d;
  return absl::StrCat(
      "#version 450 compatibility\n", "uniform sampler2D rn_in0;\nuniform sampler2D rn_in1;\n",
      "uniform sampler2D rn_in2;\nuniform sampler2D rn_in3;\nuniform sampler2D rn_in4;\n",
      "layout(location = 0) out vec4 rn_out0;\nlayout(location = 1) out vec4 rn_out1;\n",
      "layout(location = 2) out vec4 rn_out2;\nlayout(location = 3) out vec4 rn_out3;\n",
      EmitGlsl(program),
      "void main() {\n"
      "  ivec2 p = ivec2(gl_FragCoord.xy);\n"
      "  vec4 a = texelFetch(rn_in0, p, 0);\n  vec4 b = texelFetch(rn_in1, p, 0);\n"
      "  vec4 c = texelFetch(rn_in2, p, 0);\n  vec4 d = texelFetch(rn_in3, p, 0);\n",
      "  vec4 e = texelFetch(rn_in4, p, 0);\n", "  vec3 base_color = vec3(", d.base_color.x, ", ",
      d.base_color.y, ", ", d.base_color.z, ");\n", "  float roughness = ", d.roughness,
      ";\n  float metallic = ", d.metallic, ";\n  float ior = ", d.ior,
      ";\n  float transmission = ", d.transmission, ";\n",
      "  vec3 emission = vec3(0.0);\n  vec3 normal = vec3(0.0);\n  float sss = 0.0;\n",
      "  rn_material(a.xy, vec3(a.zw, b.x), b.yzw, c.xyz, c.w, d.x, d.yzw, e.xyz, base_color,\n"
      "              roughness,\n"
      "              metallic, ior, transmission, emission, normal, sss);\n"
      "  rn_out0 = vec4(base_color, roughness);\n"
      "  rn_out1 = vec4(metallic, ior, transmission, emission.x);\n"
      "  rn_out2 = vec4(emission.yz, normal.xy);\n"
      "  rn_out3 = vec4(normal.z, sss, 0.0, 0.0);\n"
      "}\n");
}

GLuint FloatTexture(int width, int height, const float* rgba) {
  GLuint t = 0;
  glGenTextures(1, &t);
  glBindTexture(GL_TEXTURE_2D, t);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGBA32F, width, height, 0, GL_RGBA, GL_FLOAT, rgba);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  return t;
}

}  // namespace

GlslShadeRunner::~GlslShadeRunner() = default;

absl::StatusOr<std::unique_ptr<GlslShadeRunner>> GlslShadeRunner::Create(int max_points) {
  auto runner = std::unique_ptr<GlslShadeRunner>(new GlslShadeRunner());
  runner->width_ = std::clamp(max_points, 1, 256);
  runner->height_ = (max_points + runner->width_ - 1) / runner->width_;
  absl::StatusOr<std::unique_ptr<GlContext>> context =
      GlContext::Create(runner->width_, runner->height_);
  if (!context.ok()) {
    return context.status();
  }
  runner->context_ = std::move(*context);
  return runner;
}

absl::StatusOr<std::vector<ShadeOutputs>> GlslShadeRunner::Eval(
    const ShadeProgram& program,
    const std::vector<ShadeInputs>& points,
    const std::vector<const Texture*>& textures) {
  if (static_cast<int>(points.size()) > width_ * height_) {
    return absl::InvalidArgumentError(
        absl::StrCat(points.size(), " points, the runner was made for ", width_ * height_));
  }
  if (textures.size() != program.textures.size()) {
    return absl::InvalidArgumentError(absl::StrCat("the program samples ", program.textures.size(),
                                                   " textures, ", textures.size(), " given"));
  }
  if (!context_->MakeCurrent()) {
    return absl::InternalError("cannot make the OSMesa context current");
  }
  absl::StatusOr<unsigned> shader = BuildGlProgram(kVertexShader, FragmentShader(program));
  if (!shader.ok()) {
    return shader.status();
  }
  const size_t n = static_cast<size_t>(width_) * static_cast<size_t>(height_);
  std::array<std::vector<float>, kPackedIn> in;
  for (auto& v : in) {
    v.assign(n * 4, 0.0f);
  }
  for (size_t i = 0; i < points.size(); ++i) {
    float packed[4 * kPackedIn] = {};
    PackInputs(points[i], packed);
    for (size_t k = 0; k < 4 * kPackedIn; ++k) {
      in[k / 4][i * 4 + k % 4] = packed[k];
    }
  }
  std::vector<GLuint> gl_textures;
  glUseProgram(*shader);
  for (int k = 0; k < kPackedIn; ++k) {
    glActiveTexture(GL_TEXTURE0 + k);
    gl_textures.push_back(FloatTexture(width_, height_, in[static_cast<size_t>(k)].data()));
    glUniform1i(glGetUniformLocation(*shader, absl::StrCat("rn_in", k).c_str()), k);
  }
  for (size_t k = 0; k < textures.size(); ++k) {
    const Texture& t = *textures[k];
    std::vector<float> rgb;
    rgb.reserve(t.texels.size() * 3);
    for (const Vec3& c : t.texels) {
      rgb.insert(rgb.end(), {c.x, c.y, c.z});
    }
    const int unit = kPackedIn + static_cast<int>(k);
    glActiveTexture(GL_TEXTURE0 + unit);
    GLuint id = 0;
    glGenTextures(1, &id);
    glBindTexture(GL_TEXTURE_2D, id);
    // Rows top to bottom as stored; the generated code flips v.
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB32F, t.width, t.height, 0, GL_RGB, GL_FLOAT, rgb.data());
    glGenerateMipmap(GL_TEXTURE_2D);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
    gl_textures.push_back(id);
    glUniform1i(glGetUniformLocation(*shader, absl::StrCat("rn_texture", k).c_str()), unit);
  }
  // The render targets are made on a unit no sampler reads (binding them on the last input's
  // unit would replace that input).
  glActiveTexture(GL_TEXTURE0 + kPackedIn + static_cast<int>(textures.size()));
  std::array<GLuint, kPacked> targets{};
  GLuint framebuffer = 0;
  glGenFramebuffers(1, &framebuffer);
  glBindFramebuffer(GL_FRAMEBUFFER, framebuffer);
  std::array<GLenum, kPacked> buffers{};
  for (int k = 0; k < kPacked; ++k) {
    targets[static_cast<size_t>(k)] = FloatTexture(width_, height_, nullptr);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0 + k, GL_TEXTURE_2D,
                           targets[static_cast<size_t>(k)], 0);
    buffers[static_cast<size_t>(k)] = GL_COLOR_ATTACHMENT0 + k;
  }
  glDrawBuffers(kPacked, buffers.data());
  absl::Status status;
  std::vector<ShadeOutputs> outputs(points.size());
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
    status = absl::UnavailableError("RGBA32F render targets are not supported by OSMesa here");
  } else {
    GLuint vao = 0;
    glGenVertexArrays(1, &vao);
    glBindVertexArray(vao);
    glViewport(0, 0, width_, height_);
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_BLEND);
    glDrawArrays(GL_TRIANGLES, 0, 3);
    std::array<std::vector<float>, kPacked> out;
    for (int k = 0; k < kPacked; ++k) {
      out[static_cast<size_t>(k)].resize(n * 4);
      glReadBuffer(GL_COLOR_ATTACHMENT0 + k);
      glReadPixels(0, 0, width_, height_, GL_RGBA, GL_FLOAT, out[static_cast<size_t>(k)].data());
    }
    glDeleteVertexArrays(1, &vao);
    for (size_t i = 0; i < points.size(); ++i) {
      float packed[16];
      for (size_t k = 0; k < 16; ++k) {
        packed[k] = out[k / 4][i * 4 + k % 4];
      }
      UnpackOutputs(program, packed, &outputs[i]);
    }
    if (glGetError() != GL_NO_ERROR) {
      status = absl::InternalError("OpenGL error while evaluating the shade tree");
    }
  }
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  glDeleteFramebuffers(1, &framebuffer);
  glDeleteTextures(kPacked, targets.data());
  glDeleteTextures(static_cast<GLsizei>(gl_textures.size()), gl_textures.data());
  glDeleteProgram(*shader);
  if (!status.ok()) {
    return status;
  }
  return outputs;
}

}  // namespace rendernode::renderer
