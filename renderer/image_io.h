// Writes frame images through OpenImageIO. Every file is written to a temporary name in the
// same directory and renamed into place, so a crash never leaves a truncated output.
#ifndef RENDERNODE_RENDERER_IMAGE_IO_H_
#define RENDERNODE_RENDERER_IMAGE_IO_H_

#include <string>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "renderer/renderer.h"

namespace rendernode::renderer {

struct FrameOutputPaths {
  std::string beauty_exr;  // float RGBA
  std::string beauty_png;  // 8-bit sRGB, clamped (exposure 1)
  std::string aov_exr;     // Z, N.x N.y N.z, albedo.R/G/B, id, velocity.x velocity.y
};

// The name outputs of a scene start with: the scene file's stem, or its directory's name for a
// file called scene.json (scenes/cornell-box/scene.json -> "cornell-box").
std::string OutputStem(const std::string& scene_path);

// Conventional paths for a frame: <dir>/<stem>.<frame, 4 digits>.{exr,png,aovs.exr}.
FrameOutputPaths OutputPathsFor(const std::string& dir, const std::string& stem, int frame);

// Creates missing directories. INTERNAL/RESOURCE_EXHAUSTED-free: failures are UNAVAILABLE
// (disk or permission problems the operator can fix) naming the file.
absl::Status WriteFrameOutputs(const FrameImages& images, const FrameOutputPaths& paths);

// sRGB transfer function of a linear value, clamped to [0, 1].
float LinearToSrgb(float linear);

// A decoded image, for tests and statistics.
struct DecodedImage {
  int width = 0;
  int height = 0;
  std::vector<std::string> channel_names;
  std::vector<float> pixels;  // interleaved
};
absl::StatusOr<DecodedImage> ReadImage(const std::string& path);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IMAGE_IO_H_
