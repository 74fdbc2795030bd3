// What the cost model learns and reads back: performance-image summaries, reference frames for
// warm prediction, reuse agreements (for k_img), cost constants and their history, and each
// frame's complexity features. Implementations are thread-safe.
#ifndef RENDERNODE_DB_COST_REPOSITORY_H_
#define RENDERNODE_DB_COST_REPOSITORY_H_

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "db/records.h"

namespace rendernode::db {

class CostRepository {
 public:
  virtual ~CostRepository() = default;

  // The done frame with a performance image of a scene (content hash) at this resolution whose
  // frame number is nearest `frame` (most recent first on ties); empty if there is none.
  // `exclude_job`/`exclude_frame` name a frame that must not be returned (the one just
  // rendered, when measuring how well others predict it).
  virtual absl::StatusOr<std::optional<ReferenceFrame>> FindReferenceFrame(
      const std::string& scene_hash,
      int width,
      int height,
      int frame,
      const std::string& exclude_job = "",
      int exclude_frame = 0) = 0;
  // Measured agreement (correlation) of a warped reference PI with a frame's own PI, by frame
  // distance, for fitting k_img (Eq. 8).
  virtual absl::Status SaveReuseAgreement(const std::string& scene_hash,
                                          const std::string& machine,
                                          int distance,
                                          double agreement) = 0;
  virtual absl::StatusOr<std::vector<std::pair<double, double>>> ReuseAgreements(
      const std::string& scene_hash, const std::string& machine, int limit) = 0;
  // Current constants of a scene on a machine (scene_hash "" = machine default), if any.
  virtual absl::StatusOr<std::optional<CostConstantsRecord>> GetCostConstants(
      const std::string& scene_hash, const std::string& machine) = 0;
  // Replaces the current constants and appends them to the history.
  virtual absl::Status SaveCostConstants(const CostConstantsRecord& constants) = 0;
  // Newest first.
  virtual absl::StatusOr<std::vector<CostConstantsRecord>> CostConstantsHistory(
      const std::string& scene_hash, const std::string& machine, int limit) = 0;
  // Replaces the complexity summary (and compressed cost map) of a frame.
  virtual absl::Status SaveFrameComplexity(const FrameComplexityRecord& record) = 0;
  virtual absl::StatusOr<std::optional<FrameComplexityRecord>> GetFrameComplexity(
      const std::string& job_id, int frame) = 0;
  // Replaces the performance-image summary of a frame.
  virtual absl::Status SavePerformanceSummary(const std::string& job_id,
                                              int frame,
                                              const std::vector<PerformanceSummary>& channels) = 0;
  // Empty if the frame has none (not rendered yet, or rendered before PIs were recorded).
  virtual absl::StatusOr<std::vector<PerformanceSummary>> GetPerformanceSummary(
      const std::string& job_id, int frame) = 0;
};

}  // namespace rendernode::db

#endif  // RENDERNODE_DB_COST_REPOSITORY_H_
