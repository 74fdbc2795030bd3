#include "renderer/io/image_io.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include <OpenImageIO/imageio.h>
#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <absl/strings/str_join.h>

#include "common/status_macros.h"
#include "common/temp_file.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
namespace {

void SetRegionAttribute(const std::optional<std::array<int, 4>>& region, OIIO::ImageSpec* spec) {
  if (region) {
    spec->attribute("rendernode:region", absl::StrJoin(*region, ","));
  }
}

// Writes interleaved pixels to `path` via a temporary file and an atomic rename.
absl::Status WriteAtomically(const std::string& path,
                             const OIIO::ImageSpec& spec,
                             const void* pixels,
                             OIIO::TypeDesc format) {
  std::error_code ec;
  if (const fs::path parent = fs::path(path).parent_path(); !parent.empty()) {
    fs::create_directories(parent, ec);
  }
  if (ec) {
    return absl::UnavailableError(
        absl::StrCat("cannot create output directory for ", path, ": ", ec.message()));
  }
  const fs::path target(path);
  const std::string tmp = TemporaryPathFor(path);  // same extension: OIIO picks the writer by it
  auto out = OIIO::ImageOutput::create(tmp);
  if (!out) {
    return absl::UnavailableError(
        absl::StrCat("no image writer for ", path, ": ", OIIO::geterror()));
  }
  if (!out->open(tmp, spec) || !out->write_image(format, pixels) || !out->close()) {
    const std::string err = out->geterror();
    fs::remove(tmp, ec);
    // OIIO does not report errno: tell a full disk apart by the space left.
    const fs::space_info space = fs::space(target.parent_path(), ec);
    const uint64_t needed = spec.image_bytes();
    if (!ec && space.available < needed + (1u << 20)) {
      return absl::ResourceExhaustedError(absl::StrCat("cannot write ", path,
                                                       ": the disk is full (", space.available,
                                                       " bytes free, about ", needed, " needed)"));
    }
    return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", err));
  }
  RN_RETURN_IF_ERROR(CommitTemporary(tmp, path));
  return absl::OkStatus();
}

}  // namespace

std::string OutputStem(const std::string& scene_path) {
  const fs::path p(scene_path);
  std::string stem = p.stem().string();
  if (stem == "scene" && !p.parent_path().filename().empty()) {
    stem = p.parent_path().filename().string();
  }
  return stem;
}

FrameOutputPaths OutputPathsFor(const std::string& dir, const std::string& stem, int frame) {
  const std::string base = (fs::path(dir) / absl::StrFormat("%s.%04d", stem, frame)).string();
  return {base + ".exr", base + ".png", base + ".aovs.exr", base + ".pi.exr"};
}

float LinearToSrgb(float v) {
  if (!(v > 0)) {
    return 0;
  }
  v = std::min(v, 1.0f);
  return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1 / 2.4f) - 0.055f;
}

absl::Status WriteFrameOutputs(const FrameImages& images, const FrameOutputPaths& paths) {
  const size_t n = static_cast<size_t>(images.width) * static_cast<size_t>(images.height);
  std::vector<float> rgba(n * 4);
  std::vector<unsigned char> srgb(n * 3);
  for (size_t i = 0; i < n; ++i) {
    const Vec3& c = images.beauty[i];
    rgba[4 * i] = c.x;
    rgba[4 * i + 1] = c.y;
    rgba[4 * i + 2] = c.z;
    rgba[4 * i + 3] = 1;
    for (int k = 0; k < 3; ++k) {
      srgb[3 * i + k] = static_cast<unsigned char>(std::lround(LinearToSrgb(c[k]) * 255.0f));
    }
  }
  OIIO::ImageSpec beauty(images.width, images.height, 4, OIIO::TypeDesc::FLOAT);
  beauty.attribute("compression", "zip");
  SetRegionAttribute(images.region, &beauty);
  RN_RETURN_IF_ERROR(WriteAtomically(paths.beauty_exr, beauty, rgba.data(), OIIO::TypeDesc::FLOAT));

  OIIO::ImageSpec png(images.width, images.height, 3, OIIO::TypeDesc::UINT8);
  png.attribute("oiio:ColorSpace", "sRGB");
  RN_RETURN_IF_ERROR(WriteAtomically(paths.beauty_png, png, srgb.data(), OIIO::TypeDesc::UINT8));

  constexpr int kAovChannels = 11;
  std::vector<float> aov(n * kAovChannels);
  for (size_t i = 0; i < n; ++i) {
    float* p = &aov[i * kAovChannels];
    p[0] = images.depth[i];
    p[1] = images.normal[i].x;
    p[2] = images.normal[i].y;
    p[3] = images.normal[i].z;
    p[4] = images.albedo[i].x;
    p[5] = images.albedo[i].y;
    p[6] = images.albedo[i].z;
    p[7] = static_cast<float>(images.object_id[i]);
    p[8] = images.velocity[i][0];
    p[9] = images.velocity[i][1];
    p[10] = images.technique.empty() ? 0.0f : static_cast<float>(images.technique[i]);
  }
  OIIO::ImageSpec aov_spec(images.width, images.height, kAovChannels, OIIO::TypeDesc::FLOAT);
  aov_spec.channelnames = {"Z",        "N.x", "N.y",        "N.z",        "albedo.R", "albedo.G",
                           "albedo.B", "id",  "velocity.x", "velocity.y", "technique"};
  aov_spec.z_channel = 0;
  // The technique channel holds indices into this list.
  aov_spec.attribute("rendernode:techniques", absl::StrJoin(images.technique_names, ","));
  aov_spec.attribute("compression", "zip");
  SetRegionAttribute(images.region, &aov_spec);
  return WriteAtomically(paths.aov_exr, aov_spec, aov.data(), OIIO::TypeDesc::FLOAT);
}

absl::Status WritePerformanceImage(const PerformanceImage& pi, const std::string& path) {
  const size_t n = static_cast<size_t>(pi.width) * static_cast<size_t>(pi.height);
  std::vector<float> interleaved(n * kPiChannelCount);
  OIIO::ImageSpec spec(pi.width, pi.height, kPiChannelCount, OIIO::TypeDesc::FLOAT);
  spec.channelnames.clear();
  for (int c = 0; c < kPiChannelCount; ++c) {
    spec.channelnames.emplace_back(PiChannelName(static_cast<PiChannel>(c)));
    const std::vector<float>& channel = pi.channels[static_cast<size_t>(c)];
    for (size_t i = 0; i < n; ++i) {
      interleaved[i * kPiChannelCount + static_cast<size_t>(c)] = channel[i];
    }
  }
  spec.attribute("compression", "zip");
  spec.attribute("rendernode:content", "performance image");
  SetRegionAttribute(pi.region, &spec);
  return WriteAtomically(path, spec, interleaved.data(), OIIO::TypeDesc::FLOAT);
}

absl::StatusOr<PerformanceImage> ReadPerformanceImage(const std::string& path) {
  RN_ASSIGN_OR_RETURN(const DecodedImage image, ReadImage(path));
  PerformanceImage pi;
  pi.Resize(image.width, image.height);
  const size_t n = static_cast<size_t>(image.width) * static_cast<size_t>(image.height);
  const size_t stride = image.channel_names.size();
  for (int c = 0; c < kPiChannelCount; ++c) {
    const std::string name(PiChannelName(static_cast<PiChannel>(c)));
    const auto it = std::find(image.channel_names.begin(), image.channel_names.end(), name);
    if (it == image.channel_names.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": not a performance image (no channel \"", name, "\")"));
    }
    const size_t k = static_cast<size_t>(it - image.channel_names.begin());
    for (size_t i = 0; i < n; ++i) {
      pi.channels[static_cast<size_t>(c)][i] = image.pixels[i * stride + k];
    }
  }
  return pi;
}

absl::Status WriteImage(const DecodedImage& image, const std::string& path) {
  const int channels = static_cast<int>(image.channel_names.size());
  if (channels == 0 || image.pixels.size() != static_cast<size_t>(image.width) *
                                                  static_cast<size_t>(image.height) *
                                                  static_cast<size_t>(channels)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": the image's pixels do not match its ",
                                                   image.width, "x", image.height, "x", channels,
                                                   " size"));
  }
  OIIO::ImageSpec spec(image.width, image.height, channels, OIIO::TypeDesc::FLOAT);
  spec.channelnames = image.channel_names;
  spec.attribute("compression", "zip");
  for (const auto& [name, value] : image.attributes) {
    spec.attribute(name, value);
  }
  return WriteAtomically(path, spec, image.pixels.data(), OIIO::TypeDesc::FLOAT);
}

absl::StatusOr<DecodedImage> ReadImage(const std::string& path) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) {
    return absl::NotFoundError(absl::StrCat("cannot open image ", path, ": ", OIIO::geterror()));
  }
  const OIIO::ImageSpec& spec = in->spec();
  DecodedImage image;
  image.width = spec.width;
  image.height = spec.height;
  image.channel_names = spec.channelnames;
  for (const OIIO::ParamValue& p : spec.extra_attribs) {
    if (p.type() == OIIO::TypeDesc::STRING && p.name().string().rfind("rendernode:", 0) == 0) {
      image.attributes.emplace_back(p.name().string(), p.get_string());
    }
  }
  image.pixels.resize(static_cast<size_t>(spec.width) * spec.height * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, image.pixels.data())) {
    return absl::DataLossError(absl::StrCat("cannot decode image ", path, ": ", in->geterror()));
  }
  return image;
}

}  // namespace rendernode::renderer
