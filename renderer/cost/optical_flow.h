// Motion between two frames without a velocity pass (thesis §3.1.5, second method): sparse
// Lucas-Kanade optical flow (OpenCV goodFeaturesToTrack + calcOpticalFlowPyrLK) densified by
// inverse-distance weighting of the nearest tracked features. Prefer the velocity AOV when it
// exists: it is exact for rendered frames (docs/cost-model.md).
#ifndef RENDERNODE_RENDERER_COST_OPTICAL_FLOW_H_
#define RENDERNODE_RENDERER_COST_OPTICAL_FLOW_H_

#include <array>
#include <vector>

#include <absl/status/statusor.h>

namespace rendernode::renderer {

struct DenseFlow {
  int width = 0;
  int height = 0;
  // Per pixel of the current frame: its position minus its position in the previous frame
  // (the same convention as the velocity AOV, so WarpBackward can use it).
  std::vector<std::array<float, 2>> velocity;
  int tracked_features = 0;
};

// `previous` and `current` are grey images in [0, 1], row-major, of the same size.
// FAILED_PRECONDITION when no feature can be tracked (a flat image).
absl::StatusOr<DenseFlow> LucasKanadeFlow(const std::vector<float>& previous,
                                          const std::vector<float>& current,
                                          int width,
                                          int height);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_COST_OPTICAL_FLOW_H_
