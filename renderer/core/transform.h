// Rotations and transforms: unit quaternions for rigid keyframes, affine transforms (3x4) for
// objects, and the one 4x4 matrix type for projections (column-major, as OpenGL takes it).
// Value types only; all functions are pure and thread-safe.
#ifndef RENDERNODE_RENDERER_CORE_TRANSFORM_H_
#define RENDERNODE_RENDERER_CORE_TRANSFORM_H_

#include <array>
#include <cmath>

#include "renderer/core/math.h"

namespace rendernode::renderer {

// Unit quaternion (x, y, z, w) for rigid rotations.
struct Quat {
  float x = 0, y = 0, z = 0, w = 1;

  static Quat FromAxisAngle(const Vec3& axis, float radians) {
    const Vec3 a = Normalize(axis);
    const float s = std::sin(radians * 0.5f);
    return {a.x * s, a.y * s, a.z * s, std::cos(radians * 0.5f)};
  }
  Vec3 Rotate(const Vec3& v) const {
    const Vec3 q{x, y, z};
    const Vec3 t = 2.0f * Cross(q, v);
    return v + w * t + Cross(q, t);
  }
};

// Spherical linear interpolation along the shorter arc.
Quat Slerp(float t, Quat a, Quat b);

// Affine transform stored as a 3x4 row-major matrix.
struct Transform {
  std::array<float, 12> m = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};

  static Transform FromTRS(const Vec3& translate, const Quat& rotate, const Vec3& scale);
  Vec3 Point(const Vec3& p) const {
    return {m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3],
            m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
            m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]};
  }
  Vec3 Vector(const Vec3& v) const {
    return {m[0] * v.x + m[1] * v.y + m[2] * v.z, m[4] * v.x + m[5] * v.y + m[6] * v.z,
            m[8] * v.x + m[9] * v.y + m[10] * v.z};
  }
  // Normals transform by the inverse transpose.
  Vec3 Normal(const Vec3& n) const;
  Transform Inverse() const;
  Transform operator*(const Transform& o) const;
};

// A projective 4x4 matrix, column-major: m[col * 4 + row] (OpenGL's layout).
using Mat4 = std::array<float, 16>;

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CORE_TRANSFORM_H_
