// Verifies the Cornell box by independent means: the same image estimated with multiple
// importance sampling, with BSDF sampling only and with next-event estimation only. Unbiased
// estimators of one integral must agree up to noise; prints per-region means and ratios.
// Usage: estimator_agreement [size] [spp for MIS] [noise threshold]
// BSDF-only uses 16x the samples. Each estimator gets its own seed, so their noise is
// independent. With a noise threshold, all three sample adaptively (spp is then the most a
// pixel takes): where the threshold is reached, the means must still agree.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "renderer/frame/renderer.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace {

using rendernode::renderer::FrameImages;
using rendernode::renderer::LightSampling;

struct Region {
  const char* name;
  double x0, y0, x1, y1;  // fractions of the image
};

// Wall regions of the bundled camera view (red left, green right).
constexpr Region kRegions[] = {
    {"red wall", 0.03, 0.25, 0.12, 0.75},  {"green wall", 0.88, 0.25, 0.97, 0.75},
    {"back wall", 0.55, 0.30, 0.75, 0.45}, {"ceiling", 0.20, 0.02, 0.80, 0.08},
    {"floor", 0.30, 0.93, 0.70, 0.98},     {"whole image", 0, 0, 1, 1},
};

void Mean(const FrameImages& img, const Region& r, double out[3]) {
  const int x0 = static_cast<int>(r.x0 * img.width), x1 = static_cast<int>(r.x1 * img.width);
  const int y0 = static_cast<int>(r.y0 * img.height), y1 = static_cast<int>(r.y1 * img.height);
  out[0] = out[1] = out[2] = 0;
  for (int y = y0; y < y1; ++y) {
    for (int x = x0; x < x1; ++x) {
      const auto& c = img.beauty[static_cast<size_t>(y * img.width + x)];
      out[0] += c.x;
      out[1] += c.y;
      out[2] += c.z;
    }
  }
  const double n = static_cast<double>((x1 - x0) * (y1 - y0));
  for (int k = 0; k < 3; ++k)
    out[k] /= n;
}

}  // namespace

int main(int argc, char** argv) {
  const int size = argc > 1 ? std::atoi(argv[1]) : 128;
  const int spp = argc > 2 ? std::atoi(argv[2]) : 256;
  const float noise_threshold = argc > 3 ? std::strtof(argv[3], nullptr) : 0.0f;
  rendernode::renderer::ResourceManager resources;
  auto scene = rendernode::renderer::LoadScene(
      std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box/scene.json", resources);
  if (!scene.ok()) {
    std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
    return 1;
  }
  rendernode::renderer::Renderer renderer;
  rendernode::renderer::RenderSettings s = scene->settings;
  s.width = s.height = size;
  s.noise_threshold = noise_threshold;
  FrameImages images[3];
  double mean_spp[3];
  const LightSampling modes[3] = {LightSampling::kMultipleImportance, LightSampling::kBsdfOnly,
                                  LightSampling::kLightOnly};
  const int spps[3] = {spp, 16 * spp, spp};
  for (int m = 0; m < 3; ++m) {
    s.light_sampling = modes[m];
    s.samples_per_pixel = spps[m];
    s.seed = static_cast<uint64_t>(m);  // independent random numbers for each estimator
    auto result = renderer.RenderFrame(*scene, 1, s, nullptr, nullptr);
    if (!result.ok()) {
      std::fprintf(stderr, "%s\n", result.status().ToString().c_str());
      return 1;
    }
    mean_spp[m] = static_cast<double>(result->stats.samples) / (size * size);
    images[m] = std::move(result->images);
  }
  std::printf("Cornell box %dx%d: MIS %d spp, BSDF-only %d spp, NEE-only %d spp (linear RGB)\n",
              size, size, spps[0], spps[1], spps[2]);
  if (noise_threshold > 0) {
    std::printf(
        "adaptive sampling, noise threshold %g: mean spp MIS %.1f, BSDF-only %.1f, "
        "NEE-only %.1f\n",
        noise_threshold, mean_spp[0], mean_spp[1], mean_spp[2]);
  }
  std::printf("%-12s %-26s %-26s %-26s %8s %8s\n", "region", "MIS", "BSDF only", "NEE only",
              "BSDF/MIS", "NEE/MIS");
  for (const Region& r : kRegions) {
    double v[3][3];
    for (int m = 0; m < 3; ++m)
      Mean(images[m], r, v[m]);
    const double lum[3] = {0.2126 * v[0][0] + 0.7152 * v[0][1] + 0.0722 * v[0][2],
                           0.2126 * v[1][0] + 0.7152 * v[1][1] + 0.0722 * v[1][2],
                           0.2126 * v[2][0] + 0.7152 * v[2][1] + 0.0722 * v[2][2]};
    std::printf("%-12s %.4f %.4f %.4f    %.4f %.4f %.4f    %.4f %.4f %.4f    %8.4f %8.4f\n", r.name,
                v[0][0], v[0][1], v[0][2], v[1][0], v[1][1], v[1][2], v[2][0], v[2][1], v[2][2],
                lum[1] / lum[0], lum[2] / lum[0]);
  }
  return 0;
}
