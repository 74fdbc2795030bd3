#include "server/jobs/scene_hashes.h"

#include <cstring>

#include "renderer/core/content_hash.h"
#include "renderer/scene/mip_texture.h"
#include "renderer/shade/shade_material.h"

namespace rendernode::server {
namespace {

// Bytes of values, hashed at the end.
class Digest {
 public:
  Digest& Add(float v) { return Raw(&v, sizeof v); }
  Digest& Add(const renderer::Vec3& v) { return Add(v.x).Add(v.y).Add(v.z); }
  Digest& Add(const std::string& s) {
    const uint64_t n = s.size();
    Raw(&n, sizeof n);
    bytes_ += s;
    return *this;
  }
  Digest& Raw(const void* p, size_t n) {
    bytes_.append(static_cast<const char*>(p), n);
    return *this;
  }
  std::string Hex() const { return renderer::Sha256Hex(bytes_).substr(0, 16); }

 private:
  std::string bytes_;
};

std::string MaterialHash(const renderer::Material& m) {
  Digest d;
  d.Add(std::to_string(static_cast<int>(m.type))).Add(m.base_color).Add(m.roughness).Add(m.ior);
  d.Add(m.emission);
  d.Add(m.base_color_texture != nullptr ? m.base_color_texture->cache_file() : std::string());
  if (m.shader != nullptr) {
    d.Add(m.shader->program().Dump());
    for (const auto& t : m.shader->textures()) {
      d.Add(t != nullptr ? t->cache_file() : std::string());
    }
  }
  return d.Hex();
}

std::string ObjectHash(const renderer::Object& o) {
  Digest d;
  d.Add(o.name);
  if (o.mesh != nullptr) {
    d.Raw(o.mesh->positions.data(), o.mesh->positions.size() * sizeof(renderer::Vec3));
    d.Raw(o.mesh->triangles.data(), o.mesh->triangles.size() * sizeof(o.mesh->triangles[0]));
  }
  for (const renderer::RigidKey& k : o.keys) {
    d.Add(k.frame).Add(k.translate).Add(k.rotate.x).Add(k.rotate.y).Add(k.rotate.z);
    d.Add(k.rotate.w).Add(k.scale);
  }
  d.Add(o.deform.amplitude).Add(o.deform.wavelength).Add(o.deform.period).Add(o.deform.direction);
  if (o.interior) {
    d.Add(o.interior->sigma_a).Add(o.interior->sigma_s).Add(o.interior->g);
  }
  return d.Hex();
}

std::string VisibilityHash(const renderer::Scene& scene) {
  Digest d;
  for (const renderer::CameraKey& k : scene.camera.keys) {
    d.Add(k.frame).Add(k.position).Add(k.look_at).Add(k.up).Add(k.fov_y_degrees);
  }
  d.Add(scene.camera.aperture_radius).Add(scene.camera.focus_distance);
  d.Add(scene.camera.exposure);
  for (const renderer::Light& l : scene.lights) {
    d.Add(std::to_string(static_cast<int>(l.type))).Add(l.position).Add(l.intensity);
    d.Add(l.spot_direction).Add(l.cos_cone_outer).Add(l.cos_cone_inner);
    d.Add(l.corner).Add(l.edge_u).Add(l.edge_v).Add(l.radiance).Add(l.direction);
    d.Add(std::to_string(l.object));
  }
  if (scene.fog) {
    d.Add(scene.fog->sigma_a).Add(scene.fog->sigma_s).Add(scene.fog->g);
  }
  return d.Hex();
}

}  // namespace

int SceneHashes::ObjectIndex(const renderer::Scene& scene, const std::string& name) const {
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    if (scene.objects[i].name == name) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

SceneHashes HashScene(const renderer::Scene& scene) {
  SceneHashes h;
  for (const renderer::Object& o : scene.objects) {
    h.material.push_back(MaterialHash(scene.materials[static_cast<size_t>(o.material)]));
    h.object.push_back(ObjectHash(o));
  }
  h.visibility = VisibilityHash(scene);
  return h;
}

}  // namespace rendernode::server
