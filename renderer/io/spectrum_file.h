// Measured emission spectra read from CSV files (through the job's file gate).
#ifndef RENDERNODE_RENDERER_IO_SPECTRUM_FILE_H_
#define RENDERNODE_RENDERER_IO_SPECTRUM_FILE_H_

#include <string>

#include <absl/status/statusor.h>

#include "renderer/core/spectrum.h"
#include "renderer/io/file_gate.h"

namespace rendernode::renderer {

// Reads a CSV file of "wavelength,value" lines (a header line and '#' comments are allowed).
// NOT_FOUND if the file is missing; INVALID_ARGUMENT naming the file and line for a malformed
// or non-increasing line, a negative value, fewer than two samples, or an all-zero spectrum in
// the visible range.
absl::StatusOr<SampledSpectrum> ReadSpectrumCsv(const std::string& path, const FileGate& gate = {});

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_SPECTRUM_FILE_H_
