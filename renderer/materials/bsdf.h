// Bidirectional scattering distribution functions in a local shading frame (z = shading normal).
//
// Conventions (pbrt-v4): `wo` points toward the viewer, `wi` toward the light, both unit length.
// Eval returns f(wo, wi) without the cosine; Pdf is the solid-angle density of Sample. Transport
// is radiance: transmission through a dielectric is scaled by 1/eta'^2. Delta lobes (smooth
// mirror, smooth glass) are only reachable through Sample; their Eval and Pdf return 0.
#ifndef RENDERNODE_RENDERER_MATERIALS_BSDF_H_
#define RENDERNODE_RENDERER_MATERIALS_BSDF_H_

#include <array>
#include <cmath>
#include <optional>
#include <utility>
#include <variant>

#include "renderer/core/math.h"
#include "renderer/core/optics.h"
#include "renderer/core/sampling.h"

namespace rendernode::renderer {

struct BsdfSample {
  Vec3 wi;
  Vec3 f;         // f(wo, wi); for delta lobes the delta's weight
  float pdf = 0;  // solid-angle pdf, or the discrete lobe probability for delta lobes
  bool delta = false;
  // The relative index of refraction crossed (eta_t / eta_i) for a transmitted direction, 1
  // otherwise: `f` carries the 1/eta^2 of radiance crossing it, which Russian roulette takes out.
  float eta = 1;
};

// |cos theta| of a direction in the shading frame, and whether two directions are on the same
// side of the surface (for the BSDFs here and the inline ones below).
inline float AbsCosTheta(const Vec3& w) {
  return std::abs(w.z);
}
inline bool SameHemisphere(const Vec3& a, const Vec3& b) {
  return a.z * b.z > 0;
}

class Bsdf {
 public:
  virtual ~Bsdf() = default;
  virtual Vec3 Eval(const Vec3& wo, const Vec3& wi) const = 0;
  virtual float Pdf(const Vec3& wo, const Vec3& wi) const = 0;
  // `u_lobe` chooses between lobes, `u` samples the chosen one. Empty if no direction results.
  virtual std::optional<BsdfSample> Sample(const Vec3& wo,
                                           float u_lobe,
                                           std::array<float, 2> u) const = 0;
  // True if every lobe is a delta (next-event estimation is pointless).
  virtual bool IsDelta() const = 0;
};

// Lambertian reflection, f = albedo / pi, cosine-weighted sampling.
class DiffuseBsdf final : public Bsdf {
 public:
  explicit DiffuseBsdf(const Vec3& albedo) : albedo_(albedo) {}
  // Inline: a path tracer that knows the BSDF's type calls these at every diffuse bounce.
  Vec3 Eval(const Vec3& wo, const Vec3& wi) const override {
    return SameHemisphere(wo, wi) ? albedo_ * kInvPi : Vec3(0);
  }
  float Pdf(const Vec3& wo, const Vec3& wi) const override {
    return SameHemisphere(wo, wi) ? CosineHemispherePdf(AbsCosTheta(wi)) : 0;
  }
  std::optional<BsdfSample> Sample(const Vec3& wo,
                                   float u_lobe,
                                   std::array<float, 2> u) const override {
    Vec3 wi = SampleCosineHemisphere(u);
    if (wo.z < 0) {
      wi.z = -wi.z;
    }
    const float pdf = CosineHemispherePdf(AbsCosTheta(wi));
    if (pdf == 0) {
      return std::nullopt;
    }
    return BsdfSample{wi, albedo_ * kInvPi, pdf, false};
  }
  bool IsDelta() const override { return false; }
  const Vec3& albedo() const { return albedo_; }

 private:
  Vec3 albedo_;
};

// Isotropic Trowbridge-Reitz (GGX) microfacet distribution with Smith height-correlated
// masking-shadowing and visible-normal sampling (Heitz 2018).
class GgxDistribution {
 public:
  explicit GgxDistribution(float alpha) : alpha_(alpha) {}
  float alpha() const { return alpha_; }
  // Below this alpha the surface is treated as perfectly smooth (a delta lobe).
  static constexpr float kSmoothAlpha = 1e-3f;
  bool EffectivelySmooth() const { return alpha_ < kSmoothAlpha; }

  float D(const Vec3& wm) const;
  float Lambda(const Vec3& w) const;
  float G1(const Vec3& w) const { return 1 / (1 + Lambda(w)); }
  float G(const Vec3& wo, const Vec3& wi) const { return 1 / (1 + Lambda(wo) + Lambda(wi)); }
  // Density of visible normals seen from w.
  float D(const Vec3& w, const Vec3& wm) const;
  Vec3 SampleVisibleNormal(const Vec3& w, std::array<float, 2> u) const;

 private:
  float alpha_;
};

// Rough metal: GGX with Schlick Fresnel on F0 = base colour; a mirror below kSmoothAlpha.
class ConductorBsdf final : public Bsdf {
 public:
  ConductorBsdf(const Vec3& f0, float alpha) : f0_(f0), distribution_(alpha) {}
  Vec3 Eval(const Vec3& wo, const Vec3& wi) const override;
  float Pdf(const Vec3& wo, const Vec3& wi) const override;
  std::optional<BsdfSample> Sample(const Vec3& wo,
                                   float u_lobe,
                                   std::array<float, 2> u) const override;
  bool IsDelta() const override { return distribution_.EffectivelySmooth(); }

 private:
  Vec3 Fresnel(float cos_theta) const;
  Vec3 f0_;
  GgxDistribution distribution_;
};

// Glass: smooth (delta reflection + refraction) or rough (GGX, Walter et al. 2007). The +z side
// of the frame is outside (vacuum); `eta` is the inside index of refraction. `tint` scales
// transmission only.
class DielectricBsdf final : public Bsdf {
 public:
  DielectricBsdf(float eta, float alpha, const Vec3& tint)
      : eta_(eta), distribution_(alpha), tint_(tint) {}
  Vec3 Eval(const Vec3& wo, const Vec3& wi) const override;
  float Pdf(const Vec3& wo, const Vec3& wi) const override;
  std::optional<BsdfSample> Sample(const Vec3& wo,
                                   float u_lobe,
                                   std::array<float, 2> u) const override;
  bool IsDelta() const override { return distribution_.EffectivelySmooth(); }

 private:
  std::optional<BsdfSample> SampleSmooth(const Vec3& wo, float u_lobe) const;
  float eta_;
  GgxDistribution distribution_;
  Vec3 tint_;
};

// A stochastic mixture of the three built-in lobes, for shade trees that blend them:
// weights (1 - metallic)(1 - transmission) diffuse, metallic conductor,
// (1 - metallic) transmission dielectric. Eval and Pdf are the weighted sums; Sample picks a
// lobe by weight (a delta lobe's sample keeps its weight in f and pdf).
class MixBsdf final : public Bsdf {
 public:
  MixBsdf(const Vec3& color, float alpha, float metallic, float transmission, float eta)
      : diffuse_(color),
        conductor_(color, alpha),
        dielectric_(eta, alpha, color),
        weights_{(1 - metallic) * (1 - transmission), metallic, (1 - metallic) * transmission} {}
  Vec3 Eval(const Vec3& wo, const Vec3& wi) const override;
  float Pdf(const Vec3& wo, const Vec3& wi) const override;
  std::optional<BsdfSample> Sample(const Vec3& wo,
                                   float u_lobe,
                                   std::array<float, 2> u) const override;
  bool IsDelta() const override;

 private:
  const Bsdf& Lobe(size_t i) const;
  DiffuseBsdf diffuse_;
  ConductorBsdf conductor_;
  DielectricBsdf dielectric_;
  std::array<float, 3> weights_;
};

// Storage for one BSDF of any built-in kind, so the integrator needs no heap allocation.
class AnyBsdf {
 public:
  template <typename T>
  explicit AnyBsdf(T bsdf) : storage_(std::move(bsdf)) {}
  const Bsdf& get() const {
    return std::visit([](const auto& b) -> const Bsdf& { return b; }, storage_);
  }
  // Calls `f` with the BSDF as its own type (its calls then bind statically).
  template <typename F>
  decltype(auto) Visit(F&& f) const {
    return std::visit(std::forward<F>(f), storage_);
  }

 private:
  std::variant<DiffuseBsdf, ConductorBsdf, DielectricBsdf, MixBsdf> storage_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_MATERIALS_BSDF_H_
