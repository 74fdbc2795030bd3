// Memory a frame needs, estimated before it is rendered so that jobs which would exceed a
// memory limit are refused instead of failing part-way.
#ifndef RENDERNODE_RENDERER_FRAME_FRAME_MEMORY_H_
#define RENDERNODE_RENDERER_FRAME_FRAME_MEMORY_H_

#include <cstdint>

#include "renderer/scene/render_settings.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// Bytes a frame of `scene` at `settings` needs beyond what the loaded scene already holds:
// frame buffers, accumulation and performance image, the per-frame world-space geometry and
// its BVH. An upper estimate.
int64_t EstimateFrameMemory(const Scene& scene, const RenderSettings& settings);
// Bytes the loaded scene itself holds (meshes and textures, each counted once).
int64_t SceneMemory(const Scene& scene);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_FRAME_MEMORY_H_
