// What the raster technique needs from a rasteriser: the frame's triangles drawn through a
// view with the depth test, giving per pixel the nearest surface's object, its depth along the
// view, and (for the camera's view) its position, normal and uv. The OpenGL implementation
// (OSMesa) is in renderer/glraster; hosts hand a factory to the renderer
// (RendererOptions::raster_device), so programs that never rasterise do not load OpenGL.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_RASTER_RASTER_DEVICE_H_
#define RENDERNODE_RENDERER_TECHNIQUES_RASTER_RASTER_DEVICE_H_

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "renderer/core/math.h"
#include "renderer/core/transform.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

// A frame's triangles in world space, three vertices each.
struct RasterMesh {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;  // per vertex; the face normal where the mesh has none
  std::vector<std::array<float, 2>> uvs;
  std::vector<uint32_t> objects;  // per triangle: scene object index + 1
};

// One view rasterised, rows top first.
struct RasterSurfaces {
  int width = 0, height = 0;
  std::vector<uint32_t> object;  // scene object index + 1; 0 where nothing was drawn
  // With a nonzero axis, (p - origin).axis (the camera's depth along its forward direction,
  // or a sun's); else |p - origin| (distance to a point light). +inf where nothing was drawn.
  std::vector<float> depth;
  // Only when asked for (the camera's view): world position, interpolated normal, uv.
  std::vector<Vec3> position, normal;
  std::vector<std::array<float, 2>> uv;
};

class RasterDevice {
 public:
  virtual ~RasterDevice() = default;
  // The triangles the draws that follow rasterise.
  virtual absl::Status Upload(const RasterMesh& mesh) = 0;
  // Draws them through `view_projection` (column-major, OpenGL clip space) into a
  // width x height view with the depth test; `surfaces` also returns positions, normals, uvs.
  virtual absl::StatusOr<RasterSurfaces> Draw(const Mat4& view_projection,
                                              int width,
                                              int height,
                                              const Vec3& origin,
                                              const Vec3& axis,
                                              bool surfaces) = 0;
  // Evaluates a shade tree that samples no texture at every point, by its GLSL backend.
  virtual absl::StatusOr<std::vector<ShadeOutputs>> EvalMaterial(
      const ShadeProgram& program, const std::vector<ShadeInputs>& points) = 0;
};

using RasterDeviceFactory = std::function<absl::StatusOr<std::unique_ptr<RasterDevice>>()>;

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_RASTER_RASTER_DEVICE_H_
