// Techniques against a high-sample path-traced reference on the bundled Cornell box: frame
// time, speed-up over the path tracer at the first row's settings, relMSE and SSIM of the
// luminance. Usage: techniques [--size N] [--reference-spp N]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "renderer/frame/renderer.h"
#include "renderer/glraster/gl_raster_device.h"
#include "renderer/io/resource_manager.h"
#include "renderer/io/scene_loader.h"

namespace rn = rendernode::renderer;

namespace {

std::vector<double> Luminance(const rn::FrameImages& images) {
  std::vector<double> y;
  for (const rn::Vec3& c : images.beauty) {
    y.push_back(0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z);
  }
  return y;
}

// Relative MSE with the usual 1e-2 guard against dark pixels.
double RelMse(const std::vector<double>& x, const std::vector<double>& r) {
  double sum = 0;
  for (size_t i = 0; i < x.size(); ++i) {
    sum += (x[i] - r[i]) * (x[i] - r[i]) / (r[i] * r[i] + 1e-2);
  }
  return sum / static_cast<double>(x.size());
}

// Mean SSIM over 8x8 windows (stride 4) of tone-mapped luminance y/(1+y).
double Ssim(const std::vector<double>& x, const std::vector<double>& r, int w, int h) {
  constexpr double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  double total = 0;
  int windows = 0;
  for (int y0 = 0; y0 + 8 <= h; y0 += 4) {
    for (int x0 = 0; x0 + 8 <= w; x0 += 4) {
      double mx = 0, mr = 0, vx = 0, vr = 0, cov = 0;
      for (int y = y0; y < y0 + 8; ++y) {
        for (int xx = x0; xx < x0 + 8; ++xx) {
          const size_t i = static_cast<size_t>(y * w + xx);
          mx += x[i] / (1 + x[i]);
          mr += r[i] / (1 + r[i]);
        }
      }
      mx /= 64;
      mr /= 64;
      for (int y = y0; y < y0 + 8; ++y) {
        for (int xx = x0; xx < x0 + 8; ++xx) {
          const size_t i = static_cast<size_t>(y * w + xx);
          const double a = x[i] / (1 + x[i]) - mx, b = r[i] / (1 + r[i]) - mr;
          vx += a * a;
          vr += b * b;
          cov += a * b;
        }
      }
      vx /= 63;
      vr /= 63;
      cov /= 63;
      total += ((2 * mx * mr + c1) * (2 * cov + c2)) / ((mx * mx + mr * mr + c1) * (vx + vr + c2));
      ++windows;
    }
  }
  return total / windows;
}

struct Variant {
  std::string label;
  std::string technique;
  int spp;
  std::vector<std::pair<std::string, std::string>> overrides;
  int vpl_paths = 64;
};

double Counter(const rn::FrameStats& stats, const std::string& name) {
  for (const auto& [key, value] : stats.technique_counters) {
    if (key == name) {
      return value;
    }
  }
  return 0;
}

// The irradiance cache over four frames, kept by one renderer or made fresh every frame, with
// a still and a moving camera: time, records computed and reused, and for the still camera the
// flicker (mean |luminance difference| to the frame before).
void CacheAcrossFrames(const rn::Scene& still, int size) {
  rn::Scene moving = still;
  rn::CameraKey later = moving.camera.keys[0];
  later.frame = 4;
  later.position = later.position + rn::Vec3(60, 0, 0);
  later.look_at = later.look_at + rn::Vec3(60, 0, 0);
  moving.camera.keys.push_back(later);
  std::printf("\nirradiance_cache over frames 1-4, %dx%d, 16 spp\n\n", size, size);
  std::printf(
      "| camera | cache | frame | seconds | records computed | reused | flicker |\n"
      "|---|---|---|---|---|---|---|\n");
  for (const bool move : {false, true}) {
    for (const bool keep : {true, false}) {
      const rn::Scene& scene = move ? moving : still;
      rn::RenderSettings s = scene.settings;
      s.width = s.height = size;
      s.samples_per_pixel = 16;
      s.technique = "irradiance_cache";
      s.capture_performance = false;
      auto kept = std::make_unique<rn::Renderer>(rn::RendererOptions{});
      std::vector<double> previous;
      for (int frame = 1; frame <= 4; ++frame) {
        std::unique_ptr<rn::Renderer> fresh;
        rn::Renderer& renderer =
            keep ? *kept : *(fresh = std::make_unique<rn::Renderer>(rn::RendererOptions{}));
        const auto start = std::chrono::steady_clock::now();
        auto r = renderer.RenderFrame(scene, frame, s, nullptr, nullptr);
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        if (!r.ok()) {
          std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
          std::exit(1);
        }
        const std::vector<double> y = Luminance(r->images);
        std::string flicker = "";
        if (!move && !previous.empty()) {
          double sum = 0;
          for (size_t i = 0; i < y.size(); ++i) {
            sum += std::abs(y[i] - previous[i]);
          }
          flicker = std::to_string(sum / static_cast<double>(y.size())).substr(0, 7);
        }
        previous = y;
        std::printf("| %s | %s | %d | %.2f | %.0f | %.0f | %s |\n", move ? "moving" : "still",
                    keep ? "kept" : "fresh", frame, seconds,
                    Counter(r->stats, "irradiance_cache.records_computed"),
                    Counter(r->stats, "irradiance_cache.records_reused"), flicker.c_str());
      }
    }
  }
}

// One frame with a fresh renderer (no cache carried between rows): its luminance and seconds.
std::vector<double> RenderLuminance(const rn::Scene& scene,
                                    const rn::RenderSettings& settings,
                                    double* seconds) {
  rn::RendererOptions options;
  options.raster_device = rn::MakeGlRasterDevice;
  rn::Renderer renderer(options);
  const auto start = std::chrono::steady_clock::now();
  auto r = renderer.RenderFrame(scene, 1, settings, nullptr, nullptr);
  *seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!r.ok()) {
    std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
    std::exit(1);
  }
  return Luminance(r->images);
}

// The foggy Cornell box: volumetric path tracing against virtual ray lights.
void FoggyBox(rn::ResourceManager& resources, int size, int reference_spp) {
  auto scene =
      rn::LoadScene(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/foggy/scene.json", resources);
  if (!scene.ok()) {
    std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
    std::exit(1);
  }
  auto render = [&](const std::string& technique, int spp, int paths, double* seconds) {
    rn::RenderSettings s = scene->settings;
    s.width = s.height = size;
    s.samples_per_pixel = spp;
    s.technique = technique;
    s.vpl_paths = paths;
    s.capture_performance = false;
    return RenderLuminance(*scene, s, seconds);
  };
  double t = 0;
  const std::vector<double> reference = render("path", reference_spp, 64, &t);
  std::printf("\nfoggy Cornell box %dx%d; reference: path %d spp (%.1f s)\n\n", size, size,
              reference_spp, t);
  std::printf("| variant | seconds | relMSE | SSIM |\n|---|---|---|---|\n");
  const struct {
    const char* label;
    const char* technique;
    int spp, paths;
  } rows[] = {{"path 16 spp", "path", 16, 64},
              {"path 64 spp", "path", 64, 64},
              {"vrl 16 spp, 64 paths/set", "vrl", 16, 64},
              {"vrl 16 spp, 128 paths/set", "vrl", 16, 128}};
  for (const auto& row : rows) {
    double seconds = 0;
    const std::vector<double> image = render(row.technique, row.spp, row.paths, &seconds);
    std::printf("| %s | %.2f | %.5f | %.4f |\n", row.label, seconds, RelMse(image, reference),
                Ssim(image, reference, size, size));
  }
}

}  // namespace

int main(int argc, char** argv) {
  int size = 128;
  int reference_spp = 2048;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--size") == 0)
      size = std::atoi(argv[i + 1]);
    if (std::strcmp(argv[i], "--reference-spp") == 0)
      reference_spp = std::atoi(argv[i + 1]);
  }
  rn::ResourceManager resources;
  auto scene = rn::LoadScene(std::string(RENDERNODE_SOURCE_DIR) + "/scenes/cornell-box/scene.json",
                             resources);
  if (!scene.ok()) {
    std::fprintf(stderr, "%s\n", scene.status().ToString().c_str());
    return 1;
  }
  auto render = [&](const Variant& v, double* seconds) {
    rn::RenderSettings s = scene->settings;
    s.width = s.height = size;
    s.samples_per_pixel = v.spp;
    s.technique = v.technique;
    s.technique_overrides = v.overrides;
    s.vpl_paths = v.vpl_paths;
    s.capture_performance = false;
    return RenderLuminance(*scene, s, seconds);
  };
  double t = 0;
  const std::vector<double> reference = render({"reference", "path", reference_spp, {}}, &t);
  std::printf("Cornell box %dx%d, max_depth %d; reference: path %d spp (%.1f s)\n\n", size, size,
              scene->settings.max_depth, reference_spp, t);
  const std::vector<Variant> variants = {
      {"path 16 spp", "path", 16, {}},
      {"path 64 spp", "path", 64, {}},
      {"vpl 4 spp, 64 paths/set", "vpl", 4, {}},
      {"vpl 16 spp, 64 paths/set", "vpl", 16, {}},
      {"vpl 16 spp, 256 paths/set", "vpl", 16, {}, 256},
      {"path + vpl walls 16 spp",
       "path",
       16,
       {{"back_wall", "vpl"}, {"floor", "vpl"}, {"ceiling", "vpl"}}},
      {"irradiance_cache 16 spp", "irradiance_cache", 16, {}},
      {"irradiance_cache 64 spp", "irradiance_cache", 64, {}},
      {"raster 16 spp (no indirect light)", "raster", 16, {}},
      {"raster+irradiance_cache 16 spp", "raster+irradiance_cache", 16, {}},
      {"raster+vpl 16 spp", "raster+vpl", 16, {}},
      {"path + irradiance_cache walls 16 spp",
       "path",
       16,
       {{"back_wall", "irradiance_cache"},
        {"floor", "irradiance_cache"},
        {"ceiling", "irradiance_cache"}}},
  };
  std::printf(
      "| variant | seconds | speed-up vs path 16 spp | relMSE | SSIM |\n|---|---|---|---|---|\n");
  double base = 0;
  for (const Variant& v : variants) {
    double seconds = 0;
    const std::vector<double> image = render(v, &seconds);
    if (base == 0)
      base = seconds;
    std::printf("| %s | %.2f | %.2f | %.5f | %.4f |\n", v.label.c_str(), seconds, base / seconds,
                RelMse(image, reference), Ssim(image, reference, size, size));
  }
  CacheAcrossFrames(*scene, size);
  FoggyBox(resources, size / 2, reference_spp / 2);
  return 0;
}
