// Geometric optics at a smooth interface between dielectrics: Fresnel reflectance, refraction
// and reflection of directions. Shared by the BSDFs and the realistic lens.
#ifndef RENDERNODE_RENDERER_CORE_OPTICS_H_
#define RENDERNODE_RENDERER_CORE_OPTICS_H_

#include "renderer/core/math.h"

namespace rendernode::renderer {

// Unpolarised Fresnel reflectance of a dielectric interface; cos_theta_i < 0 means the ray
// arrives from inside.
float FresnelDielectric(float cos_theta_i, float eta);

// Refracts `wi` about normal `n` (same side as wi or not); false on total internal reflection.
// `etap` receives the relative index of refraction used.
bool Refract(const Vec3& wi, Vec3 n, float eta, float* etap, Vec3* wt);

inline Vec3 Reflect(const Vec3& wo, const Vec3& n) {
  return -wo + 2 * Dot(wo, n) * n;
}

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_OPTICS_H_
