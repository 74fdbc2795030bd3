#include "renderer/io/spectrum_file.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <absl/strings/str_cat.h>

#include "common/json_text.h"

namespace rendernode::renderer {

absl::StatusOr<SampledSpectrum> ReadSpectrumCsv(const std::string& path, const FileGate& gate) {
  absl::StatusOr<std::string> text = gate.Read(path);
  if (!text.ok()) {
    return absl::IsNotFound(text.status())
               ? absl::NotFoundError(absl::StrCat("spectrum file not found: ", path))
               : text.status();
  }
  std::istringstream in(*text);
  SampledSpectrum samples;
  bool header = false;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (const size_t hash = line.find('#'); hash != std::string::npos) {
      line.erase(hash);
    }
    if (line.find_first_not_of(" \t\r") == std::string::npos) {
      continue;
    }
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream fields(line);
    double nm = 0, value = 0;
    std::string rest;
    if (!(fields >> nm >> value) || (fields >> rest)) {
      if (samples.empty() && !header) {
        header = true;  // one header line before the samples
        continue;
      }
      return absl::InvalidArgumentError(absl::StrCat(
          path, ":", number, ": expected \"wavelength_nm,value\", got \"", Snippet(line), "\""));
    }
    if (!std::isfinite(nm) || !std::isfinite(value) || nm <= 0 || value < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ":", number, ": wavelength must be positive and value non-negative"));
    }
    if (!samples.empty() && nm <= samples.back().first) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", number,
                                                     ": wavelengths must increase (", nm, " after ",
                                                     samples.back().first, ")"));
    }
    samples.emplace_back(nm, value);
  }
  if (samples.size() < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": a spectrum needs at least two samples"));
  }
  if (!(IntegrateXyz([&](double nm) { return Evaluate(samples, nm); }).y > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": the spectrum has no energy in the visible range (360-830 nm)"));
  }
  return samples;
}

}  // namespace rendernode::renderer
