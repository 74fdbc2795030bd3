// The lights of one frame as the techniques sample them: every scene light selected uniformly
// (pdf 1 / count), mesh lights as their triangles in world space sampled by area, and the
// environment light found by index. Built once per frame; immutable and thread-safe after.
#ifndef RENDERNODE_RENDERER_LIGHTS_LIGHT_SET_H_
#define RENDERNODE_RENDERER_LIGHTS_LIGHT_SET_H_

#include <algorithm>
#include <array>
#include <cstddef>
#include <optional>
#include <utility>
#include <vector>

#include "renderer/core/transform.h"
#include "renderer/lights/lights.h"
#include "renderer/scene/scene.h"

namespace rendernode::renderer {

class Pcg32;

// A ray of light leaving a light, for techniques that trace light paths (VPLs). `power` is the
// flux the ray carries: emitted radiance times |cos| over the position and direction pdfs
// (the light's selection probability not included).
struct EmissionSample {
  Vec3 p;
  Vec3 dir;
  Vec3 power;
};

class LightSet {
 public:
  // `object_to_world`: every object's transform at the frame (mesh lights are placed by it).
  LightSet(const Scene& scene, const std::vector<Transform>& object_to_world);

  bool empty() const { return scene_.lights.empty(); }
  // The light a uniform number u in [0, 1) selects, and the probability of selecting any one.
  size_t Select(float u) const {
    const size_t count = scene_.lights.size();
    return std::min(count - 1, static_cast<size_t>(u * static_cast<float>(count)));
  }
  float SelectPdf() const { return select_pdf_; }

  // Samples light `index` as seen from `p` (SampleLight, or a mesh light's triangles by area).
  std::optional<LightSample> Sample(size_t index, const Vec3& p, std::array<float, 2> u) const {
    const Light& light = scene_.lights[index];
    if (light.type == LightType::kMesh) {
      return SampleMesh(emitters_[static_cast<size_t>(emitter_of_light_[index])], p, u);
    }
    if (light.type == LightType::kQuad) {
      return SampleQuadLight(light, quads_[index], p, u);
    }
    return SampleLight(light, p, u);
  }
  // Quad light `index`: the solid-angle pdf with which Sample from `p` reaches its point `q`,
  // and the radiance it emits towards -ray_dir.
  float QuadPdf(size_t index, const Vec3& p, const Vec3& q) const {
    return QuadLightPdf(quads_[index], p, q);
  }
  Vec3 QuadEmission(size_t index, const Vec3& ray_dir) const {
    return renderer::QuadEmission(scene_.lights[index], quads_[index], ray_dir);
  }
  // Quad light `index`'s shape (its unit emitting normal and area), as Sample uses it.
  const QuadShape& Quad(size_t index) const { return quads_[index]; }
  // Whether any light is a quad light.
  bool AnyQuad() const {
    return std::any_of(scene_.lights.begin(), scene_.lights.end(),
                       [](const Light& l) { return l.type == LightType::kQuad; });
  }

  // Samples a ray leaving light `index`. Lights at infinity (directional, environment) start
  // their rays on a disk of `radius` around `centre` facing the light (the scene's bounding
  // sphere). Empty when the sample carries nothing.
  std::optional<EmissionSample> SampleEmission(size_t index,
                                               std::array<float, 2> u_position,
                                               std::array<float, 2> u_direction,
                                               const Vec3& centre,
                                               float radius) const;

  // The start of one of `paths` light paths: a light chosen uniformly and a ray sampled from
  // it, its origin moved off the light, carrying the flux over the selection probability and
  // the path count (so a set of `paths` paths sums to the lights' power). Empty when the
  // sample carries nothing.
  std::optional<EmissionSample> StartLightPath(Pcg32& rng,
                                               int paths,
                                               const Vec3& centre,
                                               float radius) const;

  // The environment light, or null.
  const Light* environment() const {
    return environment_ >= 0 ? &scene_.lights[static_cast<size_t>(environment_)] : nullptr;
  }
  // The mesh light an object's emitting material makes, or -1.
  int MeshLightOf(int object) const { return light_of_object_[static_cast<size_t>(object)]; }
  // Solid-angle pdf with which Sample(light) from `p` reaches point `q` (geometric normal `ng`)
  // on mesh light `light`, without the selection probability.
  float MeshPdf(int light, const Vec3& p, const Vec3& q, const Vec3& ng) const;

 private:
  // An emitting object's triangles in world space at this frame, for sampling by area.
  struct MeshEmitter {
    std::vector<std::array<Vec3, 3>> triangles;
    std::vector<Vec3> normals;  // unit geometric normals (the emitting side)
    std::vector<float> cdf;     // by area, triangles.size() + 1 entries
    float area = 0;
    Vec3 emission;
  };
  // A triangle by area and a uniform point on it: (point, normal).
  static std::pair<Vec3, Vec3> SampleMeshPoint(const MeshEmitter& emitter, std::array<float, 2> u);
  static std::optional<LightSample> SampleMesh(const MeshEmitter& emitter,
                                               const Vec3& p,
                                               std::array<float, 2> u);

  const Scene& scene_;
  float select_pdf_ = 0;  // 1 / the number of lights
  int environment_ = -1;  // index of the environment light, or -1
  std::vector<MeshEmitter> emitters_;
  std::vector<int> emitter_of_light_;  // index into emitters_, or -1
  std::vector<int> light_of_object_;   // the mesh light of an emitting object, or -1
  std::vector<QuadShape> quads_;       // by light (set for quad lights)
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_LIGHTS_LIGHT_SET_H_
