#include "learner/importance_weights.h"

#include <cmath>

#include "gtest/gtest.h"

namespace hanabi::learner {
namespace {

TEST(ImportanceWeightsTest, MatchHandComputedValues) {
  // N = 4, P = {0.5, 0.25, 0.125}: (N P)^-0.6 = {2^-0.6, 1, 2^0.6}; the largest is 2^0.6.
  auto w = ImportanceWeights({0.5, 0.25, 0.125}, 4, 0.6);
  ASSERT_TRUE(w.ok());
  EXPECT_NEAR((*w)[0], std::pow(2.0, -1.2), 1e-12);
  EXPECT_NEAR((*w)[1], std::pow(2.0, -0.6), 1e-12);
  EXPECT_DOUBLE_EQ((*w)[2], 1.0);
}

TEST(ImportanceWeightsTest, BetaZeroGivesUniformWeights) {
  auto w = ImportanceWeights({0.9, 0.01}, 100, 0.0);
  ASSERT_TRUE(w.ok());
  EXPECT_DOUBLE_EQ((*w)[0], 1.0);
  EXPECT_DOUBLE_EQ((*w)[1], 1.0);
}

TEST(ImportanceWeightsTest, RejectsBadInput) {
  EXPECT_FALSE(ImportanceWeights({}, 4, 0.6).ok());
  EXPECT_FALSE(ImportanceWeights({0.0}, 4, 0.6).ok());
  EXPECT_FALSE(ImportanceWeights({1.5}, 4, 0.6).ok());
  EXPECT_FALSE(ImportanceWeights({0.5}, 0, 0.6).ok());
  EXPECT_FALSE(ImportanceWeights({0.5}, 4, 1.5).ok());
}

}  // namespace
}  // namespace hanabi::learner
