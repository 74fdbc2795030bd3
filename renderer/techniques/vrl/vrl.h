// Technique "vrl": virtual ray lights (Novák et al. 2012) for the light scattered by fog.
//
// For users: consistent (biased for few light paths: the frame's VRLs are one set of light
// paths shared by every pixel, so the error is smooth rather than noise). Before the frame,
// `vpl_sets` x `vpl_paths` light paths leave the lights and travel through the fog as the path
// tracer's paths do (free-flight scattering, Henyey-Greenstein directions, surface bounces);
// every stretch of a light path inside the fog becomes a virtual ray light carrying the flux
// that entered it. A camera ray then takes:
//   - the light its surface sends back, path traced from the surface (emission, direct and
//     indirect light, the fog along those paths included), times the fog's transmittance;
//   - the light the fog along the camera ray scatters towards the camera, from the VRLs of one
//     light set: per VRL a point v on it (sampled by the inverse-sinh density of the two lines'
//     distance) and a point u on the camera ray (equiangular towards v), with
//     sigma_s^2 f(theta_u) f(theta_v) T T T V / |u - v|^2.
// VRLs carry single scattering (a light's first stretch) and every higher order, so the camera
// ray takes no other in-scattering. Without fog the technique has nothing to add to the path
// tracer and is refused (INVALID_ARGUMENT): use "path".
#ifndef RENDERNODE_RENDERER_TECHNIQUES_VRL_VRL_H_
#define RENDERNODE_RENDERER_TECHNIQUES_VRL_VRL_H_

#include <optional>
#include <vector>

#include "renderer/techniques/media.h"
#include "renderer/techniques/path/path_tracer.h"
#include "renderer/techniques/technique.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {

class VrlTechnique final : public Technique {
 public:
  static absl::StatusOr<std::unique_ptr<VrlTechnique>> Create(const FrameInputs& inputs);

  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override;
  void ReportCounters(std::vector<std::pair<std::string, double>>* counters) const override;

 private:
  struct Vrl {
    Vec3 start;
    Vec3 dir;  // unit: the way the light travels
    float length = 0;
    Vec3 power;  // flux entering the stretch, over the paths of its set
  };

  explicit VrlTechnique(const FrameInputs& inputs);
  void TraceLightPaths();
  // Light the fog scatters towards o along [t0, t1] of o + t d, from the VRLs of `set`.
  Vec3 Gather(const Vec3& o,
              const Vec3& d,
              float t0,
              float t1,
              int set,
              float time,
              Pcg32& rng,
              WorkCounters* work) const;
  // Light reflected by surfaces and scattered once towards the camera on [t0, t1] of the ray.
  Vec3 FromSurfaces(const CameraRay& ray, float t0, float t1, Pcg32& rng, WorkCounters* work) const;

  const FrameInputs inputs_;
  PathTracer path_;
  Fog fog_;
  std::vector<Vrl> vrls_;
  std::vector<size_t> set_begin_;
};

// The registry entry of the VRL technique.
TechniqueInfo VrlInfo();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_VRL_VRL_H_
