#include "server/jobs/deadline.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>

#include <absl/strings/match.h>
#include <absl/strings/numbers.h>
#include <absl/strings/str_cat.h>
#include <absl/strings/str_format.h>
#include <absl/strings/str_split.h>

namespace rendernode::server {
namespace {

// The frame a "frame K" sample decision was tested on; -1 for anything else (regions).
int SampleFrame(const db::DecisionRecord& d) {
  const std::vector<std::string> parts = absl::StrSplit(d.target, ' ');
  int frame = 0;
  return parts.size() == 2 && parts[0] == "frame" && absl::SimpleAtoi(parts[1], &frame) ? frame
                                                                                        : -1;
}

double SampleRatio(const db::DecisionRecord& d) {
  double from = 0, to = 0;
  return absl::SimpleAtod(d.from_choice, &from) && absl::SimpleAtod(d.decision, &to) && from > 0
             ? to / from
             : 1;
}

}  // namespace

DeadlinePlan PlanDeadline(double frame_seconds,
                          double overhead_seconds,
                          int frames_left,
                          double budget_seconds,
                          int frame,
                          double max_error,
                          const std::vector<db::DecisionRecord>& recommended) {
  DeadlinePlan plan;
  const int n = std::max(0, frames_left);
  plan.predicted_seconds = (frame_seconds + overhead_seconds) * n;
  plan.planned_seconds = plan.predicted_seconds;
  plan.planned_frame_seconds = frame_seconds;
  plan.budget_seconds = budget_seconds;
  plan.at_risk = plan.predicted_seconds > budget_seconds;
  if (!plan.at_risk) {
    return plan;
  }
  // Candidates: technique swaps, one per object, and the sample decision of the tested frame
  // nearest to this one; each saving time and within the error allowed.
  std::vector<const db::DecisionRecord*> candidates;
  const db::DecisionRecord* samples = nullptr;
  for (const db::DecisionRecord& d : recommended) {
    const double allowed = max_error > 0 ? max_error : d.tau;
    if (d.status != db::DecisionStatus::kRecommended || d.error > allowed) {
      continue;
    }
    if (d.kind == "samples") {
      const int tested = SampleFrame(d);
      if (tested >= 0 && SampleRatio(d) < 1 &&
          (samples == nullptr ||
           std::abs(tested - frame) < std::abs(SampleFrame(*samples) - frame))) {
        samples = &d;
      }
    } else if (d.kind == "technique" && d.saved_fraction > 0) {
      candidates.push_back(&d);
    }
  }
  // Technique swaps first, least error per share of time saved first, one per object.
  std::stable_sort(candidates.begin(), candidates.end(), [](const auto* a, const auto* b) {
    return a->error / a->saved_fraction < b->error / b->saved_fraction;
  });
  DeadlinePlan swaps = plan;
  std::map<std::string, bool> objects;
  double shed = 0;
  for (const db::DecisionRecord* d : candidates) {
    if (!objects.emplace(d->target, true).second) {
      continue;
    }
    swaps.applied.push_back(*d);
    shed = std::min(0.95, shed + d->saved_fraction);
    swaps.planned_frame_seconds = frame_seconds * (1 - shed);
    swaps.planned_seconds = (swaps.planned_frame_seconds + overhead_seconds) * n;
    if (swaps.planned_seconds <= budget_seconds * (1 + 1e-9)) {
      break;
    }
  }
  swaps.met = swaps.planned_seconds <= budget_seconds * (1 + 1e-9);
  if (swaps.met || samples == nullptr) {
    return swaps;
  }
  // Else fewer samples, alone: a swap's saving was measured at the job's samples and does not
  // carry to fewer (its per-frame set-up stays). No fewer than the time needs: between the
  // decision's count (its error within tau) and the job's, whatever just fits.
  DeadlinePlan fewer = plan;
  const double per_frame = budget_seconds / std::max(1, n) - overhead_seconds;
  const double ratio =
      std::clamp(per_frame / std::max(1e-12, frame_seconds), SampleRatio(*samples), 1.0);
  fewer.applied.push_back(*samples);
  double from = 0;
  if (absl::SimpleAtod(samples->from_choice, &from)) {
    fewer.applied.back().decision = std::to_string(std::max(1L, std::lround(from * ratio)));
  }
  fewer.planned_frame_seconds = frame_seconds * ratio;
  fewer.planned_seconds = (fewer.planned_frame_seconds + overhead_seconds) * n;
  fewer.met = fewer.planned_seconds <= budget_seconds * (1 + 1e-9);
  // The one that comes closer.
  return fewer.planned_seconds < swaps.planned_seconds ? fewer : swaps;
}

void ApplyDecisions(const std::vector<db::DecisionRecord>& applied,
                    renderer::RenderSettings* settings) {
  for (const db::DecisionRecord& d : applied) {
    if (d.kind == "technique") {
      settings->technique_overrides.emplace_back(d.target, d.decision);
    } else if (d.kind == "samples") {
      settings->samples_per_pixel =
          std::max(1, static_cast<int>(std::lround(settings->samples_per_pixel * SampleRatio(d))));
    }
  }
}

std::string EncodeApplied(const DeadlinePlan& plan) {
  std::string text;
  for (const db::DecisionRecord& d : plan.applied) {
    absl::StrAppend(&text, d.kind, "\t", d.target, "\t", d.from_choice, "\t", d.decision, "\t",
                    absl::StrFormat("%.6g\t%.6g", d.error, d.saved_fraction), "\n");
  }
  if (plan.at_risk && !plan.met) {
    absl::StrAppend(&text,
                    absl::StrFormat("deadline: cannot be met even with %d decision(s): predicted "
                                    "%.1f s of rendering, %.1f s left",
                                    plan.applied.size(), plan.planned_seconds, plan.budget_seconds),
                    "\n");
  }
  return text;
}

std::string DeadlineNote(const std::string& text) {
  for (const absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    if (absl::StartsWith(line, "deadline: ")) {
      return std::string(line);
    }
  }
  return "";
}

std::vector<db::DecisionRecord> DecodeApplied(const std::string& text) {
  std::vector<db::DecisionRecord> out;
  for (const absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    const std::vector<std::string> f = absl::StrSplit(line, '\t');
    if (f.size() != 6) {
      continue;  // the deadline note
    }
    db::DecisionRecord d;
    d.kind = f[0];
    d.target = f[1];
    d.from_choice = f[2];
    d.decision = f[3];
    (void)absl::SimpleAtod(f[4], &d.error);
    (void)absl::SimpleAtod(f[5], &d.saved_fraction);
    d.status = db::DecisionStatus::kRecommended;
    out.push_back(d);
  }
  return out;
}

}  // namespace rendernode::server
