// The pixel reconstruction filter, applied by filter importance sampling: each camera sample
// is placed by the filter's distribution and has weight one, so a pixel is the plain mean of
// its samples.
#ifndef RENDERNODE_RENDERER_FILM_PIXEL_FILTER_H_
#define RENDERNODE_RENDERER_FILM_PIXEL_FILTER_H_

#include <array>

#include "renderer/core/sampling.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::renderer {

// Sub-pixel sample position in [0, 1)^2 (box) or around the centre (Gaussian, sigma 0.5 px,
// truncated at 1.5 px).
std::array<float, 2> PixelOffset(PixelFilter filter, Pcg32& rng);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FILM_PIXEL_FILTER_H_
