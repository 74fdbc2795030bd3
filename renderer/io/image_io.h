// Writes frame images: EXR through OpenEXR, PNG through libpng (OpenImageIO only for other
// formats, in the module oiio_module.h opens). Every file is written to a temporary name in the
// same directory and renamed into place, so a crash never leaves a truncated output.
#ifndef RENDERNODE_RENDERER_IO_IMAGE_IO_H_
#define RENDERNODE_RENDERER_IO_IMAGE_IO_H_

#include <string>
#include <utility>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "renderer/film/frame_images.h"

namespace rendernode::renderer {

struct FrameOutputPaths {
  std::string beauty_exr;  // float RGBA
  std::string beauty_png;  // 8-bit sRGB, clamped (exposure 1)
  std::string aov_exr;     // Z, N.x N.y N.z, albedo.R/G/B, id, velocity.x velocity.y
  std::string pi_exr;      // the performance image: one float channel per PiChannel
};

// The name outputs of a scene start with: the scene file's stem, or its directory's name for a
// file called scene.json (scenes/cornell-box/scene.json -> "cornell-box").
std::string OutputStem(const std::string& scene_path);

// Conventional paths for a frame: <dir>/<stem>.<frame, 4 digits>.{exr,png,aovs.exr,pi.exr}.
FrameOutputPaths OutputPathsFor(const std::string& dir, const std::string& stem, int frame);

// Creates missing directories. INTERNAL/RESOURCE_EXHAUSTED-free: failures are UNAVAILABLE
// (disk or permission problems the operator can fix) naming the file.
absl::Status WriteFrameOutputs(const FrameImages& images, const FrameOutputPaths& paths);
// Writes the performance image as a float EXR with channels named by PiChannelName.
absl::Status WritePerformanceImage(const PerformanceImage& pi, const std::string& path);
// Reads a performance image written by WritePerformanceImage (channels matched by name).
absl::StatusOr<PerformanceImage> ReadPerformanceImage(const std::string& path);

// sRGB transfer function of a linear value, clamped to [0, 1].
float LinearToSrgb(float linear);

// A decoded image, for tests and statistics.
struct DecodedImage {
  int width = 0;
  int height = 0;
  std::vector<std::string> channel_names;
  std::vector<float> pixels;  // interleaved
  // The file's string attributes named "rendernode:..." (e.g. the AOVs' technique names).
  std::vector<std::pair<std::string, std::string>> attributes;
};
// Reads an EXR with OpenEXR (channels unlayered first, then by layer; R, G, B, A before the
// rest of a layer, as OpenImageIO lists them), any other format through the OpenImageIO module.
// Writes a float EXR (or any format OpenImageIO writes, by extension) with the image's channels
// and its rendernode: attributes, atomically.
absl::StatusOr<DecodedImage> ReadImage(const std::string& path);
absl::Status WriteImage(const DecodedImage& image, const std::string& path);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_IMAGE_IO_H_
