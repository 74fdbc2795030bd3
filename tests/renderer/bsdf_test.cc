#include "renderer/materials/bsdf.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "renderer/core/sampling.h"
#include "tests/renderer/chi2.h"

namespace rendernode::renderer {
namespace {

using testing::Chi2Test;

// Significance 1% over all chi-square runs in this file (Sidak correction).
constexpr int kChi2Runs = 15;
const double kAlpha = 1 - std::pow(1 - 0.01, 1.0 / kChi2Runs);

Vec3 Direction(float theta_degrees, float phi_degrees = 30) {
  const float t = theta_degrees * kPi / 180;
  const float p = phi_degrees * kPi / 180;
  return {std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)};
}

struct Case {
  std::string name;
  std::shared_ptr<Bsdf> bsdf;
  Vec3 wo;
};

void PrintTo(const Case& c, std::ostream* os) {
  *os << c.name;
}

class BsdfSamplingTest : public ::testing::TestWithParam<Case> {};

TEST_P(BsdfSamplingTest, SamplingMatchesPdfByChiSquare) {
  const Case& c = GetParam();
  const auto result = Chi2Test(
      [&](Pcg32& rng) -> std::optional<Vec3> {
        const float u_lobe = rng.NextFloat();
        const auto s = c.bsdf->Sample(c.wo, u_lobe, rng.Next2D());
        if (!s) {
          return std::nullopt;
        }
        return s->wi;
      },
      [&](const Vec3& wi) { return static_cast<double>(c.bsdf->Pdf(c.wo, wi)); });
  EXPECT_GT(result.p_value, kAlpha) << "chi2 " << result.statistic << " dof " << result.dof;
  // The fraction of draws that yield a direction equals the pdf's total mass.
  EXPECT_NEAR(result.sampled_fraction, result.integrated_pdf, 0.01);
  EXPECT_LE(result.integrated_pdf, 1.005);
}

TEST_P(BsdfSamplingTest, SampleWeightIsEvalTimesCosineOverPdf) {
  const Case& c = GetParam();
  Pcg32 rng(1, 2);
  int checked = 0;
  for (int i = 0; i < 2000; ++i) {
    const float u_lobe = rng.NextFloat();
    const auto s = c.bsdf->Sample(c.wo, u_lobe, rng.Next2D());
    if (!s) {
      continue;
    }
    const Vec3 f = c.bsdf->Eval(c.wo, s->wi);
    const float pdf = c.bsdf->Pdf(c.wo, s->wi);
    ASSERT_GT(pdf, 0);
    EXPECT_NEAR(s->pdf, pdf, 2e-3f * pdf + 1e-5f);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(s->f[k], f[k], 2e-3f * f[k] + 1e-5f);
    }
    ++checked;
  }
  EXPECT_GT(checked, 1000);
}

TEST_P(BsdfSamplingTest, ScatteredEnergyIsBounded) {
  const Case& c = GetParam();
  // Radiance seen from inside a dense medium is amplified by up to eta^2 (<= 1.7^2 here).
  const float bound = c.wo.z < 0 ? 1.7f * 1.7f : 1.0f;
  Pcg32 rng(3, 4);
  Vec3 sum(0);
  constexpr int kN = 200000;
  for (int i = 0; i < kN; ++i) {
    const float u_lobe = rng.NextFloat();
    if (auto s = c.bsdf->Sample(c.wo, u_lobe, rng.Next2D())) {
      sum += s->f * (std::abs(s->wi.z) / s->pdf);
    }
  }
  const Vec3 albedo = sum / static_cast<float>(kN);
  EXPECT_LE(MaxComponent(albedo), bound * 1.01f);
  EXPECT_GT(MaxComponent(albedo), 0.05f);
}

std::vector<Case> Cases() {
  return {
      {"lambert_30", std::make_shared<DiffuseBsdf>(Vec3(0.5f)), Direction(30)},
      {"lambert_80", std::make_shared<DiffuseBsdf>(Vec3(0.9f)), Direction(80)},
      {"conductor_r05_30", std::make_shared<ConductorBsdf>(Vec3(0.9f, 0.6f, 0.3f), 0.25f),
       Direction(30)},
      {"conductor_r05_75", std::make_shared<ConductorBsdf>(Vec3(0.9f), 0.25f), Direction(75)},
      {"conductor_r03_45", std::make_shared<ConductorBsdf>(Vec3(0.95f), 0.09f), Direction(45)},
      {"conductor_r08_60", std::make_shared<ConductorBsdf>(Vec3(0.7f), 0.64f), Direction(60)},
      {"dielectric_r05_out30", std::make_shared<DielectricBsdf>(1.5f, 0.25f, Vec3(1)),
       Direction(30)},
      {"dielectric_r05_out70", std::make_shared<DielectricBsdf>(1.5f, 0.25f, Vec3(1)),
       Direction(70)},
      {"dielectric_r03_out45", std::make_shared<DielectricBsdf>(1.33f, 0.09f, Vec3(1)),
       Direction(45)},
      {"dielectric_r05_in20", std::make_shared<DielectricBsdf>(1.5f, 0.25f, Vec3(1)),
       -Direction(20)},
      {"dielectric_r05_in60", std::make_shared<DielectricBsdf>(1.5f, 0.25f, Vec3(1)),
       -Direction(60)},
      {"dielectric_r08_out50", std::make_shared<DielectricBsdf>(1.7f, 0.64f, Vec3(1)),
       Direction(50)},
      // Shade-tree blends of the lobes.
      {"mix_diffuse_metal_30",
       std::make_shared<MixBsdf>(Vec3(0.8f, 0.7f, 0.4f), 0.25f, 0.5f, 0.0f, 1.5f), Direction(30)},
      {"mix_all_out45", std::make_shared<MixBsdf>(Vec3(0.9f), 0.25f, 0.3f, 0.5f, 1.5f),
       Direction(45)},
      {"mix_all_in40", std::make_shared<MixBsdf>(Vec3(0.9f), 0.36f, 0.2f, 0.7f, 1.4f),
       -Direction(40)},
  };
}

INSTANTIATE_TEST_SUITE_P(AllBsdfs,
                         BsdfSamplingTest,
                         ::testing::ValuesIn(Cases()),
                         [](const auto& test_info) { return test_info.param.name; });

TEST(BsdfTest, ChiSquareRejectsAWrongPdf) {
  // The harness must be able to fail: cosine-weighted samples against a uniform pdf.
  const auto result = Chi2Test(
      [](Pcg32& rng) -> std::optional<Vec3> { return SampleCosineHemisphere(rng.Next2D()); },
      [](const Vec3& w) { return w.z > 0 ? 1 / (2 * kPi) : 0.0; }, 40, 80, 200000);
  EXPECT_LT(result.p_value, 1e-6);
}

TEST(SamplingTest, ThePowerHeuristicOverItsPdfIsTheWeightDividedByThePdf) {
  for (const auto& [a, b] : {std::pair{1.0f, 0.0f}, {0.5f, 2.0f}, {3.0f, 0.25f}, {1e-3f, 1e3f}}) {
    EXPECT_NEAR(PowerHeuristicOverPdf(a, b), PowerHeuristic(a, b) / a, 1e-5f / a) << a << " " << b;
  }
  EXPECT_EQ(PowerHeuristicOverPdf(0, 0), 0);
}

TEST(SamplingTest, TheQuarterPiSinCosIsWithinTwoUlp) {
  // The polynomials against double-precision sin and cos, over the range and at its ends.
  auto ulps = [](float value, double exact) {
    const auto rounded = static_cast<float>(exact);
    const float ulp = std::nextafter(std::abs(rounded), 2.0f) - std::abs(rounded);
    return std::abs(value - exact) / ulp;
  };
  double worst_sin = 0, worst_cos = 0;
  constexpr int kSteps = 1 << 20;
  for (int i = 0; i <= kSteps; ++i) {
    const float x = -kPi / 4 + (kPi / 2) * static_cast<float>(i) / kSteps;
    float s = 0, c = 0;
    SinCosWithinQuarterPi(x, &s, &c);
    if (x != 0) {
      worst_sin = std::max(worst_sin, ulps(s, std::sin(static_cast<double>(x))));
    }
    worst_cos = std::max(worst_cos, ulps(c, std::cos(static_cast<double>(x))));
  }
  EXPECT_LE(worst_sin, 2.0);
  EXPECT_LE(worst_cos, 2.0);
}

TEST(SamplingTest, CosineHemisphereMatchesItsPdfAndTheConcentricMap) {
  // Cosine-weighted directions pass chi-square against cos(theta)/pi.
  const auto result = Chi2Test(
      [](Pcg32& rng) -> std::optional<Vec3> { return SampleCosineHemisphere(rng.Next2D()); },
      [](const Vec3& w) { return w.z > 0 ? w.z / kPi : 0.0; }, 40, 80, 200000);
  EXPECT_GT(result.p_value, 1e-3);
  // The disk map is Shirley and Chiu's concentric map (any faster cos/sin must keep to it).
  double worst = 0;
  for (int i = 0; i <= 200; ++i) {
    for (int j = 0; j <= 200; ++j) {
      const std::array<float, 2> u{i / 200.0f, j / 200.0f};
      const auto d = SampleUniformDisk(u);
      const double ox = 2.0 * u[0] - 1, oy = 2.0 * u[1] - 1;
      if (ox == 0 && oy == 0) {
        continue;
      }
      const bool x_major = std::abs(ox) > std::abs(oy);
      const double r = x_major ? ox : oy;
      const double theta = x_major ? kPi / 4 * (oy / ox) : kPi / 2 - kPi / 4 * (ox / oy);
      worst = std::max(
          {worst, std::abs(d[0] - r * std::cos(theta)), std::abs(d[1] - r * std::sin(theta))});
      ASSERT_LE(d[0] * d[0] + d[1] * d[1], 1.0f + 1e-6f);
    }
  }
  EXPECT_LT(worst, 1e-6);
}

TEST(BsdfTest, LambertIsReciprocalAndIntegratesToAlbedo) {
  const DiffuseBsdf bsdf(Vec3(1.0f));
  EXPECT_FLOAT_EQ(bsdf.Eval(Direction(10), Direction(70, 200)).x,
                  bsdf.Eval(Direction(70, 200), Direction(10)).x);
  // A white Lambertian surface reflects everything: the estimator is exactly 1 per sample.
  Pcg32 rng(5, 6);
  for (int i = 0; i < 100; ++i) {
    const auto s = bsdf.Sample(Direction(40), 0.5f, rng.Next2D());
    ASSERT_TRUE(s);
    EXPECT_NEAR(s->f.x * s->wi.z / s->pdf, 1.0f, 1e-5f);
  }
}

TEST(BsdfTest, ReflectionLobesAreReciprocal) {
  const ConductorBsdf conductor(Vec3(0.8f, 0.5f, 0.2f), 0.2f);
  const DielectricBsdf dielectric(1.5f, 0.2f, Vec3(1));
  Pcg32 rng(7, 8);
  for (int i = 0; i < 500; ++i) {
    const Vec3 a = SampleCosineHemisphere(rng.Next2D());
    const Vec3 b = SampleCosineHemisphere(rng.Next2D());
    for (const Bsdf* bsdf :
         {static_cast<const Bsdf*>(&conductor), static_cast<const Bsdf*>(&dielectric)}) {
      const Vec3 ab = bsdf->Eval(a, b);
      const Vec3 ba = bsdf->Eval(b, a);
      for (int k = 0; k < 3; ++k) {
        EXPECT_NEAR(ab[k], ba[k], 1e-3f * std::max(1.0f, ab[k]));
      }
    }
  }
}

TEST(BsdfTest, RefractionObeysTheRadianceScalingOfNonSymmetricScattering) {
  // Veach 1997, eq. 5.14: f(wi -> wo) / eta_o^2 = f(wo -> wi) / eta_i^2, where Eval(wo, wi) is
  // f(wi -> wo) (light arriving along wi, leaving toward wo).
  const float eta = 1.5f;
  const DielectricBsdf bsdf(eta, 0.3f, Vec3(1));
  Pcg32 rng(9, 10);
  int checked = 0;
  for (int i = 0; i < 500; ++i) {
    const Vec3 outside = SampleCosineHemisphere(rng.Next2D());
    Vec3 inside = SampleCosineHemisphere(rng.Next2D());
    inside.z = -inside.z;
    const float f_oi = bsdf.Eval(outside, inside).x;  // wo outside (eta 1), wi inside (eta)
    const float f_io = bsdf.Eval(inside, outside).x;
    if (f_oi == 0 && f_io == 0) {
      continue;
    }
    EXPECT_NEAR(f_oi / 1.0f, f_io / (eta * eta), 1e-3f * std::max(1.0f, f_oi));
    ++checked;
  }
  EXPECT_GT(checked, 100);
}

TEST(BsdfTest, SmoothDielectricSplitsByFresnel) {
  const float eta = 1.5f;
  const DielectricBsdf glass(eta, 0.0f, Vec3(1));
  ASSERT_TRUE(glass.IsDelta());
  const Vec3 wo = Direction(40, 0);
  const float r = FresnelDielectric(wo.z, eta);
  Pcg32 rng(11, 12);
  int reflected = 0;
  constexpr int kN = 100000;
  for (int i = 0; i < kN; ++i) {
    const auto s = glass.Sample(wo, rng.NextFloat(), rng.Next2D());
    ASSERT_TRUE(s);
    ASSERT_TRUE(s->delta);
    if (s->wi.z > 0) {
      ++reflected;
      EXPECT_NEAR(s->wi.x, -wo.x, 1e-6f);
      EXPECT_NEAR(s->wi.z, wo.z, 1e-6f);
    } else {
      // Snell: sin(theta_t) = sin(theta_i) / eta.
      const float sin_t = std::sqrt(s->wi.x * s->wi.x + s->wi.y * s->wi.y);
      EXPECT_NEAR(sin_t, std::sin(40 * kPi / 180) / eta, 1e-5f);
      // Transmitted radiance weight: (1 - F) / eta^2.
      EXPECT_NEAR(s->f.x * std::abs(s->wi.z) / s->pdf, 1 / (eta * eta), 1e-5f);
    }
  }
  const double p = static_cast<double>(reflected) / kN;
  EXPECT_NEAR(p, r, 4 * std::sqrt(r * (1 - r) / kN));
  // Normal incidence: ((eta - 1) / (eta + 1))^2.
  EXPECT_NEAR(FresnelDielectric(1.0f, eta), 0.04f, 1e-6f);
  // Total internal reflection beyond the critical angle from inside.
  EXPECT_FLOAT_EQ(FresnelDielectric(-std::cos(45 * kPi / 180), eta), 1.0f);
}

TEST(BsdfTest, GgxDistributionIsNormalisedOverProjectedArea) {
  for (float alpha : {0.05f, 0.2f, 0.6f, 1.0f}) {
    const GgxDistribution d(alpha);
    // Integral of D(wm) cos(theta_m) over the hemisphere is 1.
    double sum = 0;
    constexpr int kN = 400000;
    for (int i = 0; i < kN; ++i) {
      const double c = (i + 0.5) / kN;  // uniform in cos theta
      const float s = static_cast<float>(std::sqrt(1 - c * c));
      sum += d.D(Vec3(s, 0, static_cast<float>(c))) * c;
    }
    EXPECT_NEAR(sum * 2 * kPi / kN, 1.0, 0.01) << "alpha " << alpha;
  }
}

}  // namespace
}  // namespace rendernode::renderer
