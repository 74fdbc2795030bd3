// Warm per-pixel cost prediction (thesis §3.1.5, Eq. 7): the performance image of the nearest
// rendered frame of the same scene at the same resolution, optionally carried into the wanted
// frame along its motion, scaled to the wanted sample count.
//
// Motion: the velocity AOV maps a frame to the one before it, so a reference d frames away is
// warped with d times the velocity (linear motion over the gap; exact for d = 1, the identity
// for d = 0). Thread-safe if the store and renderer are.
#ifndef RENDERNODE_SERVER_COST_ESTIMATOR_H_
#define RENDERNODE_SERVER_COST_ESTIMATOR_H_

#include <memory>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "db/job_store.h"
#include "renderer/render_settings.h"

namespace rendernode::renderer {
class Renderer;
struct Scene;
}  // namespace rendernode::renderer

namespace rendernode::server {

struct CostPrediction {
  std::shared_ptr<const std::vector<float>> cost_map;  // predicted CPU seconds per pixel
  std::string source;                                  // human-readable provenance
  double valid_fraction = 1;                           // pixels not disoccluded by the warp
};

class CostEstimator {
 public:
  CostEstimator(db::JobStore& store, renderer::Renderer& renderer)
      : store_(store), renderer_(renderer) {}

  // FAILED_PRECONDITION when no frame of the scene at this resolution has a performance image;
  // DATA_LOSS when the reference's files are unreadable. `warp` traces an AOV-only preview of
  // the wanted frame (one ray per pixel) to carry the reference along its motion.
  absl::StatusOr<CostPrediction> Predict(const renderer::Scene& scene,
                                         int frame,
                                         const renderer::RenderSettings& settings,
                                         bool warp);

 private:
  db::JobStore& store_;
  renderer::Renderer& renderer_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_COST_ESTIMATOR_H_
