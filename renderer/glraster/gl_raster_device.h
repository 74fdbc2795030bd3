// The raster technique's rasteriser on OpenGL 4.5 through OSMesa (llvmpipe): one offscreen
// context per device, used from the thread that made it.
#ifndef RENDERNODE_RENDERER_GLRASTER_GL_RASTER_DEVICE_H_
#define RENDERNODE_RENDERER_GLRASTER_GL_RASTER_DEVICE_H_

#include <memory>

#include <absl/status/statusor.h>

#include "renderer/techniques/raster/raster_device.h"

namespace rendernode::renderer {

// UNAVAILABLE when no OSMesa context can be made.
absl::StatusOr<std::unique_ptr<RasterDevice>> MakeGlRasterDevice();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_GLRASTER_GL_RASTER_DEVICE_H_
