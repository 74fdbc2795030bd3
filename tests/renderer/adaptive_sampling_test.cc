// Adaptive sampling's parts: the noise estimate, the plan of checks, the pooling and the
// dilation.
// (Frames rendered adaptively are tested in integrator_test.cc.)
#include "renderer/frame/adaptive_sampling.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "renderer/core/sampling.h"

namespace rendernode::renderer {
namespace {

TEST(AdaptiveSamplingTest, TheVarianceComparesTheOddSamplesWithAllOfThem) {
  // Two samples: 1 (even) and 1 (odd): both means agree.
  EXPECT_EQ(PixelVariance(Vec3(2), Vec3(1), 2), 0);
  // Samples 0 and 2: the mean is 1, the odd one 2; (1 - 2)^2 x 3 channels x 2 samples, which is
  // the samples' own variance (2 a channel).
  EXPECT_NEAR(PixelVariance(Vec3(2), Vec3(2), 2), 6, 1e-5);
  // Odd counts: 3 samples (1, 2, 3), one odd sample (2): the means agree.
  EXPECT_NEAR(PixelVariance(Vec3(6), Vec3(2), 3), 0, 1e-6);
  // Samples 0, 0, 3: mean 1, odd mean 0; 1 x 3 channels x 3 x 2 / 4.
  EXPECT_NEAR(PixelVariance(Vec3(3), Vec3(0), 3), 4.5, 1e-5);
  EXPECT_TRUE(std::isinf(PixelVariance(Vec3(1), Vec3(0), 1)));
  EXPECT_TRUE(std::isinf(PixelVariance(Vec3(0), Vec3(0), 0)));
  EXPECT_EQ(PixelVariance(Vec3(0), Vec3(0), 8), 0);  // black is converged
}

TEST(AdaptiveSamplingTest, TheVarianceIsUnbiasedAtEvenAndOddCounts) {
  // Samples uniform on [0, 1) in each channel: a variance of 1/12 a channel, 1/4 in all. The
  // mean of many pixels' estimates must find it at every count the checks use, odd or even.
  Pcg32 rng(7, 1);
  for (const int n : {2, 3, 16, 25, 31, 64}) {
    double mean = 0;
    constexpr int kPixels = 40000;
    for (int p = 0; p < kPixels; ++p) {
      Vec3 sum(0), odd(0);
      for (int i = 0; i < n; ++i) {
        const Vec3 x(rng.NextFloat(), rng.NextFloat(), rng.NextFloat());
        sum += x;
        if ((i & 1) != 0) {
          odd += x;
        }
      }
      mean += PixelVariance(sum, odd, n) / kPixels;
    }
    EXPECT_NEAR(mean, 0.25, 0.01) << n << " samples";
  }
}

TEST(AdaptiveSamplingTest, NoiseIsTheStandardErrorScaledToTheReferenceCount) {
  static_assert(kNoiseReferenceSamples == 64);
  // A variance of 4 (a standard deviation of 2): at 64 samples the standard error, 2 / 8.
  EXPECT_NEAR(PixelNoise(4, 64), 0.25, 1e-6);
  // At 16 samples the standard error is twice that, and scaled by sqrt(64 / 16) once more: the
  // threshold gives each pixel samples in proportion to its standard deviation.
  EXPECT_NEAR(PixelNoise(4, 16), 1.0, 1e-6);
  EXPECT_NEAR(PixelNoise(16, 32), 1.0, 1e-6);
  EXPECT_EQ(PixelNoise(0, 16), 0);
  EXPECT_TRUE(std::isinf(PixelNoise(4, 0)));
  EXPECT_TRUE(std::isinf(PixelNoise(std::numeric_limits<float>::infinity(), 16)));
}

TEST(AdaptiveSamplingTest, ThePlanChecksAtFixedSampleCounts) {
  RenderSettings s;
  s.samples_per_pixel = 1024;
  EXPECT_FALSE(AdaptivePlanFor(s).enabled());
  EXPECT_EQ(AdaptivePlanFor(s).NextCheckAfter(0), 1024);
  s.noise_threshold = 0.01f;
  AdaptivePlan plan = AdaptivePlanFor(s);
  EXPECT_EQ(plan.min_samples, 64);  // 1024 / 16
  // Checks at 64, then each time the count grew by a quarter: 80, 100, 125, 156, ...
  EXPECT_EQ(plan.NextCheckAfter(0), 64);
  EXPECT_EQ(plan.NextCheckAfter(63), 64);
  EXPECT_EQ(plan.NextCheckAfter(64), 80);
  EXPECT_EQ(plan.NextCheckAfter(80), 100);
  EXPECT_EQ(plan.NextCheckAfter(101), 125);
  EXPECT_EQ(plan.NextCheckAfter(1010), 1024);
  EXPECT_TRUE(plan.ChecksAt(64));
  EXPECT_TRUE(plan.ChecksAt(100));
  EXPECT_FALSE(plan.ChecksAt(96));
  EXPECT_FALSE(plan.ChecksAt(1024));  // the last sample: nothing left to decide
  int checks = 0;
  for (int n = 0; n < 1024; n = plan.NextCheckAfter(n)) {
    checks += plan.ChecksAt(n) ? 1 : 0;
  }
  EXPECT_EQ(checks, 13);  // a few dozen at most, whatever the length
  s.samples_per_pixel = 64;
  EXPECT_EQ(AdaptivePlanFor(s).min_samples, 16);         // never below 16 unless asked
  EXPECT_EQ(AdaptivePlanFor(s).NextCheckAfter(16), 20);  // at least 4 samples apart
  s.samples_per_pixel = 8;
  EXPECT_EQ(AdaptivePlanFor(s).min_samples, 8);  // never above spp
  s.min_spp = 1;
  EXPECT_EQ(AdaptivePlanFor(s).min_samples, 2);  // a noise estimate needs two samples
  s.aovs_only = true;
  EXPECT_FALSE(AdaptivePlanFor(s).enabled());
}

// A 7x5 accumulation whose pixels all converged after 16 samples, but for `noisy`.
Accumulation Converged(int noisy_x, int noisy_y) {
  Accumulation acc;
  acc.width = 7;
  acc.height = 5;
  acc.samples_done = 16;
  acc.radiance_sum.assign(35, Vec3(16));
  acc.rng_state.assign(35, 0);
  StartAdaptive(35, &acc);
  acc.odd_sum.assign(35, Vec3(8));
  acc.pixel_samples.assign(35, 16);
  acc.odd_sum[static_cast<size_t>(noisy_y * 7 + noisy_x)] = Vec3(12);
  return acc;
}

TEST(AdaptiveSamplingTest, PixelsNearAnUnconvergedOneKeepSampling) {
  AdaptivePlan plan;
  plan.threshold = 0.05f;
  plan.min_samples = 8;
  plan.max_samples = 64;
  plan.step = 4;
  // The noisy pixel's variance (0.5^2 x 3 x 16 = 12) is pooled over its 3x3 neighbourhood: each
  // of those nine pixels is judged on 12 / 9, a noise of sqrt(12 / 9 x 64) / 16 = 0.58. Their
  // dilation then keeps a 5x5 block sampling.
  Accumulation acc = Converged(3, 2);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 25);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 7; ++x) {
      EXPECT_EQ(acc.active[static_cast<size_t>(y * 7 + x)],
                std::abs(x - 3) <= 2 && std::abs(y - 2) <= 2)
          << x << "," << y;
    }
  }
  // Below the nine pixels' noise they keep sampling; above it, every pixel stops.
  plan.threshold = 0.5f;
  acc = Converged(3, 2);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 25);
  plan.threshold = 0.6f;
  acc = Converged(3, 2);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 0);
  // At a corner, the pooling and the dilation stay inside the frame: the noisy pixel's 2x2
  // neighbourhood, dilated to 3x3.
  plan.threshold = 0.05f;
  acc = Converged(0, 0);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 9);
  // Only the area (a region render) is decided; its outside keeps its state. The noisy pixel is
  // on the region's left edge: columns 3-4 then 3-5 of rows 0-4.
  acc = Converged(3, 2);
  acc.active.assign(35, 7);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{3, 0, 7, 5}, &acc), 15);
  EXPECT_EQ(acc.active[2 * 7 + 2], 7);
  EXPECT_EQ(acc.active[2 * 7 + 3], 1);
  EXPECT_EQ(acc.active[0 * 7 + 5], 1);
  EXPECT_EQ(acc.active[0 * 7 + 6], 0);
  // Too few samples is unconverged, whatever the estimate says.
  acc = Converged(3, 2);
  plan.min_samples = 32;
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 35);
  // Nothing noisy: every pixel stops.
  acc = Converged(3, 2);
  acc.odd_sum[2 * 7 + 3] = Vec3(8);
  plan.min_samples = 8;
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 0);
}

}  // namespace
}  // namespace rendernode::renderer
