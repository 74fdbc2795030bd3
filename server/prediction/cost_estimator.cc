#include "server/prediction/cost_estimator.h"

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <utility>

#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <absl/strings/str_split.h>

#include "common/status_macros.h"
#include "renderer/cost/cost_model.h"
#include "renderer/cost/performance_blend.h"
#include "renderer/cost/performance_warp.h"
#include "renderer/film/performance_image.h"
#include "renderer/frame/renderer.h"
#include "renderer/frame/technique_mix.h"
#include "renderer/io/image_io.h"
#include "renderer/techniques/technique_registry.h"
#include "server/bundles/output_dir.h"
#include "server/node/host_info.h"
#include "server/prediction/frame_aovs.h"
#include "server/prediction/probe.h"

namespace rendernode::server {
namespace {

// A reference frame's files live in job output directories, inside the roots where anyone can
// replace them: read only what the node wrote (no symlink in its place, same real path).
absl::StatusOr<renderer::PerformanceImage> ReadReferencePi(const std::string& pi_exr) {
  if (absl::StatusOr<UniqueFd> fd = OpenWrittenOutput(pi_exr); !fd.ok()) {
    return fd.status();
  }
  return renderer::ReadPerformanceImage(pi_exr);
}

renderer::CostConstants ToModel(const db::CostConstantsRecord& c) {
  renderer::CostConstants k;
  k.t_t = c.t_t;
  k.t_a = c.t_a;
  k.k_geo = c.k_geo;
  k.k_mat = c.k_mat;
  k.t_sample = c.t_sample;
  return k;
}

// The model's constants as a record of `machine` from `source` (scene, job and time unset).
db::CostConstantsRecord ToRecord(const renderer::CostConstants& k,
                                 const std::string& machine,
                                 const std::string& source) {
  db::CostConstantsRecord c;
  c.machine = machine;
  c.t_t = k.t_t;
  c.t_a = k.t_a;
  c.k_geo = k.k_geo;
  c.k_mat = k.k_mat;
  c.t_sample = k.t_sample;
  c.source = source;
  return c;
}

}  // namespace

absl::StatusOr<ReferenceMap> CostEstimator::LoadReference(const db::ReferenceFrame& ref,
                                                          int frame,
                                                          const renderer::RenderSettings& settings,
                                                          const renderer::FrameImages* aovs,
                                                          const TechniquesById& wanted) {
  absl::StatusOr<renderer::PerformanceImage> pi = ReadReferencePi(ref.pi_exr);
  if (!pi.ok()) {
    return absl::DataLossError(
        absl::StrCat("reference performance image unreadable: ", pi.status().message()));
  }
  std::vector<float> costs = std::move((*pi)[renderer::PiChannel::kTime]);
  ReferenceMap out;
  out.frame_distance = frame - ref.frame;
  const bool warp = aovs != nullptr && out.frame_distance != 0;
  // The reference's AOVs, read once for the warp and the technique rescaling: the warp cannot
  // do without them; the rescaling is skipped when they are unreadable, or when the reference
  // and the wanted frame render everything by one and the same technique.
  std::optional<FrameAovs> ref_aovs;
  if (warp || (!wanted.empty() && !SameSingleTechnique(ref, wanted))) {
    absl::StatusOr<FrameAovs> read = ReadFrameAovs(ref.aov_exr);
    if (!read.ok() && warp) {
      return absl::DataLossError(absl::StrCat("reference ", read.status().message()));
    }
    if (read.ok()) {
      ref_aovs = *std::move(read);
    }
  }
  const bool rescaled =
      ref_aovs && !wanted.empty() &&
      RescaleTechniques(*ref_aovs, wanted, &costs, &out.technique_rescaled_pixels);
  if (warp) {
    const std::vector<uint32_t>& ids = ref_aovs->ids;
    renderer::FrameImages moved = *aovs;
    const float d = static_cast<float>(out.frame_distance);
    for (auto& v : moved.velocity) {
      v = {v[0] * d, v[1] * d};
    }
    renderer::WarpedChannel warped = renderer::WarpBackward(costs, ids, moved);
    costs = std::move(warped.values);
    out.valid = std::move(warped.valid);
  }
  // Time per pixel grows linearly with its samples.
  const float scale = static_cast<float>(settings.samples_per_pixel) /
                      static_cast<float>(std::max(1, ref.samples_per_pixel));
  for (float& c : costs) {
    c *= scale;
  }
  out.cost = std::make_shared<const std::vector<float>>(std::move(costs));
  out.source = absl::StrFormat(
      "job %s frame %d%s", ref.job_id, ref.frame,
      out.valid.empty() ? "" : absl::StrFormat(" warped over %d frame(s)", out.frame_distance));
  if (scale != 1) {
    absl::StrAppend(&out.source, absl::StrFormat(" (samples x%.3g)", scale));
  }
  if (rescaled && out.technique_rescaled_pixels > 0) {
    absl::StrAppend(&out.source,
                    absl::StrFormat(" (%.1f%% of its pixels rescaled to other techniques' "
                                    "measured costs)",
                                    100.0 * static_cast<double>(out.technique_rescaled_pixels) /
                                        static_cast<double>(std::max<size_t>(1, costs.size()))));
  }
  return out;
}

bool CostEstimator::SameSingleTechnique(const db::ReferenceFrame& ref,
                                        const TechniquesById& wanted) {
  if (std::any_of(wanted.begin(), wanted.end(),
                  [&](const std::string& t) { return t != wanted.front(); })) {
    return false;
  }
  // The frame record's "name pixels seconds" lines; none for frames before they were kept.
  std::vector<std::string> names;
  for (const absl::string_view line : absl::StrSplit(ref.techniques, '\n', absl::SkipEmpty())) {
    names.emplace_back(line.substr(0, line.find(' ')));
  }
  return names.size() == 1 && names.front() == wanted.front();
}

bool CostEstimator::RescaleTechniques(const FrameAovs& aovs,
                                      const TechniquesById& wanted,
                                      std::vector<float>* costs,
                                      int64_t* rescaled) {
  if (aovs.ids.size() != costs->size()) {
    return false;
  }
  const std::vector<std::string>& names = aovs.technique_names;
  // The ratio per (reference technique, wanted technique), looked up once each.
  std::map<std::pair<std::string, std::string>, std::optional<double>> ratio;
  const auto ratio_of = [&](const std::string& from, const std::string& to) {
    const auto key = std::make_pair(from, to);
    auto it = ratio.find(key);
    if (it == ratio.end()) {
      const std::optional<double> a = technique_rate_(from), b = technique_rate_(to);
      it = ratio.emplace(key, a && b && *a > 0 ? std::optional<double>(*b / *a) : std::nullopt)
               .first;
    }
    return it->second;
  };
  for (size_t i = 0; i < costs->size(); ++i) {
    const size_t t = aovs.technique[i];
    const size_t object = aovs.ids[i];
    if (t >= names.size() || object >= wanted.size() || names[t] == wanted[object]) {
      continue;
    }
    if (const std::optional<double> r = ratio_of(names[t], wanted[object])) {
      (*costs)[i] = static_cast<float>((*costs)[i] * *r);
      ++*rescaled;
    }
  }
  return true;
}

absl::StatusOr<CostPrediction> CostEstimator::Predict(const renderer::Scene& scene,
                                                      int frame,
                                                      const renderer::RenderSettings& settings,
                                                      bool warp) {
  std::vector<db::ReferenceFrame> refs;
  RN_ASSIGN_OR_RETURN(
      const std::optional<db::ReferenceFrame> nearest,
      store_.FindReferenceFrame(scene.content_hash, settings.width, settings.height, frame));
  if (!nearest) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no frame of ", scene.path, " has been rendered at ", settings.width, "x", settings.height,
        " yet, and cold prediction from geometry and materials is not available"));
  }
  refs.push_back(*nearest);
  if (warp) {
    // A second reference (the next nearest, often on the other side of the frame).
    RN_ASSIGN_OR_RETURN(
        const std::optional<db::ReferenceFrame> second,
        store_.FindReferenceFrame(scene.content_hash, settings.width, settings.height, frame,
                                  nearest->job_id, nearest->frame));
    if (second && second->frame != nearest->frame) {
      refs.push_back(*second);
    }
  }
  std::optional<renderer::FrameResult> aovs;
  if (warp && std::any_of(refs.begin(), refs.end(),
                          [&](const db::ReferenceFrame& r) { return r.frame != frame; })) {
    renderer::RenderSettings preview = settings;
    preview.aovs_only = true;
    preview.capture_performance = false;
    preview.region.reset();
    preview.subdivision = renderer::Subdivision::kFixed;
    preview.tile_order = renderer::TileOrder::kScan;
    preview.cost_map.reset();
    RN_ASSIGN_OR_RETURN(aovs, renderer_.RenderFrame(scene, frame, preview, nullptr, nullptr));
  }
  // The technique of every object id in the wanted frame, when techniques' costs are known.
  TechniquesById wanted;
  if (technique_rate_) {
    renderer::AutoContext context;
    context.frame = frame;
    if (const absl::StatusOr<renderer::TechniquePlan> plan = renderer::PlanTechniques(
            scene, settings, renderer::TechniqueRegistry::BuiltIn(), context);
        plan.ok()) {
      wanted.push_back(plan->names.front());
      for (size_t i = 0; i < scene.objects.size(); ++i) {
        wanted.push_back(plan->of(i));
      }
    }
  }
  CostPrediction prediction;
  for (const db::ReferenceFrame& ref : refs) {
    RN_ASSIGN_OR_RETURN(ReferenceMap map, LoadReference(ref, frame, settings,
                                                        aovs ? &aovs->images : nullptr, wanted));
    prediction.references.push_back(std::move(map));
  }
  const ReferenceMap& first = prediction.references.front();
  prediction.cost_map = first.cost;
  prediction.valid = first.valid;
  prediction.frame_distance = first.frame_distance;
  if (!first.valid.empty()) {
    prediction.valid_fraction =
        static_cast<double>(std::count(first.valid.begin(), first.valid.end(), 1)) /
        static_cast<double>(first.valid.size());
  }
  prediction.source = "performance image of " + first.source;
  for (size_t k = 1; k < prediction.references.size(); ++k) {
    absl::StrAppend(&prediction.source, " and of ", prediction.references[k].source);
  }
  return prediction;
}

absl::Status CostEstimator::MeasureReuse(const renderer::Scene& scene,
                                         int frame,
                                         const renderer::RenderSettings& settings,
                                         const renderer::FrameImages& images,
                                         const std::vector<float>& measured_time,
                                         const std::string& job_id) {
  RN_ASSIGN_OR_RETURN(const std::optional<db::ReferenceFrame> ref,
                      store_.FindReferenceFrame(scene.content_hash, settings.width, settings.height,
                                                frame, job_id, frame));
  if (!ref || ref->frame == frame) {
    return absl::OkStatus();  // nothing to compare with, or no motion to learn from
  }
  absl::StatusOr<renderer::PerformanceImage> pi = ReadReferencePi(ref->pi_exr);
  if (!pi.ok()) {
    return absl::DataLossError(
        absl::StrCat("reference performance image unreadable: ", pi.status().message()));
  }
  absl::StatusOr<FrameAovs> ref_aovs = ReadFrameAovs(ref->aov_exr);
  if (!ref_aovs.ok()) {
    return absl::DataLossError(absl::StrCat("reference ", ref_aovs.status().message()));
  }
  const std::vector<uint32_t>& ids = ref_aovs->ids;
  const int distance = frame - ref->frame;
  renderer::FrameImages moved = images;
  for (auto& v : moved.velocity) {
    v = {v[0] * static_cast<float>(distance), v[1] * static_cast<float>(distance)};
  }
  const renderer::WarpedChannel warped =
      renderer::WarpBackward((*pi)[renderer::PiChannel::kTime], ids, moved);
  const double agreement = renderer::Agreement(warped.values, measured_time, &warped.valid);
  return store_.SaveReuseAgreement(scene.content_hash, Machine(), std::abs(distance), agreement);
}

absl::StatusOr<CostPrediction> CostEstimator::PredictFrame(const renderer::Scene& scene,
                                                           int frame,
                                                           const renderer::RenderSettings& settings,
                                                           PredictionUse use) {
  const bool warp = use == PredictionUse::kEstimate;
  absl::StatusOr<CostPrediction> warm = Predict(scene, frame, settings, warp);
  if (!warm.ok() && !absl::IsFailedPrecondition(warm.status())) {
    return warm.status();
  }
  if (warm.ok() && !warp) {
    return warm;
  }
  if (!warm.ok() && settings_ != nullptr && use == PredictionUse::kEstimate) {
    // Nothing rendered yet: measure the frame with a probe; the geometric model if that fails.
    absl::StatusOr<CostPrediction> probed = PredictByProbe(scene, frame, settings);
    if (probed.ok()) {
      return probed;
    }
  }
  absl::StatusOr<CostPrediction> cold = PredictCold(scene, frame, settings);
  if (!warm.ok()) {
    return cold;  // nothing rendered yet
  }
  if (!cold.ok()) {
    return warm;
  }
  // Eq. 8: the cold c0 where the warp has no trusted reference, the reference elsewhere.
  std::vector<renderer::PerformanceReference> refs;
  for (const ReferenceMap& r : warm->references) {
    refs.push_back({r.cost.get(), r.valid.empty() ? nullptr : &r.valid,
                    static_cast<double>(r.frame_distance)});
  }
  const double k_img = KImg(scene.content_hash);
  CostPrediction prediction = *warm;
  prediction.cost_map = std::make_shared<const std::vector<float>>(
      renderer::BlendPredictions(*cold->cost_map, refs, renderer::BlendConstants{1.0, k_img}));
  prediction.source = absl::StrCat(warm->source, ", blended with the cold model (Eq. 8, k_img ",
                                   absl::StrFormat("%.3g", k_img), ")");
  return prediction;
}

std::string CostEstimator::ProbeKey(const renderer::Scene& scene,
                                    int frame,
                                    const renderer::RenderSettings& settings) {
  return absl::StrCat(scene.content_hash, " ", frame, " ", settings.width, "x", settings.height,
                      " ", settings.samples_per_pixel, " ", settings.technique);
}

absl::StatusOr<CostPrediction> CostEstimator::PredictByProbe(
    const renderer::Scene& scene, int frame, const renderer::RenderSettings& settings) {
  RN_ASSIGN_OR_RETURN(const ProbeResult probe, ProbeFrame(renderer_, scene, frame, settings));
  ProbeCalibration calibration(*settings_);
  const auto [factor, frames] = calibration.Factor();
  std::vector<float> map = probe.cost;
  double raw = 0;
  for (float& c : map) {
    raw += c;
    c = static_cast<float>(c * factor);
  }
  {
    std::lock_guard lock(probe_mu_);
    if (probed_.size() > 1000) {
      probed_.clear();  // bounded: predictions of frames never rendered
    }
    probed_[ProbeKey(scene, frame, settings)] = raw;
  }
  CostPrediction prediction;
  prediction.probed = true;
  prediction.cost_map = std::make_shared<const std::vector<float>>(std::move(map));
  prediction.source = absl::StrFormat(
      "cold: a probe render (%.1f%% of the frame's samples, %.2f s), %s",
      100 * probe.sample_fraction, probe.seconds,
      frames == 0 ? std::string("not calibrated yet")
                  : absl::StrFormat("calibrated x%.3f by %d rendered frame(s)", factor, frames));
  return prediction;
}

double CostEstimator::KImg(const std::string& scene_hash) {
  absl::StatusOr<std::vector<std::pair<double, double>>> pairs =
      store_.ReuseAgreements(scene_hash, Machine(), 200);
  const double fitted = pairs.ok() ? renderer::FitKImg(*pairs) : 0;
  return fitted > 0 ? fitted : renderer::BlendConstants{}.k_img;
}

std::string CostEstimator::CompressMap(const std::vector<float>& values) {
  const auto* src = reinterpret_cast<const Bytef*>(values.data());
  const uLong size = static_cast<uLong>(values.size() * sizeof(float));
  uLongf bound = compressBound(size);
  std::string out(bound, '\0');
  if (compress2(reinterpret_cast<Bytef*>(out.data()), &bound, src, size, Z_BEST_SPEED) != Z_OK) {
    return std::string();
  }
  out.resize(bound);
  return out;
}

absl::StatusOr<std::vector<float>> CostEstimator::DecompressMap(const std::string& bytes,
                                                                size_t count) {
  std::vector<float> values(count);
  uLongf size = static_cast<uLongf>(count * sizeof(float));
  if (uncompress(reinterpret_cast<Bytef*>(values.data()), &size,
                 reinterpret_cast<const Bytef*>(bytes.data()),
                 static_cast<uLong>(bytes.size())) != Z_OK ||
      size != count * sizeof(float)) {
    return absl::DataLossError("stored cost map is corrupt");
  }
  return values;
}

std::string CostEstimator::Machine() {
  return HostName();
}

absl::StatusOr<db::CostConstantsRecord> CostEstimator::Constants(const std::string& scene_hash) {
  const std::string machine = Machine();
  for (const std::string& key : {scene_hash, std::string()}) {
    RN_ASSIGN_OR_RETURN(std::optional<db::CostConstantsRecord> found,
                        store_.GetCostConstants(key, machine));
    if (found) {
      return *found;
    }
  }
  return ToRecord(renderer::CostConstants{}, machine, "default");
}

absl::StatusOr<std::shared_ptr<const renderer::ComplexityFeatures>> CostEstimator::Features(
    const renderer::Scene& scene, int frame, const renderer::RenderSettings& settings) {
  // Everything ComputeComplexity reads: the scene (by its content), the frame, the image's size
  // (never a region of it) and, through the material costs, the sample count and path length.
  const std::string key =
      absl::StrCat(scene.content_hash, " ", frame, " ", settings.width, "x", settings.height, " ",
                   settings.samples_per_pixel, " ", settings.max_depth);
  // The kept features of `key`, or null; called with features_mu_ held.
  auto find_kept = [this, &key]() -> std::shared_ptr<const renderer::ComplexityFeatures> {
    for (const auto& [k, features] : features_) {
      if (k == key) {
        return features;
      }
    }
    return nullptr;
  };
  if (!scene.content_hash.empty()) {
    std::lock_guard lock(features_mu_);
    if (auto kept = find_kept()) {
      return kept;
    }
  }
  const renderer::BuiltinMaterialCost materials;
  RN_ASSIGN_OR_RETURN(renderer::ComplexityFeatures computed,
                      renderer::ComputeComplexity(scene, frame, settings, materials));
  auto features = std::make_shared<const renderer::ComplexityFeatures>(std::move(computed));
  std::lock_guard lock(features_mu_);
  ++features_computed_;
  // Another thread may have kept the same frame's meanwhile: one entry each.
  if (!scene.content_hash.empty() && find_kept() == nullptr) {
    features_.emplace_front(key, features);
    if (features_.size() > kKeptFeatures) {
      features_.pop_back();
    }
  }
  return features;
}

int64_t CostEstimator::features_computed() const {
  std::lock_guard lock(features_mu_);
  return features_computed_;
}

absl::StatusOr<CostPrediction> CostEstimator::PredictCold(
    const renderer::Scene& scene, int frame, const renderer::RenderSettings& settings) {
  RN_ASSIGN_OR_RETURN(const db::CostConstantsRecord c, Constants(scene.content_hash));
  RN_ASSIGN_OR_RETURN(const std::shared_ptr<const renderer::ComplexityFeatures> kept,
                      Features(scene, frame, settings));
  const renderer::ComplexityFeatures& features = *kept;
  const renderer::CostConstants k = ToModel(c);
  CostPrediction prediction;
  prediction.cost_map =
      std::make_shared<const std::vector<float>>(renderer::PredictCost(features, k));
  prediction.source = absl::StrFormat(
      "cold model (geometry and materials: %d triangles, %d BVH leaves) with %s constants%s",
      features.triangles, features.leaves, c.source,
      c.scene_hash.empty() && c.source != "default" ? " of this machine" : "");
  return prediction;
}

absl::Status CostEstimator::Learn(const renderer::Scene& scene,
                                  int frame,
                                  const renderer::RenderSettings& settings,
                                  const std::vector<float>& measured_time,
                                  const std::string& job_id) {
  renderer::RenderSettings full = settings;
  full.region.reset();
  RN_ASSIGN_OR_RETURN(const std::shared_ptr<const renderer::ComplexityFeatures> kept,
                      Features(scene, frame, full));
  const renderer::ComplexityFeatures& features = *kept;
  // What the model predicted before learning from this frame.
  RN_ASSIGN_OR_RETURN(const db::CostConstantsRecord before, Constants(scene.content_hash));
  const std::vector<float> predicted = renderer::PredictCost(features, ToModel(before));
  db::FrameComplexityRecord record;
  record.job_id = job_id;
  record.frame = frame;
  record.triangles = features.triangles;
  record.leaves = features.leaves;
  record.width = features.width;
  record.height = features.height;
  record.feature_seconds = features.seconds;
  const double n = static_cast<double>(std::max<size_t>(1, features.n_t.size()));
  for (size_t i = 0; i < features.n_t.size(); ++i) {
    record.mean_n_t += features.n_t[i] / n;
    record.max_n_t = std::max<double>(record.max_n_t, features.n_t[i]);
    record.mean_n_a += features.n_a[i] / n;
    record.mean_m += features.m[i] / n;
    record.predicted_seconds += predicted[i];
    record.measured_seconds += measured_time[i];
  }
  record.cost_map = CompressMap(predicted);
  if (settings_ != nullptr && !settings.region) {
    // A frame probed before it was rendered calibrates the probe.
    std::optional<double> raw;
    {
      std::lock_guard lock(probe_mu_);
      if (const auto it = probed_.find(ProbeKey(scene, frame, settings)); it != probed_.end()) {
        raw = it->second;
        probed_.erase(it);
      }
    }
    if (raw) {
      RN_RETURN_IF_ERROR(ProbeCalibration(*settings_).Learn(record.measured_seconds, *raw));
    }
  }
  RN_RETURN_IF_ERROR(store_.SaveFrameComplexity(record));

  RN_ASSIGN_OR_RETURN(const renderer::CostConstants k,
                      renderer::FitCostConstants(features, measured_time));
  db::CostConstantsRecord c = ToRecord(k, Machine(), "fit");
  c.job_id = job_id;
  c.frame = frame;
  c.updated_at =
      std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  for (const std::string& key : {scene.content_hash, std::string()}) {
    c.scene_hash = key;
    RN_RETURN_IF_ERROR(store_.SaveCostConstants(c));
  }
  return absl::OkStatus();
}

}  // namespace rendernode::server
