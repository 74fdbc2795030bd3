#include "db/records.h"

#include <array>
#include <utility>

namespace rendernode::db {
namespace {

constexpr std::array<std::pair<JobState, std::string_view>, 5> kJobStates = {{
    {JobState::kQueued, "queued"},
    {JobState::kRunning, "running"},
    {JobState::kSucceeded, "succeeded"},
    {JobState::kFailed, "failed"},
    {JobState::kCancelled, "cancelled"},
}};

constexpr std::array<std::pair<FrameState, std::string_view>, 5> kFrameStates = {{
    {FrameState::kPending, "pending"},
    {FrameState::kRunning, "running"},
    {FrameState::kDone, "done"},
    {FrameState::kFailed, "failed"},
    {FrameState::kCancelled, "cancelled"},
}};

constexpr std::array<std::pair<DecisionStatus, std::string_view>, 3> kDecisionStates = {{
    {DecisionStatus::kRecommended, "recommended"},
    {DecisionStatus::kRejected, "rejected"},
    {DecisionStatus::kStale, "stale"},
}};

template <typename Enum, size_t N>
std::string_view Name(const std::array<std::pair<Enum, std::string_view>, N>& table, Enum value) {
  for (const auto& [e, name] : table) {
    if (e == value) {
      return name;
    }
  }
  return "unknown";
}

template <typename Enum, size_t N>
std::optional<Enum> Parse(const std::array<std::pair<Enum, std::string_view>, N>& table,
                          std::string_view text) {
  for (const auto& [e, name] : table) {
    if (name == text) {
      return e;
    }
  }
  return std::nullopt;
}

}  // namespace

std::string_view ToString(JobState state) {
  return Name(kJobStates, state);
}
std::string_view ToString(FrameState state) {
  return Name(kFrameStates, state);
}
std::optional<JobState> ParseJobState(std::string_view text) {
  return Parse(kJobStates, text);
}
std::optional<FrameState> ParseFrameState(std::string_view text) {
  return Parse(kFrameStates, text);
}
std::string_view ToString(DecisionStatus status) {
  return Name(kDecisionStates, status);
}
std::optional<DecisionStatus> ParseDecisionStatus(std::string_view text) {
  return Parse(kDecisionStates, text);
}

}  // namespace rendernode::db
