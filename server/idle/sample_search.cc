#include "server/idle/sample_search.h"

#include <algorithm>
#include <cmath>

#include "common/status_macros.h"

namespace rendernode::server {

int SamplesFor(int n, double e, double tau, const SearchLimits& limits) {
  const double wanted =
      tau > 0 ? static_cast<double>(n) * (e / tau) * (e / tau) : limits.max_samples;
  const int g = std::max(1, limits.granularity);
  const double rounded = std::ceil(std::min(wanted, 1e9) / g) * g;
  return static_cast<int>(std::clamp(rounded, static_cast<double>(limits.min_samples),
                                     static_cast<double>(limits.max_samples)));
}

absl::StatusOr<SearchResult> ClosedFormSearch(
    int n0, double e0, double tau, const SearchLimits& limits, const ErrorOf& verify) {
  SearchResult r;
  r.renders = 1;  // the n0-sample render the halves came from
  r.samples_rendered = n0;
  r.samples = n0;
  r.error = e0;
  const double h = limits.hysteresis;
  int n = SamplesFor(n0, e0, tau, limits);
  if (std::abs(n - n0) <= h * n0) {
    r.met = e0 <= tau * (1 + h);
    return r;  // close enough to what was rendered: no change
  }
  for (int attempt = 0; attempt < 2; ++attempt) {
    RN_ASSIGN_OR_RETURN(const double e, verify(n));
    ++r.renders;
    r.samples_rendered += n;
    r.samples = n;
    r.error = e;
    r.met = e <= tau * (1 + h);
    if (r.met || n >= limits.max_samples) {
      return r;
    }
    n = SamplesFor(n, e, tau, limits);  // one correction from the verified point
  }
  return r;
}

absl::StatusOr<SearchResult> HalvingWalk(int n0,
                                         double tau,
                                         const SearchLimits& limits,
                                         const ErrorOf& error_of) {
  SearchResult r;
  const double h = limits.hysteresis;
  int n = std::clamp(n0, limits.min_samples, limits.max_samples);
  RN_ASSIGN_OR_RETURN(double e, error_of(n));
  r.renders = 1;
  r.samples_rendered = n;
  if (e <= tau) {
    // Halve while the half still meets tau with margin.
    while (r.renders < limits.max_steps && n / 2 >= limits.min_samples) {
      RN_ASSIGN_OR_RETURN(const double half, error_of(n / 2));
      ++r.renders;
      r.samples_rendered += n / 2;
      if (!(half < tau / (1 + h))) {
        break;
      }
      n /= 2;
      e = half;
    }
  } else {
    // Double back until tau is met.
    while (e > tau * (1 + h) && r.renders < limits.max_steps && n < limits.max_samples) {
      n = std::min(limits.max_samples, 2 * n);
      RN_ASSIGN_OR_RETURN(e, error_of(n));
      ++r.renders;
      r.samples_rendered += n;
    }
  }
  r.samples = n;
  r.error = e;
  r.met = e <= tau * (1 + h);
  return r;
}

}  // namespace rendernode::server
