// Tile planning (thesis §3.1.4): how a frame (or its region) is cut into tasks for the render
// threads, and in which order the dynamic queue hands them out.
#ifndef RENDERNODE_RENDERER_FRAME_TILE_PLAN_H_
#define RENDERNODE_RENDERER_FRAME_TILE_PLAN_H_

#include <vector>

#include <absl/status/statusor.h>

#include "renderer/core/tile.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::renderer {

// The tiles of a frame in the order a dynamic queue hands them to threads (see
// RenderSettings::subdivision and ::tile_order). INVALID_ARGUMENT for a region outside the
// frame, or a cost-driven plan without a cost map of the frame's size.
absl::StatusOr<std::vector<TileRect>> PlanTiles(const RenderSettings& settings, int threads);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_TILE_PLAN_H_
