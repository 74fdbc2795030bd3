// Decisions from trials: what the trials of one choice (a scene's object moved to a technique,
// or a frame or region rendered at fewer samples) add up to, and whether a stored decision
// still holds for the scene as it is now.
//   - A choice is recommended when every frame tried met tau and it saves at least 5% of the
//     frame's time on average (less is within the timing noise of two renders),
//     rejected otherwise (a sample count above the frame's is a finding, not a saving); confidence
//     is agreeing frames / (frames + 1), so one frame alone is never certain.
//   - A decision goes stale when what it depends on changed: a technique swap on its object's
//     material or geometry, every decision on the camera and lights (the visibility hash), a
//     sample count on any object (samples decisions record hashes over all objects).
#ifndef RENDERNODE_SERVER_JOBS_DECISIONS_H_
#define RENDERNODE_SERVER_JOBS_DECISIONS_H_

#include <set>
#include <string>
#include <vector>

#include "db/records.h"
#include "renderer/scene/scene.h"
#include "server/jobs/scene_hashes.h"

namespace rendernode::server {

// The trials (of one scene, kind, target and to_choice; any order) folded into a decision:
// the newest trial of every frame counts.
db::DecisionRecord Decide(const std::vector<db::TrialRecord>& trials, double now);

// The techniques that lose on a scene: at least `min_trials` swaps to them were tried there
// (any objects, the scene as it is now: `visibility_hash` matches) and not one saved 5% of its
// frame. The idle tester plans no more swaps to them on that scene; an edit that changes the
// visibility hash (camera, lights) gives them another chance.
std::set<std::string> LosingTechniques(const std::vector<db::TrialRecord>& trials,
                                       const std::string& visibility_hash,
                                       int min_trials = 3);

// The hashes a trial of `kind` on `target` depends on, for the scene as loaded.
struct TrialDependencies {
  std::string object_hash, material_hash, visibility_hash;
};
TrialDependencies DependenciesOf(const renderer::Scene& scene,
                                 const SceneHashes& hashes,
                                 const std::string& kind,
                                 const std::string& target);

// Whether `decision` no longer holds for the scene (hashes as now).
bool IsStale(const db::DecisionRecord& decision,
             const renderer::Scene& scene,
             const SceneHashes& hashes);

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_JOBS_DECISIONS_H_
