#include "common/hanabi/matrix_game.h"

#include <algorithm>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

int Play(MatrixGameEnv* env, int card0, int card1, int a0, int a1) {
  EXPECT_TRUE(env->ResetWithCards(card0, card1).ok());
  EXPECT_TRUE(env->Step(a0, a0).ok());
  EXPECT_EQ(env->Reward(), 0.0f);
  EXPECT_TRUE(env->Step(a1, a1).ok());
  EXPECT_TRUE(env->Terminal());
  return env->Score();
}

TEST(MatrixGameTest, PayoffsAreTheBadTable) {
  MatrixGameEnv env(MatrixGameOptions{});
  // Rows action0, columns action1, per (card0, card1), as in the BAD paper.
  const int table[2][2][3][3] = {
      {{{10, 0, 0}, {4, 8, 4}, {10, 0, 0}}, {{0, 0, 10}, {4, 8, 4}, {0, 0, 10}}},
      {{{0, 0, 10}, {4, 8, 4}, {0, 0, 0}}, {{10, 0, 0}, {4, 8, 4}, {10, 0, 0}}},
  };
  for (int c0 = 0; c0 < 2; ++c0) {
    for (int c1 = 0; c1 < 2; ++c1) {
      for (int a0 = 0; a0 < 3; ++a0) {
        for (int a1 = 0; a1 < 3; ++a1) {
          EXPECT_EQ(Play(&env, c0, c1, a0, a1), table[c0][c1][a0][a1]);
          EXPECT_EQ(env.Reward(), table[c0][c1][a0][a1]);
        }
      }
    }
  }
}

TEST(MatrixGameTest, MiddleScoresEightAndTheBestJointPolicyScoresTen) {
  MatrixGameEnv env(MatrixGameOptions{});
  double middle = 0;
  for (int c0 = 0; c0 < 2; ++c0) {
    for (int c1 = 0; c1 < 2; ++c1) middle += Play(&env, c0, c1, 1, 1) / 4.0;
  }
  EXPECT_EQ(middle, 8.0);
  // Every deterministic pair of policies: player 0 maps its card to an action (9 policies),
  // player 1 maps (its card, action0) to an action (3^6 policies).
  double best = 0;
  for (int p0 = 0; p0 < 9; ++p0) {
    for (int p1 = 0; p1 < 729; ++p1) {
      double value = 0;
      for (int c0 = 0; c0 < 2; ++c0) {
        for (int c1 = 0; c1 < 2; ++c1) {
          const int a0 = c0 == 0 ? p0 % 3 : p0 / 3;
          int code = p1;
          for (int k = 0; k < c1 * 3 + a0; ++k) code /= 3;
          value += MatrixGameEnv::kPayoff[c0][c1][a0][code % 3] / 4.0;
        }
      }
      best = std::max(best, value);
    }
  }
  EXPECT_EQ(best, 10.0);
}

TEST(MatrixGameTest, ObservationsShowOwnCardSeatAndPlayerZerosActions) {
  MatrixGameEnv env(MatrixGameOptions{});
  ASSERT_TRUE(env.ResetWithCards(1, 0).ok());
  std::vector<float> obs(10);
  env.WriteObservation(0, absl::MakeSpan(obs));
  EXPECT_EQ(obs, (std::vector<float>{0, 1, 1, 0, 0, 0, 0, 0, 0, 0}));
  env.WriteObservation(1, absl::MakeSpan(obs));
  EXPECT_EQ(obs, (std::vector<float>{1, 0, 0, 1, 0, 0, 0, 0, 0, 0}));
  ASSERT_TRUE(env.Step(2, 0).ok());  // executes 2, greedy was 0
  env.WriteObservation(1, absl::MakeSpan(obs));
  EXPECT_EQ(obs, (std::vector<float>{1, 0, 0, 1, 0, 0, 1, 1, 0, 0}));

  MatrixGameOptions no_greedy;
  no_greedy.greedy_action_input = false;
  MatrixGameEnv iql(no_greedy);
  ASSERT_TRUE(iql.ResetWithCards(1, 0).ok());
  ASSERT_TRUE(iql.Step(2, 0).ok());
  iql.WriteObservation(1, absl::MakeSpan(obs));
  EXPECT_EQ(obs, (std::vector<float>{1, 0, 0, 1, 0, 0, 1, 0, 0, 0}));
}

TEST(MatrixGameTest, LegalMasksAndErrors) {
  MatrixGameEnv env(MatrixGameOptions{});
  EXPECT_EQ(env.NumActions(), 4);
  EXPECT_EQ(env.LegalActions(0), 0b0111u);
  EXPECT_EQ(env.LegalActions(1), 0b1000u);
  EXPECT_THAT(env.Step(3, 0).message(), HasSubstr("action 3 is not legal"));
  ASSERT_TRUE(env.Step(0, 0).ok());
  EXPECT_EQ(env.CurrentPlayer(), 1);
  EXPECT_EQ(env.LegalActions(0), 0b1000u);
  ASSERT_TRUE(env.Step(0, 0).ok());
  EXPECT_THAT(env.Step(0, 0).message(), HasSubstr("ended"));
  EXPECT_THAT(env.ResetWithCards(2, 0).message(), HasSubstr("must be 0 or 1"));
}

TEST(MatrixGameTest, RandomDealsAreUniform) {
  MatrixGameEnv env(MatrixGameOptions{});
  int counts[2][2] = {};
  for (int i = 0; i < 40000; ++i) {
    env.Reset();
    ++counts[env.card(0)][env.card(1)];
  }
  for (auto& row : counts) {
    for (int c : row) EXPECT_NEAR(c, 10000, 400);  // about 4 standard deviations
  }
}

}  // namespace
}  // namespace hanabi
