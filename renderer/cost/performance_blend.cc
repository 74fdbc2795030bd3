#include "renderer/cost/performance_blend.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace rendernode::renderer {

double KPerfBound(double weight_sum, int n) {
  return weight_sum > 0 ? n / weight_sum : std::numeric_limits<double>::infinity();
}

std::vector<float> BlendPredictions(const std::vector<float>& c0,
                                    const std::vector<PerformanceReference>& refs,
                                    const BlendConstants& k) {
  if (refs.empty()) {
    return c0;
  }
  const int n = static_cast<int>(refs.size());
  std::vector<float> out(c0.size());
  for (size_t p = 0; p < c0.size(); ++p) {
    double weight_sum = 0, weighted_cost = 0;
    for (const PerformanceReference& r : refs) {
      const bool valid = r.valid == nullptr || (*r.valid)[p] != 0;
      const double w = valid ? std::exp(-k.k_img * std::abs(r.frame_distance)) : 0.0;
      weight_sum += w;
      weighted_cost += w * (*r.cost)[p];
    }
    const double k_perf = std::min(k.k_perf, KPerfBound(weight_sum, n));  // Eq. 10
    out[p] = static_cast<float>((1 - k_perf * weight_sum / n) * c0[p] +
                                k_perf * weighted_cost / n);  // Eq. 8
  }
  return out;
}

double FitKImg(const std::vector<std::pair<double, double>>& pairs) {
  double num = 0, den = 0;
  for (const auto& [d, rho] : pairs) {
    if (rho <= 0 || d == 0) {
      continue;  // no information (or no agreement at all: log undefined)
    }
    num += d * -std::log(std::min(1.0, rho));
    den += d * d;
  }
  return den > 0 ? num / den : 0;
}

double Agreement(const std::vector<float>& a,
                 const std::vector<float>& b,
                 const std::vector<uint8_t>* valid) {
  double n = 0, sa = 0, sb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (valid != nullptr && (*valid)[i] == 0)
      continue;
    n += 1;
    sa += a[i];
    sb += b[i];
  }
  if (n < 2)
    return 0;
  const double ma = sa / n, mb = sb / n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (valid != nullptr && (*valid)[i] == 0)
      continue;
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0;
}

}  // namespace rendernode::renderer
