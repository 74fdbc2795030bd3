// Emission given as a spectrum, converted to the renderer's working colour space (linear sRGB,
// Rec. 709 primaries, D65 white) through the CIE 1931 2° colour-matching functions.
//
// The matching functions are the multi-lobe analytic fit of Wyman, Sloan and Shirley (JCGT
// 2013, "Simple Analytic Approximations to the CIE XYZ Color Matching Functions"), within about
// 1% of the tabulated CIE data over 380–780 nm; no table is shipped. Spectra are integrated from
// 360 to 830 nm in 1 nm steps. Every conversion is normalised so that the result has luminance
// Y = 1: a scene gives the colour by its spectrum and the strength separately.
#ifndef RENDERNODE_RENDERER_SPECTRUM_H_
#define RENDERNODE_RENDERER_SPECTRUM_H_

#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/file_gate.h"
#include "renderer/math.h"

namespace rendernode::renderer {

// x̄, ȳ, z̄ at a wavelength in nm.
Vec3 CieXyzMatching(float nm);
Vec3 XyzToLinearSrgb(const Vec3& xyz);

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
// Reads a CSV file of "wavelength,value" lines (a header line and '#' comments are allowed).
// NOT_FOUND if the file is missing; INVALID_ARGUMENT naming the file and line for a malformed
// or non-increasing line, a negative value, fewer than two samples, or an all-zero spectrum in
// the visible range.
absl::StatusOr<SampledSpectrum> ReadSpectrumCsv(const std::string& path, const FileGate& gate = {});
double Evaluate(const SampledSpectrum& spectrum, double nm);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SPECTRUM_H_
