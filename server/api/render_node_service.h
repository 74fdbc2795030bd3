// The gRPC adapter: validates requests, calls the JobManager, converts to and from the proto
// types. Handlers never render; WatchJob blocks its (sync-server) thread while it streams.
#ifndef RENDERNODE_SERVER_API_RENDER_NODE_SERVICE_H_
#define RENDERNODE_SERVER_API_RENDER_NODE_SERVICE_H_

#include "rendernode/v1/render_node.grpc.pb.h"
#include "server/api/auth.h"
#include "server/api/metrics.h"
#include "server/idle/idle_tester.h"
#include "server/jobs/job_manager.h"

namespace rendernode::server {

class RenderNodeService final : public v1::RenderNode::Service {
 public:
  // `log_dir` holds the per-job log files (see AttachJobLogFiles).
  RenderNodeService(JobManager& jobs,
                    IdleTester& idle,
                    const Authenticator& auth,
                    std::string log_dir,
                    RpcMetrics& metrics)
      : jobs_(jobs), idle_(idle), auth_(auth), log_dir_(std::move(log_dir)), metrics_(metrics) {}

  grpc::Status SubmitJob(grpc::ServerContext* context,
                         const v1::SubmitJobRequest* request,
                         v1::SubmitJobResponse* response) override;
  grpc::Status WatchJob(grpc::ServerContext* context,
                        const v1::WatchJobRequest* request,
                        grpc::ServerWriter<v1::JobEvent>* writer) override;
  grpc::Status GetJob(grpc::ServerContext* context,
                      const v1::GetJobRequest* request,
                      v1::Job* response) override;
  grpc::Status ListJobs(grpc::ServerContext* context,
                        const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;
  grpc::Status CancelJob(grpc::ServerContext* context,
                         const v1::CancelJobRequest* request,
                         v1::Job* response) override;
  grpc::Status GetNodeStatus(grpc::ServerContext* context,
                             const v1::GetNodeStatusRequest* request,
                             v1::NodeStatus* response) override;
  grpc::Status EstimateFrame(grpc::ServerContext* context,
                             const v1::EstimateFrameRequest* request,
                             v1::FrameEstimate* response) override;
  grpc::Status StreamLog(grpc::ServerContext* context,
                         const v1::StreamLogRequest* request,
                         grpc::ServerWriter<v1::LogLine>* writer) override;
  grpc::Status FetchOutput(grpc::ServerContext* context,
                           const v1::FetchOutputRequest* request,
                           grpc::ServerWriter<v1::OutputChunk>* writer) override;
  grpc::Status GetCostConstants(grpc::ServerContext* context,
                                const v1::GetCostConstantsRequest* request,
                                v1::CostConstants* response) override;
  grpc::Status SetCostConstants(grpc::ServerContext* context,
                                const v1::SetCostConstantsRequest* request,
                                v1::CostConstants* response) override;
  grpc::Status GetPerformanceImage(grpc::ServerContext* context,
                                   const v1::GetPerformanceImageRequest* request,
                                   v1::PerformanceImage* response) override;
  grpc::Status UploadScene(grpc::ServerContext* context,
                           grpc::ServerReader<v1::SceneChunk>* reader,
                           v1::SceneBundle* response) override;
  grpc::Status GetNodeReport(grpc::ServerContext* context,
                             const v1::GetNodeReportRequest* request,
                             v1::NodeReport* response) override;
  grpc::Status DrainNode(grpc::ServerContext* context,
                         const v1::DrainNodeRequest* request,
                         v1::NodeReport* response) override;
  grpc::Status ResumeNode(grpc::ServerContext* context,
                          const v1::ResumeNodeRequest* request,
                          v1::NodeReport* response) override;
  grpc::Status LockCores(grpc::ServerContext* context,
                         const v1::LockCoresRequest* request,
                         v1::NodeReport* response) override;
  grpc::Status UnlockCores(grpc::ServerContext* context,
                           const v1::UnlockCoresRequest* request,
                           v1::NodeReport* response) override;
  // Idle-time trials (idle_service.cc).
  grpc::Status GetIdleStatus(grpc::ServerContext* context,
                             const v1::GetIdleStatusRequest* request,
                             v1::IdleStatus* response) override;
  grpc::Status SetIdlePolicy(grpc::ServerContext* context,
                             const v1::SetIdlePolicyRequest* request,
                             v1::IdleStatus* response) override;
  grpc::Status ListTrials(grpc::ServerContext* context,
                          const v1::ListTrialsRequest* request,
                          v1::ListTrialsResponse* response) override;
  grpc::Status ListDecisions(grpc::ServerContext* context,
                             const v1::ListDecisionsRequest* request,
                             v1::ListDecisionsResponse* response) override;

  // Largest EXR GetPerformanceImage returns inline (the server's message limit is set above it).
  static constexpr int64_t kMaxInlineExrBytes = 64 << 20;

 private:
  JobManager& jobs_;
  IdleTester& idle_;
  const Authenticator& auth_;
  std::string log_dir_;
  RpcMetrics& metrics_;
};

// Proto view of a job snapshot (exposed for tests and the CLI's --local mode).
void ToProto(const JobSnapshot& snapshot, v1::Job* job);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_API_RENDER_NODE_SERVICE_H_
