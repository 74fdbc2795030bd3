#include "renderer/io/scene_loader.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <tuple>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_join.h>
#include <nlohmann/json.hpp>

#include "common/json_text.h"
#include "common/status_macros.h"
#include "renderer/camera/realistic_lens.h"
#include "renderer/core/content_hash.h"
#include "renderer/io/gltf_import.h"
#include "renderer/io/material_loader.h"
#include "renderer/io/spectrum_file.h"
#include "renderer/lights/environment_map.h"
#include "renderer/scene/primitives.h"
#include "renderer/shade/shade_tree.h"

namespace rendernode::renderer {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

std::string Show(const json& value) {
  return ShowJson(value);
}

// A JSON object being read: remembers which keys were consumed so that unknown keys can be
// reported, and prefixes every error with the file and the field path.
class ObjectReader {
 public:
  ObjectReader(const json& value, std::string file, std::string where)
      : value_(value), file_(std::move(file)), where_(std::move(where)) {}

  absl::Status CheckIsObject() const {
    if (!value_.is_object()) {
      return Error(where_, absl::StrCat("expected an object, got ", Show(value_)));
    }
    return absl::OkStatus();
  }

  bool Has(const std::string& key) {
    used_.insert(key);
    return value_.contains(key);
  }
  const json& Get(const std::string& key) {
    used_.insert(key);
    return value_.at(key);
  }
  std::string Field(const std::string& key) const {
    return where_.empty() ? key : absl::StrCat(where_, ".", key);
  }
  const std::string& file() const { return file_; }

  absl::Status Error(const std::string& field, const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(file_, ": ", field, ": ", what));
  }

  absl::StatusOr<std::string> String(const std::string& key, std::optional<std::string> def) {
    if (!Has(key)) {
      return Missing(key, def);
    }
    const json& v = Get(key);
    if (!v.is_string()) {
      return Error(Field(key), absl::StrCat("expected a string, got ", Show(v)));
    }
    return v.get<std::string>();
  }

  // A technique name ("path", "raster+vpl", ...): lower-case letters, digits, '_' and '+'. Whether
  // the renderer knows it is checked when a frame is planned (the loader does not know them).
  absl::StatusOr<std::string> Technique(const std::string& key, std::string def) {
    RN_ASSIGN_OR_RETURN(std::string name, String(key, def));
    const bool well_formed =
        !name.empty() && name.size() <= 32 && std::all_of(name.begin(), name.end(), [](char c) {
          return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '+';
        });
    if (!well_formed) {
      return Error(Field(key), absl::StrCat("\"", name.substr(0, 64),
                                            "\" is not a technique name (lower-case letters, "
                                            "digits, '_' and '+', at most 32)"));
    }
    return name;
  }

  absl::StatusOr<double> Number(const std::string& key,
                                std::optional<double> def,
                                double lo,
                                double hi) {
    if (!Has(key)) {
      return Missing(key, def);
    }
    const json& v = Get(key);
    if (!v.is_number()) {
      return Error(Field(key), absl::StrCat("expected a number, got ", Show(v)));
    }
    const double d = v.get<double>();
    if (!(d >= lo && d <= hi)) {
      return Error(Field(key), absl::StrCat("value ", Show(v), " is outside [", lo, ", ", hi, "]"));
    }
    return d;
  }

  absl::StatusOr<int64_t> Integer(const std::string& key,
                                  std::optional<int64_t> def,
                                  int64_t lo,
                                  int64_t hi) {
    if (!Has(key)) {
      return Missing(key, def);
    }
    const json& v = Get(key);
    if (!v.is_number_integer()) {
      return Error(Field(key), absl::StrCat("expected an integer, got ", Show(v)));
    }
    const int64_t i = v.get<int64_t>();
    if (i < lo || i > hi) {
      return Error(Field(key), absl::StrCat("value ", i, " is outside [", lo, ", ", hi, "]"));
    }
    return i;
  }

  // An array of `components` (2 or 3) numbers; a 2-array fills x and y, z = 0.
  absl::StatusOr<Vec3> Vector(const std::string& key,
                              std::optional<Vec3> def,
                              double lo,
                              double hi,
                              size_t components = 3) {
    if (!Has(key)) {
      return Missing(key, def);
    }
    const json& v = Get(key);
    if (!v.is_array() || v.size() != components ||
        !std::all_of(v.begin(), v.end(), [](const json& e) { return e.is_number(); })) {
      return Error(Field(key),
                   absl::StrCat("expected an array of ", components, " numbers, got ", Show(v)));
    }
    for (const json& e : v) {
      const double d = e.get<double>();
      if (!(d >= lo && d <= hi)) {
        return Error(Field(key),
                     absl::StrCat("component ", Show(e), " is outside [", lo, ", ", hi, "]"));
      }
    }
    return Vec3(v[0].get<float>(), v[1].get<float>(), components > 2 ? v[2].get<float>() : 0.0f);
  }

  // Every key not consumed is an error naming it.
  absl::Status CheckNoUnknownKeys() const {
    for (const auto& [key, unused] : value_.items()) {
      if (!used_.contains(key)) {
        return Error(Field(key), "unknown key");
      }
    }
    return absl::OkStatus();
  }

 private:
  template <typename T>
  absl::StatusOr<T> Missing(const std::string& key, const std::optional<T>& def) const {
    if (def.has_value()) {
      return *def;
    }
    return Error(Field(key), "required field is missing");
  }

  const json& value_;
  std::string file_;
  std::string where_;
  std::set<std::string> used_;
};

constexpr double kHuge = 1e9;

class SceneParser {
 public:
  SceneParser(std::string path,
              std::string base_dir,
              std::string text_hash,
              ResourceManager& resources,
              const FileGate& gate)
      : path_(std::move(path)),
        base_dir_(std::move(base_dir)),
        text_hash_(std::move(text_hash)),
        resources_(resources),
        gate_(gate) {}

  absl::StatusOr<Scene> Parse(const json& root) {
    ObjectReader top(root, path_, "");
    RN_RETURN_IF_ERROR(top.CheckIsObject());
    scene_.path = path_;
    RN_ASSIGN_OR_RETURN(scene_.name, top.String("name", fs::path(path_).stem().string()));
    RN_ASSIGN_OR_RETURN(const int64_t version, top.Integer("version", 1, 1, 1));
    (void)version;
    scene_.guid = NameGuid(absl::StrCat("scene:", path_));
    if (top.Has("render")) {
      RN_RETURN_IF_ERROR(ParseRender(top.Get("render")));
    }
    if (!top.Has("camera")) {
      return top.Error("camera", "required field is missing");
    }
    RN_RETURN_IF_ERROR(ParseCamera(top.Get("camera")));
    if (top.Has("shader_blocks")) {
      RN_RETURN_IF_ERROR(ParseShaderBlocks(top.Get("shader_blocks")));
    }
    RN_RETURN_IF_ERROR(ParseArray(top, "materials", true, &SceneParser::ParseMaterial));
    RN_RETURN_IF_ERROR(ParseArray(top, "objects", false, &SceneParser::ParseObject));
    RN_RETURN_IF_ERROR(ParseArray(top, "lights", false, &SceneParser::ParseLight));
    RN_RETURN_IF_ERROR(AddMeshLights(top));
    if (top.Has("fog")) {
      RN_RETURN_IF_ERROR(ParseFog(top.Get("fog")));
    }
    RN_RETURN_IF_ERROR(top.CheckNoUnknownKeys());
    if (scene_.objects.empty() && scene_.lights.empty()) {
      return top.Error("objects", "the scene has neither objects nor lights");
    }
    RN_RETURN_IF_ERROR(ComputeContentHash());
    return std::move(scene_);
  }

 private:
  using ElementParser = absl::Status (SceneParser::*)(const json&, const std::string&);

  absl::Status ParseArray(ObjectReader& top,
                          const std::string& key,
                          bool required,
                          ElementParser parse) {
    if (!top.Has(key)) {
      return required ? top.Error(key, "required field is missing") : absl::OkStatus();
    }
    const json& array = top.Get(key);
    if (!array.is_array()) {
      return top.Error(key, absl::StrCat("expected an array, got ", Show(array)));
    }
    for (size_t i = 0; i < array.size(); ++i) {
      RN_RETURN_IF_ERROR((this->*parse)(array[i], absl::StrCat(key, "[", i, "]")));
    }
    return absl::OkStatus();
  }

  // {"sigma_a": [r, g, b], "sigma_s": [r, g, b], "g": 0}: coefficients per scene unit, for
  // the fog or an object's interior (`where` names it).
  absl::StatusOr<Medium> ParseMedium(const json& value, const std::string& where) {
    ObjectReader r(value, path_, where);
    RN_RETURN_IF_ERROR(r.CheckIsObject());
    Medium m;
    RN_ASSIGN_OR_RETURN(m.sigma_a, r.Vector("sigma_a", Vec3(0), 0, 1e6));
    RN_ASSIGN_OR_RETURN(m.sigma_s, r.Vector("sigma_s", Vec3(0), 0, 1e6));
    RN_ASSIGN_OR_RETURN(const double g, r.Number("g", 0.0, -0.99, 0.99));
    m.g = static_cast<float>(g);
    if (MaxComponent(m.sigma_t()) <= 0) {
      return r.Error(where, "sigma_a and sigma_s are all zero: no medium (leave the key out)");
    }
    RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
    return m;
  }

  absl::Status ParseFog(const json& value) {
    RN_ASSIGN_OR_RETURN(scene_.fog, ParseMedium(value, "fog"));
    return absl::OkStatus();
  }

  absl::Status ParseRender(const json& value) {
    ObjectReader r(value, path_, "render");
    RN_RETURN_IF_ERROR(r.CheckIsObject());
    RenderSettings& s = scene_.settings;
    if (r.Has("resolution")) {
      const json& res = r.Get("resolution");
      if (!res.is_array() || res.size() != 2 || !res[0].is_number_integer() ||
          !res[1].is_number_integer() || res[0].get<int64_t>() < 1 || res[1].get<int64_t>() < 1 ||
          res[0].get<int64_t>() > 65536 || res[1].get<int64_t>() > 65536) {
        return r.Error("render.resolution",
                       absl::StrCat("expected [width, height] in pixels, got ", Show(res)));
      }
      s.width = res[0].get<int>();
      s.height = res[1].get<int>();
    }
    RN_ASSIGN_OR_RETURN(s.samples_per_pixel, r.Integer("spp", s.samples_per_pixel, 1, 1 << 20));
    RN_ASSIGN_OR_RETURN(s.max_depth, r.Integer("max_depth", s.max_depth, 1, 1024));
    RN_ASSIGN_OR_RETURN(const double noise_threshold,
                        r.Number("noise_threshold", s.noise_threshold, 0.0, 1.0));
    s.noise_threshold = static_cast<float>(noise_threshold);
    RN_ASSIGN_OR_RETURN(s.min_spp, r.Integer("min_spp", s.min_spp, 0, 1 << 20));
    RN_ASSIGN_OR_RETURN(s.rr_start_depth, r.Integer("rr_start_depth", s.rr_start_depth, 1, 1024));
    RN_ASSIGN_OR_RETURN(const double rr_survival_scale,
                        r.Number("rr_survival_scale", s.rr_survival_scale, 0.25, 16.0));
    s.rr_survival_scale = static_cast<float>(rr_survival_scale);
    RN_ASSIGN_OR_RETURN(const int64_t seed, r.Integer("seed", 0, 0, INT64_MAX));
    s.seed = static_cast<uint64_t>(seed);
    RN_ASSIGN_OR_RETURN(s.tile_size, r.Integer("tile_size", s.tile_size, 4, 1024));
    RN_ASSIGN_OR_RETURN(s.technique, r.Technique("technique", s.technique));
    RN_ASSIGN_OR_RETURN(const double blend_pixels,
                        r.Number("blend_zone_pixels", s.blend_zone_pixels, 0.0, 256.0));
    s.blend_zone_pixels = static_cast<float>(blend_pixels);
    RN_ASSIGN_OR_RETURN(const double blend_alpha,
                        r.Number("blend_alpha", s.blend_alpha, 0.01, 0.99));
    s.blend_alpha = static_cast<float>(blend_alpha);
    RN_ASSIGN_OR_RETURN(s.vpl_paths, r.Integer("vpl_paths", s.vpl_paths, 1, 1 << 16));
    RN_ASSIGN_OR_RETURN(s.vpl_sets, r.Integer("vpl_sets", s.vpl_sets, 1, 64));
    RN_ASSIGN_OR_RETURN(const double vpl_clamp, r.Number("vpl_clamp", s.vpl_clamp, 1e-4, 1.0));
    s.vpl_clamp = static_cast<float>(vpl_clamp);
    RN_ASSIGN_OR_RETURN(s.ic_samples, r.Integer("ic_samples", s.ic_samples, 16, 16384));
    RN_ASSIGN_OR_RETURN(const double ic_accuracy,
                        r.Number("ic_accuracy", s.ic_accuracy, 0.01, 4.0));
    RN_ASSIGN_OR_RETURN(const double ic_min, r.Number("ic_min_pixels", s.ic_min_pixels, 0.5, 64));
    RN_ASSIGN_OR_RETURN(const double ic_max, r.Number("ic_max_pixels", s.ic_max_pixels, 1, 256));
    if (ic_max < ic_min) {
      return r.Error("render.ic_max_pixels", "must not be below ic_min_pixels");
    }
    s.ic_accuracy = static_cast<float>(ic_accuracy);
    s.ic_min_pixels = static_cast<float>(ic_min);
    s.ic_max_pixels = static_cast<float>(ic_max);
    RN_ASSIGN_OR_RETURN(const double ic_motion,
                        r.Number("ic_motion_tolerance", s.ic_motion_tolerance, 0.0, 1.0));
    s.ic_motion_tolerance = static_cast<float>(ic_motion);
    RN_ASSIGN_OR_RETURN(s.raster_shadow_size,
                        r.Integer("raster_shadow_size", s.raster_shadow_size, 16, 4096));
    RN_ASSIGN_OR_RETURN(s.raster_area_samples,
                        r.Integer("raster_area_samples", s.raster_area_samples, 1, 4));
    RN_ASSIGN_OR_RETURN(const double ambient,
                        r.Number("raster_ambient", s.raster_ambient, 0.0, 1e6));
    s.raster_ambient = static_cast<float>(ambient);
    RN_ASSIGN_OR_RETURN(const std::string filter, r.String("filter", "box"));
    if (filter == "box") {
      s.filter = PixelFilter::kBox;
    } else if (filter == "gaussian") {
      s.filter = PixelFilter::kGaussian;
    } else {
      return r.Error("render.filter",
                     absl::StrCat("unknown filter \"", filter, "\" (expected box or gaussian)"));
    }
    if (r.Has("frames")) {
      frames_given_ = true;
      const json& f = r.Get("frames");
      if (!f.is_array() || f.size() != 2 || !f[0].is_number_integer() ||
          !f[1].is_number_integer() || f[0].get<int64_t>() > f[1].get<int64_t>() ||
          f[0].get<int64_t>() < -1000000 || f[1].get<int64_t>() > 1000000) {
        return r.Error("render.frames",
                       absl::StrCat("expected [first, last] with first <= last, got ", Show(f)));
      }
      s.frame_start = f[0].get<int>();
      s.frame_end = f[1].get<int>();
    }
    return r.CheckNoUnknownKeys();
  }

  absl::Status ParseCameraKey(ObjectReader& r, const CameraKey& base, CameraKey* key) {
    RN_ASSIGN_OR_RETURN(key->position, r.Vector("position", base.position, -kHuge, kHuge));
    RN_ASSIGN_OR_RETURN(key->look_at, r.Vector("look_at", base.look_at, -kHuge, kHuge));
    RN_ASSIGN_OR_RETURN(key->up, r.Vector("up", base.up, -kHuge, kHuge));
    RN_ASSIGN_OR_RETURN(key->fov_y_degrees, r.Number("fov_y", base.fov_y_degrees, 0.01, 179.0));
    if (Length(key->look_at - key->position) == 0) {
      return r.Error(r.Field("look_at"), "look_at equals position");
    }
    if (Length(Cross(key->look_at - key->position, key->up)) == 0) {
      return r.Error(r.Field("up"), "up is parallel to the viewing direction");
    }
    return absl::OkStatus();
  }

  // {"gltf": file, "camera": name or index}: a camera of a glTF file (animated with it), or a
  // view framing the file's meshes if it has none.
  absl::Status ParseGltfCamera(ObjectReader& r) {
    RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "gltf"));
    GltfImportOptions options;
    options.name = "camera";
    options.guid_prefix = scene_.guid;
    options.cameras_only = true;
    options.lights = false;
    RN_ASSIGN_OR_RETURN(const double fps, r.Number("fps", 24.0, 1e-3, 1000.0));
    options.fps = static_cast<float>(fps);
    options.frame_offset = static_cast<float>(scene_.settings.frame_start);
    options.resolve = [this](const std::string& p) { return ResolveFile(p); };
    options.gate = gate_;
    absl::StatusOr<GltfImport> g = ImportGltf(file, options, resources_);
    if (g.ok() && g->cameras.empty()) {
      options.cameras_only = false;  // to frame the meshes
      g = ImportGltf(file, options, resources_);
    }
    if (!g.ok()) {
      return absl::Status(g.status().code(),
                          absl::StrCat(path_, ": ", r.Field("gltf"), ": ", g.status().message()));
    }
    Camera& camera = scene_.camera;
    camera.guid = NameGuid(absl::StrCat(scene_.guid, ":camera"));
    if (g->cameras.empty()) {
      // Frame the bounds: a 40 degree view from the front, a little above.
      const Vec3 center = (g->bounds_lo + g->bounds_hi) * 0.5f;
      const float radius = std::max(1e-3f, Length(g->bounds_hi - g->bounds_lo) * 0.5f);
      CameraKey key;
      key.fov_y_degrees = 40;
      key.look_at = center;
      key.position = center + Vec3(0, 0.35f * radius, 1.15f * radius / std::tan(20 * kPi / 180));
      camera.keys = {key};
      scene_.warnings.push_back(absl::StrCat(path_, ": camera: ", file,
                                             " has no camera; framing its meshes from the front"));
    } else {
      size_t pick = 0;
      if (r.Has("camera")) {
        const json& c = r.Get("camera");
        bool found = false;
        for (size_t i = 0; i < g->cameras.size(); ++i) {
          if ((c.is_string() && g->cameras[i].first == c.get<std::string>()) ||
              (c.is_number_integer() && c.get<int64_t>() == static_cast<int64_t>(i))) {
            pick = i;
            found = true;
          }
        }
        if (!found) {
          std::vector<std::string> names;
          for (const auto& [n, unused] : g->cameras) {
            names.push_back(n);
          }
          return r.Error(r.Field("camera"),
                         absl::StrCat("no camera ", Show(c), " in ", file, " (it has ",
                                      absl::StrJoin(names, ", "), ")"));
        }
      }
      camera.keys = g->cameras[pick].second;
    }
    return r.CheckNoUnknownKeys();
  }

  absl::Status ParseCamera(const json& value) {
    ObjectReader r(value, path_, "camera");
    RN_RETURN_IF_ERROR(r.CheckIsObject());
    if (r.Has("gltf")) {
      return ParseGltfCamera(r);
    }
    RN_ASSIGN_OR_RETURN(const std::string type, r.String("type", "pinhole"));
    if (type != "pinhole" && type != "thin_lens" && type != "realistic") {
      return r.Error("camera.type",
                     absl::StrCat("unknown camera type \"", type,
                                  "\" (expected \"pinhole\", \"thin_lens\" or \"realistic\")"));
    }
    Camera& camera = scene_.camera;
    camera.guid = NameGuid(absl::StrCat(scene_.guid, ":camera"));
    CameraKey base;
    RN_ASSIGN_OR_RETURN(base.position, r.Vector("position", std::nullopt, -kHuge, kHuge));
    RN_ASSIGN_OR_RETURN(base.look_at, r.Vector("look_at", std::nullopt, -kHuge, kHuge));
    RN_ASSIGN_OR_RETURN(base.up, r.Vector("up", Vec3(0, 1, 0), -kHuge, kHuge));
    double f_number = 0;
    if (type == "thin_lens") {
      // The field of view follows from the sensor and the focal length.
      if (r.Has("fov_y")) {
        return r.Error(r.Field("fov_y"),
                       "a thin_lens camera derives its field of view from sensor_mm and "
                       "focal_length_mm; remove fov_y");
      }
      RN_ASSIGN_OR_RETURN(const double focal_mm,
                          r.Number("focal_length_mm", std::nullopt, 1, 5000));
      RN_ASSIGN_OR_RETURN(f_number, r.Number("f_number", std::nullopt, 0.5, 128));
      RN_ASSIGN_OR_RETURN(const Vec3 sensor,
                          r.Vector("sensor_mm", Vec3(36, 24, 0), 0, 1000, /*components=*/2));
      if (sensor.y <= 0) {
        return r.Error(r.Field("sensor_mm"), "the sensor height must be positive");
      }
      base.fov_y_degrees =
          static_cast<float>(2 * std::atan(sensor.y / (2 * focal_mm)) * 180 / 3.14159265358979);
      camera.aperture_radius = static_cast<float>(focal_mm / 1000 / (2 * f_number));
      const double look_distance = Length(base.look_at - base.position);
      RN_ASSIGN_OR_RETURN(const double focus,
                          r.Number("focus_distance", look_distance, 1e-4, kHuge));
      camera.focus_distance = static_cast<float>(focus);
    } else if (type == "realistic") {
      RN_RETURN_IF_ERROR(ParseRealisticLens(r, base, &f_number));
      base.fov_y_degrees = camera.lens->fov_y_degrees();
    } else {
      RN_ASSIGN_OR_RETURN(base.fov_y_degrees, r.Number("fov_y", std::nullopt, 0.01, 179.0));
    }
    if (r.Has("shutter")) {
      RN_ASSIGN_OR_RETURN(const Vec3 shutter, r.Vector("shutter", std::nullopt, -1, 1, 2));
      if (shutter.y < shutter.x) {
        return r.Error(r.Field("shutter"), "the shutter closes before it opens");
      }
      camera.shutter_open = shutter.x;
      camera.shutter_close = shutter.y;
    }
    if (r.Has("exposure")) {
      ObjectReader e(r.Get("exposure"), path_, r.Field("exposure"));
      RN_RETURN_IF_ERROR(e.CheckIsObject());
      RN_ASSIGN_OR_RETURN(const double iso, e.Number("iso", 100, 1, 1e7));
      RN_ASSIGN_OR_RETURN(const double seconds,
                          e.Number("shutter_seconds", std::nullopt, 1e-7, 1e4));
      std::optional<double> lens_f;
      if (f_number > 0) {
        lens_f = f_number;
      }
      RN_ASSIGN_OR_RETURN(const double n, e.Number("f_number", lens_f, 0.5, 128));
      RN_RETURN_IF_ERROR(e.CheckNoUnknownKeys());
      // Saturation-based exposure (ISO 12232, q = 0.65, K = 78): L_max = 78 N^2 / (q S t).
      camera.exposure = static_cast<float>(0.65 * iso * seconds / (78 * n * n));
    }
    RN_RETURN_IF_ERROR(ParseCameraKey(r, base, &base));
    base.frame = static_cast<float>(scene_.settings.frame_start);
    if (!r.Has("keyframes")) {
      scene_.camera.keys = {base};
      return r.CheckNoUnknownKeys();
    }
    const json& keys = r.Get("keyframes");
    RN_RETURN_IF_ERROR(CheckKeyArray(r, keys, "camera.keyframes"));
    for (size_t i = 0; i < keys.size(); ++i) {
      ObjectReader k(keys[i], path_, absl::StrCat("camera.keyframes[", i, "]"));
      RN_RETURN_IF_ERROR(k.CheckIsObject());
      CameraKey key = base;
      RN_ASSIGN_OR_RETURN(key.frame, k.Number("frame", std::nullopt, -1e6, 1e6));
      RN_RETURN_IF_ERROR(ParseCameraKey(k, base, &key));
      RN_RETURN_IF_ERROR(k.CheckNoUnknownKeys());
      if (!scene_.camera.keys.empty() && key.frame <= scene_.camera.keys.back().frame) {
        return k.Error(k.Field("frame"), "keyframes must be in increasing frame order");
      }
      scene_.camera.keys.push_back(key);
    }
    return r.CheckNoUnknownKeys();
  }

  // A realistic camera: "lens" (a lens description file, mm), "aperture_diameter_mm" (the
  // stop; default the design's), "focus_distance" (metres from the film; default to look_at),
  // "sensor_mm" ([w, h], default [36, 24]).
  absl::Status ParseRealisticLens(ObjectReader& r, const CameraKey& base, double* f_number) {
    if (r.Has("fov_y")) {
      return r.Error(r.Field("fov_y"),
                     "a realistic camera's field of view follows from its lens and sensor_mm; "
                     "remove fov_y");
    }
    RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "lens"));
    absl::StatusOr<std::string> text = gate_.Read(file);
    if (!text.ok()) {
      return absl::Status(text.status().code(), absl::StrCat(path_, ": ", r.Field("lens"), ": ",
                                                             text.status().message()));
    }
    absl::StatusOr<std::vector<LensElement>> elements = RealisticLens::Parse(*text, file);
    if (!elements.ok()) {
      return absl::Status(elements.status().code(), absl::StrCat(path_, ": ", r.Field("lens"), ": ",
                                                                 elements.status().message()));
    }
    double stop_mm = 0;
    for (const LensElement& e : *elements) {
      if (e.radius == 0) {
        stop_mm = e.aperture_diameter;
      }
    }
    RN_ASSIGN_OR_RETURN(const double aperture,
                        r.Number("aperture_diameter_mm", stop_mm, 0.01, stop_mm));
    RN_ASSIGN_OR_RETURN(const Vec3 sensor,
                        r.Vector("sensor_mm", Vec3(36, 24, 0), 0, 1000, /*components=*/2));
    if (sensor.y <= 0) {
      return r.Error(r.Field("sensor_mm"), "the sensor height must be positive");
    }
    RN_ASSIGN_OR_RETURN(
        const double focus,
        r.Number("focus_distance", Length(base.look_at - base.position), 1e-3, kHuge));
    absl::StatusOr<std::shared_ptr<const RealisticLens>> lens = RealisticLens::Create(
        *elements, static_cast<float>(aperture), static_cast<float>(focus), sensor.y / 1000);
    if (!lens.ok()) {
      return absl::Status(lens.status().code(), absl::StrCat(path_, ": ", r.Field("lens"), ": ",
                                                             file, ": ", lens.status().message()));
    }
    scene_.camera.lens = *lens;
    scene_.camera.focus_distance = static_cast<float>(focus);
    *f_number = (*lens)->focal_length() * 1000 / aperture;
    return absl::OkStatus();
  }

  absl::Status CheckKeyArray(const ObjectReader& r, const json& keys, const std::string& field) {
    if (!keys.is_array() || keys.empty()) {
      return r.Error(field, absl::StrCat("expected a non-empty array, got ", Show(keys)));
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::string> ResolveAsset(ObjectReader& r, const std::string& key) {
    RN_ASSIGN_OR_RETURN(const std::string rel, r.String(key, std::nullopt));
    absl::StatusOr<std::string> file = ResolveFile(rel);
    if (!file.ok()) {
      return absl::Status(file.status().code(),
                          absl::StrCat(path_, ": ", r.Field(key), ": ", file.status().message()));
    }
    return file;
  }

  // An asset path relative to the scene, checked and recorded for the content hash; errors
  // without the field (the caller names it).
  absl::StatusOr<std::string> ResolveFile(const std::string& rel) {
    const fs::path p = fs::path(rel).is_absolute() ? fs::path(rel) : fs::path(base_dir_) / rel;
    RN_RETURN_IF_ERROR(gate_.Allow(p.string()));
    if (!fs::is_regular_file(p)) {
      return absl::NotFoundError(absl::StrCat("asset file not found: ", p.string()));
    }
    assets_.push_back(p.string());
    return p.string();
  }

  class TextureResolver final : public ShadeTextureResolver {
   public:
    explicit TextureResolver(SceneParser& parser) : parser_(parser) {}
    absl::StatusOr<std::string> Resolve(const std::string& file) override {
      return parser_.ResolveFile(file);
    }

   private:
    SceneParser& parser_;
  };

  // "shader_blocks": [{"name": ..., "inputs": {name: type}, "nodes": [...], "outputs": {...}}]
  absl::Status ParseShaderBlocks(const json& value) {
    if (!value.is_array()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path_, ": shader_blocks: expected an array, got ", Show(value)));
    }
    for (size_t i = 0; i < value.size(); ++i) {
      const json& b = value[i];
      const std::string where = absl::StrCat("shader_blocks[", i, "]");
      if (!b.is_object() || !b.contains("name") || !b["name"].is_string()) {
        return absl::InvalidArgumentError(
            absl::StrCat(path_, ": ", where, ".name: required: the block's name"));
      }
      const std::string name = b["name"].get<std::string>();
      if (shader_blocks_.contains(name)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path_, ": ", where, ".name: duplicate shader block \"", name, "\""));
      }
      shader_blocks_[name] = &b;
    }
    return absl::OkStatus();
  }

  // A material driven by a shade tree: compiled, its textures loaded, its backend chosen.
  absl::Status ParseGraphMaterial(ObjectReader& r, Material* m) {
    const json& graph = r.Get("graph");
    const std::string where = r.Field("graph");
    ShadeBackend backend = ShadeBackend::kBytecode;
    if (graph.is_object() && graph.contains("backend")) {
      const json& b = graph["backend"];
      if (b == "native") {
        backend = ShadeBackend::kNative;
      } else if (b != "bytecode") {
        return r.Error(absl::StrCat(where, ".backend"),
                       absl::StrCat("expected \"bytecode\" or \"native\", got ", Show(b)));
      }
    }
    TextureResolver resolver(*this);
    ShadeCompileOptions options;
    options.file = path_;
    options.where = where;
    options.blocks = &shader_blocks_;
    options.textures = &resolver;
    RN_ASSIGN_OR_RETURN(ShadeCompileResult compiled, CompileShadeGraph(graph, options));
    for (std::string& w : compiled.warnings) {
      scene_.warnings.push_back(std::move(w));
    }
    std::string warning;
    RN_RETURN_IF_ERROR(AttachShadeTree(std::move(compiled.program), backend, resources_,
                                       absl::StrCat(path_, ": ", where), m, &warning, gate_));
    if (!warning.empty()) {
      scene_.warnings.push_back(absl::StrCat(path_, ": ", where, ": ", warning));
    }
    return absl::OkStatus();
  }

  // Emission: [r, g, b] in the working space, or {"blackbody": K | "spectrum": "file.csv" |
  // "d65": true, "luminance": Y} — the colour of the spectrum (luminance 1) times Y.
  absl::StatusOr<Vec3> Emission(ObjectReader& r, const std::string& key) {
    if (!r.Has(key) || r.Get(key).is_array()) {
      return r.Vector(key, std::nullopt, 0.0, kHuge);
    }
    ObjectReader e(r.Get(key), path_, r.Field(key));
    RN_RETURN_IF_ERROR(e.CheckIsObject());
    const int kinds =
        (e.Has("blackbody") ? 1 : 0) + (e.Has("spectrum") ? 1 : 0) + (e.Has("d65") ? 1 : 0);
    if (kinds != 1) {
      return r.Error(r.Field(key),
                     "give an [r, g, b] array or exactly one of blackbody, spectrum, d65");
    }
    RN_ASSIGN_OR_RETURN(const double luminance, e.Number("luminance", std::nullopt, 0.0, kHuge));
    Vec3 color;
    if (e.Has("blackbody")) {
      RN_ASSIGN_OR_RETURN(const double kelvin, e.Number("blackbody", std::nullopt, 500, 40000));
      color = BlackbodyRgb(kelvin);
    } else if (e.Has("spectrum")) {
      RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(e, "spectrum"));
      absl::StatusOr<SampledSpectrum> spectrum = ReadSpectrumCsv(file, gate_);
      if (!spectrum.ok()) {
        return absl::Status(
            spectrum.status().code(),
            absl::StrCat(path_, ": ", e.Field("spectrum"), ": ", spectrum.status().message()));
      }
      color = SpectrumToRgb([&](double nm) { return Evaluate(*spectrum, nm); });
    } else {
      const json& d65 = e.Get("d65");
      if (!d65.is_boolean() || !d65.get<bool>()) {
        return e.Error(e.Field("d65"), "expected true");
      }
      color = D65Rgb();
    }
    RN_RETURN_IF_ERROR(e.CheckNoUnknownKeys());
    return color * static_cast<float>(luminance);
  }

  absl::Status ParseMaterial(const json& value, const std::string& where) {
    ObjectReader r(value, path_, where);
    RN_RETURN_IF_ERROR(r.CheckIsObject());
    Material m;
    RN_ASSIGN_OR_RETURN(m.name, r.String("name", std::nullopt));
    if (material_index_.contains(m.name)) {
      return r.Error(r.Field("name"), absl::StrCat("duplicate material name \"", m.name, "\""));
    }
    m.guid = NameGuid(absl::StrCat(scene_.guid, ":material:", m.name));
    if (r.Has("graph")) {
      if (r.Has("type")) {
        return r.Error(r.Field("type"),
                       "a material has a type or a graph, not both (the graph drives the BSDF)");
      }
      RN_RETURN_IF_ERROR(ParseGraphMaterial(r, &m));
      RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
      material_index_[m.name] = static_cast<int>(scene_.materials.size());
      scene_.materials.push_back(std::move(m));
      return absl::OkStatus();
    }
    RN_ASSIGN_OR_RETURN(const std::string type, r.String("type", std::nullopt));
    if (type == "diffuse") {
      m.type = MaterialType::kDiffuse;
    } else if (type == "conductor") {
      m.type = MaterialType::kConductor;
    } else if (type == "dielectric") {
      m.type = MaterialType::kDielectric;
    } else if (type == "interface") {
      // Invisible: it only bounds the interior medium of the objects that use it.
      m.type = MaterialType::kInterface;
      m.base_color = Vec3(1);
      m.ior = 1;
      RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
      material_index_[m.name] = static_cast<int>(scene_.materials.size());
      scene_.materials.push_back(std::move(m));
      return absl::OkStatus();
    } else {
      return r.Error(r.Field("type"),
                     absl::StrCat("unknown material type \"", type,
                                  "\" (expected diffuse, conductor, dielectric or interface)"));
    }
    const Vec3 default_color = m.type == MaterialType::kDiffuse ? Vec3(0.8f) : Vec3(1.0f);
    RN_ASSIGN_OR_RETURN(m.base_color, r.Vector("base_color", default_color, 0.0, 1.0));
    if (r.Has("base_color_texture")) {
      RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "base_color_texture"));
      RN_ASSIGN_OR_RETURN(m.base_color_texture,
                          resources_.LoadMipTexture(file, TextureColorSpace::kAuto, gate_));
    }
    const double default_roughness = m.type == MaterialType::kConductor ? 0.3 : 0.0;
    RN_ASSIGN_OR_RETURN(m.roughness, r.Number("roughness", default_roughness, 0.0, 1.0));
    if (m.type == MaterialType::kDiffuse && r.Has("roughness")) {
      return r.Error(r.Field("roughness"), "diffuse materials have no roughness");
    }
    if (m.type == MaterialType::kDielectric) {
      RN_ASSIGN_OR_RETURN(m.ior, r.Number("ior", 1.5, 1.0001, 4.0));
    }
    if (r.Has("emission")) {
      RN_ASSIGN_OR_RETURN(m.emission, Emission(r, "emission"));
    }
    RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
    material_index_[m.name] = static_cast<int>(scene_.materials.size());
    scene_.materials.push_back(std::move(m));
    return absl::OkStatus();
  }

  absl::Status ParseRigidKey(ObjectReader& r, const RigidKey& base, RigidKey* key) {
    RN_ASSIGN_OR_RETURN(key->translate, r.Vector("translate", base.translate, -kHuge, kHuge));
    RN_ASSIGN_OR_RETURN(key->scale, r.Vector("scale", base.scale, 1e-6, kHuge));
    if (r.Has("rotate")) {
      ObjectReader rot(r.Get("rotate"), path_, r.Field("rotate"));
      RN_RETURN_IF_ERROR(rot.CheckIsObject());
      RN_ASSIGN_OR_RETURN(const Vec3 axis, rot.Vector("axis", std::nullopt, -kHuge, kHuge));
      RN_ASSIGN_OR_RETURN(const double degrees, rot.Number("degrees", std::nullopt, -1e6, 1e6));
      if (Length(axis) == 0) {
        return rot.Error(rot.Field("axis"), "rotation axis is zero");
      }
      RN_RETURN_IF_ERROR(rot.CheckNoUnknownKeys());
      key->rotate = Quat::FromAxisAngle(axis, static_cast<float>(degrees) * kPi / 180.0f);
    } else {
      key->rotate = base.rotate;
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::shared_ptr<const Mesh>> ParseGeometry(ObjectReader& r) {
    const bool has_mesh = r.Has("mesh");
    const bool has_primitive = r.Has("primitive");
    if (has_mesh == has_primitive) {
      return r.Error(r.Field("mesh"), "an object needs exactly one of \"mesh\" or \"primitive\"");
    }
    if (has_mesh) {
      RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "mesh"));
      RN_ASSIGN_OR_RETURN(const std::shared_ptr<const ObjFile> obj,
                          resources_.LoadObj(file, gate_));
      if (!r.Has("shape")) {
        return obj->shapes.size() == 1 ? obj->shapes.front().second : obj->Merged();
      }
      RN_ASSIGN_OR_RETURN(const std::string shape, r.String("shape", std::nullopt));
      std::shared_ptr<const Mesh> mesh = obj->Find(shape);
      if (mesh == nullptr) {
        std::vector<std::string> names;
        for (const auto& s : obj->shapes) {
          names.push_back(s.first);
        }
        return absl::NotFoundError(absl::StrCat(path_, ": ", r.Field("shape"), ": no shape \"",
                                                shape, "\" in ", file, " (it has ",
                                                absl::StrJoin(names, ", "), ")"));
      }
      return mesh;
    }
    ObjectReader p(r.Get("primitive"), path_, r.Field("primitive"));
    RN_RETURN_IF_ERROR(p.CheckIsObject());
    RN_ASSIGN_OR_RETURN(const std::string type, p.String("type", std::nullopt));
    std::shared_ptr<const Mesh> mesh;
    if (type == "sphere") {
      RN_ASSIGN_OR_RETURN(const double radius, p.Number("radius", 1.0, 1e-6, kHuge));
      RN_ASSIGN_OR_RETURN(const int64_t segments, p.Integer("segments", 64, 3, 4096));
      // Counted against the job's memory before it is built: 4096 segments are ~1 GB, and a
      // scene may hold many spheres. (Vertex: position, normal, uv; two triangles a quad.)
      RN_RETURN_IF_ERROR(gate_.Charge(segments * segments * (32 + 2 * 12),
                                      absl::StrCat(path_, ": ", p.Field("segments"))));
      mesh = MakeSphere(static_cast<float>(radius), static_cast<int>(segments));
    } else if (type == "plane") {
      RN_ASSIGN_OR_RETURN(const double size, p.Number("size", 1.0, 1e-6, kHuge));
      RN_ASSIGN_OR_RETURN(const double repeat, p.Number("uv_repeat", 1.0, 1e-6, 1e6));
      mesh = MakePlane(static_cast<float>(size), static_cast<float>(repeat));
    } else if (type == "box") {
      RN_ASSIGN_OR_RETURN(const double size, p.Number("size", 1.0, 1e-6, kHuge));
      mesh = MakeBox(static_cast<float>(size));
    } else {
      return p.Error(p.Field("type"), absl::StrCat("unknown primitive \"", type,
                                                   "\" (expected sphere, plane or box)"));
    }
    RN_RETURN_IF_ERROR(p.CheckNoUnknownKeys());
    return mesh;
  }

  // {"name", "gltf": file, "transform", "fps", "frame_offset", "lights"}: the meshes of a glTF
  // file (one object per primitive), its materials as shade trees and its punctual lights.
  absl::Status ParseGltfObject(ObjectReader& r, const std::string& name) {
    for (const char* key : {"material", "mesh", "primitive", "keyframes", "deform", "shape"}) {
      if (r.Has(key)) {
        return r.Error(r.Field(key), "not with gltf (the file brings its own; animate it there)");
      }
    }
    RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "gltf"));
    GltfImportOptions options;
    options.name = name;
    options.guid_prefix = scene_.guid;
    RigidKey place;
    if (r.Has("transform")) {
      ObjectReader t(r.Get("transform"), path_, r.Field("transform"));
      RN_RETURN_IF_ERROR(t.CheckIsObject());
      RN_RETURN_IF_ERROR(ParseRigidKey(t, place, &place));
      RN_RETURN_IF_ERROR(t.CheckNoUnknownKeys());
    }
    options.placement = Transform::FromTRS(place.translate, place.rotate, place.scale);
    RN_ASSIGN_OR_RETURN(const double fps, r.Number("fps", 24.0, 1e-3, 1000.0));
    RN_ASSIGN_OR_RETURN(const double offset,
                        r.Number("frame_offset", scene_.settings.frame_start, -1e6, 1e6));
    options.fps = static_cast<float>(fps);
    options.frame_offset = static_cast<float>(offset);
    if (r.Has("lights")) {
      const json& l = r.Get("lights");
      if (!l.is_boolean()) {
        return r.Error(r.Field("lights"), absl::StrCat("expected true or false, got ", Show(l)));
      }
      options.lights = l.get<bool>();
    }
    std::string technique;
    if (r.Has("technique")) {
      RN_ASSIGN_OR_RETURN(technique, r.Technique("technique", ""));
    }
    RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
    options.resolve = [this](const std::string& p) { return ResolveFile(p); };
    options.gate = gate_;
    absl::StatusOr<GltfImport> g = ImportGltf(file, options, resources_);
    if (!g.ok()) {
      return absl::Status(g.status().code(),
                          absl::StrCat(path_, ": ", r.Field("gltf"), ": ", g.status().message()));
    }
    const int first_material = static_cast<int>(scene_.materials.size());
    for (Material& m : g->materials) {
      if (material_index_.contains(m.name)) {
        return r.Error(r.Field("name"), absl::StrCat("the glTF material \"", m.name,
                                                     "\" clashes with a material of that name"));
      }
      material_index_[m.name] = static_cast<int>(scene_.materials.size());
      scene_.materials.push_back(std::move(m));
    }
    for (GltfImport::Part& part : g->parts) {
      Object o;
      o.name = part.name;
      o.guid = NameGuid(absl::StrCat(scene_.guid, ":object:", o.name, ":", scene_.objects.size()));
      o.id = static_cast<uint32_t>(scene_.objects.size() + 1);
      o.mesh = part.mesh;
      o.material = first_material + part.material;
      o.keys = std::move(part.keys);
      o.technique = technique;
      scene_.objects.push_back(std::move(o));
    }
    for (Light& l : g->lights) {
      scene_.lights.push_back(std::move(l));
    }
    for (std::string& w : g->warnings) {
      scene_.warnings.push_back(std::move(w));
    }
    if (!frames_given_ && g->last_frame > static_cast<float>(scene_.settings.frame_end)) {
      scene_.settings.frame_end = static_cast<int>(std::ceil(g->last_frame - 1e-3f));
    }
    return absl::OkStatus();
  }

  absl::Status ParseObject(const json& value, const std::string& where) {
    ObjectReader r(value, path_, where);
    RN_RETURN_IF_ERROR(r.CheckIsObject());
    Object o;
    RN_ASSIGN_OR_RETURN(o.name, r.String("name", std::nullopt));
    if (r.Has("gltf")) {
      return ParseGltfObject(r, o.name);
    }
    o.guid = NameGuid(absl::StrCat(scene_.guid, ":object:", o.name, ":", scene_.objects.size()));
    o.id = static_cast<uint32_t>(scene_.objects.size() + 1);
    // (name suffix, mesh, material) of every object this entry makes: one, or with an OBJ and
    // no "material", one per OBJ shape with the MTL material of its faces.
    std::vector<std::tuple<std::string, std::shared_ptr<const Mesh>, int>> parts;
    if (r.Has("material") || !r.Has("mesh") || r.Has("primitive")) {
      RN_ASSIGN_OR_RETURN(o.mesh, ParseGeometry(r));
      RN_ASSIGN_OR_RETURN(const std::string material, r.String("material", std::nullopt));
      const auto it = material_index_.find(material);
      if (it == material_index_.end()) {
        return r.Error(r.Field("material"), absl::StrCat("no material named \"", material, "\""));
      }
      parts.emplace_back("", o.mesh, it->second);
    } else {
      RN_ASSIGN_OR_RETURN(parts, MtlParts(r));
    }
    RigidKey base;
    if (r.Has("transform")) {
      ObjectReader t(r.Get("transform"), path_, r.Field("transform"));
      RN_RETURN_IF_ERROR(t.CheckIsObject());
      RN_RETURN_IF_ERROR(ParseRigidKey(t, base, &base));
      RN_RETURN_IF_ERROR(t.CheckNoUnknownKeys());
    }
    base.frame = static_cast<float>(scene_.settings.frame_start);
    if (r.Has("keyframes")) {
      const json& keys = r.Get("keyframes");
      RN_RETURN_IF_ERROR(CheckKeyArray(r, keys, r.Field("keyframes")));
      for (size_t i = 0; i < keys.size(); ++i) {
        ObjectReader k(keys[i], path_, absl::StrCat(r.Field("keyframes"), "[", i, "]"));
        RN_RETURN_IF_ERROR(k.CheckIsObject());
        RigidKey key = base;
        RN_ASSIGN_OR_RETURN(key.frame, k.Number("frame", std::nullopt, -1e6, 1e6));
        RN_RETURN_IF_ERROR(ParseRigidKey(k, base, &key));
        RN_RETURN_IF_ERROR(k.CheckNoUnknownKeys());
        if (!o.keys.empty() && key.frame <= o.keys.back().frame) {
          return k.Error(k.Field("frame"), "keyframes must be in increasing frame order");
        }
        o.keys.push_back(key);
      }
    } else {
      o.keys = {base};
    }
    if (r.Has("deform")) {
      ObjectReader d(r.Get("deform"), path_, r.Field("deform"));
      RN_RETURN_IF_ERROR(d.CheckIsObject());
      RN_ASSIGN_OR_RETURN(const std::string type, d.String("type", std::nullopt));
      if (type != "wave") {
        return d.Error(d.Field("type"),
                       absl::StrCat("unknown deformation \"", type, "\" (expected \"wave\")"));
      }
      RN_ASSIGN_OR_RETURN(const double amplitude, d.Number("amplitude", std::nullopt, 0.0, kHuge));
      RN_ASSIGN_OR_RETURN(const double wavelength, d.Number("wavelength", 1.0, 1e-6, kHuge));
      RN_ASSIGN_OR_RETURN(const double period, d.Number("period", 24.0, 1e-3, 1e9));
      RN_ASSIGN_OR_RETURN(o.deform.direction, d.Vector("direction", Vec3(1, 0, 0), -kHuge, kHuge));
      if (Length(o.deform.direction) < 1e-6f) {
        return d.Error(d.Field("direction"), "must not be the zero vector");
      }
      o.deform.amplitude = static_cast<float>(amplitude);
      o.deform.wavelength = static_cast<float>(wavelength);
      o.deform.period = static_cast<float>(period);
      RN_RETURN_IF_ERROR(d.CheckNoUnknownKeys());
    }
    if (r.Has("technique")) {
      RN_ASSIGN_OR_RETURN(o.technique, r.Technique("technique", ""));
    }
    if (r.Has("interior")) {
      RN_ASSIGN_OR_RETURN(o.interior, ParseMedium(r.Get("interior"), r.Field("interior")));
    }
    RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
    for (const auto& [suffix, mesh, material] : parts) {
      if (mesh->triangles.empty()) {
        return r.Error(r.Field("mesh"), absl::StrCat("the mesh", suffix, " has no triangles"));
      }
      RN_RETURN_IF_ERROR(CheckMediumBoundary(r, o, *mesh, material));
      Object part = o;
      part.name = o.name + suffix;
      part.guid =
          NameGuid(absl::StrCat(scene_.guid, ":object:", part.name, ":", scene_.objects.size()));
      part.id = static_cast<uint32_t>(scene_.objects.size() + 1);
      part.mesh = mesh;
      part.material = material;
      scene_.objects.push_back(std::move(part));
    }
    return absl::OkStatus();
  }

  // An interior medium needs a closed mesh and a surface light can enter by (not diffuse or
  // metal); an interface material needs an interior to bound.
  absl::Status CheckMediumBoundary(ObjectReader& r,
                                   const Object& o,
                                   const Mesh& mesh,
                                   int material) {
    const Material& m = scene_.materials[static_cast<size_t>(material)];
    if (!o.interior) {
      if (m.type == MaterialType::kInterface) {
        return r.Error(r.Field("material"),
                       absl::StrCat("\"", m.name,
                                    "\" is an interface: it only bounds a medium, and the object "
                                    "has no \"interior\""));
      }
      return absl::OkStatus();
    }
    if (m.shader != nullptr ||
        (m.type != MaterialType::kDielectric && m.type != MaterialType::kInterface)) {
      return r.Error(r.Field("interior"),
                     absl::StrCat("light cannot enter through the material \"", m.name,
                                  "\": an interior needs a dielectric or interface material"));
    }
    // The closure check's welding grid and edge table, counted before they are built.
    RN_RETURN_IF_ERROR(gate_.Charge(static_cast<int64_t>(mesh.positions.size()) * 48 +
                                        static_cast<int64_t>(mesh.triangles.size()) * 3 * 48,
                                    absl::StrCat(path_, ": ", r.Field("interior"))));
    if (const int64_t open = OpenEdges(mesh); open > 0) {
      return r.Error(r.Field("interior"),
                     absl::StrCat("the mesh is not closed (", open,
                                  " edges not shared by exactly two triangles): an interior "
                                  "medium needs a closed surface"));
    }
    return absl::OkStatus();
  }

  // The shapes of an OBJ with the materials its MTL file gives them, converted (see
  // scenes/README.md): Ke -> emission; dissolve < 1 or illum 4/6/7 -> dielectric (ior Ni);
  // illum 3, or Ks brighter than Kd with an exponent -> conductor (F0 Ks, roughness
  // (2 / (Ns + 2))^(1/4)); otherwise diffuse (Kd, map_Kd).
  absl::StatusOr<std::vector<std::tuple<std::string, std::shared_ptr<const Mesh>, int>>> MtlParts(
      ObjectReader& r) {
    RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "mesh"));
    RN_ASSIGN_OR_RETURN(const std::shared_ptr<const ObjFile> obj, resources_.LoadObj(file, gate_));
    std::string only;
    if (r.Has("shape")) {
      RN_ASSIGN_OR_RETURN(only, r.String("shape", std::nullopt));
    }
    std::vector<std::tuple<std::string, std::shared_ptr<const Mesh>, int>> parts;
    for (size_t s = 0; s < obj->shapes.size(); ++s) {
      const auto& [shape_name, mesh] = obj->shapes[s];
      if (!only.empty() && shape_name != only) {
        continue;
      }
      const int m = obj->shape_material[s];
      if (m < 0 || static_cast<size_t>(m) >= obj->materials.size()) {
        return r.Error(r.Field("material"), absl::StrCat("required: shape \"", shape_name, "\" of ",
                                                         file, " has no MTL material to take"));
      }
      RN_ASSIGN_OR_RETURN(const int index,
                          MaterialFromMtl(obj->materials[static_cast<size_t>(m)], file, r));
      parts.emplace_back(obj->shapes.size() > 1 && only.empty() ? "/" + shape_name : "", mesh,
                         index);
    }
    if (parts.empty()) {
      return r.Error(r.Field("shape"), absl::StrCat("no shape \"", only, "\" in ", file));
    }
    return parts;
  }

  absl::StatusOr<int> MaterialFromMtl(const ObjMaterial& mtl,
                                      const std::string& obj_file,
                                      ObjectReader& r) {
    const std::string name = absl::StrCat(fs::path(obj_file).stem().string(), "/", mtl.name);
    if (const auto it = material_index_.find(name); it != material_index_.end()) {
      return it->second;
    }
    Material m;
    m.name = name;
    m.guid = NameGuid(absl::StrCat(scene_.guid, ":material:", name));
    m.emission = mtl.ke;
    if (mtl.d < 1 || mtl.illum == 4 || mtl.illum == 6 || mtl.illum == 7) {
      m.type = MaterialType::kDielectric;
      m.ior = mtl.ni > 1.0001f ? std::min(mtl.ni, 4.0f) : 1.5f;
      m.base_color = Vec3(1);
    } else if (mtl.illum == 3 || (mtl.ns > 0 && MaxComponent(mtl.ks) > MaxComponent(mtl.kd))) {
      m.type = MaterialType::kConductor;
      m.base_color = mtl.ks;
      m.roughness = std::clamp(std::pow(2.0f / (std::max(0.0f, mtl.ns) + 2.0f), 0.25f), 0.0f, 1.0f);
    } else {
      m.type = MaterialType::kDiffuse;
      m.base_color = mtl.kd;
      if (!mtl.map_kd.empty()) {
        const fs::path texture = fs::path(obj_file).parent_path() / mtl.map_kd;
        absl::StatusOr<std::shared_ptr<const MipTexture>> image =
            resources_.LoadMipTexture(texture.string(), TextureColorSpace::kAuto, gate_);
        if (!image.ok()) {
          return absl::Status(image.status().code(),
                              absl::StrCat(path_, ": ", r.Field("mesh"), ": ", mtl.name,
                                           ".map_Kd: ", image.status().message()));
        }
        assets_.push_back(texture.string());
        m.base_color_texture = *image;
      }
    }
    m.base_color =
        Vec3(std::clamp(m.base_color.x, 0.0f, 1.0f), std::clamp(m.base_color.y, 0.0f, 1.0f),
             std::clamp(m.base_color.z, 0.0f, 1.0f));
    const int index = static_cast<int>(scene_.materials.size());
    material_index_[name] = index;
    scene_.materials.push_back(std::move(m));
    return index;
  }

  // Every object with an emitting material becomes a mesh light.
  absl::Status AddMeshLights(ObjectReader& top) {
    for (size_t i = 0; i < scene_.objects.size(); ++i) {
      const Object& o = scene_.objects[i];
      if (IsBlack(scene_.materials[static_cast<size_t>(o.material)].emission)) {
        continue;
      }
      const std::string field = absl::StrCat("objects[", i, "]");
      if (o.deforms()) {
        return top.Error(field, "an emitting object cannot deform (not supported yet)");
      }
      if (o.keys.size() > 1 && scene_.camera.motion_blur()) {
        return top.Error(field,
                         "an emitting object cannot move while the camera's shutter is open "
                         "(motion-blurred emitters are not supported yet)");
      }
      Light l;
      l.type = LightType::kMesh;
      l.name = o.name;
      l.guid = NameGuid(absl::StrCat(scene_.guid, ":mesh-light:", o.guid));
      l.object = static_cast<int>(i);
      scene_.lights.push_back(std::move(l));
    }
    return absl::OkStatus();
  }

  absl::Status ParseLight(const json& value, const std::string& where) {
    ObjectReader r(value, path_, where);
    RN_RETURN_IF_ERROR(r.CheckIsObject());
    Light l;
    RN_ASSIGN_OR_RETURN(l.name, r.String("name", absl::StrCat("light", scene_.lights.size())));
    l.guid = NameGuid(absl::StrCat(scene_.guid, ":light:", l.name, ":", scene_.lights.size()));
    RN_ASSIGN_OR_RETURN(const std::string type, r.String("type", std::nullopt));
    if (type == "point" || type == "spot") {
      l.type = LightType::kPoint;
      RN_ASSIGN_OR_RETURN(l.position, r.Vector("position", std::nullopt, -kHuge, kHuge));
      RN_ASSIGN_OR_RETURN(l.intensity, Emission(r, "intensity"));
      if (type == "spot") {
        RN_ASSIGN_OR_RETURN(const Vec3 direction,
                            r.Vector("direction", std::nullopt, -kHuge, kHuge));
        if (Length(direction) == 0) {
          return r.Error(r.Field("direction"), "must not be the zero vector");
        }
        RN_ASSIGN_OR_RETURN(const double cone, r.Number("cone_degrees", std::nullopt, 0.01, 90));
        RN_ASSIGN_OR_RETURN(const double edge, r.Number("edge_degrees", 5.0, 0.0, 90));
        if (edge > cone) {
          return r.Error(r.Field("edge_degrees"), "the soft edge is wider than the cone");
        }
        l.spot_direction = Normalize(direction);
        l.cos_cone_outer = static_cast<float>(std::cos(cone * kPi / 180));
        l.cos_cone_inner = static_cast<float>(std::cos((cone - edge) * kPi / 180));
      }
      RN_ASSIGN_OR_RETURN(const std::string falloff, r.String("falloff", "inverse_square"));
      if (falloff == "inverse_square") {
        l.falloff = Falloff::kInverseSquare;
      } else if (falloff == "none") {
        l.falloff = Falloff::kNone;
      } else {
        return r.Error(r.Field("falloff"), absl::StrCat("unknown falloff \"", falloff,
                                                        "\" (expected inverse_square or none)"));
      }
    } else if (type == "directional") {
      l.type = LightType::kDirectional;
      RN_ASSIGN_OR_RETURN(const Vec3 direction, r.Vector("direction", std::nullopt, -kHuge, kHuge));
      if (Length(direction) == 0) {
        return r.Error(r.Field("direction"), "must not be the zero vector");
      }
      l.direction = Normalize(direction);
      RN_ASSIGN_OR_RETURN(l.radiance, Emission(r, "irradiance"));
    } else if (type == "quad") {
      l.type = LightType::kQuad;
      RN_ASSIGN_OR_RETURN(l.corner, r.Vector("corner", std::nullopt, -kHuge, kHuge));
      RN_ASSIGN_OR_RETURN(l.edge_u, r.Vector("edge_u", std::nullopt, -kHuge, kHuge));
      RN_ASSIGN_OR_RETURN(l.edge_v, r.Vector("edge_v", std::nullopt, -kHuge, kHuge));
      RN_ASSIGN_OR_RETURN(l.radiance, Emission(r, "radiance"));
      if (Length(Cross(l.edge_u, l.edge_v)) == 0) {
        return r.Error(r.Field("edge_v"), "the quad has zero area");
      }
    } else if (type == "environment") {
      l.type = LightType::kEnvironment;
      if (r.Has("map")) {
        // A lat-long image (linear radiance), scaled by `radiance` (default 1).
        RN_ASSIGN_OR_RETURN(const std::string file, ResolveAsset(r, "map"));
        absl::StatusOr<std::shared_ptr<const Texture>> image =
            resources_.LoadTexture(file, TextureColorSpace::kAuto, gate_);
        if (!image.ok()) {
          return absl::Status(image.status().code(), absl::StrCat(path_, ": ", r.Field("map"), ": ",
                                                                  image.status().message()));
        }
        if (r.Has("radiance")) {
          RN_ASSIGN_OR_RETURN(l.radiance, Emission(r, "radiance"));
        } else {
          l.radiance = Vec3(1);
        }
        RN_ASSIGN_OR_RETURN(const double rotation,
                            r.Number("rotation_degrees", 0.0, -360.0, 360.0));
        l.environment_map = std::make_shared<const EnvironmentMap>(*image, l.radiance,
                                                                   static_cast<float>(rotation));
      } else {
        RN_ASSIGN_OR_RETURN(l.radiance, Emission(r, "radiance"));
      }
      for (const Light& other : scene_.lights) {
        if (other.type == LightType::kEnvironment) {
          return r.Error(r.Field("type"), "a scene has at most one environment light");
        }
      }
    } else {
      return r.Error(r.Field("type"),
                     absl::StrCat("unknown light type \"", type,
                                  "\" (expected point, spot, directional, quad or environment)"));
    }
    RN_RETURN_IF_ERROR(r.CheckNoUnknownKeys());
    scene_.lights.push_back(std::move(l));
    return absl::OkStatus();
  }

  absl::Status ComputeContentHash() {
    std::string all = text_hash_;
    for (const std::string& asset : assets_) {
      RN_ASSIGN_OR_RETURN(const std::string h, resources_.FileHash(asset, gate_));
      absl::StrAppend(&all, h);
    }
    scene_.content_hash = assets_.empty() ? all : Sha256Hex(all);
    return absl::OkStatus();
  }

  std::string path_;
  std::string base_dir_;
  std::string text_hash_;
  ResourceManager& resources_;
  Scene scene_;
  std::map<std::string, int> material_index_;
  ShadeBlockLibrary shader_blocks_;
  bool frames_given_ = false;
  std::vector<std::string> assets_;
  const FileGate& gate_;
};

}  // namespace

absl::StatusOr<Scene> ParseScene(std::string_view text,
                                 const std::string& path,
                                 const std::string& base_dir,
                                 ResourceManager& resources,
                                 const FileGate& gate) {
  json root;
  RN_RETURN_IF_ERROR(ParseJsonText(text, path, &root));
  try {
    return SceneParser(path, base_dir, Sha256Hex(text), resources, gate).Parse(root);
  } catch (const json::exception& e) {
    // The parser checks types before reading values; this is a last line of defence so that a
    // scene can never take the daemon down.
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": invalid scene: ", Snippet(e.what(), 200)));
  }
}

absl::StatusOr<Scene> LoadScene(const std::string& path,
                                ResourceManager& resources,
                                const FileGate& gate) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat("scene file not found: ", path));
  }
  const fs::path absolute = fs::absolute(path, ec);
  const std::string ext = absolute.extension().string();
  if (ext == ".gltf" || ext == ".glb") {
    // A glTF file as the scene: its meshes, materials, lights, camera and animation.
    const std::string file = absolute.string();
    const json wrapper = {{"name", absolute.stem().string()},
                          {"camera", {{"gltf", file}}},
                          {"materials", json::array()},
                          {"objects", {{{"name", absolute.stem().string()}, {"gltf", file}}}}};
    absl::StatusOr<Scene> scene =
        ParseScene(wrapper.dump(), file, absolute.parent_path().string(), resources, gate);
    if (scene.ok() && std::none_of(scene->lights.begin(), scene->lights.end(),
                                   [](const Light& l) { return l.type != LightType::kMesh; })) {
      Light sky;
      sky.type = LightType::kEnvironment;
      sky.name = "default sky";
      sky.guid = NameGuid(absl::StrCat(scene->guid, ":light:default-sky"));
      sky.radiance = Vec3(1);
      scene->lights.push_back(sky);
      scene->warnings.push_back(
          absl::StrCat(file, ": no lights; lit by a uniform white environment (radiance 1)"));
    }
    return scene;
  }
  // (A glTF scene is read once, by the importer, through the same gate.)
  RN_ASSIGN_OR_RETURN(const std::string text, gate.Read(path));
  return ParseScene(text, absolute.string(), absolute.parent_path().string(), resources, gate);
}

}  // namespace rendernode::renderer
