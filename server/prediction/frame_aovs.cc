#include "server/prediction/frame_aovs.h"

#include <algorithm>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_split.h>

#include "renderer/io/image_io.h"
#include "server/bundles/output_dir.h"

namespace rendernode::server {

absl::StatusOr<FrameAovs> ReadFrameAovs(const std::string& aov_exr) {
  if (absl::StatusOr<UniqueFd> fd = OpenWrittenOutput(aov_exr); !fd.ok()) {
    return absl::DataLossError(absl::StrCat("AOVs unusable: ", fd.status().message()));
  }
  absl::StatusOr<renderer::DecodedImage> aov = renderer::ReadImage(aov_exr);
  if (!aov.ok()) {
    return absl::DataLossError(absl::StrCat("AOVs unreadable: ", aov.status().message()));
  }
  const auto channel = [&](const char* name) {
    return static_cast<size_t>(
        std::find(aov->channel_names.begin(), aov->channel_names.end(), name) -
        aov->channel_names.begin());
  };
  const size_t stride = aov->channel_names.size();
  const size_t id = channel("id"), technique = channel("technique");
  if (id == stride) {
    return absl::DataLossError(absl::StrCat(aov_exr, " has no id channel"));
  }
  FrameAovs out;
  out.width = aov->width;
  out.height = aov->height;
  const size_t n = static_cast<size_t>(aov->width) * aov->height;
  out.ids.resize(n);
  out.technique.assign(n, 0);
  for (size_t i = 0; i < n; ++i) {
    out.ids[i] = static_cast<uint32_t>(aov->pixels[i * stride + id]);
    if (technique != stride) {
      out.technique[i] = static_cast<uint8_t>(aov->pixels[i * stride + technique]);
    }
  }
  // Written before techniques were recorded: everything was path traced.
  out.technique_names = {"path"};
  for (const auto& [key, value] : aov->attributes) {
    if (key == "rendernode:techniques" && !value.empty()) {
      out.technique_names = absl::StrSplit(value, ',');
    }
  }
  return out;
}

}  // namespace rendernode::server
