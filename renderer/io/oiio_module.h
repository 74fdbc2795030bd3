// What OpenImageIO does for the renderer, behind a module loaded on first use.
//
// Linking OpenImageIO costs every process about a quarter of a second and 130 MB before main:
// it brings some 260 libraries (codecs, video, OpenCV). Only textures and images in formats
// other than EXR need it, so it lives in librendernode_oiio.so, opened with dlopen the first
// time one of them is read. Frame outputs (EXR, PNG) are written without it (image_io.cc).
#ifndef RENDERNODE_RENDERER_IO_OIIO_MODULE_H_
#define RENDERNODE_RENDERER_IO_OIIO_MODULE_H_

#include <functional>
#include <string>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "renderer/core/math.h"
#include "renderer/io/image_io.h"
#include "renderer/scene/mip_texture.h"

namespace rendernode::renderer {

// An image decoded to float channels, as a texture source.
struct DecodedTexels {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<float> pixels;  // interleaved
  std::string colorspace;     // the file's own, e.g. "sRGB"; empty if it says none
  bool eight_bit = false;     // stored with 8-bit channels
};

// A texture file opened for filtered lookups.
struct OpenedTexture {
  void* handle = nullptr;
  int width = 0;
  int height = 0;
};

class OiioModule : public TextureSampler {
 public:
  virtual ~OiioModule() = default;

  // Decodes an image held in memory; `name` picks the format. `check_size(width, height,
  // channels)` runs on the header, before any pixel is allocated, and its error is returned.
  virtual absl::StatusOr<DecodedTexels> Decode(
      const std::string& name,
      const std::string& bytes,
      const std::function<absl::Status(int, int, int)>& check_size) = 0;
  // Writes `texels` (linear RGB) as a tiled, MIP-mapped, half-float texture file.
  virtual absl::Status MakeTexture(const std::vector<Vec3>& texels,
                                   int width,
                                   int height,
                                   const std::string& path) = 0;
  // Opens a file MakeTexture wrote in the process-wide texture system.
  virtual absl::StatusOr<OpenedTexture> OpenTexture(const std::string& path) = 0;
  // Sample(handle, ...) of an opened texture: TextureSampler.
  // Any format OpenImageIO reads or writes, by the file's contents or the name's extension.
  virtual absl::StatusOr<DecodedImage> ReadImage(const std::string& path) = 0;
  virtual absl::Status WriteImage(const DecodedImage& image, const std::string& path) = 0;
};

// The module, loaded on the first call (thread-safe) and kept until exit. Looked for at
// $RENDERNODE_OIIO_MODULE, beside the executable, in ../lib/rendernode from it, and where the
// build put it. UNAVAILABLE, naming the places tried, when it is in none of them.
absl::StatusOr<OiioModule*> LoadOiioModule();

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_OIIO_MODULE_H_
