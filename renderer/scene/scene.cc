#include "renderer/scene/scene.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "renderer/core/keyframes.h"

namespace rendernode::renderer {
std::string_view PixelFilterName(PixelFilter filter) {
  switch (filter) {
    case PixelFilter::kBox:
      return "box";
    case PixelFilter::kGaussian:
      return "gaussian";
  }
  return "box";
}

std::string_view SubdivisionName(Subdivision subdivision) {
  switch (subdivision) {
    case Subdivision::kFixed:
      return "fixed";
    case Subdivision::kQuadTree:
      return "quadtree";
    case Subdivision::kKdTree:
      return "kdtree";
    case Subdivision::kSortedPixels:
      return "pixels";
  }
  return "fixed";
}

Subdivision ParseSubdivision(std::string_view name) {
  for (Subdivision s : {Subdivision::kQuadTree, Subdivision::kKdTree, Subdivision::kSortedPixels}) {
    if (name == SubdivisionName(s)) {
      return s;
    }
  }
  return Subdivision::kFixed;
}

Vec3 Texture::Sample(float u, float v) const {
  if (width == 0 || height == 0) {
    return Vec3(0);
  }
  // Texel centres at half-integers; v flipped because rows run top to bottom.
  const float x = (u - std::floor(u)) * static_cast<float>(width) - 0.5f;
  const float y = (1.0f - (v - std::floor(v))) * static_cast<float>(height) - 0.5f;
  const float fx = std::floor(x);
  const float fy = std::floor(y);
  const float tx = x - fx;
  const float ty = y - fy;
  auto texel = [&](int ix, int iy) {
    ix = ((ix % width) + width) % width;
    iy = ((iy % height) + height) % height;
    return texels[static_cast<size_t>(iy) * static_cast<size_t>(width) + static_cast<size_t>(ix)];
  };
  const int x0 = static_cast<int>(fx);
  const int y0 = static_cast<int>(fy);
  return Lerp(ty, Lerp(tx, texel(x0, y0), texel(x0 + 1, y0)),
              Lerp(tx, texel(x0, y0 + 1), texel(x0 + 1, y0 + 1)));
}

Transform InterpolateRigid(const std::vector<RigidKey>& keys, float frame) {
  if (keys.empty()) {
    return Transform{};
  }
  size_t lo, hi;
  float t;
  BracketKeys(keys, frame, &lo, &hi, &t);
  const RigidKey& a = keys[lo];
  const RigidKey& b = keys[hi];
  return Transform::FromTRS(Lerp(t, a.translate, b.translate), Slerp(t, a.rotate, b.rotate),
                            Lerp(t, a.scale, b.scale));
}

Transform Object::TransformAt(float frame) const {
  return InterpolateRigid(keys, frame);
}

void Object::DeformedMesh(float frame,
                          std::vector<Vec3>* positions,
                          std::vector<Vec3>* normals) const {
  if (!deforms()) {
    *positions = mesh->positions;
    *normals = mesh->normals;
    return;
  }
  positions->resize(mesh->positions.size());
  normals->resize(mesh->normals.size());
  const Vec3 dir = Normalize(deform.direction);
  constexpr float kTwoPi = 6.28318530717958647692f;
  const float k = kTwoPi / deform.wavelength;  // wave number
  const bool has_normals = !mesh->normals.empty();
  // Each vertex moves along its normal by the wave height h = A sin(phase); the normal tilts
  // against the height's gradient in the tangent plane (the height-field normal, exact for a
  // flat surface and accurate while the amplitude is small against the curvature radius).
  tbb::parallel_for(tbb::blocked_range<size_t>(0, mesh->positions.size(), 4096),
                    [&](const tbb::blocked_range<size_t>& range) {
                      for (size_t i = range.begin(); i != range.end(); ++i) {
                        const Vec3& p = mesh->positions[i];
                        const Vec3 n = has_normals ? mesh->normals[i] : Vec3(0, 1, 0);
                        const float phase = k * Dot(dir, p) - kTwoPi * frame / deform.period;
                        (*positions)[i] = p + n * (deform.amplitude * std::sin(phase));
                        if (has_normals) {
                          const Vec3 tangent = dir - n * Dot(dir, n);
                          const Vec3 tilted =
                              n - tangent * (deform.amplitude * k * std::cos(phase));
                          const float length = Length(tilted);
                          (*normals)[i] = length > 0 ? tilted / length : n;
                        }
                      }
                    });
}

Bounds3 WorldBounds(const Object& object, const Transform& object_to_world) {
  Bounds3 local;
  for (const Vec3& p : object.mesh->positions) {
    local.Extend(p);
  }
  Bounds3 world;
  if (local.empty()) {
    return world;
  }
  const float pad = std::abs(object.deform.amplitude);
  local.lo = local.lo - Vec3(pad);
  local.hi = local.hi + Vec3(pad);
  for (int c = 0; c < 8; ++c) {
    world.Extend(object_to_world.Point(Vec3((c & 1) ? local.hi.x : local.lo.x,
                                            (c & 2) ? local.hi.y : local.lo.y,
                                            (c & 4) ? local.hi.z : local.lo.z)));
  }
  return world;
}

BoundingSphere SceneBoundingSphere(const Scene& scene,
                                   const std::vector<Transform>& object_to_world) {
  Bounds3 world;
  for (size_t i = 0; i < scene.objects.size() && i < object_to_world.size(); ++i) {
    const Bounds3 b = WorldBounds(scene.objects[i], object_to_world[i]);
    if (!b.empty()) {
      world.Extend(b.lo);
      world.Extend(b.hi);
    }
  }
  if (world.empty()) {
    return {};
  }
  return {(world.lo + world.hi) * 0.5f, std::max(1e-3f, 0.5f * Length(world.hi - world.lo))};
}

bool Scene::HasMedia() const {
  return fog.has_value() ||
         std::any_of(objects.begin(), objects.end(), [](const Object& o) { return o.interior; });
}

int64_t OpenEdges(const Mesh& mesh) {
  Bounds3 box;
  for (const Vec3& p : mesh.positions) {
    box.Extend(p);
  }
  if (box.empty()) {
    return 0;
  }
  // Weld: each vertex takes the id of the first vertex within `eps`, found through a grid of
  // cells `eps` wide (a cell and its 26 neighbours).
  const float eps = 1e-5f * std::max(Length(box.hi - box.lo), 1e-20f);
  const auto cell_of = [&](const Vec3& p) {
    return std::array<int64_t, 3>{static_cast<int64_t>((p.x - box.lo.x) / eps),
                                  static_cast<int64_t>((p.y - box.lo.y) / eps),
                                  static_cast<int64_t>((p.z - box.lo.z) / eps)};
  };
  const auto key = [](int64_t x, int64_t y, int64_t z) {
    return static_cast<uint64_t>(x & 0x1fffff) | (static_cast<uint64_t>(y & 0x1fffff) << 21) |
           (static_cast<uint64_t>(z & 0x1fffff) << 42);
  };
  std::unordered_map<uint64_t, std::vector<uint32_t>> cells;
  std::vector<uint32_t> weld(mesh.positions.size());
  for (uint32_t i = 0; i < mesh.positions.size(); ++i) {
    const Vec3& p = mesh.positions[i];
    const auto c = cell_of(p);
    weld[i] = i;
    for (int n = 0; n < 27 && weld[i] == i; ++n) {
      const auto it = cells.find(key(c[0] + n % 3 - 1, c[1] + n / 3 % 3 - 1, c[2] + n / 9 - 1));
      if (it == cells.end()) {
        continue;
      }
      for (const uint32_t j : it->second) {
        if (Length(mesh.positions[j] - p) <= eps) {
          weld[i] = j;
          break;
        }
      }
    }
    if (weld[i] == i) {
      cells[key(c[0], c[1], c[2])].push_back(i);
    }
  }
  std::unordered_map<uint64_t, int> uses;
  for (const auto& t : mesh.triangles) {
    const uint32_t v[3] = {weld[t[0]], weld[t[1]], weld[t[2]]};
    if (v[0] == v[1] || v[1] == v[2] || v[0] == v[2]) {
      continue;  // degenerate: no area, no edges
    }
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = std::min(v[e], v[(e + 1) % 3]), b = std::max(v[e], v[(e + 1) % 3]);
      ++uses[(static_cast<uint64_t>(a) << 32) | b];
    }
  }
  return std::count_if(uses.begin(), uses.end(), [](const auto& u) { return u.second != 2; });
}

}  // namespace rendernode::renderer
