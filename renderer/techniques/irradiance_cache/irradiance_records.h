// The records of an irradiance cache and the space they are looked up in. A record holds the
// indirect irradiance arriving at one surface point (view-independent) with its rotational and
// translational gradients (Ward & Heckbert 1992, the translational one in the form of Krivanek
// et al. 2005), the harmonic-mean distance of the surfaces around it, and the radius of its
// visibility ball (what moving objects must stay clear of for it to remain valid).
//
// Interpolation uses Tabellion & Lamorlette's weight, w = 1 - max(|p - p_i| / rho_i,
// sqrt(1 - n.n_i) / sqrt(1 - cos 10deg)), over the records with w > 0 that are not in front of
// p; rho_i is the record's radius times the accuracy factor, clamped to [min, max] pixels of
// the current frame at the record (so the same records serve a moving camera). Radii are
// clamped by the neighbours' (R_i <= R_j + |p_i - p_j|) and by the gradient (R_i <= E_i /
// |grad_t E_i|) when a record is added.
//
// Immutable once built for a frame (a frame renders with its own copy); not thread-safe while
// records are added.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_IRRADIANCE_CACHE_IRRADIANCE_RECORDS_H_
#define RENDERNODE_RENDERER_TECHNIQUES_IRRADIANCE_CACHE_IRRADIANCE_RECORDS_H_

#include <array>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "renderer/core/math.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

struct IrradianceRecord {
  Vec3 p;
  Vec3 n;
  Vec3 e;                      // indirect irradiance, W/m^2 per channel
  std::array<Vec3, 3> grad_r;  // rotational gradient of each channel (world space)
  std::array<Vec3, 3> grad_t;  // translational gradient of each channel (world space)
  float radius = 0;            // harmonic mean distance of the hemisphere's hits, clamped
  float reach = 0;             // radius of the grid cells it was filed in (rho never exceeds it)
  float visibility = 0;        // farthest hit: objects moving within it invalidate the record
  int frame = 0;               // frame it was computed for
};

// How records are weighted and clamped.
struct IrradianceLookup {
  float accuracy = 0.5f;  // rho = accuracy * radius (before the pixel clamps)
  float min_pixels = 1.5f;
  float max_pixels = 12.0f;
  Vec3 eye;                 // the frame's camera position
  float pixel_spread = 0;   // angle of one pixel: footprint = spread * distance to the eye
  float min_weight = 0.5f;  // sum of weights that counts as covered
};

class IrradianceRecords {
 public:
  // `cell` is the grid's cell size (a fraction of the scene's diagonal).
  explicit IrradianceRecords(float cell) : cell_(cell) {}

  size_t size() const { return records_.size(); }
  const std::vector<IrradianceRecord>& records() const { return records_; }
  float cell() const { return cell_; }

  // Interpolated irradiance at (p, n); false when the weights sum to less than
  // lookup.min_weight (the point is not covered).
  bool Interpolate(const Vec3& p, const Vec3& n, const IrradianceLookup& lookup, Vec3* e) const;
  // Adds a record (its radius clamped by the neighbours' and theirs by it).
  void Add(IrradianceRecord record, const IrradianceLookup& lookup);
  // Drops the records that a box of `moved` (swept by a moving object) may have changed: one
  // inside the record's visibility ball that, seen from the record, is large enough that
  // (half its diagonal / its distance)^2 exceeds `tolerance` (about the fraction of the
  // hemisphere it covers). Returns how many were dropped.
  size_t Invalidate(const std::vector<Bounds3>& moved, float tolerance);
  // Keeps the `count` most recently computed records (by frame; within a frame, those
  // added first: the coarse priming levels). Returns how many were dropped.
  size_t KeepNewest(size_t count);

  // Binary file of the records, for the state directory; Read checks every field and refuses
  // anything malformed (INVALID_ARGUMENT naming the file).
  absl::Status Write(const std::string& path, const std::string& scene_hash, int frame) const;
  static absl::StatusOr<IrradianceRecords> Read(const std::string& path,
                                                const std::string& scene_hash,
                                                int frame,
                                                float cell);

 private:
  float Rho(const IrradianceRecord& r, const IrradianceLookup& lookup) const;
  // Replaces the records by `kept` and files them again.
  void Refile(std::vector<IrradianceRecord> kept);
  uint64_t Key(int x, int y, int z) const;
  void File(uint32_t index);
  template <typename Visit>
  void ForEachNear(const Vec3& p, float radius, Visit visit) const;

  float cell_;
  std::vector<IrradianceRecord> records_;
  std::unordered_map<uint64_t, std::vector<uint32_t>> grid_;
  std::vector<uint32_t> large_;  // records reaching more than a few cells: scanned always
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_IRRADIANCE_CACHE_IRRADIANCE_RECORDS_H_
