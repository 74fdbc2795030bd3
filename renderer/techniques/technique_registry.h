// Techniques by name: the names scene files and render settings use ("path", ...), what each
// computes and whether it is unbiased, and how to create one for a frame.
#ifndef RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_REGISTRY_H_
#define RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_REGISTRY_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "renderer/techniques/technique.h"

namespace rendernode::renderer {

struct TechniqueInfo {
  std::string name;     // lower-case identifier, unique in a registry
  std::string summary;  // one line for users: what it computes and, if biased, how
  bool unbiased = false;
  // Expected cost per camera sample relative to the others (path tracing 100): which side of a
  // blend zone is "the more expensive technique" until the cost model has measured them.
  int relative_cost = 100;
  // Whether it renders participating media (the scene's fog); scenes with fog refuse the others.
  bool media = false;
  std::function<absl::StatusOr<std::unique_ptr<Technique>>(const FrameInputs&)> create;
  // Why the technique cannot render what the camera sees of a surface of this material, or
  // empty when it can. Unset: it renders every material.
  std::function<std::string(const Material&)> cannot_render;
  // Memory (bytes) the technique needs for a frame beyond the frame's images and geometry.
  // Unset: none worth counting.
  std::function<int64_t(const Scene&, const RenderSettings&)> memory;
};

// Not thread-safe while registering; Find/Create are safe to call concurrently afterwards.
class TechniqueRegistry {
 public:
  // Every technique built into the renderer, registered explicitly (no static initialisers).
  static const TechniqueRegistry& BuiltIn();

  // ALREADY_EXISTS if the name is taken; INVALID_ARGUMENT for an empty name or no factory.
  absl::Status Register(TechniqueInfo info);
  // Null if unknown.
  const TechniqueInfo* Find(std::string_view name) const;
  // INVALID_ARGUMENT naming the unknown technique and the known ones.
  absl::Status CheckKnown(std::string_view name) const;
  // As CheckKnown, then the technique's factory.
  absl::StatusOr<std::unique_ptr<Technique>> Create(std::string_view name,
                                                    const FrameInputs& inputs) const;
  // Registered names, in registration order.
  std::vector<std::string> Names() const;

 private:
  std::vector<TechniqueInfo> techniques_;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_TECHNIQUES_TECHNIQUE_REGISTRY_H_
