// Correlation statistics the benchmarks print: Pearson's r, and Spearman's rho as Pearson's r
// of the ranks (ties averaged).
#ifndef RENDERNODE_BENCH_RANK_STATS_H_
#define RENDERNODE_BENCH_RANK_STATS_H_

#include <algorithm>
#include <cmath>
#include <numeric>
#include <vector>

namespace rendernode::bench {

inline std::vector<double> Ranks(const std::vector<double>& v) {
  std::vector<size_t> idx(v.size());
  std::iota(idx.begin(), idx.end(), 0);
  std::sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  std::vector<double> r(v.size());
  for (size_t i = 0; i < idx.size();) {
    size_t j = i;
    while (j + 1 < idx.size() && v[idx[j + 1]] == v[idx[i]]) {
      ++j;
    }
    for (size_t k = i; k <= j; ++k) {
      r[idx[k]] = static_cast<double>(i + j) / 2.0;
    }
    i = j + 1;
  }
  return r;
}

inline double Pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = static_cast<double>(a.size());
  const double ma = std::accumulate(a.begin(), a.end(), 0.0) / n;
  const double mb = std::accumulate(b.begin(), b.end(), 0.0) / n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

}  // namespace rendernode::bench

#endif  // RENDERNODE_BENCH_RANK_STATS_H_
