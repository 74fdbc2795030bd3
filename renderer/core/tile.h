// Pixel rectangles: tiles, regions and partition leaves.
#ifndef RENDERNODE_RENDERER_CORE_TILE_H_
#define RENDERNODE_RENDERER_CORE_TILE_H_

namespace rendernode::renderer {

struct TileRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // half-open pixel rectangle [x0, x1) x [y0, y1)

  int width() const { return x1 - x0; }
  int height() const { return y1 - y0; }
  long long area() const { return static_cast<long long>(width()) * height(); }
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  bool operator==(const TileRect&) const = default;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_TILE_H_
