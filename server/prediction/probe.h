// Cold prediction by a probe render: what a frame of a scene the node has never rendered will
// cost, measured on the frame itself at a small fraction of its cost.
//
// The probe renders the frame at half its resolution (a quarter of the pixels) twice, at 1 and
// at 4 samples per pixel, after a render at a quarter of the resolution that loads what a first
// render loads (textures, compiled shaders, every render thread's caches) and the frame would
// not pay again. Every pixel is timed through the performance image. Over the whole probe, the
// difference of the two renders over 3 is the time per sample and the rest of the first the time
// per pixel that does not grow with samples (its AOV ray); a frame pixel takes its probe pixel's
// share (both renders together) of N x (per sample) + (per pixel). In all, about 1.3 samples
// per frame pixel.
// One calibration factor, the ratio of measured to predicted time over the frames this node
// has rendered after probing them (ProbeCalibration), corrects what the probe cannot see
// (cache behaviour at full resolution, thread scaling). bench/cold_probe measures it
// leave-one-out over every bundled scene.
#ifndef RENDERNODE_SERVER_PREDICTION_PROBE_H_
#define RENDERNODE_SERVER_PREDICTION_PROBE_H_

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "db/node_settings_repository.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::renderer {
class Renderer;
struct Scene;
}  // namespace rendernode::renderer

namespace rendernode::server {

struct ProbeResult {
  std::vector<float> cost;     // predicted render-thread seconds per frame pixel, uncalibrated
  double seconds = 0;          // wall time the probe took
  double sample_fraction = 0;  // its samples over the frame's
};

absl::StatusOr<ProbeResult> ProbeFrame(renderer::Renderer& renderer,
                                       const renderer::Scene& scene,
                                       int frame,
                                       const renderer::RenderSettings& settings);

// Each value replaced by the median of its 3x3 neighbourhood (edges clamped): takes out a
// single pixel whose time a descheduled thread inflated, keeps a step between regions.
std::vector<float> Median3x3(const std::vector<float>& v, int width, int height);

// The node's calibration of probe predictions, kept in the node settings: measured over
// predicted frame time, a running mean over the frames rendered after a probe.
class ProbeCalibration {
 public:
  explicit ProbeCalibration(db::NodeSettingsRepository& store) : store_(store) {}
  // The factor and how many frames it comes from (1 and 0 before the first).
  std::pair<double, int> Factor();
  absl::Status Learn(double measured_seconds, double predicted_seconds);

 private:
  db::NodeSettingsRepository& store_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_PREDICTION_PROBE_H_
