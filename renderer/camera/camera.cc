#include "renderer/camera/camera.h"

#include <algorithm>
#include <cmath>

#include "renderer/camera/realistic_lens.h"
#include "renderer/core/keyframes.h"
#include "renderer/core/sampling.h"

namespace rendernode::renderer {
namespace {

Vec3 PinholeDirection(
    const CameraPose& pose, float fx, float fy, float width, float height, float aspect) {
  const float x = (2 * fx / width - 1) * pose.tan_half_fov_y * aspect;
  const float y = (1 - 2 * fy / height) * pose.tan_half_fov_y;
  return Normalize(pose.forward + pose.right * x + pose.up * y);
}

}  // namespace

CameraPose Camera::PoseAt(float frame) const {
  size_t lo, hi;
  float t;
  BracketKeys(keys, frame, &lo, &hi, &t);
  const CameraKey& a = keys[lo];
  const CameraKey& b = keys[hi];
  const Vec3 position = Lerp(t, a.position, b.position);
  const Vec3 look_at = Lerp(t, a.look_at, b.look_at);
  const Vec3 up = Lerp(t, a.up, b.up);
  const float fov = a.fov_y_degrees + t * (b.fov_y_degrees - a.fov_y_degrees);

  CameraPose pose;
  pose.position = position;
  pose.forward = Normalize(look_at - position);
  pose.right = Normalize(Cross(pose.forward, up));
  pose.up = Cross(pose.right, pose.forward);
  pose.tan_half_fov_y = std::tan(fov * kPi / 360.0f);
  return pose;
}

CameraModel::CameraModel(const Camera& camera, int width, int height, float frame)
    : camera_(camera),
      pose_(camera.PoseAt(frame)),
      frame_(frame),
      width_(static_cast<float>(width)),
      height_(static_cast<float>(height)),
      aspect_(static_cast<float>(width) / static_cast<float>(height)) {}

Vec3 CameraModel::Direction(float fx, float fy) const {
  return PinholeDirection(pose_, fx, fy, width_, height_, aspect_);
}

std::optional<std::array<float, 2>> CameraModel::Project(const Vec3& q) const {
  const Vec3 d = q - pose_.position;
  const float z = Dot(d, pose_.forward);
  if (z <= 0) {
    return std::nullopt;
  }
  const float x = Dot(d, pose_.right) / (z * pose_.tan_half_fov_y * aspect_);
  const float y = Dot(d, pose_.up) / (z * pose_.tan_half_fov_y);
  return std::array<float, 2>{(x + 1) / 2 * width_, (1 - y) / 2 * height_};
}

CameraRay CameraModel::Generate(float fx, float fy, Pcg32& rng) const {
  CameraRay ray;
  const CameraPose* pose = &pose_;
  CameraPose moved;
  if (camera_.motion_blur()) {
    ray.time = rng.NextFloat();
    if (camera_.keys.size() > 1) {
      moved = camera_.PoseAt(frame_ + camera_.shutter_open +
                             ray.time * (camera_.shutter_close - camera_.shutter_open));
      pose = &moved;
    }
  }
  ray.origin = pose->position;
  ray.dir = PinholeDirection(*pose, fx, fy, width_, height_, aspect_);
  if (camera_.lens != nullptr) {
    // The film (sensor height, the image's aspect) behind the lens: the lens inverts the
    // image, so the film point of the image's right edge is on the left.
    const float h = camera_.lens->sensor_height();
    const float w = h * aspect_;
    const float film_x = -(fx / width_ - 0.5f) * w;
    const float film_y = -(0.5f - fy / height_) * h;
    Vec3 o, d;
    if (!camera_.lens->GenerateRay(film_x, film_y, rng.Next2D(), &o, &d, &ray.weight)) {
      ray.weight = 0;
      return ray;
    }
    ray.origin = pose->position + pose->right * o.x + pose->up * o.y + pose->forward * o.z;
    ray.dir = Normalize(pose->right * d.x + pose->up * d.y + pose->forward * d.z);
    return ray;
  }
  if (camera_.thin_lens()) {
    const auto disk = SampleUniformDisk(rng.Next2D());
    const Vec3 focus =
        ray.origin + ray.dir * (camera_.focus_distance / Dot(ray.dir, pose->forward));
    ray.origin += (pose->right * disk[0] + pose->up * disk[1]) * camera_.aperture_radius;
    ray.dir = Normalize(focus - ray.origin);
  }
  return ray;
}

float CameraModel::FrameTime() const {
  if (!camera_.motion_blur()) {
    return 0;
  }
  return std::clamp(-camera_.shutter_open / (camera_.shutter_close - camera_.shutter_open), 0.0f,
                    1.0f);
}

float PixelSpreadAngle(const Camera& camera, int height) {
  const float fov = camera.keys.empty() ? 45 : camera.keys.front().fov_y_degrees;
  return 2 * std::tan(fov * kPi / 360) / static_cast<float>(std::max(1, height));
}

Mat4 CameraModel::ViewProjection(float near_plane, float far_plane) const {
  return renderer::ViewProjection(pose_.position, pose_.forward, pose_.up, pose_.tan_half_fov_y,
                                  aspect_, near_plane, far_plane);
}

Mat4 ViewProjection(const Vec3& position,
                    const Vec3& forward,
                    const Vec3& up,
                    float tan_half_fov_y,
                    float aspect,
                    float near_plane,
                    float far_plane) {
  const Vec3 f = Normalize(forward);
  const Vec3 r = Normalize(Cross(f, up));
  const Vec3 u = Cross(r, f);
  const float sy = 1 / tan_half_fov_y;
  const float sx = sy / aspect;
  const float a = (far_plane + near_plane) / (near_plane - far_plane);
  const float b = 2 * far_plane * near_plane / (near_plane - far_plane);
  // Rows of view space: x = r.(p - e), y = u.(p - e), z = -f.(p - e); then the projection.
  const float tx = -Dot(r, position), ty = -Dot(u, position), tz = Dot(f, position);
  Mat4 m{};
  // Column-major: m[col * 4 + row].
  m[0] = sx * r.x;
  m[4] = sx * r.y;
  m[8] = sx * r.z;
  m[12] = sx * tx;
  m[1] = sy * u.x;
  m[5] = sy * u.y;
  m[9] = sy * u.z;
  m[13] = sy * ty;
  m[2] = -a * f.x;
  m[6] = -a * f.y;
  m[10] = -a * f.z;
  m[14] = a * tz + b;
  m[3] = f.x;
  m[7] = f.y;
  m[11] = f.z;
  m[15] = -tz;
  return m;
}

}  // namespace rendernode::renderer
