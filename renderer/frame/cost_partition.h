// Splitting a frame by predicted cost (thesis §3.1.4): a summed-area table over a per-pixel cost
// map, the quad-tree and kd-tree subdivisions, fixed buckets, and the orderings and schedules
// they are compared with. All functions are pure.
#ifndef RENDERNODE_RENDERER_FRAME_COST_PARTITION_H_
#define RENDERNODE_RENDERER_FRAME_COST_PARTITION_H_

#include <cstddef>
#include <vector>

#include "renderer/core/tile.h"

namespace rendernode::renderer {

// Cost of any rectangle in O(1): S(r) = I(x1,y1) - I(x0,y1) - I(x1,y0) + I(x0,y0).
class SummedAreaTable {
 public:
  // `cost` is row-major, width * height values (seconds, or any additive unit).
  SummedAreaTable(int width, int height, const std::vector<float>& cost);

  double Sum(const TileRect& r) const;
  double Total() const { return Sum({0, 0, width_, height_}); }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  double At(int x, int y) const { return table_[static_cast<size_t>(y) * (width_ + 1) + x]; }
  int width_;
  int height_;
  std::vector<double> table_;  // (width + 1) x (height + 1), first row and column zero
};

// Fixed square buckets of `size` pixels covering `region`, in scan order.
std::vector<TileRect> FixedTiles(const TileRect& region, int size);

// Quad-tree: a node is split in four while its cost exceeds `max_leaf_cost` and both sides are
// at least 2 * `min_size`. Leaves in depth-first order.
std::vector<TileRect> QuadTreePartition(const SummedAreaTable& sat,
                                        const TileRect& region,
                                        double max_leaf_cost,
                                        int min_size);

// kd-tree into exactly `k` regions of (as nearly as pixels allow) equal cost: split the longer
// axis where the left part holds floor(k/2)/k of the cost, recurse with floor(k/2) and the rest.
std::vector<TileRect> KdTreePartition(const SummedAreaTable& sat, const TileRect& region, int k);

// Sorts tiles by descending cost (the LPT order of a dynamic queue); ties keep scan order.
void SortByDescendingCost(const SummedAreaTable& sat, std::vector<TileRect>* tiles);

// Makespan of a dynamic queue: tasks are taken in the given order by whichever of `workers`
// becomes free first.
double DynamicQueueMakespan(const std::vector<double>& costs_in_order, int workers);
// Makespan when task i runs on worker i % workers with no sharing (static assignment).
double StaticMakespan(const std::vector<double>& costs, int workers);
// Pixels sorted by descending cost, each dealt to the least-loaded worker (LPT per pixel).
double SortedPixelsMakespan(const std::vector<float>& pixel_costs, int workers);
// Parallel efficiency: total work / (workers * makespan); 1 is perfect.
double Efficiency(double total, int workers, double makespan);

// Costs of tiles measured on a (possibly different) cost map.
std::vector<double> TileCosts(const SummedAreaTable& sat, const std::vector<TileRect>& tiles);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_COST_PARTITION_H_
