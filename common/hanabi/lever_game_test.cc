#include "common/hanabi/lever_game.h"

#include <set>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

int Play(LeverGameEnv& env, int lever0, int lever1) {
  env.Reset();
  EXPECT_TRUE(env.Step(lever0, lever0).ok());
  EXPECT_EQ(env.Reward(), 0.0f);
  EXPECT_FALSE(env.Terminal());
  EXPECT_TRUE(env.Step(lever1, lever1).ok());
  EXPECT_TRUE(env.Terminal());
  EXPECT_EQ(env.Reward(), static_cast<float>(env.Score()));
  return env.Score();
}

TEST(LeverGameTest, TheSameLeverPaysOneOrPointNineAndDifferentLeversNothing) {
  LeverGameEnv env({});
  for (int a = 0; a < 10; ++a) {
    for (int b = 0; b < 10; ++b) {
      EXPECT_EQ(Play(env, a, b), a != b ? 0 : a == 9 ? 9 : 10) << a << " " << b;
    }
  }
  EXPECT_EQ(env.MaxScore(), 10);
  EXPECT_EQ(env.NumActions(), 11);
}

TEST(LeverGameTest, PlayersSeeNothingAndPickInTurn) {
  LeverGameEnv env({});
  std::vector<float> obs(1);
  for (int step = 0; step < 2; ++step) {
    for (int p = 0; p < 2; ++p) {
      env.WriteObservation(p, absl::MakeSpan(obs));
      EXPECT_EQ(obs, std::vector<float>{1}) << "no player sees the other's pick, nor its seat";
      EXPECT_EQ(env.LegalActions(p), p == step ? 0x3ffu : 0x400u);
    }
    ASSERT_TRUE(env.Step(3, 3).ok());
  }
  EXPECT_EQ(env.LegalActions(0), 0x400u) << "after the game only the no-op";
  EXPECT_THAT(env.Step(0, 0).message(), HasSubstr("the episode has ended"));
  env.Reset();
  EXPECT_THAT(env.Step(10, 0).message(), HasSubstr("action 10 is not legal for player 0"));
  EXPECT_THAT(env.Step(0, -1).message(), HasSubstr("greedy action -1"));
  EXPECT_EQ(env.StepCount(), 0) << "a refused pick changes nothing";
}

TEST(LeverGameTest, OtherPlayShufflesTheNineEqualLeversAndKeepsOnePlayersReal) {
  LeverGameEnv env({.seed = 3, .shuffle_levers = true});
  std::set<std::vector<int>> seen;
  int identity[2] = {0, 0};
  for (int game = 0; game < 400; ++game) {
    env.Reset();
    int identities = 0;
    for (int p = 0; p < 2; ++p) {
      std::vector<int> real;
      for (int l = 0; l < 10; ++l) real.push_back(env.RealLever(p, l));
      EXPECT_EQ(real[9], 9) << "the 0.9 lever has no symmetric partner";
      EXPECT_EQ(std::set<int>(real.begin(), real.end()).size(), 10u) << "a bijection";
      bool is_identity = true;
      for (int l = 0; l < 10; ++l) is_identity = is_identity && real[l] == l;
      identity[p] += is_identity;
      identities += is_identity;
      seen.insert(real);
    }
    EXPECT_GE(identities, 1) << "one player keeps the real levers";
    // The payoff is of the real levers.
    const int a = game % 10, b = (game / 10) % 10;
    const int real_a = env.RealLever(0, a), real_b = env.RealLever(1, b);
    ASSERT_TRUE(env.Step(a, a).ok());
    ASSERT_TRUE(env.Step(b, b).ok());
    EXPECT_EQ(env.Score(), real_a != real_b ? 0 : real_a == 9 ? 9 : 10);
  }
  EXPECT_GT(identity[0], 150);
  EXPECT_GT(identity[1], 150);
  EXPECT_GT(seen.size(), 300u);
}

}  // namespace
}  // namespace hanabi
