#include "renderer/io/material_loader.h"

#include <algorithm>
#include <array>

#include <absl/strings/str_cat.h>

namespace rendernode::renderer {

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

}  // namespace rendernode::renderer
