#include "renderer/scene/mip_texture.h"

namespace rendernode::renderer {

const char* ColorSpaceName(TextureColorSpace c) {
  switch (c) {
    case TextureColorSpace::kAuto:
      return "auto";
    case TextureColorSpace::kSrgb:
      return "srgb";
    case TextureColorSpace::kLinear:
      return "linear";
  }
  return "?";
}

Vec3 MipTexture::Sample(float u, float v, float width) const {
  float rgb[3] = {0, 0, 0};
  // One texture system serves the process: one state per thread for all textures.
  thread_local void* const thread_state = sampler_->ThreadState();
  if (!sampler_->Sample(handle_, thread_state, u, v, width, rgb)) {
    return Vec3(0);
  }
  return Vec3(rgb[0], rgb[1], rgb[2]);
}

int64_t MipTexture::bytes() const {
  // Half-float RGB, and a third more for the MIP levels.
  return static_cast<int64_t>(width_) * height_ * 3 * 2 * 4 / 3;
}

}  // namespace rendernode::renderer
