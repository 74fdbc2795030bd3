// A texture looked up through OpenImageIO's TextureSystem (in the module io/oiio_module.h opens):
// tiled, MIP-mapped, cached, filtered over the lookup's footprint. The ResourceManager converts
// each source image once (linear RGB, half float, 64x64 tiles, box-filtered MIP levels) into its
// texture cache, keyed by the source's content, and hands out MipTextures that read from there.
#ifndef RENDERNODE_RENDERER_SCENE_MIP_TEXTURE_H_
#define RENDERNODE_RENDERER_SCENE_MIP_TEXTURE_H_

#include <cstdint>
#include <memory>
#include <string>

#include "renderer/core/math.h"

namespace rendernode::renderer {

// Filtered lookups in opened texture files: linear RGB at (u, v), v up, repeat wrap, over a
// footprint `width` uv units across. False (and black) when a lookup fails. Implemented by the
// OpenImageIO module (io/oiio_module.h).
// `thread_state` is what ThreadState() returned on the calling thread (the lookup's per-thread
// caches; MipTexture keeps it in its own thread_local, cheaper to reach than one in a module).
class TextureSampler {
 public:
  virtual void* ThreadState() const = 0;
  virtual bool Sample(
      void* handle, void* thread_state, float u, float v, float width, float rgb[3]) const = 0;

 protected:
  ~TextureSampler() = default;
};

enum class TextureColorSpace : uint8_t {
  kAuto,    // sRGB if the file says so or has 8-bit channels, else linear
  kSrgb,    // sRGB-encoded: linearised
  kLinear,  // used as stored (data: roughness, normals)
};
const char* ColorSpaceName(TextureColorSpace c);

class MipTexture {
 public:
  // Linear RGB at (u, v) (v up: (0, 0) is the bottom-left corner; repeat wrap), filtered over a
  // footprint `width` uv units across (0: the finest level, bilinear).
  Vec3 Sample(float u, float v, float width) const;

  int width() const { return width_; }
  int height() const { return height_; }
  int levels() const { return levels_; }
  int64_t bytes() const;  // of all MIP levels, as the TextureSystem holds them at most
  const std::string& cache_file() const { return cache_file_; }

 private:
  friend class ResourceManager;
  const TextureSampler* sampler_ = nullptr;  // loaded until exit
  void* handle_ = nullptr;                   // the sampler's handle of the texture file
  int width_ = 0, height_ = 0, levels_ = 1;
  std::string cache_file_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SCENE_MIP_TEXTURE_H_
