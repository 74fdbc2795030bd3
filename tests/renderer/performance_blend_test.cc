#include "renderer/cost/performance_blend.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "renderer/frame/cost_partition.h"

namespace rendernode::renderer {
namespace {

TEST(BlendTest, WeightsAreAConvexCombination) {
  // Eq. 8: with one valid reference at distance 0 and k_perf = 1, the reference wins entirely.
  const std::vector<float> c0 = {1, 2, 3};
  const std::vector<float> pi = {10, 20, 30};
  std::vector<float> out = BlendPredictions(c0, {{&pi, nullptr, 0}}, {1.0, 1.0});
  EXPECT_FLOAT_EQ(out[1], 20);
  // Far away references fade: the result tends to c0.
  out = BlendPredictions(c0, {{&pi, nullptr, 50}}, {1.0, 1.0});
  EXPECT_NEAR(out[2], 3, 1e-6);
  // In between it is the exact mix w * c_i + (1 - w) * c0.
  out = BlendPredictions(c0, {{&pi, nullptr, 1}}, {1.0, std::log(2.0)});
  EXPECT_NEAR(out[0], 0.5 * 10 + 0.5 * 1, 1e-5);
  // Disoccluded pixels fall back to c0.
  const std::vector<uint8_t> valid = {1, 0, 1};
  out = BlendPredictions(c0, {{&pi, &valid, 0}}, {1.0, 1.0});
  EXPECT_FLOAT_EQ(out[1], 2);
}

TEST(BlendTest, KPerfIsClampedToTheEquation10Bound) {
  const std::vector<float> c0 = {4};
  const std::vector<float> a = {8}, b = {12};
  // Two references at distance 0: weight sum 2, n = 2, bound 1. A k_perf of 5 would give c0 a
  // negative weight; clamped, the result is the plain mean of the references.
  const std::vector<float> out =
      BlendPredictions(c0, {{&a, nullptr, 0}, {&b, nullptr, 0}}, {5.0, 1.0});
  EXPECT_FLOAT_EQ(out[0], 10);
  EXPECT_DOUBLE_EQ(KPerfBound(2, 2), 1);
  EXPECT_TRUE(std::isinf(KPerfBound(0, 3)));
  // Random property check: the blend always lies between the smallest and largest input.
  std::mt19937 gen(5);
  std::uniform_real_distribution<float> u(0, 10);
  for (int i = 0; i < 500; ++i) {
    const std::vector<float> x = {u(gen)}, y = {u(gen)}, z = {u(gen)};
    const double kp = u(gen), ki = u(gen) / 5;
    const float r =
        BlendPredictions(x, {{&y, nullptr, u(gen)}, {&z, nullptr, u(gen)}}, {kp, ki})[0];
    EXPECT_GE(r, std::min({x[0], y[0], z[0]}) - 1e-4f);
    EXPECT_LE(r, std::max({x[0], y[0], z[0]}) + 1e-4f);
  }
}

TEST(BlendTest, FitKImgRecoversAKnownDecayFromNoisyAgreement) {
  std::mt19937 gen(7);
  std::normal_distribution<double> noise(0, 0.02);
  std::vector<std::pair<double, double>> pairs;
  for (int d = 1; d <= 8; ++d) {
    for (int rep = 0; rep < 20; ++rep) {
      pairs.emplace_back(d, std::exp(-0.25 * d) * (1 + noise(gen)));
    }
  }
  EXPECT_NEAR(FitKImg(pairs), 0.25, 0.01);
  EXPECT_EQ(FitKImg({}), 0);
}

TEST(BlendTest, TheThesisEq11StepsAreNotIdentities) {
  // Eq. 11 replaces a sum of exponentials by a product of sums; on random inputs the two
  // sides differ, which is why k_img is fitted numerically.
  const double k = 0.7;
  const double a[3] = {0.5, 1, 2}, b[3] = {0.2, 0.4, 3};
  double product = 0, paired = 0, summed = 0, exp_of_sum = 0;
  double sa = 0, sb = 0;
  for (int i = 0; i < 3; ++i) {
    sa += std::exp(-k * a[i]);
    sb += std::exp(-k * b[i]);
    paired += std::exp(-k * (a[i] + b[i]));
    summed += a[i];
  }
  product = sa * sb;
  exp_of_sum = std::exp(-k * summed);
  EXPECT_GT(std::abs(product - paired), 1.0);
  EXPECT_GT(std::abs(sa - exp_of_sum), 1.0);
}

TEST(BlendTest, AgreementIsPearsonOverValidPixels) {
  const std::vector<float> a = {1, 2, 3, 4}, b = {2, 4, 6, 100};
  const std::vector<uint8_t> valid = {1, 1, 1, 0};
  EXPECT_NEAR(Agreement(a, b, &valid), 1.0, 1e-12);
  EXPECT_LT(Agreement(a, b, nullptr), 1.0);
}

// The optimal makespan by exhaustive assignment (small instances only).
double OptimalMakespan(const std::vector<double>& tasks, int p) {
  std::vector<double> load(static_cast<size_t>(p), 0);
  double best = std::numeric_limits<double>::infinity();
  std::function<void(size_t)> assign = [&](size_t i) {
    if (i == tasks.size()) {
      best = std::min(best, *std::max_element(load.begin(), load.end()));
      return;
    }
    for (auto& l : load) {
      l += tasks[i];
      if (l < best)
        assign(i + 1);
      l -= tasks[i];
    }
  };
  assign(0);
  return best;
}

TEST(ScheduleTest, LptStaysWithinGrahamsBound) {
  // Graham 1969: LPT makespan <= (4/3 - 1/(3P)) * OPT.
  std::mt19937 gen(11);
  std::lognormal_distribution<double> dist(0, 1);
  double worst_ratio = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int p = 2 + trial % 2;
    std::vector<double> tasks(static_cast<size_t>(4 + trial % 6));
    for (double& t : tasks)
      t = dist(gen);
    std::vector<double> sorted = tasks;
    std::sort(sorted.begin(), sorted.end(), std::greater<>());
    const double ratio = DynamicQueueMakespan(sorted, p) / OptimalMakespan(tasks, p);
    EXPECT_LE(ratio, 4.0 / 3 - 1.0 / (3 * p) + 1e-12) << "P=" << p;
    worst_ratio = std::max(worst_ratio, ratio);
  }
  EXPECT_GT(worst_ratio, 1.0);  // the bound is not vacuous: LPT is sometimes suboptimal
}

}  // namespace
}  // namespace rendernode::renderer
