#include "renderer/frame/cost_partition.h"

#include <algorithm>
#include <functional>
#include <numeric>
#include <queue>

namespace rendernode::renderer {

SummedAreaTable::SummedAreaTable(int width, int height, const std::vector<float>& cost)
    : width_(width), height_(height), table_(static_cast<size_t>(width + 1) * (height + 1), 0.0) {
  for (int y = 0; y < height; ++y) {
    double row = 0;
    for (int x = 0; x < width; ++x) {
      row += cost[static_cast<size_t>(y) * width + x];
      table_[static_cast<size_t>(y + 1) * (width + 1) + x + 1] = At(x + 1, y) + row;
    }
  }
}

double SummedAreaTable::Sum(const TileRect& r) const {
  if (r.empty()) {
    return 0;
  }
  return At(r.x1, r.y1) - At(r.x0, r.y1) - At(r.x1, r.y0) + At(r.x0, r.y0);
}

std::vector<TileRect> FixedTiles(const TileRect& region, int size) {
  std::vector<TileRect> tiles;
  for (int y = region.y0; y < region.y1; y += size) {
    for (int x = region.x0; x < region.x1; x += size) {
      tiles.push_back({x, y, std::min(region.x1, x + size), std::min(region.y1, y + size)});
    }
  }
  return tiles;
}

namespace {

void QuadSplit(const SummedAreaTable& sat,
               const TileRect& r,
               double max_leaf_cost,
               int min_size,
               std::vector<TileRect>* leaves) {
  const bool can_split = r.width() >= 2 * min_size && r.height() >= 2 * min_size;
  if (!can_split || sat.Sum(r) <= max_leaf_cost) {
    leaves->push_back(r);
    return;
  }
  const int mx = r.x0 + r.width() / 2;
  const int my = r.y0 + r.height() / 2;
  for (const TileRect& child : {TileRect{r.x0, r.y0, mx, my}, TileRect{mx, r.y0, r.x1, my},
                                TileRect{r.x0, my, mx, r.y1}, TileRect{mx, my, r.x1, r.y1}}) {
    QuadSplit(sat, child, max_leaf_cost, min_size, leaves);
  }
}

void KdSplit(const SummedAreaTable& sat, const TileRect& r, int k, std::vector<TileRect>* out) {
  const bool horizontal = r.width() >= r.height();  // split the longer axis
  const int extent = horizontal ? r.width() : r.height();
  if (k <= 1 || extent < 2) {
    out->push_back(r);
    return;
  }
  const int k_left = k / 2;
  const double target = sat.Sum(r) * k_left / k;
  auto left_of = [&](int cut) {
    return horizontal ? TileRect{r.x0, r.y0, r.x0 + cut, r.y1}
                      : TileRect{r.x0, r.y0, r.x1, r.y0 + cut};
  };
  // Smallest cut whose left part reaches the target (the left sum is monotone in the cut).
  int lo = 1, hi = extent - 1;
  while (lo < hi) {
    const int mid = (lo + hi) / 2;
    if (sat.Sum(left_of(mid)) >= target) {
      hi = mid;
    } else {
      lo = mid + 1;
    }
  }
  // Of the cut and the one before, take the closer to the target.
  if (lo > 1 && target - sat.Sum(left_of(lo - 1)) < sat.Sum(left_of(lo)) - target) {
    --lo;
  }
  const TileRect left = left_of(lo);
  const TileRect right =
      horizontal ? TileRect{r.x0 + lo, r.y0, r.x1, r.y1} : TileRect{r.x0, r.y0 + lo, r.x1, r.y1};
  KdSplit(sat, left, k_left, out);
  KdSplit(sat, right, k - k_left, out);
}

}  // namespace

std::vector<TileRect> QuadTreePartition(const SummedAreaTable& sat,
                                        const TileRect& region,
                                        double max_leaf_cost,
                                        int min_size) {
  std::vector<TileRect> leaves;
  QuadSplit(sat, region, max_leaf_cost, std::max(1, min_size), &leaves);
  return leaves;
}

std::vector<TileRect> KdTreePartition(const SummedAreaTable& sat, const TileRect& region, int k) {
  std::vector<TileRect> regions;
  KdSplit(sat, region, std::max(1, k), &regions);
  return regions;
}

void SortByDescendingCost(const SummedAreaTable& sat, std::vector<TileRect>* tiles) {
  std::stable_sort(tiles->begin(), tiles->end(),
                   [&](const TileRect& a, const TileRect& b) { return sat.Sum(a) > sat.Sum(b); });
}

std::vector<double> TileCosts(const SummedAreaTable& sat, const std::vector<TileRect>& tiles) {
  std::vector<double> costs;
  costs.reserve(tiles.size());
  for (const TileRect& t : tiles) {
    costs.push_back(sat.Sum(t));
  }
  return costs;
}

double DynamicQueueMakespan(const std::vector<double>& costs_in_order, int workers) {
  std::priority_queue<double, std::vector<double>, std::greater<>> free_at;
  for (int w = 0; w < workers; ++w) {
    free_at.push(0);
  }
  double makespan = 0;
  for (double c : costs_in_order) {
    const double t = free_at.top() + c;
    free_at.pop();
    free_at.push(t);
    makespan = std::max(makespan, t);
  }
  return makespan;
}

double StaticMakespan(const std::vector<double>& costs, int workers) {
  std::vector<double> load(static_cast<size_t>(workers), 0);
  for (size_t i = 0; i < costs.size(); ++i) {
    load[i % load.size()] += costs[i];
  }
  return *std::max_element(load.begin(), load.end());
}

double SortedPixelsMakespan(const std::vector<float>& pixel_costs, int workers) {
  std::vector<double> sorted(pixel_costs.begin(), pixel_costs.end());
  std::sort(sorted.begin(), sorted.end(), std::greater<>());
  return DynamicQueueMakespan(sorted, workers);  // least-loaded first == first free
}

double Efficiency(double total, int workers, double makespan) {
  return makespan > 0 ? total / (workers * makespan) : 1.0;
}

}  // namespace rendernode::renderer
