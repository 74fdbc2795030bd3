// Reads a scene JSON file (format reference: scenes/README.md) into a Scene.
// Strict: unknown keys, wrong types and out-of-range values are INVALID_ARGUMENT errors naming
// the file, the field path (e.g. `materials[2].roughness`) and the value; a missing scene or
// asset file is NOT_FOUND. Assets are loaded through the given ResourceManager.
#ifndef RENDERNODE_RENDERER_IO_SCENE_LOADER_H_
#define RENDERNODE_RENDERER_IO_SCENE_LOADER_H_

#include <functional>
#include <string>
#include <string_view>

#include <absl/status/statusor.h>

#include "renderer/io/file_gate.h"
#include "renderer/io/resource_manager.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

absl::StatusOr<Scene> LoadScene(const std::string& path,
                                ResourceManager& resources,
                                const FileGate& gate = {});

// Parses scene text; relative asset paths resolve against `base_dir`; errors name `path`.
absl::StatusOr<Scene> ParseScene(std::string_view text,
                                 const std::string& path,
                                 const std::string& base_dir,
                                 ResourceManager& resources,
                                 const FileGate& gate = {});

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_SCENE_LOADER_H_
