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
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {

// The BSDF inputs at a shading point.
struct SurfaceShading {
  Vec3 color;
  float roughness = 0, metallic = 0, transmission = 0, ior = 1.5f;
  Vec3 emission;         // front-side radiance from a shade tree (varying emission only)
  Vec3 normal{0, 0, 0};  // shade-tree normal, world space; 0: the surface's
};

// The BSDF inputs of a material without a shade tree or texture: the same at every point.
inline SurfaceShading ConstantShading(const Material& material) {
  SurfaceShading s;
  s.color = material.base_color;
  s.roughness = material.roughness;
  s.ior = material.ior;
  s.metallic = material.type == MaterialType::kConductor ? 1 : 0;
  s.transmission =
      material.type == MaterialType::kDielectric || material.type == MaterialType::kInterface ? 1
                                                                                              : 0;
  return s;
}

// ShadeSurface of a material with a shade tree or a texture.
SurfaceShading ShadeVaryingSurface(const Scene& scene,
                                   const Material& material,
                                   const SurfaceHit& hit,
                                   const Vec3& dir,
                                   float footprint,
                                   WorkCounters* work);

// Evaluates `material` at `hit`, seen along `dir`. `footprint`: the pixel's footprint in world
// units at the hit (for texture filtering). Texture work is added to `work` when given. Inline
// for constant materials (every path vertex on them: no call, no result copied through memory).
inline SurfaceShading ShadeSurface(const Scene& scene,
                                   const Material& material,
                                   const SurfaceHit& hit,
                                   const Vec3& dir,
                                   float footprint,
                                   WorkCounters* work) {
  if (material.shader == nullptr && material.base_color_texture == nullptr) {
    return ConstantShading(material);
  }
  return ShadeVaryingSurface(scene, material, hit, dir, footprint, work);
}

// The BSDF inputs a shade tree's outputs make (clamped to their ranges; a non-finite value
// takes its default), whichever backend evaluated it.
SurfaceShading FromShadeOutputs(const Material& material, const ShadeOutputs& out);

// Whether light passes through the surface (transmission), so both sides are shaded apart.
// Inline with MakeBsdf: both run once per path vertex.
inline bool IsTransmissive(const Material& material, const SurfaceShading& s) {
  return material.shader != nullptr ? s.transmission > 0 && s.metallic < 1
                                    : material.type == MaterialType::kDielectric ||
                                          material.type == MaterialType::kInterface;
}

// Orients `hit` for shading a ray travelling along `dir`: the shade tree's normal (turned to the
// geometric normal's side) as the shading normal, and for an opaque surface both normals turned
// to the side the ray arrives from (opaque surfaces are two-sided). Returns whether the surface
// is transmissive. Inline: it runs once per path vertex.
inline bool OrientForShading(const Material& material,
                             const SurfaceShading& s,
                             const Vec3& dir,
                             SurfaceHit* hit) {
  const bool transmissive = IsTransmissive(material, s);
  if (!IsBlack(s.normal)) {
    hit->ns = Dot(s.normal, hit->ng) < 0 ? -s.normal : s.normal;
  }
  if (!transmissive && Dot(hit->ng, dir) > 0) {
    hit->ng = -hit->ng;
    hit->ns = -hit->ns;
  }
  return transmissive;
}

// The BSDF the shading makes: a material's built-in lobe, or for a shade tree one built-in
// lobe when the blend is at an end, else the mixture.
inline AnyBsdf MakeBsdf(const Material& material, const SurfaceShading& s) {
  const float alpha = s.roughness * s.roughness;
  if (material.shader == nullptr) {
    switch (material.type) {
      case MaterialType::kDiffuse:
        return AnyBsdf(DiffuseBsdf(s.color));
      case MaterialType::kConductor:
        return AnyBsdf(ConductorBsdf(s.color, alpha));
      case MaterialType::kDielectric:
        return AnyBsdf(DielectricBsdf(s.ior, alpha, s.color));
      case MaterialType::kInterface:  // straight through (the media techniques step over it)
        return AnyBsdf(DielectricBsdf(1, 0, Vec3(1)));
    }
  }
  // A shade tree: one built-in lobe when the blend is at an end, else the mixture.
  if (s.metallic >= 1) {
    return AnyBsdf(ConductorBsdf(s.color, alpha));
  }
  if (s.metallic <= 0 && s.transmission <= 0) {
    return AnyBsdf(DiffuseBsdf(s.color));
  }
  if (s.metallic <= 0 && s.transmission >= 1) {
    return AnyBsdf(DielectricBsdf(s.ior, alpha, s.color));
  }
  return AnyBsdf(MixBsdf(s.color, alpha, s.metallic, s.transmission, s.ior));
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_MATERIALS_SURFACE_SHADING_H_
