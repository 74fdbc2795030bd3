// Motion compensation of performance images (thesis Eq. 7): carries a previous frame's
// per-pixel cost into the current frame along the current frame's velocity AOV.
//
// The velocity AOV of the current frame is the backward field: the surface seen at pixel p was
// at p - v(p) in the previous frame. Warping with it (a gather) never leaves holes; warping with
// the forward field would (see docs/cost-model.md). A pixel is valid when p - v(p) lies in
// the previous frame and the object seen there had the same id (disocclusions are rejected).
#ifndef RENDERNODE_RENDERER_COST_PERFORMANCE_WARP_H_
#define RENDERNODE_RENDERER_COST_PERFORMANCE_WARP_H_

#include <cstdint>
#include <vector>

#include "renderer/film/frame_images.h"

namespace rendernode::renderer {

struct WarpedChannel {
  std::vector<float> values;   // warped values; invalid pixels keep the previous frame's value
  std::vector<uint8_t> valid;  // 1 where the warp is trusted
  double valid_fraction = 0;
};

// `previous` and `previous_ids` are the previous frame's channel and id AOV; `current` holds
// the current frame's AOVs (a full render or an aovs_only preview), of the same size.
WarpedChannel WarpBackward(const std::vector<float>& previous,
                           const std::vector<uint32_t>& previous_ids,
                           const FrameImages& current);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_COST_PERFORMANCE_WARP_H_
