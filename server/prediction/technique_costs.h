// What each rendering technique costs on this node: CPU seconds per camera sample of a pixel
// it renders, learned from every rendered frame's performance image (running mean) and kept in
// the node settings, so an estimate can say what the techniques chosen will cost.
// Thread-safe if the repository is.
#ifndef RENDERNODE_SERVER_PREDICTION_TECHNIQUE_COSTS_H_
#define RENDERNODE_SERVER_PREDICTION_TECHNIQUE_COSTS_H_

#include <optional>
#include <string>
#include <vector>

#include <absl/status/status.h>

#include "db/node_settings_repository.h"
#include "renderer/film/frame_images.h"

namespace rendernode::server {

class TechniqueCosts {
 public:
  explicit TechniqueCosts(db::NodeSettingsRepository& store) : store_(store) {}

  // Folds a frame's per-technique times in (frames whose pixels took `samples_per_pixel` on
  // average: fewer than the frame's count with adaptive sampling).
  absl::Status Learn(const std::vector<renderer::TechniqueShare>& shares, double samples_per_pixel);
  // Seconds per sample per pixel learned for `technique`; empty before its first frame.
  std::optional<double> SecondsPerSample(const std::string& technique);

 private:
  db::NodeSettingsRepository& store_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_PREDICTION_TECHNIQUE_COSTS_H_
