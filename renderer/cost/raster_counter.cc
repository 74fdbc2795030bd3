#include "renderer/cost/raster_counter.h"

#define GL_GLEXT_PROTOTYPES 1
#include <GL/gl.h>
#include <GL/glext.h>
#include <absl/strings/str_cat.h>

#include "renderer/gl/gl_context.h"

namespace rendernode::renderer {
namespace {

constexpr const char* kVertexShader = R"(#version 450 compatibility
layout(location = 0) in vec3 position;
layout(location = 1) in float weight;
uniform mat4 view_projection;
flat out float v_weight;
void main() {
  gl_Position = view_projection * vec4(position, 1.0);
  v_weight = weight;
}
)";

constexpr const char* kFragmentShader = R"(#version 450 compatibility
flat in float v_weight;
layout(location = 0) out vec4 color;
void main() { color = vec4(v_weight, 0.0, 0.0, 1.0); }
)";

// The 12 triangles of a box, counter-clockwise seen from outside.
void AppendBox(const Aabb& b, float weight, std::vector<float>* out) {
  const Vec3 c[8] = {{b.lo.x, b.lo.y, b.lo.z}, {b.hi.x, b.lo.y, b.lo.z}, {b.hi.x, b.hi.y, b.lo.z},
                     {b.lo.x, b.hi.y, b.lo.z}, {b.lo.x, b.lo.y, b.hi.z}, {b.hi.x, b.lo.y, b.hi.z},
                     {b.hi.x, b.hi.y, b.hi.z}, {b.lo.x, b.hi.y, b.hi.z}};
  static constexpr int kFaces[12][3] = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7},
                                        {0, 1, 5}, {0, 5, 4}, {3, 7, 6}, {3, 6, 2},
                                        {0, 4, 7}, {0, 7, 3}, {1, 2, 6}, {1, 6, 5}};
  for (const auto& f : kFaces) {
    for (int k = 0; k < 3; ++k) {
      const Vec3& p = c[f[k]];
      out->insert(out->end(), {p.x, p.y, p.z, weight});
    }
  }
}

}  // namespace

struct RasterCounter::Gl {
  std::unique_ptr<GlContext> context;
  GLuint program = 0, framebuffer = 0, texture = 0, vao = 0, vbo = 0, query = 0;
  GLint view_projection = -1;

  bool MakeCurrent() { return context->MakeCurrent(); }
  ~Gl() {
    if (context != nullptr && MakeCurrent()) {
      glDeleteQueries(1, &query);
      glDeleteBuffers(1, &vbo);
      glDeleteVertexArrays(1, &vao);
      glDeleteTextures(1, &texture);
      glDeleteFramebuffers(1, &framebuffer);
      glDeleteProgram(program);
    }
  }
};

RasterCounter::RasterCounter(int width, int height, std::unique_ptr<Gl> gl)
    : width_(width), height_(height), gl_(std::move(gl)) {}

RasterCounter::~RasterCounter() = default;

absl::StatusOr<std::unique_ptr<RasterCounter>> RasterCounter::Create(int width, int height) {
  auto gl = std::make_unique<Gl>();
  absl::StatusOr<std::unique_ptr<GlContext>> context = GlContext::Create(width, height);
  if (!context.ok()) {
    return context.status();
  }
  gl->context = std::move(*context);
  absl::StatusOr<unsigned> program = BuildGlProgram(kVertexShader, kFragmentShader);
  if (!program.ok()) {
    return program.status();
  }
  gl->program = *program;
  gl->view_projection = glGetUniformLocation(gl->program, "view_projection");

  glGenTextures(1, &gl->texture);
  glBindTexture(GL_TEXTURE_2D, gl->texture);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_R32F, width, height, 0, GL_RED, GL_FLOAT, nullptr);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glGenFramebuffers(1, &gl->framebuffer);
  glBindFramebuffer(GL_FRAMEBUFFER, gl->framebuffer);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, gl->texture, 0);
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
    return absl::UnavailableError("the R32F render target is not supported by OSMesa here");
  }
  glGenVertexArrays(1, &gl->vao);
  glGenBuffers(1, &gl->vbo);
  glGenQueries(1, &gl->query);
  if (glGetError() != GL_NO_ERROR) {
    return absl::InternalError("OpenGL error while setting up the fragment counter");
  }
  return std::unique_ptr<RasterCounter>(new RasterCounter(width, height, std::move(gl)));
}

absl::StatusOr<RasterCounter::Result> RasterCounter::Draw(const std::vector<float>& vertices,
                                                          int vertices_per_primitive,
                                                          const Mat4& view_projection,
                                                          bool cull,
                                                          std::vector<uint32_t>* per_primitive) {
  if (!gl_->MakeCurrent()) {
    return absl::InternalError("cannot make the OSMesa context current");
  }
  glBindFramebuffer(GL_FRAMEBUFFER, gl_->framebuffer);
  glViewport(0, 0, width_, height_);
  glClearColor(0, 0, 0, 0);
  glClear(GL_COLOR_BUFFER_BIT);
  glDisable(GL_DEPTH_TEST);  // depth complexity: every fragment counts, in any order
  glEnable(GL_BLEND);
  glBlendEquation(GL_FUNC_ADD);
  glBlendFunc(GL_ONE, GL_ONE);
  if (cull) {
    glEnable(GL_CULL_FACE);
    glCullFace(GL_BACK);
    glFrontFace(GL_CCW);
  } else {
    glDisable(GL_CULL_FACE);
  }
  glUseProgram(gl_->program);
  glUniformMatrix4fv(gl_->view_projection, 1, GL_FALSE, view_projection.data());
  glBindVertexArray(gl_->vao);
  glBindBuffer(GL_ARRAY_BUFFER, gl_->vbo);
  glBufferData(GL_ARRAY_BUFFER, static_cast<GLsizeiptr>(vertices.size() * sizeof(float)),
               vertices.data(), GL_STREAM_DRAW);
  glEnableVertexAttribArray(0);
  glVertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 4 * sizeof(float), nullptr);
  glEnableVertexAttribArray(1);
  glVertexAttribPointer(1, 1, GL_FLOAT, GL_FALSE, 4 * sizeof(float),
                        reinterpret_cast<const void*>(3 * sizeof(float)));
  const GLsizei count = static_cast<GLsizei>(vertices.size() / 4);
  Result result;
  if (per_primitive != nullptr) {
    // One query per primitive, all issued before any result is read: no pipeline stall.
    const GLsizei primitives = count / vertices_per_primitive;
    per_primitive->assign(static_cast<size_t>(primitives), 0);
    std::vector<GLuint> queries(static_cast<size_t>(primitives));
    if (primitives > 0) {
      glGenQueries(primitives, queries.data());
    }
    for (GLsizei i = 0; i < primitives; ++i) {
      glBeginQuery(GL_SAMPLES_PASSED, queries[static_cast<size_t>(i)]);
      glDrawArrays(GL_TRIANGLES, i * vertices_per_primitive, vertices_per_primitive);
      glEndQuery(GL_SAMPLES_PASSED);
    }
    for (GLsizei i = 0; i < primitives; ++i) {
      GLuint samples = 0;
      glGetQueryObjectuiv(queries[static_cast<size_t>(i)], GL_QUERY_RESULT, &samples);
      (*per_primitive)[static_cast<size_t>(i)] = samples;
      result.samples_passed += samples;
    }
    if (primitives > 0) {
      glDeleteQueries(primitives, queries.data());
    }
  } else {
    glBeginQuery(GL_SAMPLES_PASSED, gl_->query);
    glDrawArrays(GL_TRIANGLES, 0, count);
    glEndQuery(GL_SAMPLES_PASSED);
    GLuint samples = 0;
    glGetQueryObjectuiv(gl_->query, GL_QUERY_RESULT, &samples);
    result.samples_passed = samples;
  }
  std::vector<float> bottom_up(static_cast<size_t>(width_) * static_cast<size_t>(height_));
  glReadBuffer(GL_COLOR_ATTACHMENT0);
  glReadPixels(0, 0, width_, height_, GL_RED, GL_FLOAT, bottom_up.data());
  if (const GLenum err = glGetError(); err != GL_NO_ERROR) {
    return absl::InternalError(absl::StrCat("OpenGL error ", err, " while counting fragments"));
  }
  result.per_pixel.resize(bottom_up.size());
  for (int y = 0; y < height_; ++y) {
    std::copy_n(&bottom_up[static_cast<size_t>(height_ - 1 - y) * width_], width_,
                &result.per_pixel[static_cast<size_t>(y) * width_]);
  }
  return result;
}

absl::StatusOr<RasterCounter::Result> RasterCounter::CountTriangles(
    const std::vector<Vec3>& points,
    const std::vector<float>& weights,
    const Mat4& view_projection) {
  std::vector<float> vertices;
  vertices.reserve(points.size() * 4);
  for (size_t i = 0; i < points.size(); ++i) {
    const float w = weights.empty() ? 1.0f : weights[i / 3];
    vertices.insert(vertices.end(), {points[i].x, points[i].y, points[i].z, w});
  }
  return Draw(vertices, 3, view_projection, /*cull=*/false, nullptr);
}

absl::StatusOr<RasterCounter::Result> RasterCounter::CountBoxes(const std::vector<Aabb>& boxes,
                                                                const std::vector<float>& weights,
                                                                const Mat4& view_projection,
                                                                const Vec3& eye,
                                                                std::vector<uint32_t>* footprints) {
  // A box around the eye shows only back faces: it covers everything; add it by hand.
  std::vector<float> vertices;
  std::vector<size_t> drawn;
  float everywhere = 0;
  for (size_t i = 0; i < boxes.size(); ++i) {
    const Aabb& b = boxes[i];
    const float w = weights.empty() ? 1.0f : weights[i];
    const bool contains_eye = eye.x >= b.lo.x && eye.x <= b.hi.x && eye.y >= b.lo.y &&
                              eye.y <= b.hi.y && eye.z >= b.lo.z && eye.z <= b.hi.z;
    if (contains_eye) {
      everywhere += w;
    } else {
      AppendBox(b, w, &vertices);
      drawn.push_back(i);
    }
  }
  std::vector<uint32_t> drawn_footprints;
  absl::StatusOr<Result> result = Draw(vertices, 36, view_projection, /*cull=*/true,
                                       footprints != nullptr ? &drawn_footprints : nullptr);
  if (!result.ok()) {
    return result.status();
  }
  if (everywhere != 0) {
    for (float& v : result->per_pixel) {
      v += everywhere;
    }
  }
  if (footprints != nullptr) {
    footprints->assign(boxes.size(), static_cast<uint32_t>(width_ * height_));
    for (size_t k = 0; k < drawn.size(); ++k) {
      (*footprints)[drawn[k]] = drawn_footprints[k];
    }
  }
  return result;
}

}  // namespace rendernode::renderer
