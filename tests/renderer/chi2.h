// Pearson chi-square goodness-of-fit test of a direction sampler against its pdf, in the manner
// of Mitsuba's and pbrt's BSDF tests: histogram in (cos theta, phi) cells of equal solid angle,
// expected counts from the pdf integrated over each cell, cells with few expected samples pooled.
#ifndef RENDERNODE_TESTS_RENDERER_CHI2_H_
#define RENDERNODE_TESTS_RENDERER_CHI2_H_

#include <functional>
#include <optional>
#include <string>

#include "renderer/core/math.h"
#include "renderer/core/sampling.h"

namespace rendernode::testing {

struct Chi2Result {
  double p_value = 0;
  double statistic = 0;
  int dof = 0;
  double sampled_fraction = 0;  // samples that produced a direction / samples drawn
  double integrated_pdf = 0;    // integral of the pdf over the sphere
};

Chi2Result Chi2Test(const std::function<std::optional<renderer::Vec3>(renderer::Pcg32&)>& sample,
                    const std::function<double(const renderer::Vec3&)>& pdf,
                    int cos_bins = 40,
                    int phi_bins = 80,
                    int samples = 1000000);

// Regularised upper incomplete gamma Q(a, x), for chi-square p-values.
double GammaQ(double a, double x);

}  // namespace rendernode::testing

#endif  // RENDERNODE_TESTS_RENDERER_CHI2_H_
