#include "renderer/cost/cost_model.h"

#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "renderer/frame/renderer.h"
#include "renderer/io/scene_loader.h"
#include "tests/test_util.h"

namespace rendernode::renderer {
namespace {

TEST(NnlsTest, RecoversKnownNonNegativeCoefficients) {
  std::mt19937 gen(1);
  std::uniform_real_distribution<double> u(0, 10);
  std::vector<std::vector<double>> rows;
  std::vector<double> b;
  for (int i = 0; i < 200; ++i) {
    rows.push_back({u(gen), u(gen), u(gen)});  // three unknowns
    b.push_back(2 * rows.back()[0] + 0.5 * rows.back()[1] + 3 * rows.back()[2]);
  }
  const std::vector<double> x = NonNegativeLeastSquares(rows, b);
  EXPECT_NEAR(x[0], 2, 1e-9);
  EXPECT_NEAR(x[1], 0.5, 1e-9);
  EXPECT_NEAR(x[2], 3, 1e-9);
  // A truly negative coefficient is clamped at zero, the rest refitted.
  for (size_t i = 0; i < b.size(); ++i)
    b[i] = 2 * rows[i][0] - 1 * rows[i][1];
  const std::vector<double> y = NonNegativeLeastSquares(rows, b);
  EXPECT_EQ(y[1], 0);
  EXPECT_GE(y[0], 0);
  EXPECT_GE(y[2], 0);
}

class CostModelTest : public ::testing::Test {
 protected:
  ComplexityFeatures Features(const std::string& scene_name, int width = 64, int height = 48) {
    absl::StatusOr<Scene> scene =
        LoadScene(testing::SourcePath("scenes/" + scene_name + "/scene.json"), resources_);
    EXPECT_TRUE(scene.ok());
    scene_ = *scene;
    settings_ = scene_.settings;
    settings_.width = width;
    settings_.height = height;
    settings_.samples_per_pixel = 4;
    absl::StatusOr<ComplexityFeatures> f = ComputeComplexity(scene_, 1, settings_, costs_);
    EXPECT_TRUE(f.ok()) << f.status();
    return f.ok() ? *f : ComplexityFeatures{};
  }
  ResourceManager resources_;
  Scene scene_;
  RenderSettings settings_;
  BuiltinMaterialCost costs_;
};

TEST_F(CostModelTest, FeaturesOfTheCornellBox) {
  const ComplexityFeatures f = Features("cornell-box", 48, 48);  // the box's square view
  ASSERT_EQ(f.n_t.size(), 48u * 48);
  EXPECT_EQ(f.triangles, 2 * (5 + 5 + 5));  // 5 walls + 2 blocks of 5 quads
  EXPECT_GT(f.leaves, 0);
  // Nearly every pixel looks into the box (a thin border sees past its open front); the blocks
  // add depth complexity where they stand.
  const auto empty = std::count(f.n_t.begin(), f.n_t.end(), 0.0f);
  EXPECT_LT(empty, static_cast<long>(f.n_t.size() / 10));
  EXPECT_GE(*std::max_element(f.n_t.begin(), f.n_t.end()), 3);
  EXPECT_GT(std::accumulate(f.n_a.begin(), f.n_a.end(), 0.0), 0);
  // Per-leaf densities integrate back to the leaf totals: sum(n_at) = triangles in view.
  EXPECT_LE(std::accumulate(f.n_at.begin(), f.n_at.end(), 0.0), f.triangles + 1e-3);
  EXPECT_GT(std::accumulate(f.m.begin(), f.m.end(), 0.0), 0);
}

TEST_F(CostModelTest, GlassAndMetalCostMoreThanDiffuse) {
  Features("materials");
  const Material& checker = scene_.materials[0];
  const Material& glass = scene_.materials[1];
  const Material& gold = scene_.materials[3];
  EXPECT_GT(costs_.Cost(glass, scene_, settings_), costs_.Cost(checker, scene_, settings_));
  EXPECT_GT(costs_.Cost(gold, scene_, settings_), costs_.Cost(checker, scene_, settings_));
  // Linear in the sample count.
  RenderSettings twice = settings_;
  twice.samples_per_pixel *= 2;
  EXPECT_DOUBLE_EQ(costs_.Cost(glass, scene_, twice), 2 * costs_.Cost(glass, scene_, settings_));
}

TEST_F(CostModelTest, TheFitRecoversConstantsFromSyntheticTimes) {
  const ComplexityFeatures f = Features("materials");
  CostConstants truth;
  truth.t_t = 3e-6;
  truth.t_a = 7e-6;
  truth.k_mat = 2e-7;
  truth.t_sample = 5e-7;
  const std::vector<float> measured = PredictCost(f, truth);
  absl::StatusOr<CostConstants> fit = FitCostConstants(f, measured);
  ASSERT_TRUE(fit.ok());
  EXPECT_NEAR(fit->t_t, truth.t_t, 0.02 * truth.t_t);
  EXPECT_NEAR(fit->t_a, truth.t_a, 0.02 * truth.t_a);
  EXPECT_NEAR(fit->k_mat, truth.k_mat, 0.02 * truth.k_mat);
  EXPECT_NEAR(fit->t_sample, truth.t_sample, 0.02 * truth.t_sample);
  EXPECT_FALSE(FitCostConstants(f, std::vector<float>(3, 1.0f)).ok());
}

TEST_F(CostModelTest, ThesisUpdateRescalesToUnitSum) {
  const ComplexityFeatures f = Features("cornell-box");
  const CostConstants updated = ThesisUpdate(CostConstants{}, f, 0.5);
  EXPECT_NEAR(updated.k_geo + updated.k_mat, 1.0, 1e-12);
  EXPECT_GE(updated.k_geo, 0);
  EXPECT_GE(updated.k_mat, 0);
}

TEST_F(CostModelTest, PredictionFollowsMeasuredCostOnTheHotspotScene) {
  // Fit on one frame's measured PI, then check the prediction ranks tiles sensibly.
  const ComplexityFeatures f = Features("hotspot");
  Renderer renderer;
  absl::StatusOr<FrameResult> frame = renderer.RenderFrame(scene_, 1, settings_, nullptr, nullptr);
  ASSERT_TRUE(frame.ok());
  absl::StatusOr<CostConstants> fit = FitCostConstants(f, frame->performance[PiChannel::kTime]);
  ASSERT_TRUE(fit.ok());
  const std::vector<float> predicted = PredictCost(f, *fit);
  const double p = std::accumulate(predicted.begin(), predicted.end(), 0.0);
  const double m = std::accumulate(frame->performance[PiChannel::kTime].begin(),
                                   frame->performance[PiChannel::kTime].end(), 0.0);
  EXPECT_NEAR(p, m, 0.25 * m);  // least squares on tiles keeps the total close
}

}  // namespace
}  // namespace rendernode::renderer
