// The node's capacity as a farm manager controls it (OpenCue RQD style): a drain, lazy or
// immediate, and cores locked away from jobs. Both persist across restarts as node settings.
//
// A value type without locking: its owner (the job manager) serialises access under its own
// mutex, together with the rest of the scheduling state the decisions depend on.
#ifndef RENDERNODE_SERVER_NODE_NODE_CAPACITY_H_
#define RENDERNODE_SERVER_NODE_NODE_CAPACITY_H_

#include <optional>
#include <string>
#include <string_view>

#include <absl/status/status.h>

namespace rendernode::server {

// Up: takes and runs jobs. Draining: a drain was asked for and a frame is still running.
// Drained: a drain was asked for and nothing runs; queued jobs wait for Resume.
enum class NodeState { kUp, kDraining, kDrained };
std::string_view NodeStateName(NodeState state);

// Lazy: finish the running frame, then stop. Immediate: checkpoint the running frame at its
// next sample pass, then stop; it continues from the checkpoint after Resume.
enum class DrainMode { kLazy, kImmediate };

class NodeCapacity {
 public:
  explicit NodeCapacity(int cores_total) : cores_total_(cores_total) {}

  int cores_total() const { return cores_total_; }
  int cores_locked() const { return locked_; }
  // Cores jobs may use now (0 with every core locked).
  int cores_free() const { return cores_total_ > locked_ ? cores_total_ - locked_ : 0; }
  const std::optional<DrainMode>& drain() const { return drain_; }

  // Drains; an immediate drain upgrades a lazy one, never the reverse.
  void Drain(DrainMode mode);
  void Resume() { drain_.reset(); }
  // Locks `count` more cores (all with count < 0) / unlocks them, clamped to [0, total].
  // INVALID_ARGUMENT for count == 0.
  absl::Status Lock(int count);
  absl::Status Unlock(int count);

  // No job or frame may start: drained, or every core locked.
  bool paused() const { return drain_.has_value() || locked_ >= cores_total_; }
  // The running frame must stop at its next sample pass: an immediate drain or no core left.
  bool stop_at_pass() const { return drain_ == DrainMode::kImmediate || locked_ >= cores_total_; }
  // Why the node is paused, for logs ("draining", "all cores locked"); empty when it is not.
  std::string_view pause_reason() const;
  // The node's state given whether a frame runs and whether the process is shutting down.
  NodeState state(bool frame_running, bool shutting_down) const;

  // The persisted form: node settings "drain" ("", "lazy", "immediate") and "locked_cores".
  std::string drain_setting() const;
  std::string locked_setting() const;
  // Restores the persisted form; unknown or malformed values leave the default (up, unlocked).
  void Restore(const std::optional<std::string>& drain, const std::optional<std::string>& locked);

 private:
  absl::Status ChangeLocked(int delta);

  const int cores_total_;
  std::optional<DrainMode> drain_;
  int locked_ = 0;
};

}  // namespace rendernode::server

#endif  // RENDERNODE_SERVER_NODE_NODE_CAPACITY_H_
