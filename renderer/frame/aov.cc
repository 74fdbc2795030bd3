#include "renderer/frame/aov.h"

#include <limits>

#include "renderer/materials/surface_shading.h"

namespace rendernode::renderer {

AovTracer::AovTracer(const Scene& scene,
                     const EmbreeScene& geometry,
                     const CameraModel& camera,
                     int width,
                     int height,
                     int frame)
    : scene_(scene),
      geometry_(geometry),
      current_(camera),
      previous_(scene.camera, width, height, static_cast<float>(frame) - 1),
      time_(camera.FrameTime()),
      pixel_spread_(PixelSpreadAngle(scene.camera, height)) {
  const float f = static_cast<float>(frame);
  for (size_t i = 0; i < scene.objects.size(); ++i) {
    world_to_object_.push_back(geometry.object_transforms()[i].Inverse());
    previous_object_to_world_.push_back(scene.objects[i].TransformAt(f - 1));
  }
}

PrimaryHit AovTracer::TracePrimary(const Vec3& origin, const Vec3& dir) const {
  PrimaryHit primary;
  SurfaceHit hit;
  if (!geometry_.Intersect(origin, dir, std::numeric_limits<float>::infinity(), &hit, time_)) {
    return primary;
  }
  primary.hit = true;
  primary.depth = hit.t * Dot(dir, current_.pose().forward);
  primary.normal = hit.ns;
  primary.position = hit.p;
  if (hit.object >= 0) {
    const Object& object = scene_.objects[static_cast<size_t>(hit.object)];
    primary.object = hit.object;
    primary.object_id = object.id;
    primary.albedo = ShadeSurface(scene_, scene_.materials[static_cast<size_t>(object.material)],
                                  hit, dir, hit.t * pixel_spread_, nullptr)
                         .color;
  }
  return primary;
}

void AovTracer::TracePixel(int x, int y, FrameImages* images, WorkCounters* work) const {
  const size_t index =
      static_cast<size_t>(y) * static_cast<size_t>(images->width) + static_cast<size_t>(x);
  const float cx = static_cast<float>(x) + 0.5f;
  const float cy = static_cast<float>(y) + 0.5f;
  ++work->rays;
  const PrimaryHit primary = TracePrimary(current_.pose().position, current_.Direction(cx, cy));
  images->depth[index] = primary.hit ? primary.depth : std::numeric_limits<float>::infinity();
  images->normal[index] = primary.normal;
  images->albedo[index] = primary.albedo;
  images->object_id[index] = primary.object_id;
  images->velocity[index] = {0, 0};
  if (!primary.hit) {
    return;
  }
  Vec3 previous_point = primary.position;
  if (primary.object >= 0) {
    const auto o = static_cast<size_t>(primary.object);
    previous_point =
        previous_object_to_world_[o].Point(world_to_object_[o].Point(primary.position));
  }
  const auto before = previous_.Project(previous_point);
  if (before) {
    images->velocity[index] = {cx - (*before)[0], cy - (*before)[1]};
  }
}

}  // namespace rendernode::renderer
