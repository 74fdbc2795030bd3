// Emission given as a spectrum, converted to the renderer's working colour space (linear sRGB,
// Rec. 709 primaries, D65 white) through the CIE 1931 2° colour-matching functions.
//
// The matching functions are the multi-lobe analytic fit of Wyman, Sloan and Shirley (JCGT
// 2013, "Simple Analytic Approximations to the CIE XYZ Color Matching Functions"), within about
// 1% of the tabulated CIE data over 380–780 nm; no table is shipped. Spectra are integrated from
// 360 to 830 nm in 1 nm steps. Every conversion is normalised so that the result has luminance
// Y = 1: a scene gives the colour by its spectrum and the strength separately.
#ifndef RENDERNODE_RENDERER_CORE_SPECTRUM_H_
#define RENDERNODE_RENDERER_CORE_SPECTRUM_H_

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "renderer/core/math.h"

namespace rendernode::renderer {

// x̄, ȳ, z̄ at a wavelength in nm.
Vec3 CieXyzMatching(float nm);
Vec3 XyzToLinearSrgb(const Vec3& xyz);

// CIE XYZ of a spectral power distribution, unnormalised (360-830 nm, 1 nm steps).
Vec3 IntegrateXyz(const std::function<double(double nm)>& spd);
// The linear sRGB colour (Y = 1) of a spectral power distribution.
Vec3 SpectrumToRgb(const std::function<double(double nm)>& spd);
// Of a blackbody at `kelvin` (Planck's law).
Vec3 BlackbodyRgb(double kelvin);
// Of CIE illuminant D65: the working space's white, (1, 1, 1).
inline Vec3 D65Rgb() {
  return Vec3(1, 1, 1);
}

// A measured spectrum: (wavelength nm, value) pairs, increasing, linearly interpolated, zero
// outside the samples.
using SampledSpectrum = std::vector<std::pair<double, double>>;
double Evaluate(const SampledSpectrum& spectrum, double nm);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_SPECTRUM_H_
