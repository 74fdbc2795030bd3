// Deadline-aware frames: which decisions a frame at risk applies, in what order, within what
// error, and how they are recorded.
#include "server/jobs/deadline.h"

#include <gtest/gtest.h>

namespace rendernode::server {
namespace {

db::DecisionRecord Swap(const std::string& object,
                        const std::string& to,
                        double error,
                        double fraction) {
  db::DecisionRecord d;
  d.kind = "technique";
  d.target = object;
  d.from_choice = "path";
  d.decision = to;
  d.error = error;
  d.saved_fraction = fraction;
  d.tau = 0.05;
  d.status = db::DecisionStatus::kRecommended;
  return d;
}

db::DecisionRecord Samples(int frame, int from, int to, double error) {
  db::DecisionRecord d = Swap("", "", error, 1 - static_cast<double>(to) / from);
  d.kind = "samples";
  d.target = "frame " + std::to_string(frame);
  d.from_choice = std::to_string(from);
  d.decision = std::to_string(to);
  return d;
}

TEST(DeadlineTest, NothingIsAppliedWhenTheFramesFit) {
  const DeadlinePlan plan = PlanDeadline(10, 0, 5, 60, 1, 0, {Swap("floor", "vpl", 0.01, 0.5)});
  EXPECT_FALSE(plan.at_risk);
  EXPECT_TRUE(plan.met);
  EXPECT_TRUE(plan.applied.empty());
  EXPECT_EQ(EncodeApplied(plan), "");
}

TEST(DeadlineTest, LeastErrorPerTimeSavedFirstUntilThePredictionFits) {
  // 5 frames of 10 s, 40 s left: 20% must go.
  const std::vector<db::DecisionRecord> decisions = {
      Swap("wall", "irradiance_cache", 0.04, 0.2),   // 0.2 per unit saved
      Swap("floor", "irradiance_cache", 0.01, 0.1),  // 0.1 per unit saved: first
      Swap("floor", "vpl", 0.005, 0.01),             // 0.5 per unit: floor is already taken
      Swap("ball", "raster", 0.2, 0.9),              // over tau: never
  };
  const DeadlinePlan plan = PlanDeadline(10, 0, 5, 40, 1, 0, decisions);
  EXPECT_TRUE(plan.at_risk);
  EXPECT_TRUE(plan.met);
  ASSERT_EQ(plan.applied.size(), 2u);
  EXPECT_EQ(plan.applied[0].target, "floor");
  EXPECT_EQ(plan.applied[0].decision, "irradiance_cache");
  EXPECT_EQ(plan.applied[1].target, "wall");
  EXPECT_NEAR(plan.planned_seconds, 50 * 0.7, 1e-9);
  // A tighter max_error leaves the wall out, and the plan says it cannot make it.
  const DeadlinePlan strict = PlanDeadline(10, 0, 5, 40, 1, 0.02, decisions);
  ASSERT_EQ(strict.applied.size(), 1u);
  EXPECT_FALSE(strict.met);
  EXPECT_NE(EncodeApplied(strict).find("deadline: cannot be met even with 1 decision(s)"),
            std::string::npos);
}

TEST(DeadlineTest, TheNearestTestedFramesSampleCountScalesTheRest) {
  const std::vector<db::DecisionRecord> decisions = {
      Samples(1, 16, 8, 0.03), Samples(10, 16, 4, 0.04), Samples(12, 16, 12, 0.01)};
  // Frame 9 is nearest to frame 10's test, which allows 16 -> 4 samples; the time needs only
  // half: 16 -> 8, no fewer.
  const DeadlinePlan plan = PlanDeadline(10, 0, 4, 20, 9, 0, decisions);
  ASSERT_EQ(plan.applied.size(), 1u);
  EXPECT_EQ(plan.applied[0].target, "frame 10");
  EXPECT_EQ(plan.applied[0].decision, "8");
  EXPECT_TRUE(plan.met);
  EXPECT_NEAR(plan.planned_seconds, 20, 1e-9);
  renderer::RenderSettings s;
  s.samples_per_pixel = 32;  // a job at other settings keeps the ratio
  ApplyDecisions(plan.applied, &s);
  EXPECT_EQ(s.samples_per_pixel, 16);
  // A tighter deadline takes the decision's whole ratio, and no more.
  const DeadlinePlan tight = PlanDeadline(10, 0, 4, 5, 9, 0, decisions);
  EXPECT_EQ(tight.applied[0].decision, "4");
  EXPECT_FALSE(tight.met);
  // A per-frame overhead no decision reduces leaves less for the samples: 2.5 s of 5 s a frame.
  const DeadlinePlan costly = PlanDeadline(10, 2.5, 4, 20, 9, 0, decisions);
  EXPECT_EQ(costly.applied[0].decision, "4");
  EXPECT_TRUE(costly.met);
  EXPECT_NEAR(costly.planned_frame_seconds, 2.5, 1e-9);
}

TEST(DeadlineTest, SwapsAndFewerSamplesAreNotCombined) {
  const std::vector<db::DecisionRecord> decisions = {Swap("floor", "irradiance_cache", 0.01, 0.2),
                                                     Samples(1, 16, 4, 0.04)};
  // Swaps make it: no samples taken.
  const DeadlinePlan swap = PlanDeadline(10, 0, 4, 35, 1, 0, decisions);
  ASSERT_EQ(swap.applied.size(), 1u);
  EXPECT_EQ(swap.applied[0].kind, "technique");
  EXPECT_TRUE(swap.met);
  // They cannot: fewer samples alone, scaled to fit.
  const DeadlinePlan fewer = PlanDeadline(10, 0, 4, 20, 1, 0, decisions);
  ASSERT_EQ(fewer.applied.size(), 1u);
  EXPECT_EQ(fewer.applied[0].kind, "samples");
  EXPECT_EQ(fewer.applied[0].decision, "8");
  EXPECT_TRUE(fewer.met);
}

TEST(DeadlineTest, AppliedDecisionsRoundTripAndApply) {
  DeadlinePlan plan;
  plan.at_risk = true;
  plan.met = false;
  plan.applied = {Swap("floor", "irradiance_cache", 0.0125, 0.3), Samples(3, 64, 16, 0.02)};
  const std::vector<db::DecisionRecord> back = DecodeApplied(EncodeApplied(plan));
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].target, "floor");
  EXPECT_EQ(back[0].decision, "irradiance_cache");
  EXPECT_DOUBLE_EQ(back[0].error, 0.0125);
  EXPECT_DOUBLE_EQ(back[0].saved_fraction, 0.3);
  EXPECT_EQ(back[1].kind, "samples");
  renderer::RenderSettings s;
  s.samples_per_pixel = 64;
  ApplyDecisions(back, &s);
  EXPECT_EQ(s.samples_per_pixel, 16);
  ASSERT_EQ(s.technique_overrides.size(), 1u);
  EXPECT_EQ(s.technique_overrides[0],
            (std::pair<std::string, std::string>{"floor", "irradiance_cache"}));
}

}  // namespace
}  // namespace rendernode::server
