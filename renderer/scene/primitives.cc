#include "renderer/scene/primitives.h"

#include <cmath>

namespace rendernode::renderer {

std::shared_ptr<Mesh> MakeSphere(float radius, int segments) {
  auto mesh = std::make_shared<Mesh>();
  const int rings = std::max(2, segments / 2);
  const int sectors = std::max(3, segments);
  for (int r = 0; r <= rings; ++r) {
    const float v = static_cast<float>(r) / static_cast<float>(rings);
    const float theta = v * kPi;
    for (int s = 0; s <= sectors; ++s) {
      const float u = static_cast<float>(s) / static_cast<float>(sectors);
      const float phi = u * 2 * kPi;
      const Vec3 n{std::sin(theta) * std::cos(phi), std::cos(theta),
                   -std::sin(theta) * std::sin(phi)};
      mesh->positions.push_back(n * radius);
      mesh->normals.push_back(n);
      mesh->uvs.push_back({u, 1.0f - v});
    }
  }
  const auto idx = [&](int r, int s) { return static_cast<uint32_t>(r * (sectors + 1) + s); };
  for (int r = 0; r < rings; ++r) {
    for (int s = 0; s < sectors; ++s) {
      // Counter-clockwise seen from outside; degenerate triangles at the poles are skipped.
      if (r != 0) {
        mesh->triangles.push_back({idx(r, s), idx(r + 1, s), idx(r, s + 1)});
      }
      if (r != rings - 1) {
        mesh->triangles.push_back({idx(r, s + 1), idx(r + 1, s), idx(r + 1, s + 1)});
      }
    }
  }
  return mesh;
}

std::shared_ptr<Mesh> MakePlane(float size, float uv_repeat) {
  auto mesh = std::make_shared<Mesh>();
  const float h = size * 0.5f;
  mesh->positions = {{-h, 0, h}, {h, 0, h}, {h, 0, -h}, {-h, 0, -h}};
  mesh->normals = {{0, 1, 0}, {0, 1, 0}, {0, 1, 0}, {0, 1, 0}};
  mesh->uvs = {{0, 0}, {uv_repeat, 0}, {uv_repeat, uv_repeat}, {0, uv_repeat}};
  mesh->triangles = {{0, 1, 2}, {0, 2, 3}};
  return mesh;
}

std::shared_ptr<Mesh> MakeBox(float size) {
  auto mesh = std::make_shared<Mesh>();
  const float h = size * 0.5f;
  // Each face: normal n and two tangents (u, v) with u x v = n, so winding is outward.
  const Vec3 faces[6][3] = {
      {{1, 0, 0}, {0, 0, -1}, {0, 1, 0}}, {{-1, 0, 0}, {0, 0, 1}, {0, 1, 0}},
      {{0, 1, 0}, {1, 0, 0}, {0, 0, -1}}, {{0, -1, 0}, {1, 0, 0}, {0, 0, 1}},
      {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}},  {{0, 0, -1}, {-1, 0, 0}, {0, 1, 0}}};
  for (const auto& face : faces) {
    const Vec3& n = face[0];
    const Vec3& u = face[1];
    const Vec3& v = face[2];
    const auto base = static_cast<uint32_t>(mesh->positions.size());
    const float corners[4][2] = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
    for (const auto& c : corners) {
      mesh->positions.push_back((n + u * c[0] + v * c[1]) * h);
      mesh->normals.push_back(n);
      mesh->uvs.push_back({(c[0] + 1) / 2, (c[1] + 1) / 2});
    }
    mesh->triangles.push_back({base, base + 1, base + 2});
    mesh->triangles.push_back({base, base + 2, base + 3});
  }
  return mesh;
}

}  // namespace rendernode::renderer
