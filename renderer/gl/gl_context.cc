#include "renderer/gl/gl_context.h"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <GL/osmesa.h>
#include <absl/strings/str_cat.h>

namespace rendernode::renderer {
namespace {

absl::StatusOr<GLuint> Compile(GLenum type, const std::string& source) {
  const GLuint shader = glCreateShader(type);
  const char* text = source.c_str();
  glShaderSource(shader, 1, &text, nullptr);
  glCompileShader(shader);
  GLint ok = 0;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[4096] = {};
    glGetShaderInfoLog(shader, sizeof(log) - 1, nullptr, log);
    glDeleteShader(shader);
    return absl::InternalError(absl::StrCat("GLSL compile failed: ", log));
  }
  return shader;
}

}  // namespace

absl::StatusOr<std::unique_ptr<GlContext>> GlContext::Create(int width, int height) {
  auto gl = std::unique_ptr<GlContext>(new GlContext());
  const int attributes[] = {OSMESA_FORMAT,
                            OSMESA_RGBA,
                            OSMESA_DEPTH_BITS,
                            0,
                            OSMESA_STENCIL_BITS,
                            0,
                            OSMESA_PROFILE,
                            OSMESA_COMPAT_PROFILE,
                            OSMESA_CONTEXT_MAJOR_VERSION,
                            4,
                            OSMESA_CONTEXT_MINOR_VERSION,
                            5,
                            0};
  gl->context_ = OSMesaCreateContextAttribs(attributes, nullptr);
  if (gl->context_ == nullptr) {
    return absl::UnavailableError("cannot create an OSMesa OpenGL 4.5 context");
  }
  gl->width_ = width;
  gl->height_ = height;
  gl->buffer_.resize(static_cast<size_t>(width) * static_cast<size_t>(height) * 4);
  if (!gl->MakeCurrent()) {
    return absl::UnavailableError(
        absl::StrCat("cannot bind an OSMesa buffer of ", width, "x", height));
  }
  return gl;
}

GlContext::~GlContext() {
  if (context_ != nullptr) {
    OSMesaDestroyContext(static_cast<OSMesaContext>(context_));
  }
}

bool GlContext::MakeCurrent() {
  return OSMesaMakeCurrent(static_cast<OSMesaContext>(context_), buffer_.data(), GL_UNSIGNED_BYTE,
                           width_, height_) == GL_TRUE;
}

absl::StatusOr<unsigned> BuildGlProgram(const std::string& vertex_shader,
                                        const std::string& fragment_shader) {
  absl::StatusOr<GLuint> vs = Compile(GL_VERTEX_SHADER, vertex_shader);
  if (!vs.ok()) {
    return vs.status();
  }
  absl::StatusOr<GLuint> fs = Compile(GL_FRAGMENT_SHADER, fragment_shader);
  if (!fs.ok()) {
    glDeleteShader(*vs);
    return fs.status();
  }
  const GLuint program = glCreateProgram();
  glAttachShader(program, *vs);
  glAttachShader(program, *fs);
  glLinkProgram(program);
  glDeleteShader(*vs);
  glDeleteShader(*fs);
  GLint linked = 0;
  glGetProgramiv(program, GL_LINK_STATUS, &linked);
  if (!linked) {
    char log[4096] = {};
    glGetProgramInfoLog(program, sizeof(log) - 1, nullptr, log);
    glDeleteProgram(program);
    return absl::InternalError(absl::StrCat("GLSL link failed: ", log));
  }
  return program;
}

}  // namespace rendernode::renderer
