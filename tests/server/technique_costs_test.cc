// Per-technique costs learned from rendered frames and kept in the node settings.
#include "server/prediction/technique_costs.h"

#include <map>

#include <gtest/gtest.h>

namespace rendernode::server {
namespace {

class MemorySettings final : public db::NodeSettingsRepository {
 public:
  absl::StatusOr<std::optional<std::string>> GetNodeSetting(const std::string& key) override {
    const auto it = values_.find(key);
    return it == values_.end() ? std::optional<std::string>() : it->second;
  }
  absl::Status SetNodeSetting(const std::string& key, const std::string& value) override {
    values_[key] = value;
    return absl::OkStatus();
  }
  std::map<std::string, std::string> values_;
};

TEST(TechniqueCostsTest, LearnsSecondsPerSampleAsARunningMean) {
  MemorySettings settings;
  TechniqueCosts costs(settings);
  EXPECT_FALSE(costs.SecondsPerSample("path"));
  // 100 pixels at 4 spp in 0.4 s: 1 ms per sample; then 3 ms: the mean of the two frames.
  ASSERT_TRUE(costs.Learn({{"path", 100, 0.4}, {"raster", 0, 0}}, 4).ok());
  ASSERT_TRUE(costs.SecondsPerSample("path"));
  EXPECT_DOUBLE_EQ(*costs.SecondsPerSample("path"), 1e-3);
  EXPECT_FALSE(costs.SecondsPerSample("raster"));  // no pixels: nothing learned
  ASSERT_TRUE(costs.Learn({{"path", 100, 1.2}}, 4).ok());
  EXPECT_NEAR(*costs.SecondsPerSample("path"), 2e-3, 1e-12);
  // After many frames new ones weigh a tenth: the node's cost can drift.
  for (int i = 0; i < 30; ++i) {
    ASSERT_TRUE(costs.Learn({{"path", 100, 0.4}}, 4).ok());
  }
  EXPECT_NEAR(*costs.SecondsPerSample("path"), 1e-3, 1e-4);
  // A damaged value is ignored, not trusted.
  settings.values_["technique_cost.vpl"] = "nonsense";
  EXPECT_FALSE(costs.SecondsPerSample("vpl"));
}

}  // namespace
}  // namespace rendernode::server
