// Adaptive sampling's parts: the noise estimate, the plan of checks and the dilation.
// (Frames rendered adaptively are tested in integrator_test.cc.)
#include "renderer/frame/adaptive_sampling.h"

#include <cmath>

#include <gtest/gtest.h>

namespace rendernode::renderer {
namespace {

TEST(AdaptiveSamplingTest, NoiseComparesTheOddSamplesWithAllOfThem) {
  // Two samples: 1 (even) and 1 (odd): both means agree.
  EXPECT_EQ(PixelNoise(Vec3(2), Vec3(1), 2), 0);
  // Samples 0 and 2: the mean is 1, the odd samples' mean 2; |1-2| x 3 over a brightness of 3.
  EXPECT_NEAR(PixelNoise(Vec3(2), Vec3(2), 2), 1.0, 1e-3);
  // The same relative spread at a tenth of the brightness: judged on the square root below 1.
  EXPECT_NEAR(PixelNoise(Vec3(0.2f), Vec3(0.2f), 2), 0.3 / std::sqrt(0.3), 1e-3);
  // Odd counts: 3 samples (1, 2, 3), one odd sample (2): the means agree.
  EXPECT_NEAR(PixelNoise(Vec3(6), Vec3(2), 3), 0, 1e-6);
  EXPECT_TRUE(std::isinf(PixelNoise(Vec3(1), Vec3(0), 1)));
  EXPECT_TRUE(std::isinf(PixelNoise(Vec3(0), Vec3(0), 0)));
  EXPECT_EQ(PixelNoise(Vec3(0), Vec3(0), 8), 0);  // black is converged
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

TEST(AdaptiveSamplingTest, NeighboursOfAnUnconvergedPixelKeepSampling) {
  AdaptivePlan plan;
  plan.threshold = 0.05f;
  plan.min_samples = 8;
  plan.max_samples = 64;
  plan.step = 4;
  Accumulation acc = Converged(3, 2);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 9);
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 7; ++x) {
      EXPECT_EQ(acc.active[static_cast<size_t>(y * 7 + x)],
                std::abs(x - 3) <= 1 && std::abs(y - 2) <= 1)
          << x << "," << y;
    }
  }
  // At a corner, the dilation stays inside the frame.
  acc = Converged(0, 0);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{0, 0, 7, 5}, &acc), 4);
  // Only the area (a region render) is decided; its outside keeps its state.
  acc = Converged(3, 2);
  acc.active.assign(35, 7);
  EXPECT_EQ(UpdateActivePixels(plan, TileRect{3, 0, 7, 5}, &acc), 6);
  EXPECT_EQ(acc.active[2 * 7 + 2], 7);
  EXPECT_EQ(acc.active[2 * 7 + 3], 1);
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
