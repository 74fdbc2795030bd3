// The scene: what is rendered (camera, materials, objects, lights) and its default settings.
// A Scene is immutable once loaded and may be shared between threads and jobs; meshes and
// textures are shared with the ResourceManager that loaded them.
#ifndef RENDERNODE_RENDERER_SCENE_SCENE_H_
#define RENDERNODE_RENDERER_SCENE_SCENE_H_

#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "renderer/camera/camera.h"
#include "renderer/core/transform.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::renderer {

// Triangle mesh in object space. Normals and uvs are per vertex and either empty or the same
// size as positions.
struct Mesh {
  std::vector<Vec3> positions;
  std::vector<Vec3> normals;
  std::vector<std::array<float, 2>> uvs;
  std::vector<std::array<uint32_t, 3>> triangles;
};

// Linear-RGB float image, rows top to bottom, used as a texture.
struct Texture {
  int width = 0;
  int height = 0;
  std::vector<Vec3> texels;

  // Bilinear lookup with repeat wrapping; uv (0,0) is the bottom-left corner (OBJ convention).
  Vec3 Sample(float u, float v) const;
};

// Rigid pose at a keyframe: scale, then rotate, then translate.
struct RigidKey {
  float frame = 1;
  Vec3 translate{0, 0, 0};
  Quat rotate;
  Vec3 scale{1, 1, 1};
};

// kInterface: an invisible surface that only bounds an object's interior medium (light passes
// straight through it, shadow rays too).
enum class MaterialType { kDiffuse, kConductor, kDielectric, kInterface };

class MipTexture;
class ShadeMaterial;

// The inputs of the physically based BSDF: fixed, or driven per shading point by a shade tree.
struct Material {
  std::string guid;
  std::string name;
  MaterialType type = MaterialType::kDiffuse;
  Vec3 base_color{0.8f, 0.8f, 0.8f};  // diffuse albedo, conductor F0, dielectric tint
  std::shared_ptr<const MipTexture> base_color_texture;  // overrides base_color when set
  float roughness = 0;  // perceptual roughness in [0, 1]; GGX alpha = roughness^2
  float ior = 1.5f;     // dielectric index of refraction (outside medium: vacuum)
  // Radiance emitted from the front side (the geometric normal's side) of every surface with
  // this material: the object is then a mesh light (it still reflects with its BSDF).
  Vec3 emission{0, 0, 0};
  // A compiled shade tree: when set it drives base colour, roughness, metallic, IOR,
  // transmission, emission and normal at every shading point and the fields above only hold
  // what it folds to constants (for the cost model; a constant emission makes a mesh light).
  std::shared_ptr<const ShadeMaterial> shader;
};

// A procedural deformation of a mesh in object space: a travelling wave that moves every vertex
// along its normal (along +y for meshes without normals) by
// amplitude * sin(2 pi (dot(direction, p) / wavelength - frame / period)).
struct WaveDeform {
  float amplitude = 0;  // 0: no deformation
  float wavelength = 1;
  float period = 24;  // frames per cycle
  Vec3 direction{1, 0, 0};
};

// A homogeneous participating medium: absorption and scattering coefficients (per scene unit,
// per channel) and the Henyey-Greenstein asymmetry g (0 isotropic, > 0 forward).
struct Medium {
  Vec3 sigma_a{0, 0, 0};
  Vec3 sigma_s{0, 0, 0};
  float g = 0;
  Vec3 sigma_t() const { return sigma_a + sigma_s; }
};

struct Object {
  std::string guid;
  std::string name;
  uint32_t id = 0;  // 1-based object id written to the id AOV; 0 is the background
  std::shared_ptr<const Mesh> mesh;
  int material = 0;            // index into Scene::materials
  std::vector<RigidKey> keys;  // sorted by frame, at least one
  WaveDeform deform;
  // Technique that renders what the camera sees of this object (techniques/); empty: the
  // frame's (RenderSettings::technique).
  std::string technique;
  // The medium inside the object (its mesh is closed); paths entering it by refraction or
  // through an interface material travel in it. Unset: none.
  std::optional<Medium> interior;

  Transform TransformAt(float frame) const;
  bool deforms() const { return deform.amplitude != 0; }
  // Object-space vertex positions and normals at `frame` (the mesh's own without a deformation).
  void DeformedMesh(float frame, std::vector<Vec3>* positions, std::vector<Vec3>* normals) const;
};

enum class LightType { kPoint, kQuad, kEnvironment, kMesh, kDirectional };
enum class Falloff { kInverseSquare, kNone };

class EnvironmentMap;

struct Light {
  std::string guid;
  std::string name;
  LightType type = LightType::kPoint;
  // Point light: radiant intensity (W/sr per channel) at `position`.
  Vec3 position;
  Vec3 intensity;
  Falloff falloff = Falloff::kInverseSquare;
  // Spot light: a point light emitting only within a cone around spot_direction, full inside
  // cos_cone_inner and fading smoothly to zero at cos_cone_outer. cos_cone_outer = -1: no cone.
  Vec3 spot_direction{0, 0, -1};
  float cos_cone_outer = -1;
  float cos_cone_inner = -1;
  // Quad light: corner + edge_u + edge_v; emits radiance from the side edge_u x edge_v faces.
  Vec3 corner, edge_u, edge_v;
  // Quad and environment: emitted radiance (W/(sr m^2) per channel); with a map, its scale.
  Vec3 radiance;
  std::shared_ptr<const EnvironmentMap> environment_map;  // environment light from an image
  // Mesh light: the object whose material emits (the renderer samples its triangles by area).
  int object = -1;
  // Directional light (a sun at infinity): light travels along `direction` (unit) and arrives
  // with irradiance `radiance` (W/m^2 per channel) on a surface facing it.
  Vec3 direction{0, -1, 0};
};

struct Scene {
  std::string path;          // the scene file
  std::string content_hash;  // SHA-256 (hex) of the scene file and every asset it loads
  std::string guid;
  std::string name;
  RenderSettings settings;  // the scene's defaults
  Camera camera;
  std::vector<Material> materials;
  std::vector<Object> objects;
  std::vector<Light> lights;
  // Fog filling the box around every object (outside it, vacuum: the sky still lights the
  // scene). Unset: no medium.
  std::optional<Medium> fog;
  std::vector<std::string> warnings;  // e.g. what a shade-tree backend cannot honour

  // Fog or any object's interior medium.
  bool HasMedia() const;
};

// An axis-aligned box; empty (lo > hi) until extended.
struct Bounds3 {
  Vec3 lo{std::numeric_limits<float>::max()};
  Vec3 hi{-std::numeric_limits<float>::max()};
  void Extend(const Vec3& p) {
    lo = Min(lo, p);
    hi = Max(hi, p);
  }
  bool empty() const { return lo.x > hi.x; }
};

// Edges of `mesh` not shared by exactly two triangles, vertices welded by position (within
// 1e-5 of the mesh's size): 0 for a closed surface, the boundary an interior medium needs.
int64_t OpenEdges(const Mesh& mesh);

// World bounds of `object` placed by `object_to_world` (a deforming mesh's by its amplitude).
Bounds3 WorldBounds(const Object& object, const Transform& object_to_world);

// A sphere around every object placed by `object_to_world` (the world's bounding box's); a unit
// sphere at the origin for a scene without objects. Where light from infinity enters the scene.
struct BoundingSphere {
  Vec3 centre;
  float radius = 1;
};
BoundingSphere SceneBoundingSphere(const Scene& scene,
                                   const std::vector<Transform>& object_to_world);

// Interpolates rigid keys (translation and scale linearly, rotation by slerp).
Transform InterpolateRigid(const std::vector<RigidKey>& keys, float frame);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_SCENE_SCENE_H_
