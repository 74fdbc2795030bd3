// Deadline-aware frames: before each frame of a job with a deadline, the predicted time of
// the frames left against the time left. When they do not fit, the scene's recommended,
// still-valid idle-time decisions (decisions.h), each within the job's max_error (0: the
// decision's own tau), make them fit:
//   1. technique swaps, least error per share of time saved first, one per object, until the
//      prediction fits (their savings add);
//   2. if the swaps cannot make it, fewer samples instead: the sample decision of the tested
//      frame nearest to this one, scaled to just fit the time left but never below its own
//      ratio (to / from: the count whose error the trials kept within tau). Swaps and fewer
//      samples are not combined: a swap's saving was measured at the job's samples and does
//      not carry to fewer (its per-frame set-up stays).
// When neither makes it, the one that comes closer is applied and the plan says so.
//
// Time is counted in render-thread seconds: the cost model's prediction of the frame, plus the
// scene's per-frame overhead (what frames cost beyond their pixels), times the frames left,
// against the wall seconds left times the render threads. Region sample decisions are not
// applied: a frame has one sample count.
#ifndef RENDERNODE_SERVER_JOBS_DEADLINE_H_
#define RENDERNODE_SERVER_JOBS_DEADLINE_H_

#include <string>
#include <vector>

#include "db/records.h"
#include "renderer/scene/render_settings.h"

namespace rendernode::server {

struct DeadlinePlan {
  bool at_risk = false;              // the frames left do not fit without decisions
  bool met = true;                   // they fit with `applied`
  double predicted_seconds = 0;      // render-thread seconds of the frames left, as asked
  double planned_seconds = 0;        // with `applied`
  double budget_seconds = 0;         // wall seconds left x render threads
  double planned_frame_seconds = 0;  // one frame's predicted seconds with `applied`
  std::vector<db::DecisionRecord> applied;
};

// `frame_seconds`: the predicted render-thread seconds of one frame as the job asks it;
// `overhead_seconds`: what a frame costs beyond that (set-up, writing, learning), which no
// decision reduces. `planned_frame_seconds` of the plan is the first alone, after decisions.
DeadlinePlan PlanDeadline(double frame_seconds,
                          double overhead_seconds,
                          int frames_left,
                          double budget_seconds,
                          int frame,
                          double max_error,
                          const std::vector<db::DecisionRecord>& recommended);

// The job's settings with the decisions applied: per-object technique overrides, and the
// samples per pixel scaled by a sample decision's ratio (at least 1).
void ApplyDecisions(const std::vector<db::DecisionRecord>& applied,
                    renderer::RenderSettings* settings);

// FrameRecord::decisions: one tab-separated line per decision (kind, target, from, to, error,
// saved fraction), then "deadline: ..." when the plan was not met. Decode reads the decisions
// back (a resumed frame renders as it started).
std::string EncodeApplied(const DeadlinePlan& plan);
std::vector<db::DecisionRecord> DecodeApplied(const std::string& text);
// The "deadline: ..." line of the text, empty when the plan was met.
std::string DeadlineNote(const std::string& text);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_DEADLINE_H_
