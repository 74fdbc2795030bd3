// One frame of a job, end to end: resume (from its checkpoint) -> predict (its cost, to order
// the tiles) -> render -> write (its outputs) -> learn (performance summary, reuse agreement,
// cost-model constants). The scheduler (JobManager) decides which frame runs when; the pipeline
// runs it, reporting back through a FrameHost. Behind an interface so that scheduler tests can
// use a fake that renders nothing.
#ifndef RENDERNODE_SERVER_JOBS_FRAME_PIPELINE_H_
#define RENDERNODE_SERVER_JOBS_FRAME_PIPELINE_H_

#include <cstdint>
#include <memory>
#include <string>

#include "db/job_store.h"
#include "db/records.h"
#include "renderer/scene/render_settings.h"
#include "server/jobs/job_types.h"

namespace rendernode::renderer {
class CancellationToken;
class Renderer;
struct Scene;
}  // namespace rendernode::renderer

namespace rendernode::server {

class CostEstimator;
class PathPolicy;
struct NodeConfig;

// What a frame in flight reads from and reports to the node. Called from render threads as
// well as the worker: implementations must be thread-safe and quick.
class FrameHost {
 public:
  virtual ~FrameHost() = default;
  // Progress of the running frame; a report for another frame number starts afresh.
  virtual void ReportLive(const LiveFrame& live) = 0;
  // The estimated memory of the frame about to render.
  virtual void ReportEstimate(int64_t bytes) = 0;
  // Something watchers may want to see changed (a frame's record was stored).
  virtual void Changed() = 0;
  // Whether the frame must stop at its next sample pass (drain, shutdown, every core locked).
  virtual bool StopAtPass() = 0;
  // Render threads for the next sample pass.
  virtual int PassThreads() = 0;
  // Whether a cancellation of the running frame came from a shutdown (the frame then runs
  // again later) rather than from its job being cancelled.
  virtual bool ShutdownCancelled() = 0;
};

struct FrameTask {
  const db::JobRecord& job;
  const renderer::Scene& scene;  // loaded for this run of the job
  db::FrameRecord frame;         // as stored: PENDING (or RUNNING after a crash)
  renderer::CancellationToken* cancel = nullptr;
};

class FramePipeline {
 public:
  virtual ~FramePipeline() = default;
  // Runs the frame and returns its final record, already stored: DONE, FAILED (error set),
  // CANCELLED, or PENDING (stopped at a sample pass for a drain, a shutdown or locked cores;
  // it runs again, from its checkpoint when one was written).
  virtual db::FrameRecord Run(const FrameTask& task, FrameHost& host) = 0;
};

// The pipeline that renders: everything borrowed must outlive it.
std::unique_ptr<FramePipeline> MakeRenderPipeline(db::JobStore& store,
                                                  renderer::Renderer& renderer,
                                                  CostEstimator& estimator,
                                                  const PathPolicy& policy,
                                                  const NodeConfig& config,
                                                  int64_t frame_memory_limit);

// The render settings a stored job asks for (the technique's own defaults elsewhere).
renderer::RenderSettings SettingsFor(const db::JobRecord& job,
                                     const renderer::RenderSettings& scene_settings);
// Where frame `frame` of job `job_id` checkpoints under the state directory.
std::string CheckpointPath(const std::string& state_dir, const std::string& job_id, int frame);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_FRAME_PIPELINE_H_
