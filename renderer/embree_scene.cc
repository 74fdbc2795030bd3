#include "renderer/embree_scene.h"

#include <limits>

#include <absl/strings/str_cat.h>
#include <embree3/rtcore.h>

#include "common/status_macros.h"

namespace rendernode::renderer {
namespace {

void OnEmbreeError(void* user, RTCError code, const char* message) {
  static_cast<EmbreeDevice*>(user)->RecordError(static_cast<int>(code), message);
}

}  // namespace

EmbreeDevice::EmbreeDevice() : device_(rtcNewDevice(nullptr)) {
  if (device_ != nullptr) {
    rtcSetDeviceErrorFunction(device_, &OnEmbreeError, this);
  }
}

EmbreeDevice::~EmbreeDevice() {
  if (device_ != nullptr) {
    rtcReleaseDevice(device_);
  }
}

void EmbreeDevice::RecordError(int code, const char* message) {
  std::lock_guard lock(mu_);
  if (error_.empty()) {
    error_ = absl::StrCat("Embree error ", code, ": ", message ? message : "");
  }
}

absl::Status EmbreeDevice::TakeError() {
  if (device_ == nullptr) {
    return absl::InternalError("Embree device could not be created");
  }
  std::lock_guard lock(mu_);
  if (error_.empty()) {
    return absl::OkStatus();
  }
  absl::Status status = absl::InternalError(error_);
  error_.clear();
  return status;
}

EmbreeScene::~EmbreeScene() {
  if (scene_ != nullptr) {
    rtcReleaseScene(scene_);
  }
}

absl::Status EmbreeScene::Attach(Geometry geometry, EmbreeDevice& device) {
  RTCGeometry geom = rtcNewGeometry(device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                               RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                               geometry.positions.size()));
  auto* indices = static_cast<uint32_t*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                              3 * sizeof(uint32_t), geometry.triangles.size()));
  if (vertices == nullptr || indices == nullptr) {
    rtcReleaseGeometry(geom);
    RN_RETURN_IF_ERROR(device.TakeError());
    return absl::ResourceExhaustedError("Embree could not allocate geometry buffers");
  }
  for (size_t i = 0; i < geometry.positions.size(); ++i) {
    vertices[3 * i] = geometry.positions[i].x;
    vertices[3 * i + 1] = geometry.positions[i].y;
    vertices[3 * i + 2] = geometry.positions[i].z;
  }
  for (size_t i = 0; i < geometry.triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      indices[3 * i + k] = geometry.triangles[i][k];
    }
  }
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(scene_, geom);
  rtcReleaseGeometry(geom);
  if (id != geometries_.size()) {
    return absl::InternalError("unexpected Embree geometry id");
  }
  geometries_.push_back(std::move(geometry));
  return device.TakeError();
}

absl::StatusOr<std::unique_ptr<EmbreeScene>> EmbreeScene::Build(const Scene& scene,
                                                                float frame,
                                                                EmbreeDevice& device) {
  RN_RETURN_IF_ERROR(device.TakeError());
  std::unique_ptr<EmbreeScene> result(new EmbreeScene());
  result->scene_ = rtcNewScene(device.get());
  rtcSetSceneBuildQuality(result->scene_, RTC_BUILD_QUALITY_HIGH);
  Vec3 lo(std::numeric_limits<float>::max());
  Vec3 hi(-std::numeric_limits<float>::max());

  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const Object& object = scene.objects[i];
    const Transform xf = object.TransformAt(frame);
    result->transforms_.push_back(xf);
    Geometry g;
    g.object = static_cast<int>(i);
    g.triangles = object.mesh->triangles;
    g.uvs = object.mesh->uvs;
    g.positions.reserve(object.mesh->positions.size());
    for (const Vec3& p : object.mesh->positions) {
      g.positions.push_back(xf.Point(p));
      lo = Min(lo, g.positions.back());
      hi = Max(hi, g.positions.back());
    }
    for (const Vec3& n : object.mesh->normals) {
      g.normals.push_back(Normalize(xf.Normal(n)));
    }
    RN_RETURN_IF_ERROR(result->Attach(std::move(g), device));
  }
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const Light& light = scene.lights[i];
    if (light.type != LightType::kQuad) {
      continue;
    }
    Geometry g;
    g.light = static_cast<int>(i);
    g.positions = {light.corner, light.corner + light.edge_u,
                   light.corner + light.edge_u + light.edge_v, light.corner + light.edge_v};
    g.triangles = {{0, 1, 2}, {0, 2, 3}};
    for (const Vec3& p : g.positions) {
      lo = Min(lo, p);
      hi = Max(hi, p);
    }
    RN_RETURN_IF_ERROR(result->Attach(std::move(g), device));
  }
  rtcCommitScene(result->scene_);
  RN_RETURN_IF_ERROR(device.TakeError());
  if (lo.x <= hi.x) {
    result->extent_ = std::max(1e-3f, Length(hi - lo));
  }
  return result;
}

bool EmbreeScene::Intersect(const Vec3& origin,
                            const Vec3& dir,
                            float t_max,
                            SurfaceHit* hit) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  rh.ray.org_x = origin.x;
  rh.ray.org_y = origin.y;
  rh.ray.org_z = origin.z;
  rh.ray.dir_x = dir.x;
  rh.ray.dir_y = dir.y;
  rh.ray.dir_z = dir.z;
  rh.ray.tnear = 0;
  rh.ray.tfar = t_max;
  rh.ray.time = 0;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(scene_, &context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
    return false;
  }
  const Geometry& g = geometries_[rh.hit.geomID];
  const auto& tri = g.triangles[rh.hit.primID];
  const float b1 = rh.hit.u;
  const float b2 = rh.hit.v;
  const float b0 = 1 - b1 - b2;
  const Vec3& p0 = g.positions[tri[0]];
  const Vec3& p1 = g.positions[tri[1]];
  const Vec3& p2 = g.positions[tri[2]];
  hit->t = rh.ray.tfar;
  hit->p = p0 * b0 + p1 * b1 + p2 * b2;
  hit->ng = Normalize(Cross(p1 - p0, p2 - p0));
  hit->ns = hit->ng;
  if (!g.normals.empty()) {
    const Vec3 ns =
        Normalize(g.normals[tri[0]] * b0 + g.normals[tri[1]] * b1 + g.normals[tri[2]] * b2);
    if (IsFinite(ns) && Length(ns) > 0.5f) {
      hit->ns = Dot(ns, hit->ng) < 0 ? -ns : ns;
    }
  }
  hit->u = hit->v = 0;
  if (!g.uvs.empty()) {
    hit->u = g.uvs[tri[0]][0] * b0 + g.uvs[tri[1]][0] * b1 + g.uvs[tri[2]][0] * b2;
    hit->v = g.uvs[tri[0]][1] * b0 + g.uvs[tri[1]][1] * b1 + g.uvs[tri[2]][1] * b2;
  }
  hit->object = g.object;
  hit->light = g.light;
  return true;
}

bool EmbreeScene::Occluded(const Vec3& origin, const Vec3& dir, float t_max) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray;
  ray.org_x = origin.x;
  ray.org_y = origin.y;
  ray.org_z = origin.z;
  ray.dir_x = dir.x;
  ray.dir_y = dir.y;
  ray.dir_z = dir.z;
  ray.tnear = 0;
  ray.tfar = t_max;
  ray.time = 0;
  ray.mask = 0xFFFFFFFFu;
  ray.id = 0;
  ray.flags = 0;
  rtcOccluded1(scene_, &context, &ray);
  return ray.tfar < 0;
}

}  // namespace rendernode::renderer
