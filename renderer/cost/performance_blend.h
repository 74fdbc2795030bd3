// Blending the cold prediction with performance images of nearby frames (thesis Eq. 8-11).
//
// Eq. 8 per pixel, with w_i(p) = V_i(p) * exp(-k_img * |df_i|) and n references:
//   c(p) = (1 - k_perf * sum_i w_i(p) / n) * c0(p) + k_perf * sum_i w_i(p) * c_i(p) / n
// V_i is the warp's validity (0 where disoccluded) and |df_i| the frame distance of reference i.
// The weights sum to one; Eq. 10 (k_perf < n / sum_i w_i) keeps them non-negative, and is
// enforced per pixel. Eq. 11's closed form for k_img is not an identity (docs/cost-model.md
// says why); FitKImg estimates it by least squares on log-agreement instead. Eq. 9's update of
// k_perf is not applied: k_perf stays at its default of 1 (a reference weighs by its warp
// validity and distance alone), within the Eq. 10 bound.
#ifndef RENDERNODE_RENDERER_COST_PERFORMANCE_BLEND_H_
#define RENDERNODE_RENDERER_COST_PERFORMANCE_BLEND_H_

#include <cstdint>
#include <utility>
#include <vector>

namespace rendernode::renderer {

struct PerformanceReference {
  const std::vector<float>* cost = nullptr;     // warped into the wanted frame, seconds
  const std::vector<uint8_t>* valid = nullptr;  // null: every pixel valid
  double frame_distance = 1;                    // |df|
};

// Defaults: a reference one frame away weighs e^-0.1 = 0.90, ten frames away 0.37. The cold
// model is much less accurate than a warped PI, hence the slow decay.
struct BlendConstants {
  double k_perf = 1.0;
  double k_img = 0.1;
};

// Eq. 8 with the Eq. 10 bound applied per pixel.
std::vector<float> BlendPredictions(const std::vector<float>& c0,
                                    const std::vector<PerformanceReference>& references,
                                    const BlendConstants& constants);

// Largest k_perf Eq. 10 allows for weights summing to `weight_sum` over n references.
double KPerfBound(double weight_sum, int n);

// k_img from (frame distance, agreement in (0, 1]) pairs, modelling agreement = exp(-k * d):
// least squares through the origin on -ln(agreement).
double FitKImg(const std::vector<std::pair<double, double>>& distance_agreement);

// Pearson correlation of two maps over the pixels where `valid` is set (all if null).
double Agreement(const std::vector<float>& a,
                 const std::vector<float>& b,
                 const std::vector<uint8_t>* valid);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_COST_PERFORMANCE_BLEND_H_
