#include "renderer/frame/tile_plan.h"

#include <algorithm>
#include <string>

#include <absl/strings/str_cat.h>

#include "renderer/frame/cost_partition.h"

namespace rendernode::renderer {

absl::StatusOr<std::vector<TileRect>> PlanTiles(const RenderSettings& s, int threads) {
  const TileRect region = s.RenderArea();
  if (region.empty() || region.x0 < 0 || region.y0 < 0 || region.x1 > s.width ||
      region.y1 > s.height) {
    return absl::InvalidArgumentError(
        absl::StrCat("region [", region.x0, ", ", region.x1, ") x [", region.y0, ", ", region.y1,
                     ") is empty or outside the ", s.width, "x", s.height, " frame"));
  }
  const bool needs_costs =
      s.subdivision != Subdivision::kFixed || s.tile_order == TileOrder::kCostDescending;
  if (!needs_costs) {
    return FixedTiles(region, s.tile_size);
  }
  const size_t pixels = static_cast<size_t>(s.width) * static_cast<size_t>(s.height);
  if (s.cost_map == nullptr || s.cost_map->size() != pixels) {
    return absl::InvalidArgumentError(
        absl::StrCat("the ", std::string(SubdivisionName(s.subdivision)),
                     " subdivision and cost order need a cost map of ", pixels, " values, got ",
                     s.cost_map ? s.cost_map->size() : 0));
  }
  const SummedAreaTable sat(s.width, s.height, *s.cost_map);
  std::vector<TileRect> tiles;
  switch (s.subdivision) {
    case Subdivision::kFixed:
      tiles = FixedTiles(region, s.tile_size);
      break;
    case Subdivision::kQuadTree: {
      constexpr int kTasksPerThread = 32;
      const double max_leaf = sat.Sum(region) / (kTasksPerThread * std::max(1, threads));
      tiles = QuadTreePartition(sat, region, max_leaf, 8);
      break;
    }
    case Subdivision::kKdTree:
      tiles =
          KdTreePartition(sat, region, static_cast<int>(FixedTiles(region, s.tile_size).size()));
      break;
    case Subdivision::kSortedPixels:
      tiles = FixedTiles(region, 1);
      break;
  }
  if (s.tile_order == TileOrder::kCostDescending) {
    SortByDescendingCost(sat, &tiles);
  }
  return tiles;
}

}  // namespace rendernode::renderer
