// The camera: its keyframed description as a scene holds it (Camera), its pose at one instant
// (CameraPose), and the one model every part of the renderer asks for rays and projections
// (CameraModel): the techniques for camera rays, the AOVs for pixel-centre rays and motion
// vectors, the cost model and rasteriser for the GL view-projection of the same view.
//
// Image-plane conventions: (fx, fy) in pixels, x right, y down, (0, 0) the top-left corner of
// the frame. Lens quantities are in scene units, taken to be metres.
#ifndef RENDERNODE_RENDERER_CAMERA_CAMERA_H_
#define RENDERNODE_RENDERER_CAMERA_CAMERA_H_

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "renderer/core/math.h"
#include "renderer/core/transform.h"

namespace rendernode::renderer {

class Pcg32;
class RealisticLens;

struct CameraKey {
  float frame = 1;
  Vec3 position{0, 0, 0};
  Vec3 look_at{0, 0, 1};
  Vec3 up{0, 1, 0};
  float fov_y_degrees = 45;
};

// Camera pose at one instant, ready to generate rays.
struct CameraPose {
  Vec3 position;
  Vec3 forward, right, up;  // orthonormal; right = forward x up, so the image is not mirrored
  float tan_half_fov_y = 1;
};

// A pinhole, or a thin lens focused at `focus_distance`, or a realistic lens (a traced lens
// design; `position` is then the film's centre); a shutter open over part of the frame
// interval (motion blur); an exposure multiplier on the radiance (photographic exposure).
struct Camera {
  std::string guid;
  std::vector<CameraKey> keys;  // sorted by frame, at least one
  float aperture_radius = 0;    // 0: pinhole
  float focus_distance = 1;     // along the viewing direction
  // Shutter interval in frames relative to the rendered frame ([0, 0]: an instant). Each camera
  // sample takes a time uniformly in it; rigid motion and the camera move with the time.
  float shutter_open = 0;
  float shutter_close = 0;
  float exposure = 1;                         // radiance to pixel value
  std::shared_ptr<const RealisticLens> lens;  // set: rays are traced through this lens

  bool thin_lens() const { return aperture_radius > 0; }
  bool motion_blur() const { return shutter_close > shutter_open; }

  // Keyframes interpolated linearly; clamped outside the keyed range.
  CameraPose PoseAt(float frame) const;
};

// One camera sample's ray. `time` in [0, 1] over the shutter interval; `weight` scales the
// sample (realistic lenses: vignetting; 0 when the lens blocks the ray).
struct CameraRay {
  Vec3 origin;
  Vec3 dir;
  float time = 0;
  float weight = 1;
};

// The camera of one frame at one resolution. Immutable; borrows the Camera (which must outlive
// it); thread-safe.
class CameraModel {
 public:
  CameraModel(const Camera& camera, int width, int height, float frame);

  // The ray of one camera sample through film position (fx, fy): a time in the shutter
  // interval (motion blur), the pose at that time, and a point on the lens (thin lens: every
  // ray through the pixel's point on the focal plane). Draws random numbers only for the
  // features the camera has, so a pinhole without motion blur draws none.
  CameraRay Generate(float fx, float fy, Pcg32& rng) const;

  // The pinhole direction through (fx, fy) at the frame's own pose (the AOVs' rays).
  Vec3 Direction(float fx, float fy) const;
  // Where world point `q` lands on the film at the frame's pose; empty behind the camera.
  std::optional<std::array<float, 2>> Project(const Vec3& q) const;
  // The shutter time of the frame itself (the AOVs show the scene at the frame).
  float FrameTime() const;
  // The perspective view-projection of the frame's pose for a rasteriser.
  Mat4 ViewProjection(float near_plane, float far_plane) const;

  const CameraPose& pose() const { return pose_; }

 private:
  const Camera& camera_;
  CameraPose pose_;
  float frame_;
  float width_, height_, aspect_;
};

// The angle (radians) one pixel of an image `height` pixels tall subtends at the camera, by the
// first key's field of view: how fast a pixel's footprint grows along a path (texture filtering).
float PixelSpreadAngle(const Camera& camera, int height);

// Perspective view-projection of a pinhole pose (column-major, OpenGL clip space).
Mat4 ViewProjection(const Vec3& position,
                    const Vec3& forward,
                    const Vec3& up,
                    float tan_half_fov_y,
                    float aspect,
                    float near_plane,
                    float far_plane);

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CAMERA_CAMERA_H_
