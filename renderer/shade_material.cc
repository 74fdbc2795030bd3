#include "renderer/shade_material.h"

#include <algorithm>

#include <absl/strings/str_cat.h>

#include "renderer/shade_native.h"

namespace rendernode::renderer {

const char* BackendName(ShadeBackend b) {
  return b == ShadeBackend::kNative ? "native" : "bytecode";
}

ShadeMaterial::ShadeMaterial(ShadeProgram program,
                             std::vector<std::shared_ptr<const MipTexture>> textures)
    : program_(std::make_unique<const ShadeProgram>(std::move(program))),
      bytecode_(*program_),
      textures_(std::move(textures)),
      static_cost_(StaticCost(*program_)),
      texture_fetches_(TextureFetches(*program_)) {
  for (const ShadeInstr& in : program_->instrs) {
    const auto input = static_cast<ShadeInput>(static_cast<int>(in.imm[0]));
    uses_tangent_frame_ =
        uses_tangent_frame_ || (in.op == ShadeOp::kInput &&
                                (input == ShadeInput::kTangent || input == ShadeInput::kBitangent));
  }
}

ShadeMaterial::~ShadeMaterial() = default;

std::shared_ptr<const ShadeMaterial> ShadeMaterial::Create(
    ShadeProgram program,
    std::vector<std::shared_ptr<const MipTexture>> textures,
    ShadeBackend requested,
    const std::string& guid,
    const std::string& cache_dir,
    std::string* warning) {
  auto material =
      std::shared_ptr<ShadeMaterial>(new ShadeMaterial(std::move(program), std::move(textures)));
  if (requested == ShadeBackend::kNative) {
    absl::StatusOr<std::unique_ptr<NativeShader>> native =
        NativeShader::Load(*material->program_, guid, cache_dir);
    if (native.ok()) {
      material->native_ = std::move(*native);
    } else if (warning != nullptr) {
      *warning = absl::StrCat("native backend unavailable, using the bytecode: ",
                              native.status().message());
    }
  }
  return material;
}

void ShadeMaterial::Eval(const ShadeInputs& inputs, ShadeOutputs* outputs) const {
  if (native_ != nullptr) {
    native_->Eval(inputs, this, outputs);
  } else {
    bytecode_.Eval(inputs, this, outputs);
  }
}

Vec3 ShadeMaterial::Sample(int texture, float u, float v, float width) const {
  const auto k = static_cast<size_t>(texture);
  return k < textures_.size() && textures_[k] != nullptr ? textures_[k]->Sample(u, v, width)
                                                         : Vec3(0);
}

absl::Status AttachShadeTree(ShadeProgram program,
                             ShadeBackend backend,
                             ResourceManager& resources,
                             const std::string& where,
                             Material* m,
                             std::string* warning,
                             const FileGate& gate) {
  std::vector<std::shared_ptr<const MipTexture>> textures;
  for (const ShadeTextureRef& t : program.textures) {
    absl::StatusOr<std::shared_ptr<const MipTexture>> texture =
        resources.LoadMipTexture(t.file, t.color, gate);
    if (!texture.ok()) {
      return absl::Status(texture.status().code(),
                          absl::StrCat(where, ": ", texture.status().message()));
    }
    textures.push_back(*texture);
  }
  auto unit = [](float x) { return std::clamp(x, 0.0f, 1.0f); };
  std::array<float, 3> c;
  if (program.ConstantOutput(ShadeOutput::kBaseColor, &c)) {
    m->base_color = Vec3(unit(c[0]), unit(c[1]), unit(c[2]));
  }
  if (program.ConstantOutput(ShadeOutput::kRoughness, &c)) {
    m->roughness = unit(c[0]);
  }
  if (program.ConstantOutput(ShadeOutput::kEmission, &c)) {
    m->emission = Vec3(std::max(c[0], 0.0f), std::max(c[1], 0.0f), std::max(c[2], 0.0f));
  }
  std::array<float, 3> metallic{0, 0, 0}, transmission{0, 0, 0};
  const bool constant_metallic = program.output(ShadeOutput::kMetallic) < 0 ||
                                 program.ConstantOutput(ShadeOutput::kMetallic, &metallic);
  const bool constant_transmission =
      program.output(ShadeOutput::kTransmission) < 0 ||
      program.ConstantOutput(ShadeOutput::kTransmission, &transmission);
  m->type = !constant_metallic || !constant_transmission ? MaterialType::kDiffuse
            : metallic[0] >= 1                           ? MaterialType::kConductor
            : transmission[0] >= 1                       ? MaterialType::kDielectric
                                                         : MaterialType::kDiffuse;
  m->shader = ShadeMaterial::Create(std::move(program), std::move(textures), backend, m->guid,
                                    resources.cache_dir(), warning);
  return absl::OkStatus();
}

int64_t ShadeMaterial::texture_bytes() const {
  int64_t bytes = 0;
  for (const auto& t : textures_) {
    bytes += t != nullptr ? t->bytes() : 0;
  }
  return bytes;
}

}  // namespace rendernode::renderer
