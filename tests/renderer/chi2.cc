#include "tests/renderer/chi2.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace rendernode::testing {
namespace {

using renderer::kPi;
using renderer::Vec3;

double GammaPSeries(double a, double x) {
  double sum = 1.0 / a;
  double term = sum;
  for (int n = 1; n < 100000; ++n) {
    term *= x / (a + n);
    sum += term;
    if (std::abs(term) < std::abs(sum) * 1e-15) {
      break;
    }
  }
  return sum * std::exp(-x + a * std::log(x) - std::lgamma(a));
}

double GammaQContinuedFraction(double a, double x) {
  // Modified Lentz evaluation of the continued fraction for Q(a, x).
  constexpr double kTiny = 1e-300;
  double b = x + 1 - a;
  double c = 1 / kTiny;
  double d = 1 / b;
  double h = d;
  for (int i = 1; i < 100000; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::abs(d) < kTiny)
      d = kTiny;
    c = b + an / c;
    if (std::abs(c) < kTiny)
      c = kTiny;
    d = 1 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1) < 1e-15) {
      break;
    }
  }
  return std::exp(-x + a * std::log(x) - std::lgamma(a)) * h;
}

}  // namespace

double GammaQ(double a, double x) {
  if (x <= 0) {
    return 1;
  }
  return x < a + 1 ? 1 - GammaPSeries(a, x) : GammaQContinuedFraction(a, x);
}

Chi2Result Chi2Test(const std::function<std::optional<Vec3>(renderer::Pcg32&)>& sample,
                    const std::function<double(const Vec3&)>& pdf,
                    int cos_bins,
                    int phi_bins,
                    int samples) {
  const int cells = cos_bins * phi_bins;
  std::vector<double> observed(cells, 0), expected(cells, 0);
  auto cell_of = [&](const Vec3& w) {
    const double c = std::clamp(static_cast<double>(w.z), -1.0, 1.0);
    double phi = std::atan2(static_cast<double>(w.y), static_cast<double>(w.x));
    if (phi < 0)
      phi += 2 * kPi;
    const int ic = std::min(cos_bins - 1, static_cast<int>((c + 1) / 2 * cos_bins));
    const int ip = std::min(phi_bins - 1, static_cast<int>(phi / (2 * kPi) * phi_bins));
    return ic * phi_bins + ip;
  };
  renderer::Pcg32 rng(12345, 678);
  int produced = 0;
  for (int i = 0; i < samples; ++i) {
    if (auto w = sample(rng)) {
      observed[cell_of(*w)] += 1;
      ++produced;
    }
  }
  // Midpoint rule on a sub-grid; each cell spans equal solid angle in (cos theta, phi).
  constexpr int kSub = 8;
  const double dc = 2.0 / cos_bins;
  const double dp = 2 * kPi / phi_bins;
  double total_pdf = 0;
  for (int ic = 0; ic < cos_bins; ++ic) {
    for (int ip = 0; ip < phi_bins; ++ip) {
      double integral = 0;
      for (int a = 0; a < kSub; ++a) {
        for (int b = 0; b < kSub; ++b) {
          const double c = -1 + dc * (ic + (a + 0.5) / kSub);
          const double phi = dp * (ip + (b + 0.5) / kSub);
          const double s = std::sqrt(std::max(0.0, 1 - c * c));
          const Vec3 w(static_cast<float>(s * std::cos(phi)), static_cast<float>(s * std::sin(phi)),
                       static_cast<float>(c));
          integral += pdf(w);
        }
      }
      integral *= dc * dp / (kSub * kSub);
      total_pdf += integral;
      expected[ic * phi_bins + ip] = integral * samples;
    }
  }
  // Pool cells with small expectations (in ascending order of expectation).
  std::vector<int> order(cells);
  for (int i = 0; i < cells; ++i)
    order[i] = i;
  std::sort(order.begin(), order.end(), [&](int a, int b) { return expected[a] < expected[b]; });
  double pooled_obs = 0, pooled_exp = 0, chi2 = 0;
  int dof = -1;
  for (int i : order) {
    if (expected[i] == 0) {
      if (observed[i] > samples * 1e-5) {
        // Samples where the pdf says none can be: a hard failure.
        return {0, 1e30, 1, static_cast<double>(produced) / samples, total_pdf};
      }
      continue;
    }
    if (expected[i] < 5) {
      pooled_obs += observed[i];
      pooled_exp += expected[i];
      continue;
    }
    const double diff = observed[i] - expected[i];
    chi2 += diff * diff / expected[i];
    ++dof;
  }
  if (pooled_exp > 0) {
    const double diff = pooled_obs - pooled_exp;
    chi2 += diff * diff / pooled_exp;
    ++dof;
  }
  Chi2Result r;
  r.statistic = chi2;
  r.dof = std::max(1, dof);
  r.p_value = GammaQ(r.dof / 2.0, chi2 / 2.0);
  r.sampled_fraction = static_cast<double>(produced) / samples;
  r.integrated_pdf = total_pdf;
  return r;
}

}  // namespace rendernode::testing
