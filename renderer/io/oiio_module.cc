// librendernode_oiio.so: the renderer's uses of OpenImageIO (oiio_module.h). Built as a module
// of its own and opened with dlopen, so processes that never read a texture never load it.
#include "renderer/io/oiio_module.h"

#include <mutex>
#include <sstream>

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/texture.h>
#include <absl/strings/str_cat.h>

#include "common/json_text.h"

namespace rendernode::renderer {
namespace {

class Oiio final : public OiioModule {
 public:
  absl::StatusOr<DecodedTexels> Decode(
      const std::string& name,
      const std::string& bytes,
      const std::function<absl::Status(int, int, int)>& check_size) override {
    OIIO::Filesystem::IOMemReader memory(const_cast<char*>(bytes.data()), bytes.size());
    auto input = OIIO::ImageInput::open(name, nullptr, &memory);
    if (!input) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": cannot read image: ", Snippet(OIIO::geterror(), 200)));
    }
    const OIIO::ImageSpec& spec = input->spec();
    if (absl::Status s = check_size(spec.width, spec.height, spec.nchannels); !s.ok()) {
      return s;
    }
    DecodedTexels out;
    out.width = spec.width;
    out.height = spec.height;
    out.channels = spec.nchannels;
    out.pixels.resize(static_cast<size_t>(spec.width) * spec.height * spec.nchannels);
    if (!input->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, out.pixels.data())) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": cannot decode image: ", Snippet(input->geterror(), 200)));
    }
    out.colorspace = spec.get_string_attribute("oiio:ColorSpace");
    out.eight_bit = spec.format.basetype == OIIO::TypeDesc::UINT8;
    return out;
  }

  absl::Status MakeTexture(const std::vector<Vec3>& texels,
                           int width,
                           int height,
                           const std::string& path) override {
    OIIO::ImageSpec spec(width, height, 3, OIIO::TypeDesc::FLOAT);
    OIIO::ImageBuf source(spec, const_cast<Vec3*>(texels.data()));
    OIIO::ImageSpec config;
    config.tile_width = config.tile_height = 64;
    config.format = OIIO::TypeDesc::HALF;
    config.attribute("compression", "zip");
    config.attribute("maketx:filtername", "box");
    config.attribute("maketx:fixnan", "box3");
    std::stringstream log;
    if (!OIIO::ImageBufAlgo::make_texture(OIIO::ImageBufAlgo::MakeTxTexture, source, path, config,
                                          &log)) {
      return absl::ResourceExhaustedError(absl::StrCat("cannot write the MIP-mapped texture ", path,
                                                       ": ", OIIO::geterror(), log.str()));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<OpenedTexture> OpenTexture(const std::string& path) override {
    OIIO::TextureSystem* ts = System();
    auto* handle = ts->get_texture_handle(OIIO::ustring(path));
    int resolution[2] = {0, 0};
    if (handle == nullptr ||
        !ts->get_texture_info(handle, nullptr, 0, OIIO::ustring("resolution"),
                              OIIO::TypeDesc(OIIO::TypeDesc::INT, 2), resolution)) {
      return absl::InvalidArgumentError(
          absl::StrCat("the TextureSystem cannot open ", path, ": ", ts->geterror()));
    }
    return OpenedTexture{handle, resolution[0], resolution[1]};
  }

  void* ThreadState() const override { return system_->get_perthread_info(); }

  bool Sample(void* handle, void* thread_state, float u, float v, float width, float rgb[3])
      const override {
    OIIO::TextureSystem* system = system_;
    OIIO::TextureOpt options;
    options.swrap = OIIO::TextureOpt::WrapPeriodic;
    options.twrap = OIIO::TextureOpt::WrapPeriodic;
    // Bilinear within a level (texel centres reproduce texels, as the rasteriser's GL_LINEAR),
    // trilinear between levels.
    options.interpmode = OIIO::TextureOpt::InterpBilinear;
    options.mipmode = OIIO::TextureOpt::MipModeTrilinear;
    auto* perthread = static_cast<OIIO::TextureSystem::Perthread*>(thread_state);
    // OIIO's t runs down the image; ours up. An isotropic footprint.
    if (!system->texture(static_cast<OIIO::TextureSystem::TextureHandle*>(handle), perthread,
                         options, u, 1 - v, width, 0, 0, width, 3, rgb)) {
      (void)system->geterror();  // cleared; a failed lookup is black
      return false;
    }
    return true;
  }

  absl::StatusOr<DecodedImage> ReadImage(const std::string& path) override {
    auto in = OIIO::ImageInput::open(path);
    if (!in) {
      return absl::NotFoundError(
          absl::StrCat("cannot open image ", path, ": ", Snippet(OIIO::geterror(), 200)));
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
    if (static_cast<double>(spec.width) * spec.height * spec.nchannels > 2147483648.0) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": an image of ", spec.width, "x",
                                                     spec.height, "x", spec.nchannels,
                                                     " is not read"));
    }
    image.pixels.resize(static_cast<size_t>(spec.width) * spec.height * spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, image.pixels.data())) {
      return absl::DataLossError(
          absl::StrCat("cannot decode image ", path, ": ", Snippet(in->geterror(), 200)));
    }
    return image;
  }

  absl::Status WriteImage(const DecodedImage& image, const std::string& path) override {
    OIIO::ImageSpec spec(image.width, image.height, static_cast<int>(image.channel_names.size()),
                         OIIO::TypeDesc::FLOAT);
    spec.channelnames = image.channel_names;
    for (const auto& [name, value] : image.attributes) {
      spec.attribute(name, value);
    }
    auto out = OIIO::ImageOutput::create(path);
    if (!out) {
      return absl::UnavailableError(
          absl::StrCat("no image writer for ", path, ": ", OIIO::geterror()));
    }
    if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, image.pixels.data()) ||
        !out->close()) {
      return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", out->geterror()));
    }
    return absl::OkStatus();
  }

 private:
  // The process-wide TextureSystem (files are named by content, so managers can share it).
  // It is never destroyed: OIIO 2.4's TextureSystem::destroy deletes through the base class
  // (AddressSanitizer reports a new/delete type mismatch), and the shared one lives until exit.
  OIIO::TextureSystem* System() {
    std::call_once(once_, [this] {
      system_ = OIIO::TextureSystem::create(/*shared=*/true);
      system_->attribute("max_memory_MB", 1024.0f);
    });
    return system_;
  }

  std::once_flag once_;
  OIIO::TextureSystem* system_ = nullptr;
};

}  // namespace
}  // namespace rendernode::renderer

extern "C" __attribute__((visibility("default"))) rendernode::renderer::OiioModule*
rendernode_oiio_module() {
  static rendernode::renderer::Oiio module;
  return &module;
}
