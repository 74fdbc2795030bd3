// Drain and core-lock decisions, and their persisted form.
#include "server/node/node_capacity.h"

#include <climits>

#include <gtest/gtest.h>

namespace rendernode::server {
namespace {

TEST(NodeCapacityTest, AnImmediateDrainUpgradesALazyOneButNotTheReverse) {
  NodeCapacity c(4);
  EXPECT_FALSE(c.paused());
  c.Drain(DrainMode::kLazy);
  EXPECT_TRUE(c.paused());
  EXPECT_FALSE(c.stop_at_pass());  // a lazy drain lets the running frame finish
  c.Drain(DrainMode::kImmediate);
  EXPECT_TRUE(c.stop_at_pass());
  c.Drain(DrainMode::kLazy);
  EXPECT_EQ(c.drain(), DrainMode::kImmediate);
  c.Resume();
  EXPECT_FALSE(c.paused());
  EXPECT_EQ(c.state(/*frame_running=*/false, /*shutting_down=*/false), NodeState::kUp);
}

TEST(NodeCapacityTest, LockedCoresAreClampedAndAllLockedPauses) {
  NodeCapacity c(4);
  ASSERT_TRUE(c.Lock(3).ok());
  EXPECT_EQ(c.cores_free(), 1);
  EXPECT_FALSE(c.paused());
  ASSERT_TRUE(c.Lock(INT_MAX).ok());
  ASSERT_TRUE(c.Lock(INT_MAX).ok());  // must not wrap around to "nothing locked"
  EXPECT_EQ(c.cores_locked(), 4);
  EXPECT_EQ(c.cores_free(), 0);
  EXPECT_TRUE(c.paused());
  EXPECT_TRUE(c.stop_at_pass());
  EXPECT_EQ(c.pause_reason(), "all cores locked");
  ASSERT_TRUE(c.Unlock(-1).ok());
  EXPECT_EQ(c.cores_locked(), 0);
  EXPECT_TRUE(absl::IsInvalidArgument(c.Lock(0)));
  EXPECT_TRUE(absl::IsInvalidArgument(c.Unlock(0)));
}

TEST(NodeCapacityTest, TheStateDistinguishesDrainingFromDrained) {
  NodeCapacity c(2);
  EXPECT_EQ(c.state(true, /*shutting_down=*/true), NodeState::kDraining);
  c.Drain(DrainMode::kLazy);
  EXPECT_EQ(c.state(true, false), NodeState::kDraining);
  EXPECT_EQ(c.state(false, false), NodeState::kDrained);
  EXPECT_EQ(NodeStateName(NodeState::kDrained), "drained");
}

TEST(NodeCapacityTest, PersistedSettingsRoundTripAndBadOnesAreIgnored) {
  NodeCapacity c(8);
  c.Drain(DrainMode::kImmediate);
  ASSERT_TRUE(c.Lock(5).ok());
  NodeCapacity restored(8);
  restored.Restore(c.drain_setting(), c.locked_setting());
  EXPECT_EQ(restored.drain(), DrainMode::kImmediate);
  EXPECT_EQ(restored.cores_locked(), 5);

  NodeCapacity smaller(2);  // the machine lost cores since: clamp
  smaller.Restore(std::string("lazy"), std::string("5"));
  EXPECT_EQ(smaller.cores_locked(), 2);
  NodeCapacity bad(4);
  bad.Restore(std::string("sideways"), std::string("three"));
  EXPECT_FALSE(bad.drain().has_value());
  EXPECT_EQ(bad.cores_locked(), 0);
}

}  // namespace
}  // namespace rendernode::server
