// RenderNodeService's idle-time trial RPCs.
#include <absl/strings/str_cat.h>

#include "common/status_macros.h"
#include "server/api/render_node_service.h"
#include "server/api/rpc_guard.h"

namespace rendernode::server {
namespace {

void FillIdleStatus(const IdleStatus& s, v1::IdleStatus* out) {
  out->set_enabled(s.enabled);
  out->set_state(s.state);
  for (const std::string& r : s.running) {
    out->add_running(r);
  }
  out->set_progress(s.progress);
  out->set_planned(s.planned);
  out->set_trials_done(s.trials_done);
  out->set_seconds_used(s.seconds_used);
  out->set_preemptions(s.preemptions);
  out->set_preempt_p50_seconds(s.preempt_p50);
  out->set_preempt_p99_seconds(s.preempt_p99);
  out->set_preempt_max_seconds(s.preempt_max);
  out->set_trials_this_run(s.trials_this_run);
}

}  // namespace

grpc::Status RenderNodeService::GetIdleStatus(grpc::ServerContext* context,
                                              const v1::GetIdleStatusRequest* request,
                                              v1::IdleStatus* response) {
  return Guard(auth_, metrics_, context, "GetIdleStatus", [&]() -> absl::Status {
    FillIdleStatus(idle_.Status(), response);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::SetIdlePolicy(grpc::ServerContext* context,
                                              const v1::SetIdlePolicyRequest* request,
                                              v1::IdleStatus* response) {
  return Guard(auth_, metrics_, context, "SetIdlePolicy", [&]() -> absl::Status {
    if (request->permission() != v1::SetIdlePolicyRequest::PERMISSION_UNCHANGED) {
      if (request->scene_path().empty()) {
        return absl::InvalidArgumentError("scene_path: which scene to allow or deny");
      }
      RN_RETURN_IF_ERROR(
          idle_.SetPermission(request->scene_path(),
                              request->permission() == v1::SetIdlePolicyRequest::PERMISSION_ALLOW));
    } else if (!request->scene_path().empty()) {
      return absl::InvalidArgumentError("scene_path given without a permission to set");
    }
    if (request->tests() != v1::SetIdlePolicyRequest::SWITCH_UNCHANGED) {
      RN_RETURN_IF_ERROR(idle_.SetEnabled(request->tests() == v1::SetIdlePolicyRequest::SWITCH_ON));
    }
    FillIdleStatus(idle_.Status(), response);
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::ListTrials(grpc::ServerContext* context,
                                           const v1::ListTrialsRequest* request,
                                           v1::ListTrialsResponse* response) {
  return Guard(auth_, metrics_, context, "ListTrials", [&]() -> absl::Status {
    if (request->limit() < 0) {
      return absl::InvalidArgumentError(absl::StrCat("limit must be >= 0, got ", request->limit()));
    }
    RN_ASSIGN_OR_RETURN(
        const std::vector<db::TrialRecord> trials,
        idle_.ListTrials(request->scene_path(), request->limit() == 0 ? 100 : request->limit()));
    for (const db::TrialRecord& t : trials) {
      v1::Trial* p = response->add_trials();
      p->set_id(t.id);
      p->set_scene_path(t.scene_path);
      p->set_job_id(t.job_id);
      p->set_frame(t.frame);
      p->set_kind(t.kind);
      p->set_target(t.target);
      p->set_from_choice(t.from_choice);
      p->set_to_choice(t.to_choice);
      p->set_metric(t.metric);
      p->set_tau(t.tau);
      p->set_error(t.error);
      p->set_target_error(t.target_error);
      p->set_ssim(t.ssim);
      p->set_seconds_saved(t.seconds_saved);
      p->set_seconds_spent(t.seconds_spent);
      p->set_renders(t.renders);
      p->set_method(t.method);
      p->set_created_at(t.created_at);
    }
    return absl::OkStatus();
  });
}

grpc::Status RenderNodeService::ListDecisions(grpc::ServerContext* context,
                                              const v1::ListDecisionsRequest* request,
                                              v1::ListDecisionsResponse* response) {
  return Guard(auth_, metrics_, context, "ListDecisions", [&]() -> absl::Status {
    if (request->scene_path().empty()) {
      return absl::InvalidArgumentError("scene_path: whose decisions to list");
    }
    RN_ASSIGN_OR_RETURN(const std::vector<db::DecisionRecord> decisions,
                        idle_.ListDecisions(request->scene_path()));
    for (const db::DecisionRecord& d : decisions) {
      v1::Decision* p = response->add_decisions();
      p->set_kind(d.kind);
      p->set_target(d.target);
      p->set_from_choice(d.from_choice);
      p->set_decision(d.decision);
      p->set_metric(d.metric);
      p->set_tau(d.tau);
      p->set_error(d.error);
      p->set_seconds_saved(d.seconds_saved);
      p->set_frames(d.frames);
      p->set_agreeing(d.agreeing);
      p->set_confidence(d.confidence);
      p->set_status(std::string(db::ToString(d.status)));
      p->set_updated_at(d.updated_at);
    }
    return absl::OkStatus();
  });
}

}  // namespace rendernode::server
