#include "server/jobs/decisions.h"

#include <algorithm>
#include <map>

#include "renderer/core/content_hash.h"

namespace rendernode::server {
namespace {

// Savings below this share of the frame are within the timing noise of two renders.
constexpr double kMinSaving = 0.05;

}  // namespace

std::set<std::string> LosingTechniques(const std::vector<db::TrialRecord>& trials,
                                       const std::string& visibility_hash,
                                       int min_trials) {
  std::map<std::string, std::pair<int, bool>> tried;  // technique: trials, any saved enough
  for (const db::TrialRecord& t : trials) {
    if (t.kind != "technique" || t.visibility_hash != visibility_hash) {
      continue;
    }
    auto& [count, saved] = tried[t.to_choice];
    ++count;
    saved = saved || (t.frame_seconds > 0 && t.seconds_saved >= kMinSaving * t.frame_seconds);
  }
  std::set<std::string> losing;
  for (const auto& [technique, result] : tried) {
    if (result.first >= min_trials && !result.second) {
      losing.insert(technique);
    }
  }
  return losing;
}

db::DecisionRecord Decide(const std::vector<db::TrialRecord>& trials, double now) {
  db::DecisionRecord d;
  d.updated_at = now;
  if (trials.empty()) {
    return d;
  }
  // The newest trial of each frame.
  std::map<std::pair<std::string, int>, const db::TrialRecord*> newest;
  for (const db::TrialRecord& t : trials) {
    const db::TrialRecord*& slot = newest[{t.job_id, t.frame}];
    if (slot == nullptr || t.id > slot->id) {
      slot = &t;
    }
  }
  const db::TrialRecord* last = nullptr;
  double saved = 0, frame_seconds = 0;
  for (const auto& [key, t] : newest) {
    ++d.frames;
    d.agreeing += t->target_error <= t->tau ? 1 : 0;
    d.error = std::max(d.error, t->target_error);
    saved += t->seconds_saved;
    frame_seconds += t->frame_seconds;
    if (last == nullptr || t->id > last->id) {
      last = t;
    }
  }
  d.scene_path = last->scene_path;
  d.scene_hash = last->scene_hash;
  d.kind = last->kind;
  d.target = last->target;
  d.from_choice = last->from_choice;
  d.decision = last->to_choice;
  d.metric = last->metric;
  d.tau = last->tau;
  d.seconds_saved = saved / d.frames;
  d.saved_fraction = frame_seconds > 0 ? saved / frame_seconds : 0;
  d.confidence = static_cast<double>(d.agreeing) / (d.frames + 1);
  // Safe on every frame tried, and cheaper by more than timing noise (5% of the frame).
  d.status = d.agreeing == d.frames && d.seconds_saved > 0 && d.saved_fraction >= kMinSaving
                 ? db::DecisionStatus::kRecommended
                 : db::DecisionStatus::kRejected;
  d.object_hash = last->object_hash;
  d.material_hash = last->material_hash;
  d.visibility_hash = last->visibility_hash;
  return d;
}

TrialDependencies DependenciesOf(const renderer::Scene& scene,
                                 const SceneHashes& hashes,
                                 const std::string& kind,
                                 const std::string& target) {
  TrialDependencies deps;
  deps.visibility_hash = hashes.visibility;
  if (kind == "technique") {
    const int i = hashes.ObjectIndex(scene, target);
    if (i >= 0) {
      deps.object_hash = hashes.object[static_cast<size_t>(i)];
      deps.material_hash = hashes.material[static_cast<size_t>(i)];
    }
    return deps;
  }
  // A sample count depends on everything in view.
  std::string objects, materials;
  for (size_t i = 0; i < hashes.object.size(); ++i) {
    objects += hashes.object[i];
    materials += hashes.material[i];
  }
  deps.object_hash = renderer::Sha256Hex(objects).substr(0, 16);
  deps.material_hash = renderer::Sha256Hex(materials).substr(0, 16);
  return deps;
}

bool IsStale(const db::DecisionRecord& decision,
             const renderer::Scene& scene,
             const SceneHashes& hashes) {
  const TrialDependencies now = DependenciesOf(scene, hashes, decision.kind, decision.target);
  return now.object_hash != decision.object_hash || now.material_hash != decision.material_hash ||
         now.visibility_hash != decision.visibility_hash;
}

}  // namespace rendernode::server
