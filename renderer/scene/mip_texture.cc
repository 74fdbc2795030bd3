#include "renderer/scene/mip_texture.h"

#include <OpenImageIO/texture.h>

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
  auto* system = static_cast<OIIO::TextureSystem*>(system_);
  auto* handle = static_cast<OIIO::TextureSystem::TextureHandle*>(handle_);
  OIIO::TextureOpt options;
  options.swrap = OIIO::TextureOpt::WrapPeriodic;
  options.twrap = OIIO::TextureOpt::WrapPeriodic;
  // Bilinear within a level (texel centres reproduce texels, as the rasteriser's GL_LINEAR),
  // trilinear between levels.
  options.interpmode = OIIO::TextureOpt::InterpBilinear;
  options.mipmode = OIIO::TextureOpt::MipModeTrilinear;
  float rgb[3] = {0, 0, 0};
  // OIIO's t runs down the image; ours up. An isotropic footprint.
  // The per-thread state of the (process-wide) TextureSystem, looked up once per thread.
  thread_local OIIO::TextureSystem::Perthread* const perthread = system->get_perthread_info();
  if (!system->texture(handle, perthread, options, u, 1 - v, width, 0, 0, width, 3, rgb)) {
    (void)system->geterror();  // cleared; a failed lookup is black
    return Vec3(0);
  }
  return Vec3(rgb[0], rgb[1], rgb[2]);
}

int64_t MipTexture::bytes() const {
  // Half-float RGB, and a third more for the MIP levels.
  return static_cast<int64_t>(width_) * height_ * 3 * 2 * 4 / 3;
}

}  // namespace rendernode::renderer
