#include "renderer/camera/realistic_lens.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <absl/strings/str_cat.h>

#include "common/json_text.h"
#include "renderer/core/optics.h"
#include "renderer/core/sampling.h"

namespace rendernode::renderer {
namespace {

constexpr int kPupilBins = 32;  // RealisticLens::kBins
constexpr int kPupilGrid = 96;

// Ray-sphere intersection for a lens surface of curvature `radius` centred on the axis at
// `z_center`; the hit a ray travelling along d meets first on the side of the surface the lens
// uses. Returns false on a miss. `n` faces against d.
bool IntersectSurface(
    float radius, float z_center, const Vec3& o, const Vec3& d, float* t, Vec3* n) {
  const Vec3 oc(o.x, o.y, o.z - z_center);
  const float a = Dot(d, d);
  const float b = 2 * Dot(d, oc);
  const float c = Dot(oc, oc) - radius * radius;
  const float disc = b * b - 4 * a * c;
  if (disc < 0) {
    return false;
  }
  const float root = std::sqrt(disc);
  const float q = b < 0 ? -0.5f * (b - root) : -0.5f * (b + root);
  float t0 = q / a, t1 = c / q;
  if (t0 > t1) {
    std::swap(t0, t1);
  }
  // Travelling toward the film (-z) a surface convex toward the scene (radius > 0) is met at
  // its near side; every other combination at its far side.
  const bool closer = (d.z < 0) != (radius < 0);
  *t = closer ? t0 : t1;
  if (!(*t > 0)) {
    return false;
  }
  Vec3 normal = Normalize(oc + d * *t);
  if (Dot(normal, d) > 0) {
    normal = -normal;
  }
  *n = normal;
  return true;
}

// Refraction from the medium of index eta_i into eta_t; false on total internal reflection.
bool RefractThrough(const Vec3& d, const Vec3& n, float eta_i, float eta_t, Vec3* out) {
  float etap;
  Vec3 wt;
  if (!Refract(-d, n, eta_t / eta_i, &etap, &wt)) {
    return false;
  }
  *out = Normalize(wt);
  return true;
}

float Medium(const LensElement& e) {
  return e.ior == 0 ? 1.0f : e.ior;
}

}  // namespace

absl::StatusOr<std::vector<LensElement>> RealisticLens::Parse(const std::string& text,
                                                              const std::string& file) {
  std::vector<LensElement> elements;
  std::istringstream lines(text);
  std::string line;
  int number = 0;
  while (std::getline(lines, line)) {
    ++number;
    if (const size_t hash = line.find('#'); hash != std::string::npos) {
      line.resize(hash);
    }
    if (line.find_first_not_of(" \t\r") == std::string::npos) {
      continue;
    }
    std::istringstream fields(line);
    LensElement e;
    std::string rest;
    if (!(fields >> e.radius >> e.thickness >> e.ior >> e.aperture_diameter) || (fields >> rest)) {
      return absl::InvalidArgumentError(absl::StrCat(
          file, ": line ", number, ": expected \"radius thickness ior aperture\" (mm), got \"",
          Snippet(line), "\""));
    }
    if (!std::isfinite(e.radius) || !(e.thickness >= 0) || !(e.ior == 0 || e.ior >= 1) ||
        !(e.aperture_diameter > 0) || e.thickness > 1e4f || e.ior > 4) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": line ", number,
                       ": thickness must be >= 0, ior 0 (air) or in [1, 4], aperture > 0, got \"",
                       Snippet(line), "\""));
    }
    if (e.radius != 0 && std::abs(e.radius) < e.aperture_diameter / 2) {
      return absl::InvalidArgumentError(absl::StrCat(file, ": line ", number,
                                                     ": the aperture is wider than the surface's "
                                                     "sphere (|radius| < aperture / 2)"));
    }
    elements.push_back(e);
  }
  if (elements.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": a lens needs at least two elements"));
  }
  if (std::none_of(elements.begin(), elements.end(),
                   [](const LensElement& e) { return e.radius == 0; })) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": no aperture stop (an element with radius 0)"));
  }
  return elements;
}

float RealisticLens::front_z() const {
  float z = 0;
  for (const LensElement& e : elements_) {
    z += e.thickness;
  }
  return z;
}

float RealisticLens::fov_y_degrees() const {
  return 2 * std::atan(sensor_height_ / (2 * focal_length_)) * 180 / kPi;
}

// The ray meets interface `e` whose vertex is at z: stops there, or refracts from eta_from into
// eta_to; false if it misses the surface, falls outside its aperture or reflects totally.
bool RealisticLens::PassInterface(
    const LensElement& e, float z, float eta_from, float eta_to, Ray* r) {
  float t = 0;
  Vec3 n;
  if (e.radius == 0) {
    if (r->d.z == 0) {
      return false;
    }
    t = (z - r->o.z) / r->d.z;
    if (!(t > 0)) {
      return false;
    }
  } else if (!IntersectSurface(e.radius, z - e.radius, r->o, r->d, &t, &n)) {
    return false;
  }
  const Vec3 p = r->o + r->d * t;
  const float half = e.aperture_diameter / 2;
  if (p.x * p.x + p.y * p.y > half * half) {
    return false;
  }
  r->o = p;
  return e.radius == 0 || RefractThrough(r->d, n, eta_from, eta_to, &r->d);
}

bool RealisticLens::TraceFromFilm(const Ray& in, Ray* out) const {
  // From the film (z = 0) through the elements back to front, toward +z.
  if (in.d.z <= 0) {
    return false;
  }
  Ray r = in;
  float z = 0;
  for (size_t k = elements_.size(); k-- > 0;) {
    z += elements_[k].thickness;
    const float eta_to = k > 0 ? Medium(elements_[k - 1]) : 1.0f;
    if (!PassInterface(elements_[k], z, Medium(elements_[k]), eta_to, &r)) {
      return false;
    }
  }
  *out = r;
  return true;
}

bool RealisticLens::TraceFromScene(const Ray& in, Ray* out) const {
  // From the scene through the elements front to back, toward -z.
  if (in.d.z >= 0) {
    return false;
  }
  Ray r = in;
  float z = front_z();
  for (size_t k = 0; k < elements_.size(); ++k) {
    const float eta_from = k > 0 ? Medium(elements_[k - 1]) : 1.0f;
    if (!PassInterface(elements_[k], z, eta_from, Medium(elements_[k]), &r)) {
      return false;
    }
    z -= elements_[k].thickness;
  }
  *out = r;
  return true;
}

bool RealisticLens::ThickLens(std::array<float, 2>* pz, std::array<float, 2>* fz) const {
  // Rays parallel to the axis at a small height, from each side; where they cross the axis is
  // the focal point, where they reach their entry height the principal plane.
  const float x = 0.001f * sensor_height_;
  auto cardinal = [&](const Ray& in, const Ray& out, float* p, float* f) {
    if (std::abs(out.d.x) < 1e-12f) {
      return false;
    }
    const float tf = -out.o.x / out.d.x;
    *f = out.o.z + out.d.z * tf;
    const float tp = (in.o.x - out.o.x) / out.d.x;
    *p = out.o.z + out.d.z * tp;
    return true;
  };
  Ray scene{{x, 0, front_z() + 1}, {0, 0, -1}}, film_side;
  if (!TraceFromScene(scene, &film_side) || !cardinal(scene, film_side, &(*pz)[0], &(*fz)[0])) {
    return false;
  }
  Ray film{{x, 0, rear_z() - 1}, {0, 0, 1}}, scene_side;
  return TraceFromFilm(film, &scene_side) && cardinal(film, scene_side, &(*pz)[1], &(*fz)[1]);
}

absl::StatusOr<std::shared_ptr<const RealisticLens>> RealisticLens::Create(
    const std::vector<LensElement>& elements_mm,
    float aperture_diameter_mm,
    float focus_distance,
    float sensor_height) {
  auto lens = std::shared_ptr<RealisticLens>(new RealisticLens());
  lens->sensor_height_ = sensor_height;
  for (LensElement e : elements_mm) {
    if (e.radius == 0) {
      if (aperture_diameter_mm > e.aperture_diameter) {
        return absl::InvalidArgumentError(
            absl::StrCat("the aperture diameter ", aperture_diameter_mm,
                         " mm is wider than the design's stop (", e.aperture_diameter, " mm)"));
      }
      e.aperture_diameter = aperture_diameter_mm;
    }
    e.radius *= 0.001f;
    e.thickness *= 0.001f;
    e.aperture_diameter *= 0.001f;
    lens->elements_.push_back(e);
  }
  std::array<float, 2> pz, fz;
  if (!lens->ThickLens(&pz, &fz)) {
    return absl::InvalidArgumentError("rays parallel to the axis do not pass the lens");
  }
  // Thick-lens focusing (pbrt's FocusThickLens, in these coordinates: z toward the scene).
  const float p0 = -pz[0], f0 = -fz[0], p1 = -pz[1];
  const float f = f0 - p0;
  const float z = -focus_distance;
  const float c = (p1 - z - p0) * (p1 - z - 4 * f - p0);
  if (!(f > 0) || !(c > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("the lens cannot focus at ", focus_distance,
                                                   " m (effective focal length ", f * 1000,
                                                   " mm)"));
  }
  const float delta = 0.5f * (p1 - z + p0 - std::sqrt(c));
  lens->elements_.back().thickness += delta;
  if (!(lens->elements_.back().thickness > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("focusing at ", focus_distance, " m puts the film inside the lens"));
  }
  lens->focal_length_ = f;
  lens->ComputeExitPupil();
  if (lens->pupil_[0].Area() <= 0) {
    return absl::InvalidArgumentError("no ray from the centre of the film passes the lens");
  }
  // The mean cos^4 x pass of samples of the film centre's pupil bounds, so that weights
  // average to 1 there (a uniform sky renders as 1 at the centre of the image).
  Pcg32 rng(1, 2);
  double sum = 0;
  constexpr int kSamples = 16384;
  for (int i = 0; i < kSamples; ++i) {
    const Vec3 toward = Normalize(lens->pupil_[0].Sample(rng.Next2D(), lens->rear_z()));
    Ray out;
    if (lens->TraceFromFilm({Vec3(0), toward}, &out)) {
      sum += std::pow(toward.z, 4.0f);
    }
  }
  lens->center_pass_ = static_cast<float>(std::max(sum, 1.0) / kSamples);
  return std::shared_ptr<const RealisticLens>(lens);
}

void RealisticLens::ComputeExitPupil() {
  // For film points at radius r along +x, the box of rear-plane points whose rays pass, from a
  // grid over the rear element (pbrt's exit-pupil bounds), grown by one grid cell.
  pupil_max_radius_ = 0.5f * sensor_height_ * std::sqrt(1.0f + 3.0f * 3.0f);  // aspect <= 3
  const float r_rear = rear_radius();
  const float cell = 2 * r_rear / kPupilGrid;
  for (int b = 0; b < kPupilBins; ++b) {
    const float r0 = pupil_max_radius_ * static_cast<float>(b) / kPupilBins;
    const float r1 = pupil_max_radius_ * static_cast<float>(b + 1) / kPupilBins;
    Box box;
    for (int i = 0; i < kPupilGrid; ++i) {
      for (int j = 0; j < kPupilGrid; ++j) {
        const float px = -r_rear + (static_cast<float>(i) + 0.5f) * cell;
        const float py = -r_rear + (static_cast<float>(j) + 0.5f) * cell;
        if (px * px + py * py > r_rear * r_rear) {
          continue;
        }
        const float fx =
            r0 + (r1 - r0) * static_cast<float>((i * 7 + j * 13) % kPupilGrid) / kPupilGrid;
        const Vec3 film(fx, 0, 0);
        Ray out;
        if (TraceFromFilm({film, Normalize(Vec3(px, py, rear_z()) - film)}, &out)) {
          box.Add(px, py);
        }
      }
    }
    if (box.lo[0] <= box.hi[0]) {
      box.lo = {box.lo[0] - cell, box.lo[1] - cell};
      box.hi = {box.hi[0] + cell, box.hi[1] + cell};
    }
    pupil_[static_cast<size_t>(b)] = box;
  }
}

bool RealisticLens::GenerateRay(
    float x, float y, std::array<float, 2> u, Vec3* origin, Vec3* dir, float* weight) const {
  const float r = std::sqrt(x * x + y * y);
  const auto bin =
      static_cast<size_t>(std::min<float>(kPupilBins - 1, r / pupil_max_radius_ * kPupilBins));
  const Box& box = pupil_[bin];
  if (!(box.Area() > 0)) {
    return false;
  }
  // The bounds were found along +x: turn the sample to the film point's direction.
  const Vec3 p = box.Sample(u, rear_z());
  const float c = r > 0 ? x / r : 1, s = r > 0 ? y / r : 0;
  const Vec3 rear(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
  const Vec3 film(x, y, 0);
  const Vec3 toward = Normalize(rear - film);
  Ray out;
  if (!TraceFromFilm({film, toward}, &out)) {
    return false;
  }
  const float c2 = toward.z * toward.z;
  *origin = out.o;
  *dir = Normalize(out.d);
  // cos^4 falloff times the sampled area, relative to the film centre's.
  *weight = c2 * c2 * (box.Area() / pupil_[0].Area()) / center_pass_;
  return true;
}

}  // namespace rendernode::renderer
