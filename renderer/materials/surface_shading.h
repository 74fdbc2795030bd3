// Material evaluation at a surface point, shared by every technique and the AOVs: the BSDF
// inputs (a material's fixed ones, or its shade tree's evaluated at the hit) and the BSDF they
// make. Pure functions; thread-safe.
#ifndef RENDERNODE_RENDERER_MATERIALS_SURFACE_SHADING_H_
#define RENDERNODE_RENDERER_MATERIALS_SURFACE_SHADING_H_

#include "renderer/core/math.h"
#include "renderer/film/performance_image.h"
#include "renderer/geometry/embree_scene.h"
#include "renderer/materials/bsdf.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// The BSDF inputs at a shading point.
struct SurfaceShading {
  Vec3 color;
  float roughness = 0, metallic = 0, transmission = 0, ior = 1.5f;
  Vec3 emission;         // front-side radiance from a shade tree (varying emission only)
  Vec3 normal{0, 0, 0};  // shade-tree normal, world space; 0: the surface's
};

// Evaluates `material` at `hit`, seen along `dir`. `footprint`: the pixel's footprint in world
// units at the hit (for texture filtering). Texture work is added to `work` when given.
SurfaceShading ShadeSurface(const Scene& scene,
                            const Material& material,
                            const SurfaceHit& hit,
                            const Vec3& dir,
                            float footprint,
                            WorkCounters* work);

// The BSDF the shading makes: a material's built-in lobe, or for a shade tree one built-in
// lobe when the blend is at an end, else the mixture.
AnyBsdf MakeBsdf(const Material& material, const SurfaceShading& shading);

// Whether light passes through the surface (transmission), so both sides are shaded apart.
bool IsTransmissive(const Material& material, const SurfaceShading& shading);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_MATERIALS_SURFACE_SHADING_H_
