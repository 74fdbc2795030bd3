#include "renderer/io/image_io.h"

#include <png.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>
#include <tuple>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStringAttribute.h>
#include <OpenEXR/ImfThreading.h>
#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <absl/strings/str_join.h>

#include "common/status_macros.h"
#include "common/temp_file.h"
#include "renderer/io/oiio_module.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
namespace {

// Frame outputs are written with OpenEXR and libpng directly: OpenImageIO (and its hundreds of
// libraries) is loaded only when a texture or another format needs it (oiio_module.h).

using Attributes = std::vector<std::pair<std::string, std::string>>;

void AddRegionAttribute(const std::optional<std::array<int, 4>>& region, Attributes* attributes) {
  if (region) {
    attributes->emplace_back("rendernode:region", absl::StrJoin(*region, ","));
  }
}

absl::Status CreateParent(const std::string& path) {
  std::error_code ec;
  if (const fs::path parent = fs::path(path).parent_path(); !parent.empty()) {
    fs::create_directories(parent, ec);
  }
  if (ec) {
    return absl::UnavailableError(
        absl::StrCat("cannot create output directory for ", path, ": ", ec.message()));
  }
  return absl::OkStatus();
}

// A failed write: RESOURCE_EXHAUSTED when the disk is full (the libraries do not report errno:
// told apart by the space left), else UNAVAILABLE.
absl::Status WriteFailure(const std::string& path, const std::string& why, uint64_t needed) {
  std::error_code ec;
  const fs::space_info space = fs::space(fs::path(path).parent_path(), ec);
  if (!ec && space.available < needed + (1u << 20)) {
    return absl::ResourceExhaustedError(absl::StrCat("cannot write ", path, ": the disk is full (",
                                                     space.available, " bytes free, about ", needed,
                                                     " needed)"));
  }
  return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", why));
}

// OpenEXR compresses and decompresses a file's blocks on this many threads (by default on the
// calling one alone): a frame's files are written after its render, when the cores are free.
void UseExrThreads() {
  static std::once_flag once;
  std::call_once(once, [] {
    Imf::setGlobalThreadCount(
        std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, 8));
  });
}

// Writes interleaved float channels as a ZIP-compressed scanline EXR, via a temporary file and
// an atomic rename.
absl::Status WriteExr(const std::string& path,
                      int width,
                      int height,
                      const std::vector<std::string>& channels,
                      const float* pixels,
                      const Attributes& attributes) {
  RN_RETURN_IF_ERROR(CreateParent(path));
  UseExrThreads();
  const std::string tmp = TemporaryPathFor(path);
  const size_t stride = channels.size() * sizeof(float);
  try {
    Imf::Header header(width, height);
    header.compression() = Imf::ZIP_COMPRESSION;
    Imf::FrameBuffer frame;
    for (size_t c = 0; c < channels.size(); ++c) {
      header.channels().insert(channels[c], Imf::Channel(Imf::FLOAT));
      frame.insert(channels[c],
                   Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(pixels + c)),
                              stride, stride * static_cast<size_t>(width)));
    }
    for (const auto& [name, value] : attributes) {
      header.insert(name, Imf::StringAttribute(value));
    }
    Imf::OutputFile file(tmp.c_str(), header);
    file.setFrameBuffer(frame);
    file.writePixels(height);
  } catch (const std::exception& e) {
    std::error_code ec;
    fs::remove(tmp, ec);
    return WriteFailure(path, e.what(),
                        static_cast<uint64_t>(width) * static_cast<uint64_t>(height) * stride);
  }
  return CommitTemporary(tmp, path);
}

[[noreturn]] void OnPngError(png_structp png, png_const_charp message) {
  std::snprintf(static_cast<char*>(png_get_error_ptr(png)), 256, "%s", message);
  png_longjmp(png, 1);
}

void OnPngWarning(png_structp, png_const_charp) {}

// The libpng part of WritePng: only plain data lives here, as an error returns by longjmp.
// zlib level 1 with adaptive filters: a 256x256 preview in a quarter of the default's time,
// about 10% larger.
bool EncodePng(FILE* file, int width, int height, const unsigned char* rgb, char* error) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, error, OnPngError, OnPngWarning);
  if (png == nullptr) {
    std::snprintf(error, 256, "out of memory");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (info == nullptr || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_init_io(png, file);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), 8,
               PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 1);
  png_write_info(png, info);
  for (int y = 0; y < height; ++y) {
    png_write_row(png, rgb + static_cast<size_t>(y) * 3 * static_cast<size_t>(width));
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

// Writes 8-bit RGB as a PNG, via a temporary file and an atomic rename.
absl::Status WritePng(const std::string& path, int width, int height, const unsigned char* rgb) {
  RN_RETURN_IF_ERROR(CreateParent(path));
  const std::string tmp = TemporaryPathFor(path);
  const uint64_t bytes = static_cast<uint64_t>(width) * static_cast<uint64_t>(height) * 3;
  FILE* file = std::fopen(tmp.c_str(), "wb");
  if (file == nullptr) {
    return WriteFailure(path, std::strerror(errno), bytes);
  }
  char error[256] = "";
  const bool encoded = EncodePng(file, width, height, rgb, error);
  const bool closed = std::fclose(file) == 0;
  if (!encoded || !closed) {
    std::error_code ec;
    fs::remove(tmp, ec);
    return WriteFailure(path, encoded ? "cannot close the file" : error, bytes);
  }
  return CommitTemporary(tmp, path);
}

bool IsExr(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  unsigned char magic[4] = {0, 0, 0, 0};
  in.read(reinterpret_cast<char*>(magic), 4);
  return in && magic[0] == 0x76 && magic[1] == 0x2f && magic[2] == 0x31 && magic[3] == 0x01;
}

// The order channels are listed in: unlayered ones first, then by layer; within a layer R, G,
// B, A, then the rest by name (OpenEXR stores them by name alone).
std::tuple<std::string, int, std::string> ChannelOrder(const std::string& name) {
  const size_t dot = name.rfind('.');
  const std::string layer = dot == std::string::npos ? "" : name.substr(0, dot);
  const std::string suffix = dot == std::string::npos ? name : name.substr(dot + 1);
  static constexpr const char* kColour[] = {"R", "G", "B", "A"};
  int rank = 4;
  for (int i = 0; i < 4; ++i) {
    if (suffix == kColour[i]) {
      rank = i;
    }
  }
  return {layer, rank, suffix};
}

absl::StatusOr<DecodedImage> ReadExr(const std::string& path) {
  DecodedImage image;
  UseExrThreads();
  try {
    Imf::InputFile file(path.c_str());
    const Imf::Header& header = file.header();
    const Imath::Box2i window = header.dataWindow();
    image.width = window.max.x - window.min.x + 1;
    image.height = window.max.y - window.min.y + 1;
    for (auto it = header.channels().begin(); it != header.channels().end(); ++it) {
      image.channel_names.emplace_back(it.name());
    }
    std::stable_sort(image.channel_names.begin(), image.channel_names.end(),
                     [](const std::string& a, const std::string& b) {
                       return ChannelOrder(a) < ChannelOrder(b);
                     });
    for (auto it = header.begin(); it != header.end(); ++it) {
      const std::string name = it.name();
      if (name.rfind("rendernode:", 0) == 0) {
        if (const auto* text = dynamic_cast<const Imf::StringAttribute*>(&it.attribute())) {
          image.attributes.emplace_back(name, text->value());
        }
      }
    }
    const size_t n = image.channel_names.size();
    // A header can claim any size: refuse what no frame of this node is (2^31 values).
    if (image.width < 1 || image.height < 1 || n == 0 ||
        static_cast<double>(image.width) * image.height * static_cast<double>(n) > 2147483648.0) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": an image of ", image.width, "x",
                                                     image.height, "x", n, " is not read"));
    }
    image.pixels.resize(static_cast<size_t>(image.width) * static_cast<size_t>(image.height) * n);
    const size_t stride = n * sizeof(float);
    // The slices' origin is the data window's: OpenEXR addresses pixels in absolute coordinates.
    char* origin =
        reinterpret_cast<char*>(image.pixels.data()) -
        static_cast<ptrdiff_t>(window.min.x) * static_cast<ptrdiff_t>(stride) -
        static_cast<ptrdiff_t>(window.min.y) * static_cast<ptrdiff_t>(stride) * image.width;
    Imf::FrameBuffer frame;
    for (size_t c = 0; c < n; ++c) {
      frame.insert(image.channel_names[c],
                   Imf::Slice(Imf::FLOAT, origin + c * sizeof(float), stride,
                              stride * static_cast<size_t>(image.width)));
    }
    file.setFrameBuffer(frame);
    file.readPixels(window.min.y, window.max.y);
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat("cannot decode image ", path, ": ", e.what()));
  }
  return image;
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
  Attributes region;
  AddRegionAttribute(images.region, &region);
  RN_RETURN_IF_ERROR(WriteExr(paths.beauty_exr, images.width, images.height, {"R", "G", "B", "A"},
                              rgba.data(), region));
  RN_RETURN_IF_ERROR(WritePng(paths.beauty_png, images.width, images.height, srgb.data()));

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
  // The technique channel holds indices into this list.
  Attributes attributes = {{"rendernode:techniques", absl::StrJoin(images.technique_names, ",")}};
  AddRegionAttribute(images.region, &attributes);
  return WriteExr(paths.aov_exr, images.width, images.height,
                  {"Z", "N.x", "N.y", "N.z", "albedo.R", "albedo.G", "albedo.B", "id", "velocity.x",
                   "velocity.y", "technique"},
                  aov.data(), attributes);
}

absl::Status WritePerformanceImage(const PerformanceImage& pi, const std::string& path) {
  const size_t n = static_cast<size_t>(pi.width) * static_cast<size_t>(pi.height);
  std::vector<float> interleaved(n * kPiChannelCount);
  std::vector<std::string> names;
  for (int c = 0; c < kPiChannelCount; ++c) {
    names.emplace_back(PiChannelName(static_cast<PiChannel>(c)));
    const std::vector<float>& channel = pi.channels[static_cast<size_t>(c)];
    for (size_t i = 0; i < n; ++i) {
      interleaved[i * kPiChannelCount + static_cast<size_t>(c)] = channel[i];
    }
  }
  Attributes attributes = {{"rendernode:content", "performance image"}};
  AddRegionAttribute(pi.region, &attributes);
  return WriteExr(path, pi.width, pi.height, names, interleaved.data(), attributes);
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
  if (fs::path(path).extension() != ".exr") {
    RN_ASSIGN_OR_RETURN(OiioModule * oiio, LoadOiioModule());
    RN_RETURN_IF_ERROR(CreateParent(path));
    const std::string tmp = TemporaryPathFor(path);  // same extension: it picks the writer
    if (absl::Status s = oiio->WriteImage(image, tmp); !s.ok()) {
      std::error_code ec;
      fs::remove(tmp, ec);
      return s;
    }
    return CommitTemporary(tmp, path);
  }
  return WriteExr(path, image.width, image.height, image.channel_names, image.pixels.data(),
                  image.attributes);
}

absl::StatusOr<DecodedImage> ReadImage(const std::string& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("cannot open image ", path, ": no such file"));
  }
  if (IsExr(path)) {
    return ReadExr(path);
  }
  RN_ASSIGN_OR_RETURN(OiioModule * oiio, LoadOiioModule());
  return oiio->ReadImage(path);
}

}  // namespace rendernode::renderer
