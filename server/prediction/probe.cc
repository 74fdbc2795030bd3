#include "server/prediction/probe.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "renderer/frame/renderer.h"

namespace rendernode::server {
namespace {

constexpr const char* kFactorSetting = "probe.calibration";

double Sum(const std::vector<float>& v) {
  return std::accumulate(v.begin(), v.end(), 0.0);
}

}  // namespace

absl::StatusOr<ProbeResult> ProbeFrame(renderer::Renderer& renderer,
                                       const renderer::Scene& scene,
                                       int frame,
                                       const renderer::RenderSettings& settings) {
  renderer::RenderSettings p = settings;
  p.capture_performance = true;
  p.region.reset();
  p.cost_map.reset();
  p.subdivision = renderer::Subdivision::kFixed;
  p.tile_order = renderer::TileOrder::kScan;
  p.width = std::max(1, (settings.width + 1) / 2);
  p.height = std::max(1, (settings.height + 1) / 2);
  const auto start = std::chrono::steady_clock::now();
  std::vector<float> t1, t2;
  for (const int n : {0, 1, 2}) {
    renderer::RenderSettings q = p;
    if (n == 0) {  // loads what a first render loads
      q.width = std::max(1, settings.width / 16);
      q.height = std::max(1, settings.height / 16);
    }
    q.samples_per_pixel = std::max(1, n);
    RN_ASSIGN_OR_RETURN(const renderer::FrameResult r,
                        renderer.RenderFrame(scene, frame, q, nullptr, nullptr));
    if (n > 0) {
      (n == 1 ? t1 : t2) = r.performance[renderer::PiChannel::kTime];
    }
  }
  ProbeResult out;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double per_sample = std::max(0.0, Sum(t2) - Sum(t1));
  const double per_pixel = std::max(0.0, 2 * Sum(t1) - Sum(t2));
  const double total = std::max(1e-12, Sum(t2));
  const int spp = std::max(1, settings.samples_per_pixel);
  out.cost.resize(static_cast<size_t>(settings.width) * settings.height);
  for (int y = 0; y < settings.height; ++y) {
    for (int x = 0; x < settings.width; ++x) {
      const double share = t2[static_cast<size_t>((y / 2) * p.width + x / 2)] / total;
      out.cost[static_cast<size_t>(y) * settings.width + x] =
          static_cast<float>(share * (spp * per_sample + per_pixel));
    }
  }
  const double probe_samples =
      static_cast<double>(p.width) * p.height * 3 +
      static_cast<double>(std::max(1, settings.width / 16)) * std::max(1, settings.height / 16);
  out.sample_fraction =
      probe_samples / (static_cast<double>(settings.width) * settings.height * spp);
  return out;
}

std::pair<double, int> ProbeCalibration::Factor() {
  const absl::StatusOr<std::optional<std::string>> v = store_.GetNodeSetting(kFactorSetting);
  double factor = 0, frames = 0;
  if (!v.ok() || !v->has_value() || std::sscanf((*v)->c_str(), "%lf %lf", &factor, &frames) != 2 ||
      !(factor > 0) || !std::isfinite(factor) || !(frames >= 1)) {
    return {1.0, 0};
  }
  return {factor, static_cast<int>(frames)};
}

absl::Status ProbeCalibration::Learn(double measured_seconds, double predicted_seconds) {
  if (!(measured_seconds > 0) || !(predicted_seconds > 0)) {
    return absl::OkStatus();
  }
  const double ratio = std::clamp(measured_seconds / predicted_seconds, 0.05, 20.0);
  const auto [factor, frames] = Factor();
  // A running mean over the first frames, then an exponential one.
  const double weight = std::max(1.0 / (frames + 1), 0.1);
  const double updated = frames == 0 ? ratio : factor + weight * (ratio - factor);
  return store_.SetNodeSetting(kFactorSetting,
                               absl::StrCat(updated, " ", std::min(frames + 1, 1000000)));
}

}  // namespace rendernode::server
