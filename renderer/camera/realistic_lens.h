// A realistic camera lens (Kolb, Mitchell and Hanrahan 1995, as in pbrt's RealisticCamera):
// rays from a point on the film are traced through the spherical elements and the aperture stop
// of a lens description, so depth of field, vignetting, distortion and aberrations are those of
// the real design. The film is focused on a distance with the thick-lens approximation.
//
// Lens coordinates: the optical axis is +z toward the scene, the film plane is z = 0, x right
// and y up as the camera's. Lengths in metres (descriptions are in millimetres).
#ifndef RENDERNODE_RENDERER_CAMERA_REALISTIC_LENS_H_
#define RENDERNODE_RENDERER_CAMERA_REALISTIC_LENS_H_

#include <algorithm>
#include <array>
#include <memory>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "renderer/core/math.h"

namespace rendernode::renderer {

// One interface, listed from the front (scene side) to the back (film side), as in patents and
// pbrt's .dat files: curvature radius (0: the aperture stop), thickness (distance to the next
// interface toward the film), index of refraction of the medium behind it (0 or 1: air) and
// aperture diameter.
struct LensElement {
  float radius = 0;
  float thickness = 0;
  float ior = 1;
  float aperture_diameter = 0;
};

class RealisticLens {
 public:
  // Parses a lens description: one element per line, "radius thickness ior aperture" in mm,
  // '#' comments. Errors name `file` and the line.
  static absl::StatusOr<std::vector<LensElement>> Parse(const std::string& text,
                                                        const std::string& file);

  // Elements in millimetres; the stop's diameter is set to `aperture_diameter_mm` (at most the
  // design's); the film is moved to focus at `focus_distance` metres from the film.
  // `sensor_height` (metres) sets the field of view. INVALID_ARGUMENT if the lens does not
  // form an image (focus not reachable, no stop, rays cannot pass).
  static absl::StatusOr<std::shared_ptr<const RealisticLens>> Create(
      const std::vector<LensElement>& elements_mm,
      float aperture_diameter_mm,
      float focus_distance,
      float sensor_height);

  // The ray from film point (x, y) (metres, lens coordinates) through the rear element point
  // chosen by u, leaving the front element: origin and unit direction in lens coordinates and
  // the sample's weight (cos^4 of the film angle, normalised so that the centre of the film
  // gets 1); false if the lens blocks it.
  bool GenerateRay(
      float x, float y, std::array<float, 2> u, Vec3* origin, Vec3* dir, float* weight) const;

  float focal_length() const { return focal_length_; }  // effective, from the thick lens
  float film_distance() const { return elements_.back().thickness; }  // film to rear element
  float front_z() const;  // the front element's vertex, from the film
  float sensor_height() const { return sensor_height_; }
  // Vertical field of view the film sees through the lens (for previews and cost estimates).
  float fov_y_degrees() const;

 private:
  RealisticLens() = default;
  struct Ray {
    Vec3 o, d;
  };
  static bool PassInterface(const LensElement& e, float z, float eta_from, float eta_to, Ray* r);
  bool TraceFromFilm(const Ray& in, Ray* out) const;
  bool TraceFromScene(const Ray& in, Ray* out) const;
  // Principal plane and focal point z of the lens seen from the scene side ([0]) and the film
  // side ([1]).
  bool ThickLens(std::array<float, 2>* pz, std::array<float, 2>* fz) const;
  float rear_z() const { return elements_.back().thickness; }
  // A box in the rear element's plane.
  struct Box {
    std::array<float, 2> lo{1e30f, 1e30f}, hi{-1e30f, -1e30f};
    void Add(float x, float y) {
      lo = {std::min(lo[0], x), std::min(lo[1], y)};
      hi = {std::max(hi[0], x), std::max(hi[1], y)};
    }
    float Area() const {
      return hi[0] > lo[0] && hi[1] > lo[1] ? (hi[0] - lo[0]) * (hi[1] - lo[1]) : 0;
    }
    Vec3 Sample(std::array<float, 2> u, float z) const {
      return {lo[0] + (hi[0] - lo[0]) * u[0], lo[1] + (hi[1] - lo[1]) * u[1], z};
    }
  };
  void ComputeExitPupil();
  float rear_radius() const { return elements_.back().aperture_diameter / 2; }

  std::vector<LensElement> elements_;  // metres
  float sensor_height_ = 0.024f;
  float focal_length_ = 0;
  float center_pass_ = 1;  // mean cos^4 x pass over the centre's pupil box: the normaliser
  static constexpr int kBins = 32;
  std::array<Box, kBins> pupil_;  // exit-pupil bounds by film radius
  float pupil_max_radius_ = 0;
};

}  // namespace rendernode::renderer

#endif  // RENDERNODE_RENDERER_CAMERA_REALISTIC_LENS_H_
