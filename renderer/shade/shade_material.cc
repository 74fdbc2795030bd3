#include "renderer/shade/shade_material.h"

#include <algorithm>

#include <absl/strings/str_cat.h>

#include "renderer/shade/backends/native.h"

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

int64_t ShadeMaterial::texture_bytes() const {
  int64_t bytes = 0;
  for (const auto& t : textures_) {
    bytes += t != nullptr ? t->bytes() : 0;
  }
  return bytes;
}

}  // namespace rendernode::renderer
