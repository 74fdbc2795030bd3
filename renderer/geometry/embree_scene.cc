#include "renderer/geometry/embree_scene.h"

#include <chrono>
#include <cmath>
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

namespace {

using Clock = std::chrono::steady_clock;

void Grow(const Vec3& p, Vec3* lo, Vec3* hi) {
  *lo = Min(*lo, p);
  *hi = Max(*hi, p);
}

}  // namespace

SceneGeometry::~SceneGeometry() {
  for (auto& [index, pending] : pending_) {
    const Refittable built = pending.get();  // waits for a running rebuild
    if (built.geometry != nullptr) {
      rtcReleaseGeometry(built.geometry);
    }
    if (built.scene != nullptr) {
      rtcReleaseScene(built.scene);
    }
  }
  for (Part& part : parts_) {
    if (part.deforming != nullptr) {
      rtcReleaseGeometry(part.deforming);
    }
    if (part.scene != nullptr) {
      rtcReleaseScene(part.scene);
    }
  }
}

absl::Status SceneGeometry::Attach(Part& part, Shape shape, EmbreeDevice& device, bool refit) {
  RTCGeometry geom = rtcNewGeometry(device.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0,
                                                               RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                                               shape.positions.size()));
  auto* indices = static_cast<uint32_t*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                              3 * sizeof(uint32_t), shape.triangles.size()));
  if (vertices == nullptr || indices == nullptr) {
    rtcReleaseGeometry(geom);
    RN_RETURN_IF_ERROR(device.TakeError());
    return absl::ResourceExhaustedError("Embree could not allocate geometry buffers");
  }
  for (size_t i = 0; i < shape.positions.size(); ++i) {
    vertices[3 * i] = shape.positions[i].x;
    vertices[3 * i + 1] = shape.positions[i].y;
    vertices[3 * i + 2] = shape.positions[i].z;
    Grow(shape.positions[i], &part.lo, &part.hi);
  }
  for (size_t i = 0; i < shape.triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      indices[3 * i + k] = shape.triangles[i][k];
    }
  }
  if (part.object < 0) {
    // As FillHit would compute them at every hit (the same operations: the same bits).
    shape.faces.resize(shape.triangles.size());
    for (size_t i = 0; i < shape.triangles.size(); ++i) {
      const auto& tri = shape.triangles[i];
      const Vec3& p0 = shape.positions[tri[0]];
      const Vec3 ng = Cross(shape.positions[tri[1]] - p0, shape.positions[tri[2]] - p0);
      const float area2 = Length(ng);
      shape.faces[i] = {area2 > 0 ? ng / area2 : ng, area2};
    }
  }
  if (refit) {
    // Kept to rewrite its vertices every frame; REFIT is honoured under a LOW-quality scene.
    rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_REFIT);
    rtcRetainGeometry(geom);
    part.deforming = geom;
  }
  rtcCommitGeometry(geom);
  const unsigned id = rtcAttachGeometry(part.scene, geom);
  rtcReleaseGeometry(geom);
  if (id != part.shapes.size()) {
    return absl::InternalError("unexpected Embree geometry id");
  }
  part.shapes.push_back(std::move(shape));
  return device.TakeError();
}

absl::StatusOr<std::shared_ptr<SceneGeometry>> SceneGeometry::Build(
    const Scene& scene, EmbreeDevice& device, std::optional<float> bake_frame) {
  RN_RETURN_IF_ERROR(device.TakeError());
  const auto start = Clock::now();
  std::shared_ptr<SceneGeometry> result(new SceneGeometry());
  result->content_hash_ = scene.content_hash;
  auto new_part = [&](int object) -> Part& {
    Part& part = result->parts_.emplace_back();
    part.scene = rtcNewScene(device.get());
    rtcSetSceneBuildQuality(part.scene, RTC_BUILD_QUALITY_HIGH);
    part.object = object;
    part.lo = Vec3(std::numeric_limits<float>::max());
    part.hi = Vec3(-std::numeric_limits<float>::max());
    return part;
  };
  new_part(-1);  // parts_[0]: everything in world space
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    const Object& object = scene.objects[i];
    result->meshes_.push_back(object.mesh);
    const bool deforming = !bake_frame && object.deforms();
    const bool animated = !bake_frame && (object.keys.size() > 1 || deforming);
    // Static objects are baked at their only pose; animated ones stay in object space.
    const float pose = bake_frame.value_or(object.keys[0].frame);
    const Transform xf = animated ? Transform{} : object.TransformAt(pose);
    Shape shape;
    shape.object = static_cast<int>(i);
    shape.triangles = object.mesh->triangles;
    shape.uvs = object.mesh->uvs;
    std::vector<Vec3> positions, normals;
    object.DeformedMesh(pose, &positions, &normals);
    shape.positions.reserve(positions.size());
    for (const Vec3& p : positions) {
      shape.positions.push_back(xf.Point(p));
    }
    for (const Vec3& n : normals) {
      shape.normals.push_back(Normalize(xf.Normal(n)));
    }
    Part& part = animated ? new_part(static_cast<int>(i)) : result->parts_[0];
    if (deforming) {
      // LOW quality selects the two-level builder that honours the geometry's REFIT quality;
      // without the DYNAMIC flag Embree 3.13 still rebuilds on every commit (measured: 190 ms
      // against 11 ms for 2M triangles).
      rtcSetSceneBuildQuality(part.scene, RTC_BUILD_QUALITY_LOW);
      rtcSetSceneFlags(part.scene, RTC_SCENE_FLAG_DYNAMIC);
      ++result->deforming_parts_;
    }
    RN_RETURN_IF_ERROR(result->Attach(part, std::move(shape), device, deforming));
  }
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const Light& light = scene.lights[i];
    if (light.type != LightType::kQuad) {
      continue;
    }
    Shape shape;
    shape.light = static_cast<int>(i);
    shape.positions = {light.corner, light.corner + light.edge_u,
                       light.corner + light.edge_u + light.edge_v, light.corner + light.edge_v};
    shape.triangles = {{0, 1, 2}, {0, 2, 3}};
    RN_RETURN_IF_ERROR(result->Attach(result->parts_[0], std::move(shape), device));
  }
  for (Part& part : result->parts_) {
    rtcCommitScene(part.scene);
  }
  RN_RETURN_IF_ERROR(device.TakeError());
  result->build_seconds_ = std::chrono::duration<double>(Clock::now() - start).count();
  return result;
}

SceneGeometry::Refittable SceneGeometry::BuildRefittable(
    RTCDeviceTy* device,
    std::vector<Vec3> positions,
    std::vector<std::array<uint32_t, 3>> triangles) {
  Refittable r;
  RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* vertices = static_cast<float*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), positions.size()));
  auto* indices = static_cast<uint32_t*>(rtcSetNewGeometryBuffer(
      geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), triangles.size()));
  if (vertices == nullptr || indices == nullptr) {
    rtcReleaseGeometry(geom);
    return r;
  }
  for (size_t i = 0; i < positions.size(); ++i) {
    vertices[3 * i] = positions[i].x;
    vertices[3 * i + 1] = positions[i].y;
    vertices[3 * i + 2] = positions[i].z;
  }
  for (size_t i = 0; i < triangles.size(); ++i) {
    for (size_t k = 0; k < 3; ++k) {
      indices[3 * i + k] = triangles[i][k];
    }
  }
  rtcSetGeometryBuildQuality(geom, RTC_BUILD_QUALITY_REFIT);
  rtcCommitGeometry(geom);
  r.scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(r.scene, RTC_BUILD_QUALITY_LOW);
  rtcSetSceneFlags(r.scene, RTC_SCENE_FLAG_DYNAMIC);
  rtcAttachGeometry(r.scene, geom);
  r.geometry = geom;  // the reference the part keeps (the scene holds its own)
  rtcCommitScene(r.scene);
  return r;
}

void SceneGeometry::SwapInFinishedRebuilds() {
  for (auto it = pending_.begin(); it != pending_.end();) {
    if (it->second.wait_for(std::chrono::seconds(0)) != std::future_status::ready) {
      ++it;
      continue;
    }
    const Refittable built = it->second.get();
    Part& part = parts_[it->first];
    if (built.scene == nullptr) {
      rebuild_next_ = true;  // the background build failed: rebuild in place
    } else {
      rtcReleaseGeometry(part.deforming);
      rtcReleaseScene(part.scene);
      part.scene = built.scene;
      part.deforming = built.geometry;
    }
    it = pending_.erase(it);
  }
}

absl::StatusOr<bool> SceneGeometry::Deform(const Scene& scene, float frame, EmbreeDevice& device) {
  if (deforming_parts_ == 0 || frame == deformed_frame_) {
    return false;
  }
  // A background rebuild that has finished replaces its part's tree (refitted below to this
  // frame); one still running leaves the old tree refitting.
  const bool had_pending = !pending_.empty();
  SwapInFinishedRebuilds();
  const bool swapped = had_pending && pending_.empty() && !rebuild_next_;
  const bool async = async_rebuild_ && rebuild_next_ && pending_.empty();
  const bool rebuild = rebuild_next_ && !async;
  std::vector<Vec3> positions, normals;
  for (Part& part : parts_) {
    if (part.deforming == nullptr) {
      continue;
    }
    const Object& object = scene.objects[static_cast<size_t>(part.object)];
    object.DeformedMesh(frame, &positions, &normals);
    Shape& shape = part.shapes[0];
    shape.positions = positions;
    shape.normals = normals;
    auto* vertices =
        static_cast<float*>(rtcGetGeometryBufferData(part.deforming, RTC_BUFFER_TYPE_VERTEX, 0));
    part.lo = Vec3(std::numeric_limits<float>::max());
    part.hi = Vec3(-std::numeric_limits<float>::max());
    for (size_t v = 0; v < positions.size(); ++v) {
      vertices[3 * v] = positions[v].x;
      vertices[3 * v + 1] = positions[v].y;
      vertices[3 * v + 2] = positions[v].z;
      Grow(positions[v], &part.lo, &part.hi);
    }
    rtcUpdateGeometryBuffer(part.deforming, RTC_BUFFER_TYPE_VERTEX, 0);
    if (rebuild) {
      // Marking the topology modified makes the REFIT builder build a fresh SAH tree.
      rtcUpdateGeometryBuffer(part.deforming, RTC_BUFFER_TYPE_INDEX, 0);
    }
    rtcCommitGeometry(part.deforming);
    rtcCommitScene(part.scene);
  }
  RN_RETURN_IF_ERROR(device.TakeError());
  deformed_frame_ = frame;
  if (async) {
    // Build fresh trees of this frame's vertices in the background; frames go on refitting.
    for (size_t i = 0; i < parts_.size(); ++i) {
      if (parts_[i].deforming != nullptr) {
        pending_[i] = std::async(std::launch::async, &SceneGeometry::BuildRefittable, device.get(),
                                 parts_[i].shapes[0].positions, parts_[i].shapes[0].triangles);
      }
    }
    rebuild_next_ = false;
  }
  if (rebuild || swapped) {
    rebuild_next_ = false;
    measure_fresh_ = true;
    last_rebuild_async_ = swapped;
  }
  return rebuild || swapped;
}

void SceneGeometry::ReportThroughput(double rays_per_second, int64_t rays) {
  if (deforming_parts_ == 0 || !(rays_per_second > 0) || rays < kPolicyMinRays) {
    return;
  }
  if (measure_fresh_) {
    fresh_rays_per_second_ = rays_per_second;
    measure_fresh_ = false;
  } else if (rays_per_second < kRefitTolerance * fresh_rays_per_second_) {
    rebuild_next_ = true;
  }
}

bool SceneGeometry::Matches(const Scene& scene) const {
  if (scene.content_hash != content_hash_ || scene.objects.size() != meshes_.size()) {
    return false;
  }
  for (size_t i = 0; i < meshes_.size(); ++i) {
    if (scene.objects[i].mesh != meshes_[i]) {
      return false;
    }
  }
  return true;
}

EmbreeScene::~EmbreeScene() {
  if (scene_ != nullptr) {
    rtcReleaseScene(scene_);
  }
}

absl::StatusOr<std::unique_ptr<EmbreeScene>> EmbreeScene::Build(
    const Scene& scene,
    float frame,
    EmbreeDevice& device,
    std::shared_ptr<const SceneGeometry> geometry) {
  if (geometry == nullptr) {
    RN_ASSIGN_OR_RETURN(geometry, SceneGeometry::Build(scene, device, frame));
  }
  RN_RETURN_IF_ERROR(device.TakeError());
  std::unique_ptr<EmbreeScene> result(new EmbreeScene());
  result->geometry_ = geometry;
  result->motion_ = scene.camera.motion_blur();
  for (const Object& object : scene.objects) {
    const Transform xf = object.TransformAt(frame);
    result->transforms_.push_back(xf);
    if (result->motion_) {
      result->open_.push_back(object.TransformAt(frame + scene.camera.shutter_open));
      result->close_.push_back(object.TransformAt(frame + scene.camera.shutter_close));
    }
    result->inverses_.push_back(xf.Inverse());
    const auto& m = xf.m;
    const float det = m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
                      m[2] * (m[4] * m[9] - m[5] * m[8]);
    result->mirrored_.push_back(det < 0);
  }
  if (geometry->parts_.size() == 1 && geometry->parts_[0].object < 0) {
    // Nothing moves: the world-space part is the scene. A top level over one identity instance
    // would only add a traversal step and a ray transform to every ray.
    const SceneGeometry::Part& part = geometry->parts_[0];
    rtcRetainScene(part.scene);
    result->scene_ = part.scene;
    result->direct_ = true;
    if (part.lo.x <= part.hi.x) {
      result->extent_ = std::max(1e-3f, Length(part.hi - part.lo));
    }
    RN_RETURN_IF_ERROR(device.TakeError());
    return result;
  }
  result->scene_ = rtcNewScene(device.get());
  Vec3 lo(std::numeric_limits<float>::max());
  Vec3 hi(-std::numeric_limits<float>::max());
  for (const SceneGeometry::Part& part : geometry->parts_) {
    const auto o = static_cast<size_t>(std::max(0, part.object));
    const Transform xf = part.object >= 0 ? result->transforms_[o] : Transform{};
    const bool moves = result->motion_ && part.object >= 0;
    if (part.lo.x <= part.hi.x) {
      for (int corner = 0; corner < 8; ++corner) {
        const Vec3 c(corner & 1 ? part.hi.x : part.lo.x, corner & 2 ? part.hi.y : part.lo.y,
                     corner & 4 ? part.hi.z : part.lo.z);
        Grow(xf.Point(c), &lo, &hi);
        if (moves) {
          Grow(result->open_[o].Point(c), &lo, &hi);
          Grow(result->close_[o].Point(c), &lo, &hi);
        }
      }
    }
    RTCGeometry instance = rtcNewGeometry(device.get(), RTC_GEOMETRY_TYPE_INSTANCE);
    rtcSetGeometryInstancedScene(instance, part.scene);
    if (moves) {
      rtcSetGeometryTimeStepCount(instance, 2);
      rtcSetGeometryTransform(instance, 0, RTC_FORMAT_FLOAT3X4_ROW_MAJOR,
                              result->open_[o].m.data());
      rtcSetGeometryTransform(instance, 1, RTC_FORMAT_FLOAT3X4_ROW_MAJOR,
                              result->close_[o].m.data());
    } else {
      rtcSetGeometryTimeStepCount(instance, 1);
      rtcSetGeometryTransform(instance, 0, RTC_FORMAT_FLOAT3X4_ROW_MAJOR, xf.m.data());
    }
    rtcCommitGeometry(instance);
    rtcAttachGeometry(result->scene_, instance);
    rtcReleaseGeometry(instance);
  }
  rtcCommitScene(result->scene_);
  RN_RETURN_IF_ERROR(device.TakeError());
  if (lo.x <= hi.x) {
    result->extent_ = std::max(1e-3f, Length(hi - lo));
  }
  return result;
}

namespace {

void SetRay(const Vec3& origin, const Vec3& dir, float t_max, float time, RTCRay* ray) {
  ray->org_x = origin.x;
  ray->org_y = origin.y;
  ray->org_z = origin.z;
  ray->dir_x = dir.x;
  ray->dir_y = dir.y;
  ray->dir_z = dir.z;
  ray->tnear = 0;
  ray->tfar = t_max;
  ray->time = time;
  ray->mask = 0xFFFFFFFFu;
  ray->id = 0;
  ray->flags = 0;
}

void SetRayHit(const Vec3& origin, const Vec3& dir, float t_max, float time, RTCRayHit* rh) {
  SetRay(origin, dir, t_max, time, &rh->ray);
  rh->hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh->hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
}

// Whether Embree found a hit (with a top level of instances, a hit carries its instance).
bool IsHit(const RTCHit& h, bool direct) {
  return h.geomID != RTC_INVALID_GEOMETRY_ID && (direct || h.instID[0] != RTC_INVALID_GEOMETRY_ID);
}

// Scratch of the batch queries, one per thread (kept between batches: no allocation per call).
thread_local std::vector<RTCRayHit> batch_rays;

}  // namespace

bool EmbreeScene::Intersect(
    const Vec3& origin, const Vec3& dir, float t_max, SurfaceHit* hit, float time) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRayHit rh;
  SetRayHit(origin, dir, t_max, time, &rh);
  rtcIntersect1(scene_, &context, &rh);
  if (!IsHit(rh.hit, direct_)) {
    return false;
  }
  FillHit(rh.hit.instID[0], rh.hit.geomID, rh.hit.primID, rh.hit.u, rh.hit.v, rh.ray.tfar, time,
          hit);
  return true;
}

void EmbreeScene::IntersectBatch(std::span<const RayQuery> rays,
                                 bool coherent,
                                 std::span<SurfaceHit> hits,
                                 std::span<uint8_t> found) const {
  if (rays.empty()) {
    return;
  }
  std::vector<RTCRayHit>& rh = batch_rays;
  if (rh.size() < rays.size()) {
    rh.resize(rays.size());  // grown once, never shrunk: growing zeroes
  }
  for (size_t k = 0; k < rays.size(); ++k) {
    SetRayHit(rays[k].origin, rays[k].dir, rays[k].t_max, rays[k].time, &rh[k]);
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags =
      coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
  rtcIntersect1M(scene_, &context, rh.data(), static_cast<unsigned>(rays.size()),
                 sizeof(RTCRayHit));
  for (size_t k = 0; k < rays.size(); ++k) {
    const RTCHit& h = rh[k].hit;
    found[k] = IsHit(h, direct_);
    if (found[k]) {
      FillHit(h.instID[0], h.geomID, h.primID, h.u, h.v, rh[k].ray.tfar, rays[k].time, &hits[k]);
    }
  }
}

void EmbreeScene::OccludedBatch(std::span<const RayQuery> rays, std::span<uint8_t> occluded) const {
  if (rays.empty()) {
    return;
  }
  std::vector<RTCRayHit>& rh = batch_rays;  // only the rays are used
  if (rh.size() < rays.size()) {
    rh.resize(rays.size());  // grown once, never shrunk: growing zeroes
  }
  for (size_t k = 0; k < rays.size(); ++k) {
    SetRay(rays[k].origin, rays[k].dir, rays[k].t_max, rays[k].time, &rh[k].ray);
  }
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
  rtcOccluded1M(scene_, &context, &rh[0].ray, static_cast<unsigned>(rays.size()),
                sizeof(RTCRayHit));
  for (size_t k = 0; k < rays.size(); ++k) {
    occluded[k] = rh[k].ray.tfar < 0;
  }
}

void EmbreeScene::FillHit(unsigned instance,
                          unsigned geometry,
                          unsigned primitive,
                          float b1,
                          float b2,
                          float t,
                          float time,
                          SurfaceHit* hit) const {
  const SceneGeometry::Part& part = geometry_->parts_[direct_ ? 0 : instance];
  const SceneGeometry::Shape& g = part.shapes[geometry];
  const auto& tri = g.triangles[primitive];
  const float b0 = 1 - b1 - b2;
  const Vec3& p0 = g.positions[tri[0]];
  const Vec3& p1 = g.positions[tri[1]];
  const Vec3& p2 = g.positions[tri[2]];
  Vec3 p = p0 * b0 + p1 * b1 + p2 * b2;
  Vec3 e1 = p1 - p0, e2 = p2 - p0;  // edges, to world space below
  Vec3 ns(0);
  if (!g.normals.empty()) {
    ns = g.normals[tri[0]] * b0 + g.normals[tri[1]] * b1 + g.normals[tri[2]] * b2;
  }
  // The unit geometric normal and twice the triangle's world-space area.
  Vec3 ng;
  float world_area2 = 0;
  if (part.object < 0) {
    const SceneGeometry::Shape::Face& face = g.faces[primitive];
    ng = face.normal;
    world_area2 = face.area2;
  } else {
    // Object space to world space at this frame; normals by the inverse transpose, and the
    // geometric normal flipped by a mirroring transform as the winding is.
    const auto o = static_cast<size_t>(part.object);
    Transform xf = transforms_[o];
    Transform inv = inverses_[o];
    if (motion_) {
      // The transform Embree traced with: the linear blend of shutter open and close.
      for (size_t k = 0; k < 12; ++k) {
        xf.m[k] = (1 - time) * open_[o].m[k] + time * close_[o].m[k];
      }
      inv = xf.Inverse();
    }
    auto normal = [&](const Vec3& n) {
      return Vec3(inv.m[0] * n.x + inv.m[4] * n.y + inv.m[8] * n.z,
                  inv.m[1] * n.x + inv.m[5] * n.y + inv.m[9] * n.z,
                  inv.m[2] * n.x + inv.m[6] * n.y + inv.m[10] * n.z);
    };
    p = xf.Point(p);
    ng = Normalize(normal(Cross(e1, e2)) * (mirrored_[o] ? -1.0f : 1.0f));
    e1 = xf.Vector(e1);
    e2 = xf.Vector(e2);
    world_area2 = Length(Cross(e1, e2));
    ns = normal(ns);
  }
  hit->t = t;
  hit->p = p;
  hit->ng = ng;
  hit->ns = hit->ng;
  if (!g.normals.empty()) {
    ns = Normalize(ns);
    if (IsFinite(ns) && Length(ns) > 0.5f) {
      hit->ns = Dot(ns, hit->ng) < 0 ? -ns : ns;
    }
  }
  hit->u = hit->v = 0;
  if (!g.uvs.empty()) {
    hit->u = g.uvs[tri[0]][0] * b0 + g.uvs[tri[1]][0] * b1 + g.uvs[tri[2]][0] * b2;
    hit->v = g.uvs[tri[0]][1] * b0 + g.uvs[tri[1]][1] * b1 + g.uvs[tri[2]][1] * b2;
    const auto& t0 = g.uvs[tri[0]];
    const auto& t1 = g.uvs[tri[1]];
    const auto& t2 = g.uvs[tri[2]];
    const float uv_area2 =
        std::abs((t1[0] - t0[0]) * (t2[1] - t0[1]) - (t2[0] - t0[0]) * (t1[1] - t0[1]));
    hit->uv_per_world = world_area2 > 0 ? std::sqrt(uv_area2 / world_area2) : 0;
    const float du1 = t1[0] - t0[0], dv1 = t1[1] - t0[1];
    const float du2 = t2[0] - t0[0], dv2 = t2[1] - t0[1];
    const float det = du1 * dv2 - du2 * dv1;
    if (std::abs(det) > 1e-20f) {
      hit->dpdu = (e1 * dv2 - e2 * dv1) / det;
      hit->dpdv = (e2 * du1 - e1 * du2) / det;
    } else {
      hit->dpdu = hit->dpdv = Vec3(0);
    }
  } else {
    hit->uv_per_world = 0;
    hit->dpdu = hit->dpdv = Vec3(0);
  }
  hit->object = g.object;
  hit->light = g.light;
  hit->time = time;
}

bool EmbreeScene::Occluded(const Vec3& origin, const Vec3& dir, float t_max, float time) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray;
  SetRay(origin, dir, t_max, time, &ray);
  rtcOccluded1(scene_, &context, &ray);
  return ray.tfar < 0;
}

}  // namespace rendernode::renderer
