#include "server/prediction/technique_costs.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <absl/strings/str_cat.h>

#include "common/status_macros.h"

namespace rendernode::server {
namespace {

std::string Key(const std::string& technique) {
  return absl::StrCat("technique_cost.", technique);
}

// "<seconds per sample> <frames>"; empty for a missing or malformed value.
std::optional<std::pair<double, double>> Parse(const std::optional<std::string>& value) {
  double mean = 0, frames = 0;
  if (!value || std::sscanf(value->c_str(), "%lf %lf", &mean, &frames) != 2 ||
      !std::isfinite(mean) || !(mean >= 0) || !(frames >= 1)) {
    return std::nullopt;
  }
  return std::pair{mean, frames};
}

}  // namespace

absl::Status TechniqueCosts::Learn(const std::vector<renderer::TechniqueShare>& shares,
                                   double samples_per_pixel) {
  for (const renderer::TechniqueShare& share : shares) {
    if (share.pixels <= 0 || !(share.seconds > 0) || !(samples_per_pixel >= 1)) {
      continue;
    }
    const double measured = share.seconds / (static_cast<double>(share.pixels) * samples_per_pixel);
    RN_ASSIGN_OR_RETURN(const std::optional<std::string> stored,
                        store_.GetNodeSetting(Key(share.name)));
    const auto before = Parse(stored);
    // A running mean over the first frames, then an exponential one (the node changes).
    const double frames = before ? before->second + 1 : 1;
    const double weight = std::max(1 / frames, 0.1);
    const double mean = before ? before->first + weight * (measured - before->first) : measured;
    RN_RETURN_IF_ERROR(
        store_.SetNodeSetting(Key(share.name), absl::StrCat(mean, " ", std::min(frames, 1e6))));
  }
  return absl::OkStatus();
}

std::optional<double> TechniqueCosts::SecondsPerSample(const std::string& technique) {
  const absl::StatusOr<std::optional<std::string>> stored = store_.GetNodeSetting(Key(technique));
  if (!stored.ok()) {
    return std::nullopt;
  }
  const auto parsed = Parse(*stored);
  return parsed ? std::optional<double>(parsed->first) : std::nullopt;
}

}  // namespace rendernode::server
