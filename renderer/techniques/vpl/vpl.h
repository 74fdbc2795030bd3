// Technique "vpl": instant radiosity with virtual point lights.
//
// For users: biased by the clamp, made consistent again by bias compensation; on diffuse
// scenes it converges to the path tracer with structured, low-frequency error instead of
// noise. Before the frame, `vpl_sets` x `vpl_paths` light paths leave the lights (by their
// power) and every non-specular surface they reach keeps a virtual point light (the BSDF there
// and the flux that arrived). At a camera ray's first non-specular surface the direct light is
// sampled as by the path tracer, and the indirect light is gathered from the VPLs of one light
// set (chosen per sample) with one shadow ray each and the geometry term clamped at 1/d^2,
// d = vpl_clamp x the scene's diagonal (without the clamp a VPL near a surface paints a
// bright splotch). The energy the clamp removes is restored by Kollig-Keller bias
// compensation: a BSDF-sampled ray to the surfaces closer than that distance, weighted by the
// clamped fraction (1 - G_clamp / G) and shaded recursively the same way. Specular surfaces
// are followed as mirrors and glass (their emission counted); path lengths respect max_depth.
//
// Left out: light reaching a diffuse surface straight from a specular one (a caustic seen
// directly) has no VPL to come from, and VPLs on glossy surfaces re-emit by their BSDF, so
// sharp glossy inter-reflection is blotchy. Lights without inverse-square falloff are traced
// as if they had it. Rough glass is refused (it needs the path tracer).
#ifndef RENDERNODE_RENDERER_TECHNIQUES_VPL_VPL_H_
#define RENDERNODE_RENDERER_TECHNIQUES_VPL_VPL_H_

#include <vector>

#include "renderer/geometry/embree_scene.h"
#include "renderer/lights/light_set.h"
#include "renderer/materials/bsdf.h"
#include "renderer/techniques/technique.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {

class VplTechnique final : public Technique {
 public:
  explicit VplTechnique(const FrameInputs& inputs);

  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override;

  // Indirect light leaving `hit` (oriented for shading, seen along `dir`) by `bsdf`: the VPLs
  // of the set `rng` picks, and the compensation (for techniques that light surfaces
  // themselves and want only the indirect part).
  Vec3 IndirectAt(const SurfaceHit& hit,
                  const Vec3& dir,
                  const AnyBsdf& bsdf,
                  bool transmissive,
                  Pcg32& rng,
                  WorkCounters* work) const;

  // VPLs made for this frame (all sets).
  size_t vpl_count() const { return vpls_.size(); }

 private:
  struct Vpl {
    Vec3 p;
    Vec3 n;       // shading normal, on the side the light arrived from
    Vec3 ng;      // geometric normal, same side
    Frame frame;  // shading frame about n
    Vec3 wo;      // towards where the light came from, local
    AnyBsdf bsdf;
    Vec3 power;  // flux arrived, over the paths of its set
    int depth;   // surfaces on its light path, this one included
    float time;
  };
  // A non-specular surface point with its BSDF.
  struct ShadingPoint {
    SurfaceHit hit;
    Frame frame;
    Vec3 wo;  // local
    AnyBsdf bsdf{DiffuseBsdf(Vec3(0))};
    bool transmissive = false;
  };

  void TraceLightPaths();
  // Samples the BSDF at `x` to continue a path: false when it ends there.
  static bool Continue(const ShadingPoint& x, Pcg32& rng, Vec3* beta, Vec3* o, Vec3* d);
  // The BSDF at `hit` seen along `dir`; false for an emitter quad (no BSDF).
  bool Shade(SurfaceHit* hit,
             const Vec3& dir,
             float footprint,
             WorkCounters* work,
             ShadingPoint* out,
             Vec3* emission) const;
  // Light leaving a non-specular point towards wo: direct, gathered and compensated.
  Vec3 Reflected(const ShadingPoint& x, int vertex, int set, Pcg32& rng, WorkCounters* work) const;
  Vec3 Gather(const ShadingPoint& x, int vertex, int set, WorkCounters* work) const;
  Vec3 Compensate(const ShadingPoint& x, int vertex, int set, Pcg32& rng, WorkCounters* work) const;

  const Scene& scene_;
  const EmbreeScene& geometry_;
  const LightSet& lights_;
  const RenderSettings& settings_;
  int frame_;
  const CancellationToken* cancel_;
  float pixel_spread_;
  float frame_time_;  // light paths see the scene at the frame's own time
  float g_limit_;     // clamp of the geometry term, 1/m^2
  float clamp_distance_;
  std::vector<Vpl> vpls_;
  std::vector<size_t> set_begin_;  // vpls_ of set s: [set_begin_[s], set_begin_[s + 1])
};

// The registry entry of the VPL technique.
TechniqueInfo VplInfo();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_VPL_VPL_H_
