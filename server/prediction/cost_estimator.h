// Warm per-pixel cost prediction (thesis §3.1.5, Eq. 7): the performance image of the nearest
// rendered frame of the same scene at the same resolution, optionally carried into the wanted
// frame along its motion, scaled to the wanted sample count.
//
// Motion: the velocity AOV maps a frame to the one before it, so a reference d frames away is
// warped with d times the velocity (linear motion over the gap; exact for d = 1, the identity
// for d = 0).
//
// Techniques: a reference's pixels were rendered by the techniques its AOVs record; where the
// wanted frame renders an object by another technique (a scene edit, a per-object override),
// its pixels are scaled by the ratio of the two techniques' measured costs per sample on this
// node (TechniqueCosts), before any warp. Thread-safe if the store and renderer are.
#ifndef RENDERNODE_SERVER_PREDICTION_COST_ESTIMATOR_H_
#define RENDERNODE_SERVER_PREDICTION_COST_ESTIMATOR_H_

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <absl/status/statusor.h>

#include "db/cost_repository.h"
#include "db/node_settings_repository.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::renderer {
struct ComplexityFeatures;
class Renderer;
struct FrameImages;
struct Scene;
}  // namespace rendernode::renderer

namespace rendernode::server {

struct FrameAovs;

// One rendered frame's PI carried into the wanted frame.
struct ReferenceMap {
  std::shared_ptr<const std::vector<float>> cost;  // seconds per pixel, spp-scaled
  std::vector<uint8_t> valid;                      // empty: all valid (not warped)
  int frame_distance = 0;
  std::string source;
  int64_t technique_rescaled_pixels = 0;  // scaled to another technique's cost
};

struct CostPrediction {
  std::shared_ptr<const std::vector<float>> cost_map;  // predicted CPU seconds per pixel
  std::string source;                                  // human-readable provenance
  double valid_fraction = 1;                           // pixels not disoccluded by the warp
  std::vector<uint8_t> valid;                          // per pixel; empty when not warped
  int frame_distance = 0;                              // to the reference frame (warm only)
  bool probed = false;  // measured by a probe render: every technique's pixels as they cost
  // Warm with warping: the nearest rendered frames (up to two, e.g. one before and one after),
  // nearest first; cost_map/valid/frame_distance above describe the first.
  std::vector<ReferenceMap> references;
};

// What a prediction is for: the two uses of the node's one prediction policy (PredictFrame).
enum class PredictionUse {
  kEstimate,   // EstimateFrame: as accurate as the node can be (warp, blend with the cold model)
  kTileOrder,  // ordering a frame's tiles: the nearest PI as it is (only the order matters,
               // and the warp would cost an AOV pass; see bench/load_balance)
};

class CostEstimator {
 public:
  // Measured CPU seconds per sample of a pixel rendered by a technique; empty when unknown.
  using TechniqueRate = std::function<std::optional<double>(const std::string& technique)>;

  // With `settings`, an estimate for a scene never rendered at the resolution is a probe
  // render (probe.h) calibrated by the frames this node rendered after probing them.
  CostEstimator(db::CostRepository& store,
                renderer::Renderer& renderer,
                TechniqueRate technique_rate = nullptr,
                db::NodeSettingsRepository* settings = nullptr)
      : store_(store),
        renderer_(renderer),
        technique_rate_(std::move(technique_rate)),
        settings_(settings) {}

  // The node's prediction policy, for EstimateFrame and the scheduler alike: the warm
  // prediction from the nearest rendered frame where there is one (for kEstimate warped along
  // the frame's motion and blended with the cold model per Eq. 8, the cold c0 where the warp
  // has no trusted reference), the cold model for a scene never rendered at this resolution.
  // Errors as Predict and PredictCold (a warm prediction's DATA_LOSS is returned, not hidden).
  absl::StatusOr<CostPrediction> PredictFrame(const renderer::Scene& scene,
                                              int frame,
                                              const renderer::RenderSettings& settings,
                                              PredictionUse use);

  // FAILED_PRECONDITION when no frame of the scene at this resolution has a performance image;
  // DATA_LOSS when the reference's files are unreadable. `warp` traces an AOV-only preview of
  // the wanted frame (one ray per pixel) to carry the reference along its motion.
  absl::StatusOr<CostPrediction> Predict(const renderer::Scene& scene,
                                         int frame,
                                         const renderer::RenderSettings& settings,
                                         bool warp);

  // Cold prediction c0 (Eq. 1) from geometry and materials, with the scene's constants on this
  // machine, else the machine's, else the thesis' initial values.
  absl::StatusOr<CostPrediction> PredictCold(const renderer::Scene& scene,
                                             int frame,
                                             const renderer::RenderSettings& settings);

  // After a frame: records what the cold model predicted for it (summary and compressed c0
  // map, with the constants in force before), then fits the constants on its measured PI (NNLS)
  // and records them for the scene and as the machine's default.
  absl::Status Learn(const renderer::Scene& scene,
                     int frame,
                     const renderer::RenderSettings& settings,
                     const std::vector<float>& measured_time,
                     const std::string& job_id);

  // After a frame: measures how well the nearest other rendered frame's PI, warped along this
  // frame's motion, agrees with this frame's PI (correlation), and records it by distance.
  absl::Status MeasureReuse(const renderer::Scene& scene,
                            int frame,
                            const renderer::RenderSettings& settings,
                            const renderer::FrameImages& images,
                            const std::vector<float>& measured_time,
                            const std::string& job_id);
  // k_img of Eq. 8 for a scene, fitted to the recorded agreements (default 0.1 without data).
  double KImg(const std::string& scene_hash);

  // How many times the cold model's features were computed (not found among the kept ones).
  int64_t features_computed() const;

  // zlib-compressed float32 maps, as stored in frame_complexity.cost_map.
  static std::string CompressMap(const std::vector<float>& values);
  static absl::StatusOr<std::vector<float>> DecompressMap(const std::string& bytes, size_t count);

  // The constants in force for a scene (scene_hash "" = machine default) and where from.
  absl::StatusOr<db::CostConstantsRecord> Constants(const std::string& scene_hash);
  static std::string Machine();

 private:
  // Technique per object id (0: the background) of the wanted frame; empty when no rates.
  using TechniquesById = std::vector<std::string>;
  absl::StatusOr<ReferenceMap> LoadReference(const db::ReferenceFrame& ref,
                                             int frame,
                                             const renderer::RenderSettings& settings,
                                             const renderer::FrameImages* aovs,
                                             const TechniquesById& wanted);
  // Whether the reference (by its frame record) and `wanted` render everything by one and the
  // same technique: no pixel to rescale, no file to read.
  static bool SameSingleTechnique(const db::ReferenceFrame& ref, const TechniquesById& wanted);
  // Scales the reference's pixels whose technique differs from `wanted`'s; false (nothing
  // done) when the AOVs are not the frame's size.
  bool RescaleTechniques(const FrameAovs& aovs,
                         const TechniquesById& wanted,
                         std::vector<float>* costs,
                         int64_t* rescaled);

  // The probe's prediction of a frame never rendered, kept until the frame is rendered and
  // calibrates the probe.
  absl::StatusOr<CostPrediction> PredictByProbe(const renderer::Scene& scene,
                                                int frame,
                                                const renderer::RenderSettings& settings);
  static std::string ProbeKey(const renderer::Scene& scene,
                              int frame,
                              const renderer::RenderSettings& settings);

  db::CostRepository& store_;
  renderer::Renderer& renderer_;
  TechniqueRate technique_rate_;
  db::NodeSettingsRepository* settings_;
  std::mutex probe_mu_;
  std::map<std::string, double> probed_;  // ProbeKey -> uncalibrated predicted seconds

  // The cold model's features of a frame (renderer::ComputeComplexity, a few rasterisations),
  // kept for the last kKeptFeatures frames: a frame's cold prediction and its learning ask for
  // the same ones, and so does every job that renders that frame again.
  absl::StatusOr<std::shared_ptr<const renderer::ComplexityFeatures>> Features(
      const renderer::Scene& scene, int frame, const renderer::RenderSettings& settings);
  static constexpr size_t kKeptFeatures = 4;
  mutable std::mutex features_mu_;
  // Newest first: (what the features depend on, the features).
  std::deque<std::pair<std::string, std::shared_ptr<const renderer::ComplexityFeatures>>> features_;
  int64_t features_computed_ = 0;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_PREDICTION_COST_ESTIMATOR_H_
