#include "renderer/frame/frame_memory.h"

#include <set>

#include "renderer/film/performance_image.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/scene/mip_texture.h"
#include "renderer/shade/shade_material.h"
#include "renderer/techniques/technique_registry.h"

namespace rendernode::renderer {

int64_t SceneMemory(const Scene& scene) {
  std::set<const void*> seen;
  int64_t bytes = 0;
  for (const Object& o : scene.objects) {
    if (o.mesh != nullptr && seen.insert(o.mesh.get()).second) {
      bytes += static_cast<int64_t>(o.mesh->positions.size() * sizeof(Vec3) +
                                    o.mesh->normals.size() * sizeof(Vec3) +
                                    o.mesh->uvs.size() * sizeof(o.mesh->uvs[0]) +
                                    o.mesh->triangles.size() * sizeof(o.mesh->triangles[0]));
    }
  }
  for (const Material& m : scene.materials) {
    if (m.base_color_texture != nullptr && seen.insert(m.base_color_texture.get()).second) {
      bytes += m.base_color_texture->bytes();
    }
    if (m.shader != nullptr) {
      for (const auto& t : m.shader->textures()) {
        if (t != nullptr && seen.insert(t.get()).second) {
          bytes += t->bytes();
        }
      }
    }
  }
  return bytes;
}

int64_t EstimateFrameMemory(const Scene& scene, const RenderSettings& settings) {
  const int64_t pixels = static_cast<int64_t>(settings.width) * settings.height;
  // beauty 12, depth 4, normal 12, albedo 12, id 4, velocity 8, radiance sums 12, rng 8,
  // technique 1.
  int64_t per_pixel = 73;
  if (settings.noise_threshold > 0) {
    // Adaptive sampling: odd-sample sums, sample counts, active flags, and what a convergence
    // check holds: two variances and two masks.
    per_pixel += 12 + 4 + 1 + 8 + 2;
  }
  if (settings.capture_performance) {
    per_pixel += kPiChannelCount * static_cast<int64_t>(sizeof(float));
  }
  int64_t geometry = 0;
  for (const Object& o : scene.objects) {
    if (o.mesh != nullptr) {
      // World-space vertices and indices for Embree plus its BVH (about 2 nodes per triangle),
      // and each triangle's unit normal and area.
      geometry += static_cast<int64_t>(o.mesh->positions.size()) * 16 +
                  static_cast<int64_t>(o.mesh->triangles.size()) * (12 + 128 + 16);
    }
  }
  // What the frame's techniques keep (VPLs, caches). A frame whose plan fails renders nothing.
  int64_t techniques = 0;
  const TechniqueRegistry& registry = TechniqueRegistry::BuiltIn();
  if (const absl::StatusOr<TechniquePlan> plan = PlanTechniques(scene, settings, registry);
      plan.ok()) {
    for (const std::string& name : plan->names) {
      const TechniqueInfo* info = registry.Find(name);
      if (info->memory) {
        techniques += info->memory(scene, settings);
      }
    }
  }
  constexpr int64_t kFixedOverhead = 16 << 20;  // thread stacks, tile plans, Embree device
  return pixels * per_pixel + geometry + techniques + kFixedOverhead;
}

}  // namespace rendernode::renderer
