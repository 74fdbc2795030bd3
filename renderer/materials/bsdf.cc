#include "renderer/materials/bsdf.h"

#include <algorithm>
#include <cmath>

#include "renderer/core/sampling.h"

namespace rendernode::renderer {
namespace {

float CosTheta(const Vec3& w) {
  return w.z;
}
float Cos2Theta(const Vec3& w) {
  return w.z * w.z;
}
float Tan2Theta(const Vec3& w) {
  const float c2 = Cos2Theta(w);
  return std::max(0.0f, 1 - c2) / c2;
}

}  // namespace

// --- Lambert ---------------------------------------------------------------------------------

// --- GGX -------------------------------------------------------------------------------------

float GgxDistribution::D(const Vec3& wm) const {
  const float tan2 = Tan2Theta(wm);
  if (!std::isfinite(tan2)) {
    return 0;
  }
  const float cos4 = Cos2Theta(wm) * Cos2Theta(wm);
  if (cos4 < 1e-16f) {
    return 0;
  }
  const float a2 = alpha_ * alpha_;
  const float e = 1 + tan2 / a2;
  return 1 / (kPi * a2 * cos4 * e * e);
}

float GgxDistribution::Lambda(const Vec3& w) const {
  const float tan2 = Tan2Theta(w);
  if (!std::isfinite(tan2)) {
    return 0;
  }
  return (std::sqrt(1 + alpha_ * alpha_ * tan2) - 1) / 2;
}

float GgxDistribution::D(const Vec3& w, const Vec3& wm) const {
  const float cos_w = AbsCosTheta(w);
  return cos_w > 0 ? G1(w) / cos_w * D(wm) * std::abs(Dot(w, wm)) : 0;
}

Vec3 GgxDistribution::SampleVisibleNormal(const Vec3& w, std::array<float, 2> u) const {
  // Stretch to the hemisphere configuration, sample the projected disk, unstretch.
  Vec3 wh = Normalize(Vec3(alpha_ * w.x, alpha_ * w.y, w.z));
  if (wh.z < 0) {
    wh = -wh;
  }
  const Vec3 t1 = wh.z < 0.99999f ? Normalize(Cross(Vec3(0, 0, 1), wh)) : Vec3(1, 0, 0);
  const Vec3 t2 = Cross(wh, t1);
  auto p = SampleUniformDisk(u);
  const float h = std::sqrt(std::max(0.0f, 1 - p[0] * p[0]));
  const float s = (1 + wh.z) / 2;
  p[1] = (1 - s) * h + s * p[1];
  const float pz = std::sqrt(std::max(0.0f, 1 - p[0] * p[0] - p[1] * p[1]));
  const Vec3 nh = p[0] * t1 + p[1] * t2 + pz * wh;
  return Normalize(Vec3(alpha_ * nh.x, alpha_ * nh.y, std::max(1e-6f, nh.z)));
}

// --- Conductor -------------------------------------------------------------------------------

Vec3 ConductorBsdf::Fresnel(float cos_theta) const {
  const float m = 1 - std::clamp(cos_theta, 0.0f, 1.0f);
  const float m5 = m * m * m * m * m;
  return f0_ + (Vec3(1) - f0_) * m5;
}

Vec3 ConductorBsdf::Eval(const Vec3& wo, const Vec3& wi) const {
  if (distribution_.EffectivelySmooth() || !SameHemisphere(wo, wi)) {
    return Vec3(0);
  }
  const float cos_o = AbsCosTheta(wo);
  const float cos_i = AbsCosTheta(wi);
  Vec3 wm = wi + wo;
  if (cos_i == 0 || cos_o == 0 || Dot(wm, wm) == 0) {
    return Vec3(0);
  }
  wm = Normalize(wm);
  const Vec3 f = Fresnel(std::abs(Dot(wo, wm)));
  return f * (distribution_.D(wm) * distribution_.G(wo, wi) / (4 * cos_i * cos_o));
}

float ConductorBsdf::Pdf(const Vec3& wo, const Vec3& wi) const {
  if (distribution_.EffectivelySmooth() || !SameHemisphere(wo, wi)) {
    return 0;
  }
  Vec3 wm = wo + wi;
  if (Dot(wm, wm) == 0) {
    return 0;
  }
  wm = Normalize(wm);
  if (wm.z < 0) {
    wm = -wm;
  }
  return distribution_.D(wo, wm) / (4 * std::abs(Dot(wo, wm)));
}

std::optional<BsdfSample> ConductorBsdf::Sample(const Vec3& wo,
                                                float u_lobe,
                                                std::array<float, 2> u) const {
  if (wo.z == 0) {
    return std::nullopt;
  }
  if (distribution_.EffectivelySmooth()) {
    const Vec3 wi(-wo.x, -wo.y, wo.z);
    return BsdfSample{wi, Fresnel(AbsCosTheta(wi)) / AbsCosTheta(wi), 1, true};
  }
  const Vec3 wm = distribution_.SampleVisibleNormal(wo, u);
  const Vec3 wi = Reflect(wo, wm);
  if (!SameHemisphere(wo, wi)) {
    return std::nullopt;
  }
  const float pdf = Pdf(wo, wi);
  if (pdf == 0) {
    return std::nullopt;
  }
  return BsdfSample{wi, Eval(wo, wi), pdf, false};
}

// --- Dielectric ------------------------------------------------------------------------------

std::optional<BsdfSample> DielectricBsdf::SampleSmooth(const Vec3& wo, float u_lobe) const {
  const float r = FresnelDielectric(CosTheta(wo), eta_);
  const float t = 1 - r;
  if (u_lobe < r) {
    const Vec3 wi(-wo.x, -wo.y, wo.z);
    return BsdfSample{wi, Vec3(r / AbsCosTheta(wi)), r, true};
  }
  float etap;
  Vec3 wi;
  if (!Refract(wo, Vec3(0, 0, 1), eta_, &etap, &wi)) {
    return std::nullopt;
  }
  const Vec3 f = tint_ * (t / AbsCosTheta(wi) / (etap * etap));
  return BsdfSample{wi, f, t, true, etap};
}

// Generalised half vector of a reflection or refraction pair, facing +z; false if degenerate or
// if either direction sees the back of the microfacet.
static bool HalfVector(const Vec3& wo, const Vec3& wi, float eta, Vec3* wm, float* etap) {
  const float cos_o = CosTheta(wo);
  const float cos_i = CosTheta(wi);
  const bool reflect = cos_i * cos_o > 0;
  *etap = 1;
  if (!reflect) {
    *etap = cos_o > 0 ? eta : 1 / eta;
  }
  Vec3 m = wi * *etap + wo;
  if (cos_i == 0 || cos_o == 0 || Dot(m, m) == 0) {
    return false;
  }
  m = Normalize(m);
  if (m.z < 0) {
    m = -m;
  }
  if (Dot(m, wi) * cos_i < 0 || Dot(m, wo) * cos_o < 0) {
    return false;
  }
  *wm = m;
  return true;
}

Vec3 DielectricBsdf::Eval(const Vec3& wo, const Vec3& wi) const {
  Vec3 wm;
  float etap;
  if (distribution_.EffectivelySmooth() || !HalfVector(wo, wi, eta_, &wm, &etap)) {
    return Vec3(0);
  }
  const float cos_o = CosTheta(wo);
  const float cos_i = CosTheta(wi);
  const float f = FresnelDielectric(Dot(wo, wm), eta_);
  if (etap == 1) {
    return Vec3(distribution_.D(wm) * distribution_.G(wo, wi) * f / std::abs(4 * cos_i * cos_o));
  }
  const float denom_sqrt = Dot(wi, wm) + Dot(wo, wm) / etap;
  const float denom = denom_sqrt * denom_sqrt * cos_i * cos_o;
  const float ft = distribution_.D(wm) * (1 - f) * distribution_.G(wo, wi) *
                   std::abs(Dot(wi, wm) * Dot(wo, wm) / denom) / (etap * etap);
  return tint_ * ft;
}

float DielectricBsdf::Pdf(const Vec3& wo, const Vec3& wi) const {
  Vec3 wm;
  float etap;
  if (distribution_.EffectivelySmooth() || !HalfVector(wo, wi, eta_, &wm, &etap)) {
    return 0;
  }
  const float r = FresnelDielectric(Dot(wo, wm), eta_);
  const float t = 1 - r;
  if (etap == 1) {
    return distribution_.D(wo, wm) / (4 * std::abs(Dot(wo, wm))) * r / (r + t);
  }
  const float denom_sqrt = Dot(wi, wm) + Dot(wo, wm) / etap;
  const float dwm_dwi = std::abs(Dot(wi, wm)) / (denom_sqrt * denom_sqrt);
  return distribution_.D(wo, wm) * dwm_dwi * t / (r + t);
}

std::optional<BsdfSample> DielectricBsdf::Sample(const Vec3& wo,
                                                 float u_lobe,
                                                 std::array<float, 2> u) const {
  if (wo.z == 0) {
    return std::nullopt;
  }
  if (distribution_.EffectivelySmooth()) {
    return SampleSmooth(wo, u_lobe);
  }
  const Vec3 wm = distribution_.SampleVisibleNormal(wo, u);
  const float r = FresnelDielectric(Dot(wo, wm), eta_);
  Vec3 wi;
  float etap = 1;
  if (u_lobe < r) {
    wi = Reflect(wo, wm);
    if (!SameHemisphere(wo, wi)) {
      return std::nullopt;
    }
  } else {
    if (!Refract(wo, wm, eta_, &etap, &wi) || SameHemisphere(wo, wi) || wi.z == 0) {
      return std::nullopt;
    }
  }
  const float pdf = Pdf(wo, wi);
  if (pdf == 0) {
    return std::nullopt;
  }
  return BsdfSample{wi, Eval(wo, wi), pdf, false, etap};
}

// --- Mixture ---------------------------------------------------------------------------------

const Bsdf& MixBsdf::Lobe(size_t i) const {
  return i == 0 ? static_cast<const Bsdf&>(diffuse_)
                : (i == 1 ? static_cast<const Bsdf&>(conductor_) : dielectric_);
}

Vec3 MixBsdf::Eval(const Vec3& wo, const Vec3& wi) const {
  Vec3 f(0);
  for (size_t i = 0; i < 3; ++i) {
    if (weights_[i] > 0) {
      f += Lobe(i).Eval(wo, wi) * weights_[i];
    }
  }
  return f;
}

float MixBsdf::Pdf(const Vec3& wo, const Vec3& wi) const {
  float pdf = 0;
  for (size_t i = 0; i < 3; ++i) {
    if (weights_[i] > 0) {
      pdf += Lobe(i).Pdf(wo, wi) * weights_[i];
    }
  }
  return pdf;
}

std::optional<BsdfSample> MixBsdf::Sample(const Vec3& wo,
                                          float u_lobe,
                                          std::array<float, 2> u) const {
  // Choose a lobe with probability weight (the weights sum to 1) and reuse u_lobe within it.
  size_t last = 0;
  for (size_t i = 0; i < 3; ++i) {
    if (weights_[i] > 0) {
      last = i;
    }
  }
  size_t lobe = last;
  float start = 0;
  for (size_t i = 0; i < last; ++i) {
    if (weights_[i] <= 0) {
      continue;
    }
    if (u_lobe < start + weights_[i]) {
      lobe = i;
      break;
    }
    start += weights_[i];
  }
  const float w = weights_[lobe];
  if (w <= 0) {
    return std::nullopt;
  }
  const float u_inner = std::clamp((u_lobe - start) / w, 0.0f, 0.99999994f);
  std::optional<BsdfSample> s = Lobe(lobe).Sample(wo, u_inner, u);
  if (!s) {
    return std::nullopt;
  }
  if (s->delta) {
    s->f *= w;
    s->pdf *= w;
    return s;
  }
  s->f = Eval(wo, s->wi);
  s->pdf = Pdf(wo, s->wi);
  if (s->pdf == 0) {
    return std::nullopt;
  }
  return s;
}

bool MixBsdf::IsDelta() const {
  for (size_t i = 0; i < 3; ++i) {
    if (weights_[i] > 0 && !Lobe(i).IsDelta()) {
      return false;
    }
  }
  return true;
}

}  // namespace rendernode::renderer
