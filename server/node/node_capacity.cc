#include "server/node/node_capacity.h"

#include <algorithm>
#include <cstdint>

#include <absl/strings/numbers.h>
#include <absl/strings/str_cat.h>

namespace rendernode::server {

std::string_view NodeStateName(NodeState state) {
  switch (state) {
    case NodeState::kUp:
      return "up";
    case NodeState::kDraining:
      return "draining";
    case NodeState::kDrained:
      return "drained";
  }
  return "up";
}

void NodeCapacity::Drain(DrainMode mode) {
  if (!drain_ || mode == DrainMode::kImmediate) {
    drain_ = mode;
  }
}

absl::Status NodeCapacity::Lock(int count) {
  return ChangeLocked(count < 0 ? cores_total_ : count);
}

absl::Status NodeCapacity::Unlock(int count) {
  return ChangeLocked(count < 0 ? -cores_total_ : -count);
}

absl::Status NodeCapacity::ChangeLocked(int delta) {
  if (delta == 0) {
    return absl::InvalidArgumentError("cores must be positive (or -1 for all)");
  }
  // 64-bit: Lock(INT_MAX) twice must not wrap around to "nothing locked".
  locked_ = static_cast<int>(std::clamp<int64_t>(int64_t{locked_} + delta, 0, cores_total_));
  return absl::OkStatus();
}

std::string_view NodeCapacity::pause_reason() const {
  if (drain_) {
    return "draining";
  }
  return locked_ >= cores_total_ ? "all cores locked" : "";
}

NodeState NodeCapacity::state(bool frame_running, bool shutting_down) const {
  if (!drain_ && !shutting_down) {
    return NodeState::kUp;
  }
  return frame_running ? NodeState::kDraining : NodeState::kDrained;
}

std::string NodeCapacity::drain_setting() const {
  return !drain_ ? "" : *drain_ == DrainMode::kLazy ? "lazy" : "immediate";
}

std::string NodeCapacity::locked_setting() const {
  return absl::StrCat(locked_);
}

void NodeCapacity::Restore(const std::optional<std::string>& drain,
                           const std::optional<std::string>& locked) {
  if (drain == "lazy") {
    drain_ = DrainMode::kLazy;
  } else if (drain == "immediate") {
    drain_ = DrainMode::kImmediate;
  }
  int cores = 0;
  if (locked && absl::SimpleAtoi(*locked, &cores)) {
    locked_ = std::clamp(cores, 0, cores_total_);
  }
}

}  // namespace rendernode::server
