#include "renderer/materials/surface_shading.h"

#include <algorithm>
#include <cmath>

#include "renderer/scene/mip_texture.h"
#include "renderer/shade/shade_material.h"

namespace rendernode::renderer {

SurfaceShading FromShadeOutputs(const Material& material, const ShadeOutputs& out) {
  SurfaceShading s;
  auto unit = [](float x) { return std::isfinite(x) ? std::clamp(x, 0.0f, 1.0f) : 0.0f; };
  s.color = Vec3(unit(out.base_color.x), unit(out.base_color.y), unit(out.base_color.z));
  s.roughness = unit(out.roughness);
  s.metallic = unit(out.metallic);
  s.transmission = unit(out.transmission);
  s.ior = std::isfinite(out.ior) ? std::clamp(out.ior, 1.0001f, 4.0f) : 1.5f;
  // A constant emission is the material's (a mesh light, sampled); only varying emission here.
  if (IsBlack(material.emission) && IsFinite(out.emission)) {
    s.emission = Max(out.emission, Vec3(0));
  }
  if (IsFinite(out.normal) && Dot(out.normal, out.normal) > 1e-12f) {
    s.normal = Normalize(out.normal);
  }
  return s;
}

SurfaceShading ShadeVaryingSurface(const Scene& scene,
                                   const Material& material,
                                   const SurfaceHit& hit,
                                   const Vec3& dir,
                                   float footprint,
                                   WorkCounters* counters) {
  const float uv_width = footprint * hit.uv_per_world;
  if (material.shader != nullptr) {
    ShadeInputs in;
    in.u = hit.u;
    in.v = hit.v;
    in.position = hit.p;
    in.normal = hit.ns;
    in.view = -dir;
    in.object_id =
        hit.object >= 0 ? static_cast<float>(scene.objects[static_cast<size_t>(hit.object)].id) : 0;
    in.footprint = uv_width;
    // The tangent frame: u's direction made orthogonal to the shading normal, v's on the side
    // the uv mapping puts it (mirrored uvs flip it); any frame without uvs.
    const Vec3 t = hit.dpdu - hit.ns * Dot(hit.ns, hit.dpdu);
    if (!material.shader->uses_tangent_frame()) {
      // Not read by this graph.
    } else if (Dot(t, t) > 1e-20f) {
      in.tangent = Normalize(t);
      in.bitangent = Cross(hit.ns, in.tangent);
      if (Dot(in.bitangent, hit.dpdv) < 0) {
        in.bitangent = -in.bitangent;
      }
    } else {
      const Frame frame = Frame::FromNormal(hit.ns);
      in.tangent = frame.ToWorld(Vec3(1, 0, 0));
      in.bitangent = frame.ToWorld(Vec3(0, 1, 0));
    }
    ShadeOutputs out;
    material.shader->Eval(in, &out);
    if (counters != nullptr && material.shader->texture_fetches() > 0) {
      const auto fetches = static_cast<int64_t>(material.shader->texture_fetches());
      counters->texture_samples += fetches;
      counters->texel_bytes += fetches * 8 * 6;  // trilinear: 8 half-float RGB texels
    }
    return FromShadeOutputs(material, out);
  }
  SurfaceShading s = ConstantShading(material);
  if (material.base_color_texture != nullptr) {
    if (counters != nullptr) {
      ++counters->texture_samples;
      counters->texel_bytes += 8 * 6;
    }
    s.color = material.base_color_texture->Sample(hit.u, hit.v, uv_width);
  }
  return s;
}

}  // namespace rendernode::renderer
