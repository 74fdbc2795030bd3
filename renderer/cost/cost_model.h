// The cold per-pixel cost prediction of thesis §3.1.1-3.1.3, before anything was rendered:
//   c0(p) = k_geo * G(p) + k_mat * M(p)                         (Eq. 1, seconds)
//   G(p)  = t_t * (n_t(p) + n_at(p)) + t_a * n_a(p)             (Eq. 4)
//   M(p)  = sum over shadow-BVH leaves l covering p of
//           (sum of the costs of l's distinct materials) / A_l  (Eq. 5-6, §3.1.3)
// n_t is the depth complexity (triangle fragments per pixel, depth test off), n_a the number of
// leaves of a shadow BVH (rtcBuildBVH) whose box covers p, n_at = sum of N_tri(l) / A_l, and A_l
// the leaf's footprint in pixels (docs/cost-model.md says why these definitions).
#ifndef RENDERNODE_RENDERER_COST_COST_MODEL_H_
#define RENDERNODE_RENDERER_COST_COST_MODEL_H_

#include <vector>

#include <absl/status/statusor.h>

#include "renderer/scene/render_settings.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

// Cost of shading one camera sample's worth of a material, in ray-equivalents. Behind an
// interface so that the shade-tree compiler can supply its own estimate later.
class MaterialCostModel {
 public:
  virtual ~MaterialCostModel() = default;
  virtual double Cost(const Material& material,
                      const Scene& scene,
                      const RenderSettings& settings) const = 0;
};

// Eq. 5 for this integrator: it picks one branch per vertex by Fresnel probability, so a chain
// of d interactions costs d + 1 rays, not 2^(d+1) - 1. The expected chain length follows from
// the continuation probability (albedo, or the hemispherical Schlick average
// F0 + (1 - F0) / 21 for metals), capped by max_depth; non-delta vertices add a shadow ray.
// Shade-tree materials add StaticCost(program) x kShadeOpRayCost per interaction: one weighted
// op of the bytecode against one ray. bench/shade_tree measures both: 4.3 ns per op and 126 ns
// per ray (one thread, a small scene) on the development machine, so 1/30; rays get dearer in
// bigger scenes, and the fitted k_mat absorbs the difference.
inline constexpr double kShadeOpRayCost = 1.0 / 30;

class BuiltinMaterialCost final : public MaterialCostModel {
 public:
  double Cost(const Material& material,
              const Scene& scene,
              const RenderSettings& settings) const override;
};

struct ComplexityFeatures {
  int width = 0;
  int height = 0;
  std::vector<float> n_t;   // triangle fragments per pixel
  std::vector<float> n_a;   // leaves covering the pixel
  std::vector<float> n_at;  // sum of leaf triangles per leaf footprint pixel
  std::vector<float> m;     // material complexity, ray-equivalents x samples per pixel
  int samples_per_pixel = 1;
  int triangles = 0;
  int leaves = 0;
  double seconds = 0;  // time it took to compute them
};

// Rasterises frame `frame` of the scene (OSMesa) and projects its shadow BVH. UNAVAILABLE if no
// OpenGL context can be made.
absl::StatusOr<ComplexityFeatures> ComputeComplexity(const Scene& scene,
                                                     int frame,
                                                     const RenderSettings& settings,
                                                     const MaterialCostModel& materials);

// Constants of Eq. 1 and 4; c0 in seconds. t_t and t_a start at the thesis' 1 us and 20 us.
// t_sample extends Eq. 1 with the cost every camera sample has whatever it sees (its primary
// ray, film update): without it pixels that see only the background are predicted free.
struct CostConstants {
  double k_geo = 1.0;
  double k_mat = 1e-6;
  double t_t = 1e-6;
  double t_a = 20e-6;
  double t_sample = 1e-7;
};

// c0 per pixel (Eq. 1).
std::vector<float> PredictCost(const ComplexityFeatures& features, const CostConstants& constants);

// The sound update: non-negative least squares of measured per-tile time on the per-tile sums
// of (n_t + n_at, n_a, M, samples). It calibrates t_t, t_a (seconds per operation, with
// k_geo = 1), k_mat and t_sample. `measured` is a per-pixel time map of the same size (the PI's
// time channel). INVALID_ARGUMENT for mismatched sizes.
absl::StatusOr<CostConstants> FitCostConstants(const ComplexityFeatures& features,
                                               const std::vector<float>& measured,
                                               int tile = 16);

// The thesis' own update (Eq. 2-3, on frame totals) followed by its rescaling by
// 1 / (k_geo + k_mat). Kept for comparison; the rescaling makes c0 unitless, so the node uses
// FitCostConstants.
CostConstants ThesisUpdate(const CostConstants& old,
                           const ComplexityFeatures& features,
                           double measured_seconds);

// Per-tile sums of the fit's features (n_t + n_at, n_a, M, samples) and of `measured`.
void TileFeatureRows(const ComplexityFeatures& features,
                     const std::vector<float>& measured,
                     int tile,
                     std::vector<std::vector<double>>* rows,
                     std::vector<double>* b);

// Constants from NNLS coefficients in TileFeatureRows order.
CostConstants ConstantsFromCoefficients(const std::vector<double>& beta);

// Solves min |A x - b| subject to x >= 0 for a few unknowns (exact, by trying every active set).
std::vector<double> NonNegativeLeastSquares(const std::vector<std::vector<double>>& rows,
                                            const std::vector<double>& b);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_COST_COST_MODEL_H_
