#include "renderer/core/transform.h"

namespace rendernode::renderer {

Quat Slerp(float t, Quat a, Quat b) {
  float cos_theta = a.x * b.x + a.y * b.y + a.z * b.z + a.w * b.w;
  if (cos_theta < 0) {
    b = {-b.x, -b.y, -b.z, -b.w};
    cos_theta = -cos_theta;
  }
  float wa = 1 - t;
  float wb = t;
  // Nearly parallel: linear interpolation is exact to float precision and avoids 0/0.
  if (cos_theta < 0.9995f) {
    const float theta = std::acos(cos_theta);
    const float sin_theta = std::sin(theta);
    wa = std::sin((1 - t) * theta) / sin_theta;
    wb = std::sin(t * theta) / sin_theta;
  }
  Quat q{wa * a.x + wb * b.x, wa * a.y + wb * b.y, wa * a.z + wb * b.z, wa * a.w + wb * b.w};
  const float len = std::sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w);
  return {q.x / len, q.y / len, q.z / len, q.w / len};
}

Transform Transform::FromTRS(const Vec3& translate, const Quat& rotate, const Vec3& scale) {
  const Vec3 c0 = rotate.Rotate({scale.x, 0, 0});
  const Vec3 c1 = rotate.Rotate({0, scale.y, 0});
  const Vec3 c2 = rotate.Rotate({0, 0, scale.z});
  Transform t;
  t.m = {c0.x, c1.x,        c2.x, translate.x, c0.y, c1.y,
         c2.y, translate.y, c0.z, c1.z,        c2.z, translate.z};
  return t;
}

Transform Transform::Inverse() const {
  const float a = m[0], b = m[1], c = m[2], d = m[4], e = m[5], f = m[6], g = m[8], h = m[9],
              i = m[10];
  const float A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const float det = a * A + b * B + c * C;
  const float inv = det != 0 ? 1.0f / det : 0.0f;
  Transform r;
  r.m[0] = A * inv;
  r.m[1] = -(b * i - c * h) * inv;
  r.m[2] = (b * f - c * e) * inv;
  r.m[4] = B * inv;
  r.m[5] = (a * i - c * g) * inv;
  r.m[6] = -(a * f - c * d) * inv;
  r.m[8] = C * inv;
  r.m[9] = -(a * h - b * g) * inv;
  r.m[10] = (a * e - b * d) * inv;
  const Vec3 t = r.Vector({m[3], m[7], m[11]});
  r.m[3] = -t.x;
  r.m[7] = -t.y;
  r.m[11] = -t.z;
  return r;
}

Vec3 Transform::Normal(const Vec3& n) const {
  const Transform inv = Inverse();
  // Multiply by the transpose of the inverse's linear part.
  return {inv.m[0] * n.x + inv.m[4] * n.y + inv.m[8] * n.z,
          inv.m[1] * n.x + inv.m[5] * n.y + inv.m[9] * n.z,
          inv.m[2] * n.x + inv.m[6] * n.y + inv.m[10] * n.z};
}

Transform Transform::operator*(const Transform& o) const {
  Transform r;
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 4; ++col) {
      float v = (col == 3) ? m[row * 4 + 3] : 0.0f;
      for (int k = 0; k < 3; ++k) {
        v += m[row * 4 + k] * o.m[k * 4 + col];
      }
      r.m[row * 4 + col] = v;
    }
  }
  return r;
}

}  // namespace rendernode::renderer
