#include "renderer/frame/frame_session.h"

#include "common/status_macros.h"

namespace rendernode::renderer {

FrameSession::FrameSession(bool reuse_geometry,
                           bool async_rebuild,
                           std::string cache_dir,
                           RasterDeviceFactory raster_device)
    : reuse_geometry_(reuse_geometry),
      async_rebuild_(async_rebuild),
      device_(std::make_unique<EmbreeDevice>()),
      technique_states_(std::move(cache_dir), std::move(raster_device)) {}

FrameSession::~FrameSession() = default;

absl::StatusOr<std::shared_ptr<SceneGeometry>> FrameSession::SharedFor(const Scene& scene,
                                                                       float frame,
                                                                       bool* built) {
  *built = true;
  if (!reuse_geometry_) {
    return SceneGeometry::Build(scene, *device_, frame);
  }
  std::lock_guard lock(geometry_mu_);
  *built = geometry_ == nullptr || !geometry_->Matches(scene);
  if (*built) {
    geometry_.reset();  // release the old scene's memory before building the new one
    RN_ASSIGN_OR_RETURN(geometry_, SceneGeometry::Build(scene, *device_));
  }
  return geometry_;
}

absl::StatusOr<FrameGeometry> FrameSession::GeometryAt(const Scene& scene, int frame) {
  const float f = static_cast<float>(frame);
  FrameGeometry g;
  RN_ASSIGN_OR_RETURN(g.shared, SharedFor(scene, f, &g.built));
  if (g.shared->deforms()) {
    // Deforming meshes are moved to this frame in place: no other frame may trace meanwhile.
    g.deform_lock = std::unique_lock<std::mutex>(deform_mu_);
    g.shared->set_async_rebuild(async_rebuild_);
    RN_ASSIGN_OR_RETURN(const bool rebuilt, g.shared->Deform(scene, f, *device_));
    g.swapped = rebuilt && g.shared->last_rebuild_async();
    g.refitted = !rebuilt && !g.built;
    g.built = g.built || rebuilt;
  }
  RN_ASSIGN_OR_RETURN(g.scene, EmbreeScene::Build(scene, f, *device_, g.shared));
  return g;
}

}  // namespace rendernode::renderer
