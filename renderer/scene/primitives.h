// Procedural meshes for scene files and tests.
#ifndef RENDERNODE_RENDERER_SCENE_PRIMITIVES_H_
#define RENDERNODE_RENDERER_SCENE_PRIMITIVES_H_

#include <memory>

#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// UV sphere centred at the origin with smooth normals and (u, v) = (longitude, latitude) / 2pi.
std::shared_ptr<Mesh> MakeSphere(float radius, int segments);

// Square in the xz plane centred at the origin, normal +y, uv in [0, repeat]^2.
std::shared_ptr<Mesh> MakePlane(float size, float uv_repeat);

// Axis-aligned cube centred at the origin with flat faces (24 vertices) and per-face uvs.
std::shared_ptr<Mesh> MakeBox(float size);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SCENE_PRIMITIVES_H_
