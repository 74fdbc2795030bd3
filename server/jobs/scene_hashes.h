// What an idle-time decision depends on, as content hashes of a loaded scene: per object its
// material (every BSDF input and emission; a shade tree by its compiled program's text) and
// its geometry and placement (mesh, keyframes, deformation), and the frame's visibility
// (camera and lights). Editing one object's material changes that object's material hash only,
// so the other objects' decisions survive; moving the camera or a light changes the
// visibility hash, which every decision depends on.
#ifndef RENDERNODE_SERVER_JOBS_SCENE_HASHES_H_
#define RENDERNODE_SERVER_JOBS_SCENE_HASHES_H_

#include <string>
#include <vector>

#include "renderer/scene/scene.h"

namespace rendernode::server {

struct SceneHashes {
  std::vector<std::string> material;  // per object
  std::vector<std::string> object;    // per object
  std::string visibility;

  // Index of the object named `name`, or -1.
  int ObjectIndex(const renderer::Scene& scene, const std::string& name) const;
};

SceneHashes HashScene(const renderer::Scene& scene);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_SCENE_HASHES_H_
