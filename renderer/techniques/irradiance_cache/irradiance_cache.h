// Technique "irradiance_cache": Ward-style irradiance caching with gradients, kept across the
// frames of a scene.
//
// For users: biased (interpolation smooths indirect light: fine detail of indirect shadows is
// lost), consistent in the record density. At a camera ray's first surface, if it is diffuse,
// the direct light is sampled as by the path tracer and the indirect light is interpolated
// from records: each record holds the indirect irradiance at a point, from `ic_samples`
// stratified cosine-weighted hemisphere rays, each followed by the path tracer (so indirect
// light of every order up to max_depth), with its rotational and translational gradients.
// Records are placed by a priming pass over the frame's pixel centres, coarse to fine (every
// 8th, 4th, 2nd pixel, then all), adding a record wherever the existing ones do not cover a
// centre, before any sample is taken; sample points the records miss (a jittered sample past
// an edge) take one path-traced indirect sample instead. Non-diffuse surfaces (glossy, mirror,
// glass, shade trees with metal or transmission) are path traced for the whole sample.
//
// Across frames: records are view-independent and stay with the scene (by content hash) in
// the renderer: the next frame reuses them, drops those whose visibility ball (the farthest
// surface their hemisphere rays hit; the whole scene if a ray escaped) a moving object's swept
// bounds touch (all of them when a moving object emits light: its light reaches records
// anywhere), and primes only what is left uncovered. Frames of one scene take the cache in
// turn (a frame waits for one still being built) and each renders with its own copy, so what a
// frame sees does not change under it. With a cache directory the records of every frame are
// also written there (atomically, by scene hash and frame): a frame rendered again, or resumed
// after a restart, finds exactly its records and renders the same image; another frame of the
// scene starts from the nearest stored one. At most width x height / 4 records are kept (the
// oldest frames' go first).
//
// Settings: ic_samples, ic_accuracy, ic_min_pixels, ic_max_pixels, max_depth. Refuses built-in
// conductors and dielectrics (the cache holds irradiance, which only a diffuse surface turns
// into radiance). Left out: emission that varies over a shade tree is found only by BSDF
// sampling, which this technique does not do at the first surface.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_IRRADIANCE_CACHE_IRRADIANCE_CACHE_H_
#define RENDERNODE_RENDERER_TECHNIQUES_IRRADIANCE_CACHE_IRRADIANCE_CACHE_H_

#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "renderer/techniques/irradiance_cache/irradiance_records.h"
#include "renderer/techniques/path/path_tracer.h"
#include "renderer/techniques/technique.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {

class IrradianceCacheTechnique final : public Technique {
 public:
  explicit IrradianceCacheTechnique(const FrameInputs& inputs);

  Vec3 Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const override;
  void ReportCounters(std::vector<std::pair<std::string, double>>* counters) const override;

  // The record the cache would make for the surface seen along a ray (for tests: gradients
  // against finite differences); empty when that surface is not diffuse.
  std::optional<IrradianceRecord> RecordAt(const Vec3& origin, const Vec3& dir, Pcg32& rng) const;
  // Indirect irradiance at a diffuse point from the records; empty where they do not cover it.
  std::optional<Vec3> IrradianceAt(const Vec3& p, const Vec3& n) const {
    Vec3 e;
    return records_->Interpolate(p, n, lookup_, &e) ? std::optional<Vec3>(e) : std::nullopt;
  }
  // The records this frame renders with.
  const IrradianceRecords& records() const { return *records_; }
  size_t records_computed() const { return computed_; }
  size_t records_reused() const { return reused_; }

 private:
  // A surface point as a record sees it.
  struct Site {
    SurfaceHit hit;  // oriented for shading
    bool diffuse = false;
  };
  Site SiteAt(const Vec3& origin, const Vec3& dir, float time, WorkCounters* work) const;
  IrradianceRecord ComputeRecord(const SurfaceHit& hit, Pcg32& rng, WorkCounters* work) const;
  // Records for every pixel centre of the frame the cache does not cover yet.
  void Prime(IrradianceRecords* records);
  // The records to start this frame from, and the frame they were made for.
  std::pair<std::shared_ptr<const IrradianceRecords>, int> Start(const std::string& dir) const;
  // The swept bounds of the objects that move between two frames; `emitter_moved` is set when
  // one of them emits light (which then reaches records anywhere).
  std::vector<Bounds3> MovedBetween(int from, int to, bool* emitter_moved) const;

  const FrameInputs inputs_;
  const Scene& scene_;
  const EmbreeScene& geometry_;
  const LightSet& lights_;
  const RenderSettings& settings_;
  PathTracer path_;
  IrradianceLookup lookup_;
  float diagonal_;
  std::shared_ptr<const IrradianceRecords> records_;
  size_t computed_ = 0;
  size_t reused_ = 0;
  size_t invalidated_ = 0;
};

// The registry entry of the irradiance cache.
TechniqueInfo IrradianceCacheInfo();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_IRRADIANCE_CACHE_IRRADIANCE_CACHE_H_
