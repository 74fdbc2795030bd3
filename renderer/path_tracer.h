// Unidirectional path tracer with next-event estimation, multiple importance sampling (power
// heuristic) and Russian roulette. Internal to the renderer; the host uses Renderer.
#ifndef RENDERNODE_RENDERER_PATH_TRACER_H_
#define RENDERNODE_RENDERER_PATH_TRACER_H_

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "renderer/bsdf.h"
#include "renderer/embree_scene.h"
#include "renderer/lights.h"
#include "renderer/render_settings.h"
#include "renderer/sampling.h"
#include "renderer/scene.h"

namespace rendernode::renderer {

// Work done by the integrator, accumulated over the samples of one pixel (the performance image).
struct PathCounters {
  int64_t rays = 0;             // rtcIntersect1 + rtcOccluded1 calls
  int64_t misses = 0;           // intersection rays that hit nothing
  int max_depth = 0;            // deepest path (bounces) of the pixel
  int64_t texture_samples = 0;  // texture lookups
  int64_t texel_bytes = 0;      // bytes of texel data those lookups read
};

// What the pixel-centre camera ray sees, for the AOVs.
struct PrimaryHit {
  bool hit = false;
  float depth = 0;
  Vec3 normal;
  Vec3 albedo;
  uint32_t object_id = 0;
  Vec3 position;
  int object = -1;
};

class PathTracer {
 public:
  PathTracer(const Scene& scene, const EmbreeScene& geometry, const RenderSettings& settings);

  // Radiance arriving along the ray; `counters` accumulates the work it took.
  // `time` in [0, 1] over the shutter interval (motion blur).
  Vec3 Li(const Vec3& origin,
          const Vec3& dir,
          Pcg32& rng,
          PathCounters* counters,
          float time = 0) const;
  PrimaryHit TracePrimary(const Vec3& origin,
                          const Vec3& dir,
                          const Vec3& forward,
                          float time = 0) const;

 private:
  // The BSDF inputs at a shading point: the material's fixed ones, or its shade tree's.
  struct Shading {
    Vec3 color;
    float roughness = 0, metallic = 0, transmission = 0, ior = 1.5f;
    Vec3 emission;         // front-side radiance from a shade tree (varying emission only)
    Vec3 normal{0, 0, 0};  // shade-tree normal, world space; 0: the surface's
  };
  // `footprint`: the pixel's footprint in world units at the hit (for texture filtering).
  Shading Shade(const Material& material,
                const SurfaceHit& hit,
                const Vec3& dir,
                float footprint,
                PathCounters* counters) const;
  static AnyBsdf MakeBsdf(const Material& material, const Shading& s);
  static bool Transmissive(const Material& material, const Shading& s);
  // Next-event estimate at a surface point, MIS-weighted against BSDF sampling.
  Vec3 SampleDirect(const Bsdf& bsdf,
                    const Frame& frame,
                    const Vec3& wo,
                    const SurfaceHit& hit,
                    bool transmissive,
                    Pcg32& rng,
                    PathCounters* counters) const;
  Vec3 Offset(const SurfaceHit& hit, const Vec3& dir) const;
  // An emitting object's triangles in world space at this frame, for sampling by area.
  struct MeshEmitter {
    std::vector<std::array<Vec3, 3>> triangles;
    std::vector<Vec3> normals;  // unit geometric normals (the emitting side)
    std::vector<float> cdf;     // by area, triangles.size() + 1 entries
    float area = 0;
    Vec3 emission;
  };
  std::optional<LightSample> SampleMesh(const MeshEmitter& emitter,
                                        const Vec3& p,
                                        std::array<float, 2> u) const;
  // Solid-angle pdf of reaching `hit` (on the emitter) from `p` by SampleMesh.
  static float MeshPdf(const MeshEmitter& emitter, const Vec3& p, const SurfaceHit& hit);
  float LightSelectPdf() const { return 1.0f / static_cast<float>(scene_.lights.size()); }

  const Scene& scene_;
  const EmbreeScene& geometry_;
  const RenderSettings& settings_;
  int environment_ = -1;  // index of the environment light, or -1
  std::vector<MeshEmitter> emitters_;
  std::vector<int> emitter_of_light_;  // index into emitters_, or -1
  std::vector<int> light_of_object_;   // the mesh light of an emitting object, or -1
  float epsilon_;                      // ray offset, scaled with the scene
  float pixel_spread_ = 0;             // angle a pixel subtends at the camera (radians)
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_PATH_TRACER_H_
