// Per-pixel adaptive sampling: a pixel stops taking samples once more samples would lower the
// frame's squared error by too little. The error of a pixel's mean is estimated from a "half
// buffer": the mean of its odd-numbered samples against the mean of all of them, whose squared
// difference estimates the variance of the pixel's samples. The estimate is pooled over the
// pixel's 3x3 neighbourhood, and a pixel's noise is its standard error scaled by
// sqrt(kNoiseReferenceSamples / samples): a fixed threshold then gives each pixel samples in
// proportion to its standard deviation, the count that minimises the frame's summed squared
// error for the samples spent (uniform sampling gives every pixel the same; a threshold on the
// plain error gives them in proportion to the variance, too many to the noisiest). Pixels next
// to one that has not converged keep sampling (a 3x3 dilation), so no converged island stands
// in a noisy area and edges keep their neighbours.
//
// Decisions are made at fixed sample counts and from the accumulation alone: a frame resumed
// from a checkpoint, or rendered in passes of another size, is the same image bit for bit.
#ifndef RENDERNODE_RENDERER_FRAME_ADAPTIVE_SAMPLING_H_
#define RENDERNODE_RENDERER_FRAME_ADAPTIVE_SAMPLING_H_

#include <cstdint>

#include "renderer/core/math.h"
#include "renderer/core/tile.h"
#include "renderer/film/frame_images.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::renderer {

struct AdaptivePlan {
  float threshold = 0;  // 0: adaptive sampling is off
  int max_samples = 0;  // the frame's samples per pixel
  int min_samples = 0;  // no pixel stops before this many
  int step = 0;         // the least number of samples between two checks

  bool enabled() const { return threshold > 0; }
  // The first sample count after `samples` at which pixels are checked; max_samples when none.
  int NextCheckAfter(int samples) const;
  bool ChecksAt(int samples) const;
};

// The plan of a frame: min_spp 0 chooses spp/16 clamped to [16, 64] (never above spp). Pixels
// are checked at min_samples, then each time the count has grown by a quarter (at least
// `step` = 4 samples): 16, 20, 25, 31, 38, ... so a frame of any length has a few dozen checks
// at most, and a pixel overshoots its convergence by at most a quarter of its samples.
AdaptivePlan AdaptivePlanFor(const RenderSettings& settings);

// The sample count at which a pixel's noise is its standard error (see the top of this file).
inline constexpr int kNoiseReferenceSamples = 64;

// An estimate of the variance of one sample of a pixel (summed over RGB) from the sum of its
// samples and the sum of its odd-numbered ones (0-based): the squared difference of the two
// means, scaled so that it is unbiased. +inf with fewer than two samples.
float PixelVariance(const Vec3& sum, const Vec3& odd_sum, int samples);

// The noise a pixel is judged on, from its variance (pooled over its neighbourhood) and its
// samples: sqrt(variance * kNoiseReferenceSamples) / samples, i.e. its standard error times
// sqrt(kNoiseReferenceSamples / samples). +inf without samples or with an infinite variance.
float PixelNoise(float variance, int samples);

// Adds the adaptive buffers to an accumulation of `pixels` pixels: every pixel active.
void StartAdaptive(size_t pixels, Accumulation* acc);

// Camera samples the accumulation holds over `area` (with or without adaptive sampling).
int64_t SamplesTaken(const Accumulation& acc, const TileRect& area);
// Pixels of `area` that still sample (adaptive buffers required).
int64_t CountActive(const Accumulation& acc, const TileRect& area);

// Decides which pixels of `area` keep sampling: the unconverged ones (fewer than min_samples, or
// noise at or above the threshold) and their 8 neighbours inside `area`. Returns how many.
int64_t UpdateActivePixels(const AdaptivePlan& plan, const TileRect& area, Accumulation* acc);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_FRAME_ADAPTIVE_SAMPLING_H_
