// Technique "raster" (and "raster+irradiance_cache", "raster+vpl"): deferred shading of a
// rasterised frame.
//
// For users: biased (shadow-map resolution and filtering, lights approximated as below, no
// indirect light unless asked for). Before the frame, the rasteriser (OpenGL through OSMesa)
// draws every object with the camera model's own projection into a G-buffer: per pixel centre
// the nearest surface's object, depth, position, normal and uv, so what it sees agrees with
// the ray tracer's pixel-centre AOVs. Materials are evaluated at every pixel: shade trees
// without textures by the shade-tree compiler's GLSL backend on the rasteriser, the others
// (built-in materials, textured shade trees) on the CPU. Each pixel is then lit with the same
// BSDFs the path tracer uses:
//   - point and spot lights: exactly, with a shadow cube map (`raster_shadow_size` texels a
//     side) filtered over 3x3 texels (percentage-closer filtering);
//   - directional lights: with an orthographic shadow map over the scene's bounding sphere;
//   - quad lights: as raster_area_samples^2 point emitters at the centres of a stratified
//     grid over the quad, each with its share of the quad's power, its cosine fall-off and its
//     own shadow cube (soft shadows from a few hard ones);
//   - the environment: as unoccluded ambient, albedo x its mean radiance;
//   - mesh lights light nothing (their emission is still seen);
//   - indirect light: `raster_ambient` x albedo, or with "raster+irradiance_cache" the
//     irradiance cache's records, with "raster+vpl" the VPLs (both made for this frame as by
//     those techniques).
// A camera sample takes the shaded value of the pixel its first hit projects to (or of a
// neighbouring pixel showing the same object); where none does (a silhouette between pixel
// centres), or the pixel's material is transmissive, it is path traced. Objects rendered by
// other techniques still see rasterised objects in their shadows, reflections and indirect
// light: those rays are traced as always. Glass (built-in dielectrics) is refused.
//
// Needs a rasteriser from the host (RendererOptions::raster_device); UNAVAILABLE otherwise.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_RASTER_RASTER_H_
#define RENDERNODE_RENDERER_TECHNIQUES_RASTER_RASTER_H_

#include <atomic>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "renderer/materials/surface_shading.h"
#include "renderer/techniques/irradiance_cache/irradiance_cache.h"
#include "renderer/techniques/path/path_tracer.h"
#include "renderer/techniques/raster/raster_device.h"
#include "renderer/techniques/technique.h"
#include "renderer/techniques/technique_registry.h"
#include "renderer/techniques/vpl/vpl.h"

namespace rendernode::renderer {

class RasterTechnique final : public Technique {
 public:
  enum class Indirect { kAmbient, kIrradianceCache, kVpl };

  // Rasterises and shades the frame. UNAVAILABLE without a rasteriser; INVALID_ARGUMENT for
  // more shadowed emitters than it keeps.
  static absl::StatusOr<std::unique_ptr<RasterTechnique>> Create(const FrameInputs& inputs,
                                                                 Indirect indirect);

  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override;
  void ReportCounters(std::vector<std::pair<std::string, double>>* counters) const override;

  // The camera's rasterised view (for tests: it must agree with the ray-traced AOVs).
  const RasterSurfaces& view() const { return view_; }
  // The shaded value of every pixel centre (valid where the view shows a surface).
  const std::vector<Vec3>& shaded() const { return radiance_; }

 private:
  // A point that casts shadow-mapped light: a point or spot light, or one sample of a quad.
  struct Emitter {
    size_t light = 0;
    std::array<float, 2> u{0.5f, 0.5f};  // the quad's point, as SampleLight takes it
    float share = 1;                     // of the light's power
    bool directional = false;
    Vec3 origin;                            // cube centre, or (directional) the map's eye
    Vec3 axis;                              // directional: the light's direction of travel
    std::array<Mat4, 6> view_projection{};  // cube faces (one for directional)
    std::array<std::vector<float>, 6> depth;
    float texel = 0;  // directional: world size of a texel
  };

  RasterTechnique(const FrameInputs& inputs, Indirect indirect);
  absl::Status Prepare();
  absl::Status DrawShadows(RasterDevice& device);
  absl::Status ShadeMaterials(RasterDevice& device, std::vector<SurfaceShading>* shading) const;
  Vec3 ShadePixel(size_t pixel, const SurfaceShading& shading, Pcg32& rng);
  // Fraction of 3x3 shadow-map texels around `p` that see it lit (1: unshadowed).
  float Visibility(const Emitter& e, const Vec3& p, const Vec3& n) const;

  const FrameInputs inputs_;
  const Indirect indirect_;
  PathTracer path_;
  std::unique_ptr<IrradianceCacheTechnique> cache_;
  std::unique_ptr<VplTechnique> vpls_;
  RasterSurfaces view_;
  std::vector<Emitter> emitters_;
  std::vector<Vec3> radiance_;
  std::vector<uint8_t> shadable_;  // 0 where the pixel is path traced instead
  Vec3 ambient_;                   // environment mean + raster_ambient
  float diagonal_ = 1;
  mutable std::atomic<int64_t> traced_{0};  // samples path traced instead
};

// The registry entries: "raster", "raster+irradiance_cache", "raster+vpl".
std::vector<TechniqueInfo> RasterInfos();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_RASTER_RASTER_H_
