#include "renderer/io/region_merge.h"

#include <algorithm>
#include <cstdlib>
#include <map>
#include <regex>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_join.h>
#include <absl/strings/str_split.h>

#include "common/status_macros.h"

namespace rendernode::renderer {
namespace {

constexpr char kRegionAttribute[] = "rendernode:region";
constexpr char kTechniquesAttribute[] = "rendernode:techniques";

std::string RegionText(const std::array<int, 4>& r) {
  return absl::StrJoin(r, ",");
}

std::optional<std::string> Attribute(const DecodedImage& image, const std::string& name) {
  for (const auto& [key, value] : image.attributes) {
    if (key == name) {
      return value;
    }
  }
  return std::nullopt;
}

// The region an input covers: given, else its attribute; checked against the frame.
absl::StatusOr<std::array<int, 4>> RegionOf(const RegionInput& input, const DecodedImage& image) {
  std::optional<std::array<int, 4>> region = input.region;
  if (!region) {
    const std::optional<std::string> text = Attribute(image, kRegionAttribute);
    if (!text) {
      return absl::InvalidArgumentError(
          absl::StrCat(input.path, ": no ", kRegionAttribute,
                       " attribute (it was not rendered as a region); give its region as ",
                       input.path, "@x0,y0,x1,y1"));
    }
    region = ParseRegion(*text);
    if (!region) {
      return absl::InvalidArgumentError(
          absl::StrCat(input.path, ": ", kRegionAttribute, " is \"", *text, "\", not x0,y0,x1,y1"));
    }
  }
  const auto [x0, y0, x1, y1] = *region;
  if (x0 >= x1 || y0 >= y1 || x1 > image.width || y1 > image.height) {
    return absl::InvalidArgumentError(absl::StrCat(input.path, ": region ", RegionText(*region),
                                                   " is empty or outside the ", image.width, "x",
                                                   image.height, " frame"));
  }
  return *region;
}

bool Overlap(const std::array<int, 4>& a, const std::array<int, 4>& b, std::array<int, 4>* both) {
  *both = {std::max(a[0], b[0]), std::max(a[1], b[1]), std::min(a[2], b[2]), std::min(a[3], b[3])};
  return (*both)[0] < (*both)[2] && (*both)[1] < (*both)[3];
}

// The names of an AOV image's technique indices.
std::vector<std::string> Techniques(const DecodedImage& image) {
  const std::optional<std::string> text = Attribute(image, kTechniquesAttribute);
  return text ? std::vector<std::string>(absl::StrSplit(*text, ',')) : std::vector<std::string>{};
}

}  // namespace

std::optional<double> RegionSeconds(const DecodedImage& image, const std::array<int, 4>& region) {
  const auto time = std::find(image.channel_names.begin(), image.channel_names.end(), "time");
  if (time == image.channel_names.end()) {
    return std::nullopt;
  }
  const size_t stride = image.channel_names.size();
  const size_t c = static_cast<size_t>(time - image.channel_names.begin());
  double seconds = 0;
  for (int y = std::max(0, region[1]); y < std::min(region[3], image.height); ++y) {
    for (int x = std::max(0, region[0]); x < std::min(region[2], image.width); ++x) {
      seconds += image.pixels[(static_cast<size_t>(y) * image.width + x) * stride + c];
    }
  }
  return seconds;
}

std::optional<std::array<int, 4>> ParseRegion(const std::string& text) {
  std::smatch m;
  if (!std::regex_match(text, m, std::regex(R"((\d{1,9}),(\d{1,9}),(\d{1,9}),(\d{1,9}))"))) {
    return std::nullopt;
  }
  return std::array<int, 4>{std::atoi(m[1].str().c_str()), std::atoi(m[2].str().c_str()),
                            std::atoi(m[3].str().c_str()), std::atoi(m[4].str().c_str())};
}

absl::StatusOr<MergeResult> MergeRegions(const std::vector<RegionInput>& inputs) {
  if (inputs.empty()) {
    return absl::InvalidArgumentError("nothing to merge: give the regions' EXRs");
  }
  std::vector<DecodedImage> images;
  MergeResult out;
  for (const RegionInput& input : inputs) {
    RN_ASSIGN_OR_RETURN(DecodedImage image, ReadImage(input.path));
    if (!images.empty()) {
      const DecodedImage& first = images.front();
      if (image.width != first.width || image.height != first.height) {
        return absl::InvalidArgumentError(absl::StrCat(
            input.path, " is ", image.width, "x", image.height, " but ", inputs[0].path, " is ",
            first.width, "x", first.height, ": regions of one frame have the frame's size"));
      }
      if (image.channel_names != first.channel_names) {
        return absl::InvalidArgumentError(
            absl::StrCat(input.path, " has channels ", absl::StrJoin(image.channel_names, ","),
                         " but ", inputs[0].path, " has ", absl::StrJoin(first.channel_names, ","),
                         ": merge beauty, AOV and performance images separately"));
      }
    }
    MergedRegion r;
    r.path = input.path;
    RN_ASSIGN_OR_RETURN(r.region, RegionOf(input, image));
    r.pixels = static_cast<int64_t>(r.region[2] - r.region[0]) * (r.region[3] - r.region[1]);
    for (size_t j = 0; j < out.regions.size(); ++j) {
      std::array<int, 4> both{};
      if (Overlap(r.region, out.regions[j].region, &both)) {
        return absl::InvalidArgumentError(absl::StrCat(
            input.path, " (region ", RegionText(r.region), ") and ", out.regions[j].path,
            " (region ", RegionText(out.regions[j].region), ") overlap in ", RegionText(both)));
      }
    }
    out.regions.push_back(r);
    images.push_back(std::move(image));
  }
  const DecodedImage& first = images.front();
  const int64_t frame_pixels = static_cast<int64_t>(first.width) * first.height;
  int64_t covered = 0;
  for (const MergedRegion& r : out.regions) {
    covered += r.pixels;
  }
  const size_t channels = first.channel_names.size();
  if (covered != frame_pixels) {
    // No region overlaps another, so the area says whether there is a gap; the mask says where.
    std::vector<uint8_t> mask(static_cast<size_t>(frame_pixels), 0);
    for (const MergedRegion& r : out.regions) {
      for (int y = r.region[1]; y < r.region[3]; ++y) {
        std::fill_n(mask.begin() + static_cast<ptrdiff_t>(y) * first.width + r.region[0],
                    r.region[2] - r.region[0], 1);
      }
    }
    std::array<int, 4> gap = {first.width, first.height, 0, 0};
    for (int y = 0; y < first.height; ++y) {
      for (int x = 0; x < first.width; ++x) {
        if (!mask[static_cast<size_t>(y) * first.width + x]) {
          gap = {std::min(gap[0], x), std::min(gap[1], y), std::max(gap[2], x + 1),
                 std::max(gap[3], y + 1)};
        }
      }
    }
    return absl::InvalidArgumentError(
        absl::StrCat("the regions leave ", frame_pixels - covered, " of the frame's ", frame_pixels,
                     " pixels uncovered, within ", RegionText(gap), ": a region is missing"));
  }
  // Technique indices: into the union of the inputs' lists, in order of first appearance.
  const auto technique =
      std::find(first.channel_names.begin(), first.channel_names.end(), std::string("technique"));
  std::vector<std::string> names;
  out.image = first;
  out.image.attributes.clear();
  for (const auto& [key, value] : first.attributes) {
    if (key != kRegionAttribute && key != kTechniquesAttribute) {
      out.image.attributes.emplace_back(key, value);
    }
  }
  for (size_t k = 0; k < images.size(); ++k) {
    const DecodedImage& in = images[k];
    MergedRegion& r = out.regions[k];
    std::vector<float> remap;
    for (const std::string& name : Techniques(in)) {
      auto it = std::find(names.begin(), names.end(), name);
      if (it == names.end()) {
        it = names.insert(names.end(), name);
      }
      remap.push_back(static_cast<float>(it - names.begin()));
    }
    for (int y = r.region[1]; y < r.region[3]; ++y) {
      for (int x = r.region[0]; x < r.region[2]; ++x) {
        const size_t at = (static_cast<size_t>(y) * first.width + x) * channels;
        std::copy_n(in.pixels.begin() + static_cast<ptrdiff_t>(at), channels,
                    out.image.pixels.begin() + static_cast<ptrdiff_t>(at));
        if (technique != first.channel_names.end() && !remap.empty()) {
          const size_t c = at + static_cast<size_t>(technique - first.channel_names.begin());
          const size_t index = static_cast<size_t>(std::max(0.0f, in.pixels[c]));
          out.image.pixels[c] = index < remap.size() ? remap[index] : in.pixels[c];
        }
      }
    }
    r.seconds = RegionSeconds(in, r.region);
  }
  if (!names.empty()) {
    out.image.attributes.emplace_back(kTechniquesAttribute, absl::StrJoin(names, ","));
  }
  return out;
}

}  // namespace rendernode::renderer
