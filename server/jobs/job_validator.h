// Turns a client's request into a job the node can run, or says why it cannot: the scene is
// loaded through the confinement check and within the job's memory, every field is checked
// against the node's limits, and errors are redacted for the client. Stores nothing.
// Thread-safe (the resource manager and bundle store are).
#ifndef RENDERNODE_SERVER_JOBS_JOB_VALIDATOR_H_
#define RENDERNODE_SERVER_JOBS_JOB_VALIDATOR_H_

#include <cstdint>
#include <string>

#include <absl/status/status.h>
#include <absl/status/statusor.h>

#include "db/records.h"
#include "renderer/scene/scene.h"
#include "server/bundles/bundle_store.h"
#include "server/bundles/path_policy.h"
#include "server/jobs/job_types.h"
#include "server/node/node_config.h"

namespace rendernode::renderer {
class ResourceManager;
}  // namespace rendernode::renderer

namespace rendernode::server {

// Frame numbers a job may name (the scene format's range).
inline constexpr int64_t kMaxFrameNumber = 1000000;

class JobValidator {
 public:
  // Everything borrowed must outlive the validator.
  JobValidator(const NodeConfig& config,
               const PathPolicy& policy,
               BundleStore& bundles,
               renderer::ResourceManager& resources,
               int64_t frame_memory_limit)
      : config_(config),
        policy_(policy),
        bundles_(bundles),
        resources_(resources),
        frame_memory_limit_(frame_memory_limit) {}

  // Fills `job` (all but its id and times) from the request, the scene's defaults and the
  // node's limits. INVALID_ARGUMENT / NOT_FOUND / PERMISSION_DENIED for a bad request or
  // scene, RESOURCE_EXHAUSTED beyond the limits. Messages may name the state directory: pass
  // them through ForClient.
  absl::Status Validate(const JobRequest& request, db::JobRecord* job) const;

  // Loads a scene a job names: PERMISSION_DENIED outside the allowed roots; the assets of a
  // bundle's scene must stay inside that bundle. `memory_budget` bounds each file read and
  // image decoded (0: the node's frame limit). Errors are as a client may see them.
  absl::StatusOr<renderer::Scene> LoadAllowedScene(const std::string& scene_path,
                                                   int64_t memory_budget = 0) const;

  // `status` as a client may see it: the state directory's path replaced by "<state>".
  absl::Status ForClient(const absl::Status& status) const;

 private:
  // The absolute scene path the request names (directly or by bundle), its text checked.
  absl::StatusOr<std::string> ScenePathOf(const JobRequest& r) const;
  // Resolution, samples, depth and frames: sane, and within the node's limits.
  absl::Status CheckFrameSettings(const db::JobRecord& job) const;
  // The frame's estimated memory against the job's (or the node's) limit.
  absl::Status CheckMemory(const JobRequest& r,
                           const renderer::Scene& scene,
                           db::JobRecord* job) const;
  // The frame's technique and the overrides, checked against the scene's objects.
  absl::Status CheckTechniques(const JobRequest& r,
                               const renderer::Scene& scene,
                               db::JobRecord* job) const;
  absl::Status CheckRegion(const JobRequest& r, db::JobRecord* job) const;
  absl::Status CheckOutputDir(const JobRequest& r, db::JobRecord* job) const;

  const NodeConfig& config_;
  const PathPolicy& policy_;
  BundleStore& bundles_;
  renderer::ResourceManager& resources_;
  const int64_t frame_memory_limit_;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_JOB_VALIDATOR_H_
