// glTF 2.0 (tinygltf): meshes, the node hierarchy's transforms, PBR metallic-roughness
// materials mapped onto the shade tree, textures (external or embedded), cameras,
// KHR_lights_punctual and animations of node transforms (translation, rotation, scale).
// What is not supported (skins, morph targets, occlusion maps, texture transforms,
// second uv sets, non-triangle primitives) is skipped with a warning; a required extension
// we do not know is an error.
#ifndef RENDERNODE_RENDERER_IO_GLTF_IMPORT_H_
#define RENDERNODE_RENDERER_IO_GLTF_IMPORT_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/io/file_gate.h"
#include "renderer/io/resource_manager.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

struct GltfImportOptions {
  std::string name;  // prefix of the objects', materials' and lights' names
  std::string guid_prefix;
  Transform placement;        // applied on top of the file's own transforms
  float fps = 24;             // animation seconds to frames
  float frame_offset = 1;     // the frame at animation time 0
  bool lights = true;         // import KHR_lights_punctual
  bool cameras_only = false;  // skip meshes and materials (reading a camera)
  // Decides whether an external file (buffer, image) the glTF references may be read, as the
  // scene's asset check; returns its absolute path and records it for the content hash.
  std::function<absl::StatusOr<std::string>(const std::string& path)> resolve;
  // Every file is opened through it (the glTF file itself included).
  FileGate gate;
};

struct GltfImport {
  struct Part {
    std::string name;
    std::shared_ptr<const Mesh> mesh;
    int material = -1;  // index into materials
    std::vector<RigidKey> keys;
  };
  std::vector<Part> parts;
  std::vector<Material> materials;
  std::vector<Light> lights;
  // Cameras of the file in node order (name, keys at the animation's times).
  std::vector<std::pair<std::string, std::vector<CameraKey>>> cameras;
  float last_frame = 1;                         // the end of the animation, in frames
  Vec3 bounds_lo{0, 0, 0}, bounds_hi{0, 0, 0};  // of the parts at the first frame
  std::vector<std::string> warnings;
};

// `file` is the absolute path of a .gltf or .glb. Errors are INVALID_ARGUMENT (malformed or
// unsupported) or NOT_FOUND, with the file named and no field prefix (the caller adds it).
absl::StatusOr<GltfImport> ImportGltf(const std::string& file,
                                      const GltfImportOptions& options,
                                      ResourceManager& resources);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_IO_GLTF_IMPORT_H_
