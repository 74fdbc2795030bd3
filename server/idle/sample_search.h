// Finding the fewest samples per pixel whose error stays under a threshold tau, two ways:
//   - the closed form: Monte Carlo error falls as 1/sqrt(N), so from the error e0 of n0
//     samples (measured from two independent halves of one n0-sample render, without a
//     reference), N* = n0 (e0 / tau)^2; one render of N* verifies it, and one correction
//     follows if it misses tau by more than the hysteresis;
//   - the walk the thesis describes: halve N while the error of N/2 stays under tau (by the
//     hysteresis margin), double it while the error of N is over tau; one render per step.
// Both report what they spent, so the two can be compared on the same frames (bench/deadline,
// the trials table). Pure logic: the caller renders and measures.
#ifndef RENDERNODE_SERVER_IDLE_SAMPLE_SEARCH_H_
#define RENDERNODE_SERVER_IDLE_SAMPLE_SEARCH_H_

#include <cstdint>
#include <functional>

#include <absl/status/statusor.h>

namespace rendernode::server {

struct SearchLimits {
  int min_samples = 1;
  int max_samples = 1 << 16;
  int granularity = 1;      // counts are rounded up to a multiple of this
  double hysteresis = 0.1;  // a change of under 10% is no change; a miss of under 10% no miss
  int max_steps = 16;       // renders the walk may take
};

struct SearchResult {
  int samples = 0;               // the count chosen
  double error = 0;              // its measured error (rel_rmse)
  int renders = 0;               // renders spent
  int64_t samples_rendered = 0;  // their samples per pixel, summed: what the search cost
  bool met = false;              // error <= tau (1 + hysteresis)
};

// The error of a render of `samples` samples per pixel (rendering it).
using ErrorOf = std::function<absl::StatusOr<double>(int samples)>;

// `e0`: the error of `n0` samples, measured from halves of one render (counted as spent).
absl::StatusOr<SearchResult> ClosedFormSearch(
    int n0, double e0, double tau, const SearchLimits& limits, const ErrorOf& verify);

absl::StatusOr<SearchResult> HalvingWalk(int n0,
                                         double tau,
                                         const SearchLimits& limits,
                                         const ErrorOf& error_of);

// N (e / tau)^2 rounded up to the granularity and clamped to the limits.
int SamplesFor(int n, double e, double tau, const SearchLimits& limits);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_IDLE_SAMPLE_SEARCH_H_
