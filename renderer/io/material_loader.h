// Binds a compiled shade tree to a scene material: loads the textures it reads through the
// resource manager (and the job's file gate) and attaches the compiled shader.
#ifndef RENDERNODE_RENDERER_IO_MATERIAL_LOADER_H_
#define RENDERNODE_RENDERER_IO_MATERIAL_LOADER_H_

#include <string>

#include <absl/status/status.h>

#include "renderer/io/file_gate.h"
#include "renderer/io/resource_manager.h"
#include "renderer/scene/scene.h"
#include "renderer/shade/shade_material.h"

namespace rendernode::renderer {

// Makes `program` drive `material`: loads its textures (errors prefixed with `where`), keeps
// what folds to constants in the material's fixed fields (base colour, roughness, emission:
// the cost model and mesh lights read them; the type from constant metallic/transmission) and
// attaches the compiled shader. *warning (if given) says why a native backend fell back.
absl::Status AttachShadeTree(ShadeProgram program,
                             ShadeBackend backend,
                             ResourceManager& resources,
                             const std::string& where,
                             Material* material,
                             std::string* warning,
                             const FileGate& gate = {});

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_MATERIAL_LOADER_H_
