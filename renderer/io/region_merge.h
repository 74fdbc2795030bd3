// Assembles the EXRs of a frame rendered as regions (on several nodes, say) into the frame:
// beauty, AOV or performance images alike, every channel copied inside each input's region.
// Refused, naming the files: inputs of different sizes or channels, a region unknown (the
// file has no rendernode:region attribute and none was given), outside the frame or empty,
// regions that overlap, and gaps (pixels no region covers).
#ifndef RENDERNODE_RENDERER_IO_REGION_MERGE_H_
#define RENDERNODE_RENDERER_IO_REGION_MERGE_H_

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/io/image_io.h"

namespace rendernode::renderer {

struct RegionInput {
  std::string path;
  // x0, y0, x1, y1 (half-open); unset: the file's rendernode:region attribute.
  std::optional<std::array<int, 4>> region;
};

struct MergedRegion {
  std::string path;
  std::array<int, 4> region{};
  int64_t pixels = 0;
  // Render-thread seconds of the region's pixels, where the input is a performance image
  // (its "time" channel).
  std::optional<double> seconds;
};

struct MergeResult {
  DecodedImage image;  // without a rendernode:region attribute: it is the whole frame
  std::vector<MergedRegion> regions;
};

// The inputs' images read and merged. AOV technique indices are remapped when the inputs'
// technique lists (rendernode:techniques) differ.
absl::StatusOr<MergeResult> MergeRegions(const std::vector<RegionInput>& inputs);

// The sum of the image's "time" channel (a performance image's render-thread seconds) inside
// `region`, clipped to the image; nullopt when it has no such channel.
std::optional<double> RegionSeconds(const DecodedImage& image, const std::array<int, 4>& region);

// "x0,y0,x1,y1" as a region; nullopt if it is not four non-negative integers.
std::optional<std::array<int, 4>> ParseRegion(const std::string& text);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_REGION_MERGE_H_
