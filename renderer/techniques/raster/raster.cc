#include "renderer/techniques/raster/raster.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include <absl/strings/str_cat.h>
#include <tbb/parallel_for.h>

#include "common/status_macros.h"
#include "renderer/core/sampling.h"
#include "renderer/materials/surface_shading.h"
#include "renderer/shade/shade_material.h"
#include "renderer/techniques/direct_light.h"

namespace rendernode::renderer {
namespace {

constexpr float kInfinity = std::numeric_limits<float>::infinity();
constexpr size_t kMaxShadowCubes = 16;  // point emitters with a shadow cube, per frame

// clip = m (p, 1), m column-major; false behind the view.
bool ToTexel(const Mat4& m, const Vec3& p, int size, float* tx, float* ty) {
  const float x = m[0] * p.x + m[4] * p.y + m[8] * p.z + m[12];
  const float y = m[1] * p.x + m[5] * p.y + m[9] * p.z + m[13];
  const float w = m[3] * p.x + m[7] * p.y + m[11] * p.z + m[15];
  if (!(w > 0)) {
    return false;
  }
  *tx = (x / w + 1) * 0.5f * static_cast<float>(size);
  *ty = (1 - y / w) * 0.5f * static_cast<float>(size);  // rows top first, as drawn
  return true;
}

// An orthographic view along `forward` of the cube [-r, r]^2 x [0, depth] in front of `eye`.
Mat4 OrthoViewProjection(const Vec3& eye, const Vec3& forward, float r, float depth) {
  const Frame f = Frame::FromNormal(forward);
  const Vec3 right = f.s, up = f.t;
  Mat4 m{};
  m[0] = right.x / r;
  m[4] = right.y / r;
  m[8] = right.z / r;
  m[12] = -Dot(right, eye) / r;
  m[1] = up.x / r;
  m[5] = up.y / r;
  m[9] = up.z / r;
  m[13] = -Dot(up, eye) / r;
  // z from 0 (at the eye) to depth maps to -1..1.
  m[2] = 2 * forward.x / depth;
  m[6] = 2 * forward.y / depth;
  m[10] = 2 * forward.z / depth;
  m[14] = -2 * Dot(forward, eye) / depth - 1;
  m[15] = 1;
  return m;
}

int CubeFace(const Vec3& d) {
  const Vec3 a(std::abs(d.x), std::abs(d.y), std::abs(d.z));
  if (a.x >= a.y && a.x >= a.z) {
    return d.x > 0 ? 0 : 1;
  }
  if (a.y >= a.z) {
    return d.y > 0 ? 2 : 3;
  }
  return d.z > 0 ? 4 : 5;
}

}  // namespace

RasterTechnique::RasterTechnique(const FrameInputs& inputs, Indirect indirect)
    : inputs_(inputs),
      indirect_(indirect),
      path_(inputs),
      diagonal_(std::max(1e-6f, inputs.geometry.extent())) {}

absl::StatusOr<std::unique_ptr<RasterTechnique>> RasterTechnique::Create(const FrameInputs& inputs,
                                                                         Indirect indirect) {
  auto technique = std::unique_ptr<RasterTechnique>(new RasterTechnique(inputs, indirect));
  RN_RETURN_IF_ERROR(technique->Prepare());
  return technique;
}

absl::Status RasterTechnique::Prepare() {
  if (inputs_.states == nullptr || !inputs_.states->raster_device()) {
    return absl::UnavailableError(
        "the raster technique needs a rasteriser (OpenGL), which this program does not have; "
        "render on a node");
  }
  RN_ASSIGN_OR_RETURN(std::unique_ptr<RasterDevice> device, inputs_.states->raster_device()());
  const Scene& scene = inputs_.scene;
  const std::vector<Transform>& xf = inputs_.geometry.object_transforms();
  RasterMesh mesh;
  std::vector<Vec3> positions, normals;
  float far_plane = 0;
  const Vec3 eye = inputs_.camera.pose().position;
  for (size_t i = 0; i < scene.objects.size() && i < xf.size(); ++i) {
    const Object& o = scene.objects[i];
    o.DeformedMesh(static_cast<float>(inputs_.frame), &positions, &normals);
    for (const auto& t : o.mesh->triangles) {
      const Vec3 w[3] = {xf[i].Point(positions[t[0]]), xf[i].Point(positions[t[1]]),
                         xf[i].Point(positions[t[2]])};
      const Vec3 face = Normalize(Cross(w[1] - w[0], w[2] - w[0]));
      for (int k = 0; k < 3; ++k) {
        mesh.positions.push_back(w[k]);
        mesh.normals.push_back(normals.empty() ? face : Normalize(xf[i].Normal(normals[t[k]])));
        mesh.uvs.push_back(o.mesh->uvs.empty() ? std::array<float, 2>{0, 0} : o.mesh->uvs[t[k]]);
        far_plane = std::max(far_plane, Length(w[k] - eye));
      }
      mesh.objects.push_back(static_cast<uint32_t>(i + 1));
    }
  }
  RN_RETURN_IF_ERROR(device->Upload(mesh));
  far_plane = std::max(far_plane * 1.01f, 1e-3f);
  const RenderSettings& s = inputs_.settings;
  RN_ASSIGN_OR_RETURN(
      view_, device->Draw(inputs_.camera.ViewProjection(far_plane * 1e-5f, far_plane), s.width,
                          s.height, eye, inputs_.camera.pose().forward, true));
  RN_RETURN_IF_ERROR(DrawShadows(*device));
  if (inputs_.cancel != nullptr && inputs_.cancel->IsCancelled()) {
    return absl::OkStatus();  // the frame is discarded
  }
  std::vector<SurfaceShading> shading;
  RN_RETURN_IF_ERROR(ShadeMaterials(*device, &shading));
  device.reset();
  if (indirect_ == Indirect::kIrradianceCache) {
    cache_ = std::make_unique<IrradianceCacheTechnique>(inputs_);
  } else if (indirect_ == Indirect::kVpl) {
    vpls_ = std::make_unique<VplTechnique>(inputs_);
  }
  ambient_ = Vec3(s.raster_ambient);
  if (const Light* env = inputs_.lights.environment()) {
    // The environment's mean radiance, from a fixed stratified set of directions.
    constexpr int kSide = 32;
    Vec3 sum(0);
    for (int j = 0; j < kSide; ++j) {
      for (int k = 0; k < kSide; ++k) {
        sum += EnvironmentRadiance(*env,
                                   SampleUniformSphere({(static_cast<float>(j) + 0.5f) / kSide,
                                                        (static_cast<float>(k) + 0.5f) / kSide}));
      }
    }
    ambient_ += sum / static_cast<float>(kSide * kSide);
  }
  const size_t n = view_.object.size();
  radiance_.assign(n, Vec3(0));
  shadable_.assign(n, 0);
  tbb::parallel_for(size_t{0}, n, [&](size_t i) {
    if (view_.object[i] == 0 || (inputs_.cancel != nullptr && inputs_.cancel->IsCancelled())) {
      return;
    }
    Pcg32 rng = SequenceRng(s.seed ^ 0x7a57e7, inputs_.frame, i);
    radiance_[i] = ShadePixel(i, shading[i], rng);
  });
  return absl::OkStatus();
}

absl::Status RasterTechnique::DrawShadows(RasterDevice& device) {
  const Scene& scene = inputs_.scene;
  const RenderSettings& s = inputs_.settings;
  const int k = s.raster_area_samples;
  size_t cubes = 0;
  for (size_t i = 0; i < scene.lights.size(); ++i) {
    const Light& light = scene.lights[i];
    if (light.type == LightType::kPoint) {
      Emitter e;
      e.light = i;
      e.origin = light.position;
      emitters_.push_back(e);
      ++cubes;
    } else if (light.type == LightType::kQuad) {
      for (int a = 0; a < k; ++a) {
        for (int b = 0; b < k; ++b) {
          Emitter e;
          e.light = i;
          e.u = {(static_cast<float>(a) + 0.5f) / static_cast<float>(k),
                 (static_cast<float>(b) + 0.5f) / static_cast<float>(k)};
          e.share = 1.0f / static_cast<float>(k * k);
          e.origin = light.corner + light.edge_u * e.u[0] + light.edge_v * e.u[1];
          emitters_.push_back(e);
          ++cubes;
        }
      }
    } else if (light.type == LightType::kDirectional) {
      Emitter e;
      e.light = i;
      e.directional = true;
      e.axis = Normalize(light.direction);
      emitters_.push_back(e);
    }
  }
  if (cubes > kMaxShadowCubes) {
    return absl::InvalidArgumentError(absl::StrCat(
        scene.path, ": the raster technique shadows at most ", kMaxShadowCubes,
        " point emitters (point and spot lights, quad lights as raster_area_samples^2 each); "
        "this frame has ",
        cubes, ": render it with \"path\" or lower raster_area_samples"));
  }
  // The scene's bounding sphere, for the suns' maps.
  const BoundingSphere sphere = SceneBoundingSphere(scene, inputs_.geometry.object_transforms());
  const Vec3 centre = sphere.centre;
  const float radius = sphere.radius;
  const int size = s.raster_shadow_size;
  static const Vec3 kFaces[6] = {{1, 0, 0},  {-1, 0, 0}, {0, 1, 0},
                                 {0, -1, 0}, {0, 0, 1},  {0, 0, -1}};
  for (Emitter& e : emitters_) {
    if (inputs_.cancel != nullptr && inputs_.cancel->IsCancelled()) {
      return absl::OkStatus();
    }
    if (e.directional) {
      e.origin = centre - e.axis * (2 * radius);
      e.view_projection[0] = OrthoViewProjection(e.origin, e.axis, radius, 4 * radius);
      e.texel = 2 * radius / static_cast<float>(size);
      RN_ASSIGN_OR_RETURN(RasterSurfaces map,
                          device.Draw(e.view_projection[0], size, size, e.origin, e.axis, false));
      e.depth[0] = std::move(map.depth);
      continue;
    }
    const float far_plane = Length(e.origin - centre) + radius * 1.01f;
    for (int f = 0; f < 6; ++f) {
      const Vec3 up = std::abs(kFaces[f].y) > 0 ? Vec3(0, 0, 1) : Vec3(0, 1, 0);
      e.view_projection[static_cast<size_t>(f)] =
          ViewProjection(e.origin, kFaces[f], up, 1, 1, far_plane * 1e-5f, far_plane);
      RN_ASSIGN_OR_RETURN(RasterSurfaces map, device.Draw(e.view_projection[static_cast<size_t>(f)],
                                                          size, size, e.origin, Vec3(0), false));
      e.depth[static_cast<size_t>(f)] = std::move(map.depth);
    }
  }
  return absl::OkStatus();
}

absl::Status RasterTechnique::ShadeMaterials(RasterDevice& device,
                                             std::vector<SurfaceShading>* shading) const {
  const Scene& scene = inputs_.scene;
  const size_t n = view_.object.size();
  shading->assign(n, SurfaceShading{});
  const Vec3 eye = inputs_.camera.pose().position;
  const float spread = PixelSpreadAngle(scene.camera, inputs_.settings.height);
  // Shade trees that sample no texture run on the rasteriser, one draw per material.
  std::map<int, std::vector<size_t>> on_gpu;
  for (size_t i = 0; i < n; ++i) {
    if (view_.object[i] == 0) {
      continue;
    }
    const Object& o = scene.objects[view_.object[i] - 1];
    const Material& m = scene.materials[static_cast<size_t>(o.material)];
    if (m.shader != nullptr && m.shader->program().textures.empty()) {
      on_gpu[o.material].push_back(i);
      continue;
    }
    SurfaceHit hit;
    hit.p = view_.position[i];
    hit.ng = hit.ns = Normalize(view_.normal[i]);
    hit.u = view_.uv[i][0];
    hit.v = view_.uv[i][1];
    hit.object = static_cast<int>(view_.object[i] - 1);
    hit.t = Length(hit.p - eye);
    (*shading)[i] = ShadeSurface(scene, m, hit, Normalize(hit.p - eye), hit.t * spread, nullptr);
  }
  for (const auto& [material, pixels] : on_gpu) {
    const Material& m = scene.materials[static_cast<size_t>(material)];
    std::vector<ShadeInputs> points(pixels.size());
    for (size_t k = 0; k < pixels.size(); ++k) {
      const size_t i = pixels[k];
      ShadeInputs& in = points[k];
      in.u = view_.uv[i][0];
      in.v = view_.uv[i][1];
      in.position = view_.position[i];
      in.normal = Normalize(view_.normal[i]);
      in.view = Normalize(eye - in.position);
      in.object_id = static_cast<float>(scene.objects[view_.object[i] - 1].id);
      const Frame frame = Frame::FromNormal(in.normal);
      in.tangent = frame.ToWorld(Vec3(1, 0, 0));
      in.bitangent = frame.ToWorld(Vec3(0, 1, 0));
    }
    RN_ASSIGN_OR_RETURN(const std::vector<ShadeOutputs> outputs,
                        device.EvalMaterial(m.shader->program(), points));
    for (size_t k = 0; k < pixels.size(); ++k) {
      (*shading)[pixels[k]] = FromShadeOutputs(m, outputs[k]);
    }
  }
  return absl::OkStatus();
}

float RasterTechnique::Visibility(const Emitter& e, const Vec3& p, const Vec3& n) const {
  const int size = inputs_.settings.raster_shadow_size;
  const Vec3 d = p - e.origin;
  int face = 0;
  float depth = 0, texel = 0;
  if (e.directional) {
    depth = Dot(d, e.axis);
    texel = e.texel;
  } else {
    face = CubeFace(d);
    depth = Length(d);
    texel = 2 * depth / static_cast<float>(size);
  }
  const Vec3 to_light = e.directional ? -e.axis : -d / std::max(depth, 1e-20f);
  const float cos_l = std::abs(Dot(n, to_light));
  // Slope-scaled: a surface seen edge-on by the light spans more depth per texel.
  const float bias = 2 * texel / std::max(cos_l, 0.2f) + 1e-4f * diagonal_;
  float tx = 0, ty = 0;
  if (!ToTexel(e.view_projection[static_cast<size_t>(face)], p, size, &tx, &ty)) {
    return 1;
  }
  const std::vector<float>& map = e.depth[static_cast<size_t>(face)];
  const int cx = static_cast<int>(std::floor(tx)), cy = static_cast<int>(std::floor(ty));
  int lit = 0;
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const int x = std::clamp(cx + dx, 0, size - 1), y = std::clamp(cy + dy, 0, size - 1);
      lit += map[static_cast<size_t>(y) * static_cast<size_t>(size) + static_cast<size_t>(x)] >=
             depth - bias;
    }
  }
  return static_cast<float>(lit) / 9;
}

Vec3 RasterTechnique::ShadePixel(size_t i, const SurfaceShading& shading, Pcg32& rng) {
  const Scene& scene = inputs_.scene;
  const Object& o = scene.objects[view_.object[i] - 1];
  const Material& material = scene.materials[static_cast<size_t>(o.material)];
  if (IsTransmissive(material, shading)) {
    return Vec3(0);  // path traced instead
  }
  const Vec3 eye = inputs_.camera.pose().position;
  SurfaceHit hit;
  hit.p = view_.position[i];
  hit.ng = hit.ns = Normalize(view_.normal[i]);
  hit.object = static_cast<int>(view_.object[i] - 1);
  hit.time = inputs_.camera.FrameTime();
  const Vec3 dir = Normalize(hit.p - eye);
  Vec3 radiance(0);
  if (Dot(hit.ng, dir) < 0) {
    radiance += shading.emission + material.emission;
  }
  OrientForShading(material, shading, dir, &hit);
  const Frame frame = Frame::FromNormal(hit.ns);
  const Vec3 wo = frame.ToLocal(-dir);
  const AnyBsdf any_bsdf = MakeBsdf(material, shading);
  const Bsdf& bsdf = any_bsdf.get();
  for (const Emitter& e : emitters_) {
    const auto ls = SampleLight(scene.lights[e.light], hit.p, e.u);
    if (!ls || Dot(ls->wi, hit.ng) <= 0 || !(ls->pdf > 0)) {
      continue;
    }
    const Vec3 wi = frame.ToLocal(ls->wi);
    const Vec3 f = bsdf.Eval(wo, wi) * std::abs(wi.z);
    if (IsBlack(f) || IsBlack(ls->radiance)) {
      continue;
    }
    radiance += f * ls->radiance * (e.share * Visibility(e, hit.p, hit.ng) / ls->pdf);
  }
  radiance += shading.color * ambient_;
  if (cache_ != nullptr && shading.metallic <= 0) {
    if (const std::optional<Vec3> e = cache_->IrradianceAt(hit.p, hit.ns)) {
      radiance += shading.color * (*e / kPi);
    }
  } else if (vpls_ != nullptr) {
    WorkCounters work;
    radiance += vpls_->IndirectAt(hit, dir, any_bsdf, false, rng, &work);
  }
  shadable_[i] = 1;
  return radiance;
}

Vec3 RasterTechnique::Li(const CameraRay& ray, Pcg32& rng, WorkCounters* work) const {
  SurfaceHit hit;
  ++work->rays;
  if (!inputs_.geometry.Intersect(ray.origin, ray.dir, kInfinity, &hit, ray.time)) {
    ++work->misses;
    const Light* env = inputs_.lights.environment();
    return env != nullptr ? EnvironmentRadiance(*env, ray.dir) : Vec3(0);
  }
  if (hit.light >= 0) {
    return inputs_.lights.QuadEmission(static_cast<size_t>(hit.light), ray.dir);
  }
  // The shaded pixel centre the hit projects to, or a neighbour showing the same object.
  if (const auto film = inputs_.camera.Project(hit.p)) {
    const int w = view_.width, h = view_.height;
    const int cx = static_cast<int>(std::floor((*film)[0]));
    const int cy = static_cast<int>(std::floor((*film)[1]));
    const uint32_t object = static_cast<uint32_t>(hit.object + 1);
    for (const auto& [dx, dy] :
         {std::pair{0, 0}, {1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {-1, -1}, {1, -1}, {-1, 1}}) {
      const int x = cx + dx, y = cy + dy;
      if (x < 0 || y < 0 || x >= w || y >= h) {
        continue;
      }
      const size_t i = static_cast<size_t>(y) * static_cast<size_t>(w) + static_cast<size_t>(x);
      if (view_.object[i] == object && shadable_[i]) {
        return radiance_[i];
      }
    }
  }
  ++traced_;
  return path_.Li(ray, rng, work);
}

void RasterTechnique::ReportCounters(std::vector<std::pair<std::string, double>>* counters) const {
  counters->emplace_back("raster.shadow_emitters", static_cast<double>(emitters_.size()));
  counters->emplace_back("raster.path_traced_samples", static_cast<double>(traced_.load()));
  if (cache_ != nullptr) {
    cache_->ReportCounters(counters);
  }
}

std::vector<TechniqueInfo> RasterInfos() {
  std::vector<TechniqueInfo> infos;
  const std::pair<const char*, RasterTechnique::Indirect> kinds[] = {
      {"raster", RasterTechnique::Indirect::kAmbient},
      {"raster+irradiance_cache", RasterTechnique::Indirect::kIrradianceCache},
      {"raster+vpl", RasterTechnique::Indirect::kVpl}};
  for (const auto& [name, indirect] : kinds) {
    TechniqueInfo info;
    info.name = name;
    info.summary =
        indirect == RasterTechnique::Indirect::kAmbient
            ? "rasterised deferred shading with shadow maps, ambient indirect light (biased)"
            : absl::StrCat("rasterised deferred shading with shadow maps, indirect light from ",
                           indirect == RasterTechnique::Indirect::kVpl ? "virtual point lights"
                                                                       : "the irradiance cache",
                           " (biased)");
    info.unbiased = false;
    info.relative_cost = indirect == RasterTechnique::Indirect::kAmbient ? 5 : 25;
    info.create =
        [kind = indirect](const FrameInputs& inputs) -> absl::StatusOr<std::unique_ptr<Technique>> {
      RN_ASSIGN_OR_RETURN(std::unique_ptr<RasterTechnique> t,
                          RasterTechnique::Create(inputs, kind));
      return std::unique_ptr<Technique>(std::move(t));
    };
    info.cannot_render = [](const Material& m) -> std::string {
      if (m.shader == nullptr && m.type == MaterialType::kDielectric) {
        return "glass refracts the light behind it, which a rasteriser does not see; render it "
               "with \"path\"";
      }
      return "";
    };
    info.memory = [](const Scene& scene, const RenderSettings& s) -> int64_t {
      int64_t triangles = 0;
      for (const Object& o : scene.objects) {
        triangles += static_cast<int64_t>(o.mesh->triangles.size());
      }
      const int64_t pixels = static_cast<int64_t>(s.width) * s.height;
      const int64_t map = static_cast<int64_t>(s.raster_shadow_size) * s.raster_shadow_size;
      // Triangle soup twice (ours and the driver's), the G-buffer and shading per pixel, and
      // the shadow cubes at their most.
      return triangles * 3 * 2 * 36 + pixels * (16 * 4 + 64) +
             static_cast<int64_t>(kMaxShadowCubes) * 6 * map * 4 * 2;
    };
    infos.push_back(std::move(info));
  }
  return infos;
}

}  // namespace rendernode::renderer
