// Per-pixel fragment counting by rasterisation through OSMesa (llvmpipe, OpenGL 4.5
// compatibility), for the geometric complexity of thesis Eq. 4.
//
// Fragments are counted by additive blending of a per-primitive weight into an R32F colour
// target with the depth test OFF: the result is the depth complexity, independent of draw
// order (the thesis' depth-tested count depends on it; see docs/cost-model.md). One
// RasterCounter owns one OSMesa context and must be used from the thread that created it.
#ifndef RENDERNODE_RENDERER_COST_RASTER_COUNTER_H_
#define RENDERNODE_RENDERER_COST_RASTER_COUNTER_H_

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/core/transform.h"

namespace rendernode::renderer {

struct Aabb {
  Vec3 lo, hi;
};

class RasterCounter {
 public:
  // UNAVAILABLE if no OSMesa context can be made.
  static absl::StatusOr<std::unique_ptr<RasterCounter>> Create(int width, int height);
  ~RasterCounter();
  RasterCounter(const RasterCounter&) = delete;
  RasterCounter& operator=(const RasterCounter&) = delete;

  struct Result {
    std::vector<float> per_pixel;  // row-major, top row first
    uint64_t samples_passed = 0;   // GL_SAMPLES_PASSED over the whole draw
  };

  // Triangles as 3 world-space points each; every fragment adds `weight` (per triangle, or 1
  // when `weights` is empty). No culling.
  absl::StatusOr<Result> CountTriangles(const std::vector<Vec3>& triangle_points,
                                        const std::vector<float>& weights,
                                        const Mat4& view_projection);

  // Boxes drawn with back faces culled, so a box adds its weight exactly once to every pixel it
  // covers; a box containing the eye covers the whole image. `footprints` (if not null) gets
  // each box's covered pixel count from an occlusion query.
  absl::StatusOr<Result> CountBoxes(const std::vector<Aabb>& boxes,
                                    const std::vector<float>& weights,
                                    const Mat4& view_projection,
                                    const Vec3& eye,
                                    std::vector<uint32_t>* footprints);

 private:
  struct Gl;
  RasterCounter(int width, int height, std::unique_ptr<Gl> gl);
  absl::StatusOr<Result> Draw(const std::vector<float>& vertices,
                              int vertices_per_primitive,
                              const Mat4& view_projection,
                              bool cull,
                              std::vector<uint32_t>* per_primitive_samples);
  int width_, height_;
  std::unique_ptr<Gl> gl_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_COST_RASTER_COUNTER_H_
