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
constexpr int kProbeSamples = 4;  // the second probe render's samples per pixel

double Sum(const std::vector<float>& v) {
  return std::accumulate(v.begin(), v.end(), 0.0);
}

std::vector<float> Added(const std::vector<float>& a, const std::vector<float>& b) {
  std::vector<float> sum(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    sum[i] = a[i] + b[i];
  }
  return sum;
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
  // The warm-up must cover enough tiles for every render thread to take some: what a thread
  // loads on its first samples (textures, compiled shaders, its own caches) would otherwise land
  // in the first timed render and be read as time per pixel.
  const int warm_width = std::max(1, settings.width / 4);
  const int warm_height = std::max(1, settings.height / 4);
  std::vector<float> t1, t4;
  for (const int n : {0, 1, kProbeSamples}) {
    renderer::RenderSettings q = p;
    if (n == 0) {
      q.width = warm_width;
      q.height = warm_height;
    }
    q.samples_per_pixel = std::max(1, n);
    RN_ASSIGN_OR_RETURN(const renderer::FrameResult r,
                        renderer.RenderFrame(scene, frame, q, nullptr, nullptr));
    if (n > 0) {
      (n == 1 ? t1 : t4) = r.performance[renderer::PiChannel::kTime];
    }
  }
  ProbeResult out;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // Renders of a few milliseconds are noisy; the wider the gap between the two sample counts,
  // the less that noise weighs on the time per sample.
  const double per_sample = std::max(0.0, (Sum(t4) - Sum(t1)) / (kProbeSamples - 1));
  const double per_pixel = std::max(0.0, Sum(t1) - per_sample);
  // A pixel's share of the frame from both renders (five samples rank pixels better than one),
  // through a 3x3 median: a render thread descheduled while it renders one pixel makes that
  // pixel look hundreds of times dearer than its neighbours.
  const std::vector<float> shape = Median3x3(Added(t1, t4), p.width, p.height);
  const double total = std::max(1e-12, Sum(shape));
  const int spp = std::max(1, settings.samples_per_pixel);
  out.cost.resize(static_cast<size_t>(settings.width) * settings.height);
  for (int y = 0; y < settings.height; ++y) {
    for (int x = 0; x < settings.width; ++x) {
      const size_t i = static_cast<size_t>((y / 2) * p.width + x / 2);
      out.cost[static_cast<size_t>(y) * settings.width + x] =
          static_cast<float>(shape[i] / total * (spp * per_sample + per_pixel));
    }
  }
  const double probe_samples = static_cast<double>(p.width) * p.height * (1 + kProbeSamples) +
                               static_cast<double>(warm_width) * warm_height;
  out.sample_fraction =
      probe_samples / (static_cast<double>(settings.width) * settings.height * spp);
  return out;
}

std::vector<float> Median3x3(const std::vector<float>& v, int width, int height) {
  std::vector<float> out(v.size());
  float window[9];
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      int n = 0;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = std::clamp(x + dx, 0, width - 1), yy = std::clamp(y + dy, 0, height - 1);
          window[n++] = v[static_cast<size_t>(yy) * width + xx];
        }
      }
      std::nth_element(window, window + 4, window + 9);
      out[static_cast<size_t>(y) * width + x] = window[4];
    }
  }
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
