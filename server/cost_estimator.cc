#include "server/cost_estimator.h"

#include <algorithm>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>

#include "common/status_macros.h"
#include "renderer/image_io.h"
#include "renderer/performance_image.h"
#include "renderer/performance_warp.h"
#include "renderer/renderer.h"

namespace rendernode::server {
namespace {

absl::StatusOr<std::vector<uint32_t>> ReadObjectIds(const std::string& aov_exr) {
  absl::StatusOr<renderer::DecodedImage> aov = renderer::ReadImage(aov_exr);
  if (!aov.ok()) {
    return absl::DataLossError(absl::StrCat("reference AOVs unreadable: ", aov.status().message()));
  }
  const auto it = std::find(aov->channel_names.begin(), aov->channel_names.end(), "id");
  if (it == aov->channel_names.end()) {
    return absl::DataLossError(absl::StrCat(aov_exr, " has no id channel"));
  }
  const size_t k = static_cast<size_t>(it - aov->channel_names.begin());
  const size_t stride = aov->channel_names.size();
  std::vector<uint32_t> ids(static_cast<size_t>(aov->width) * aov->height);
  for (size_t i = 0; i < ids.size(); ++i) {
    ids[i] = static_cast<uint32_t>(aov->pixels[i * stride + k]);
  }
  return ids;
}

}  // namespace

absl::StatusOr<CostPrediction> CostEstimator::Predict(const renderer::Scene& scene,
                                                      int frame,
                                                      const renderer::RenderSettings& settings,
                                                      bool warp) {
  RN_ASSIGN_OR_RETURN(
      const std::optional<db::ReferenceFrame> ref,
      store_.FindReferenceFrame(scene.content_hash, settings.width, settings.height, frame));
  if (!ref) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no frame of ", scene.path, " has been rendered at ", settings.width, "x", settings.height,
        " yet, and cold prediction from geometry and materials is not available"));
  }
  absl::StatusOr<renderer::PerformanceImage> pi = renderer::ReadPerformanceImage(ref->pi_exr);
  if (!pi.ok()) {
    return absl::DataLossError(
        absl::StrCat("reference performance image unreadable: ", pi.status().message()));
  }
  std::vector<float> costs = std::move((*pi)[renderer::PiChannel::kTime]);
  CostPrediction prediction;
  const int distance = frame - ref->frame;
  if (warp && distance != 0) {
    RN_ASSIGN_OR_RETURN(const std::vector<uint32_t> ids, ReadObjectIds(ref->aov_exr));
    renderer::RenderSettings preview = settings;
    preview.aovs_only = true;
    preview.capture_performance = false;
    preview.region.reset();
    preview.subdivision = renderer::Subdivision::kFixed;
    preview.tile_order = renderer::TileOrder::kScan;
    preview.cost_map.reset();
    RN_ASSIGN_OR_RETURN(renderer::FrameResult aovs,
                        renderer_.RenderFrame(scene, frame, preview, nullptr, nullptr));
    for (auto& v : aovs.images.velocity) {
      v = {v[0] * static_cast<float>(distance), v[1] * static_cast<float>(distance)};
    }
    const renderer::WarpedChannel warped = renderer::WarpBackward(costs, ids, aovs.images);
    costs = warped.values;
    prediction.valid_fraction = warped.valid_fraction;
  }
  // Time per pixel grows linearly with its samples.
  const float scale = static_cast<float>(settings.samples_per_pixel) /
                      static_cast<float>(std::max(1, ref->samples_per_pixel));
  for (float& c : costs) {
    c *= scale;
  }
  prediction.cost_map = std::make_shared<const std::vector<float>>(std::move(costs));
  prediction.source = absl::StrFormat(
      "performance image of job %s frame %d%s, samples scaled x%.3g", ref->job_id, ref->frame,
      warp && distance != 0 ? absl::StrFormat(", warped over %d frame(s)", distance) : "", scale);
  return prediction;
}

}  // namespace rendernode::server
