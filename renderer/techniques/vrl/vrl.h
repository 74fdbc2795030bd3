// Technique "vrl": virtual ray lights (Novák et al. 2012) for the light scattered by media
// (the fog and objects' interiors).
//
// For users: consistent (biased for few light paths: the frame's VRLs are one set of light
// paths shared by every pixel, so the error is smooth rather than noise). Before the frame,
// `vpl_sets` x `vpl_paths` light paths leave the lights and travel through the media as the
// path tracer's paths do (free-flight scattering, Henyey-Greenstein directions, surface
// bounces, interfaces stepped through); every stretch of a light path inside a medium becomes
// a virtual ray light carrying the flux that entered it. Along every stretch of a camera ray
// inside a medium, the camera then takes:
//   - light straight from the lights scattered once there (equiangular, one shadow ray);
//   - light scattered there that had scattered in a medium before, from the VRLs of one light
//     set: per VRL a point v on it (sampled by the inverse-sinh density of the two lines'
//     distance) and a point u on the camera ray (equiangular towards v), with
//     sigma_s(u) sigma_s(v) f(theta_u) f(theta_v) T T T V / |u - v|^2;
//   - light from surfaces scattered there (a point by the medium's fall-off, a direction by the
//     phase function, what the surface there reflects path traced);
// and what the ray's end sends back, path traced from there (emission, direct and indirect
// light, the media along those paths included), times the media's transmittance. Without any
// medium the technique has nothing to add to the path tracer and is refused
// (INVALID_ARGUMENT): use "path".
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
    const HomogeneousMedium* medium = nullptr;
    MediumStack stack;  // the interiors the stretch is in
  };
  // A stretch [t0, t1] of a camera ray o + t d in a medium, for a path in `stack`.
  struct CameraStretch {
    Vec3 o, d;
    const HomogeneousMedium* medium = nullptr;
    float t0 = 0, t1 = 0;
    MediumStack stack;
    float time = 0;
  };

  explicit VrlTechnique(const FrameInputs& inputs);
  void TraceLightPaths();
  // Light the medium scatters towards the camera along `c`, from the VRLs of `set`.
  Vec3 Gather(const CameraStretch& c, int set, Pcg32& rng, WorkCounters* work) const;
  // Light reflected by surfaces and scattered once towards the camera along `c`.
  Vec3 FromSurfaces(const CameraStretch& c, Pcg32& rng, WorkCounters* work) const;

  const FrameInputs inputs_;
  PathTracer path_;
  const SceneMedia& media_;
  std::vector<Vrl> vrls_;
  std::vector<size_t> set_begin_;
};

// The registry entry of the VRL technique.
TechniqueInfo VrlInfo();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_VRL_VRL_H_
