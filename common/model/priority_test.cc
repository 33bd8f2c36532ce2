#include "common/model/priority.h"

#include <vector>

#include "gtest/gtest.h"

namespace hanabi {
namespace {

TEST(PriorityTest, NStepRewardStopsAtTheLastStep) {
  const std::vector<float> r = {1, 0, 2, 4};
  // gamma 0.5, n 3: step 0 sums 1 + 0 + 0.25 * 2; step 2 only reaches steps 2 and 3.
  EXPECT_FLOAT_EQ(NStepReward(r, 0, 3, 0.5), 1.5f);
  EXPECT_FLOAT_EQ(NStepReward(r, 2, 3, 0.5), 4.0f);
  EXPECT_FLOAT_EQ(NStepReward(r, 3, 3, 0.5), 4.0f);
  EXPECT_TRUE(NStepBootstraps(0, 4, 3));
  EXPECT_FALSE(NStepBootstraps(1, 4, 3));
}

TEST(PriorityTest, TransitionPriorityIsTheAbsoluteTdError) {
  EXPECT_FLOAT_EQ(TransitionPriority(1, true, 0.5f, 4, 5), 2.0f);
  EXPECT_FLOAT_EQ(TransitionPriority(1, false, 0.5f, 4, 5), 4.0f);
}

TEST(PriorityTest, AggregateUsesTheReferenceFloatConstants) {
  const std::vector<float> p = {1, 3, 2};
  // (1 - 0.9f) in double is 0.10000002384..., not 0.1f.
  const float expected = 0.9f * 3 + static_cast<float>(1.0 - 0.9f) * 6.0f / 3.0f;
  EXPECT_EQ(AggregatePriority(p), expected);
  EXPECT_EQ(AggregatePriority({}), 0.0f);
}

}  // namespace
}  // namespace hanabi
