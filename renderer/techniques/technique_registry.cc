#include "renderer/techniques/technique_registry.h"

#include <absl/strings/str_cat.h>
#include <absl/strings/str_join.h>

#include "renderer/techniques/irradiance_cache/irradiance_cache.h"
#include "renderer/techniques/path/path_tracer.h"
#include "renderer/techniques/raster/raster.h"
#include "renderer/techniques/vpl/vpl.h"
#include "renderer/techniques/vrl/vrl.h"

namespace rendernode::renderer {

const TechniqueRegistry& TechniqueRegistry::BuiltIn() {
  static const TechniqueRegistry* const registry = [] {
    auto* r = new TechniqueRegistry;
    // A failure here is a programming error (two built-ins with one name), not input.
    (void)r->Register(PathTracerInfo());
    (void)r->Register(VplInfo());
    (void)r->Register(IrradianceCacheInfo());
    (void)r->Register(VrlInfo());
    for (TechniqueInfo& info : RasterInfos()) {
      (void)r->Register(std::move(info));
    }
    return r;
  }();
  return *registry;
}

absl::Status TechniqueRegistry::Register(TechniqueInfo info) {
  if (info.name.empty() || !info.create) {
    return absl::InvalidArgumentError("a technique needs a name and a factory");
  }
  if (Find(info.name) != nullptr) {
    return absl::AlreadyExistsError(
        absl::StrCat("technique \"", info.name, "\" is already registered"));
  }
  techniques_.push_back(std::move(info));
  return absl::OkStatus();
}

const TechniqueInfo* TechniqueRegistry::Find(std::string_view name) const {
  for (const TechniqueInfo& t : techniques_) {
    if (t.name == name) {
      return &t;
    }
  }
  return nullptr;
}

absl::Status TechniqueRegistry::CheckKnown(std::string_view name) const {
  if (Find(name) != nullptr) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown technique \"", std::string(name),
                                                 "\" (known: ", absl::StrJoin(Names(), ", "), ")"));
}

absl::StatusOr<std::unique_ptr<Technique>> TechniqueRegistry::Create(
    std::string_view name, const FrameInputs& inputs) const {
  const TechniqueInfo* info = Find(name);
  if (info == nullptr) {
    return CheckKnown(name);  // the error naming the known techniques
  }
  return info->create(inputs);
}

std::vector<std::string> TechniqueRegistry::Names() const {
  std::vector<std::string> names;
  for (const TechniqueInfo& t : techniques_) {
    names.push_back(t.name);
  }
  return names;
}

}  // namespace rendernode::renderer
