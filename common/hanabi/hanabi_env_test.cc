#include "common/hanabi/hanabi_env.h"

#include <algorithm>
#include <memory>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

std::unique_ptr<HanabiEnv> MakeEnv(int players = 2, int64_t seed = 1, int max_len = 80,
                                   ObservationKind kind = ObservationKind::kSad) {
  HanabiEnvOptions options;
  options.params.players = players;
  options.params.seed = seed;
  options.max_episode_length = max_len;
  options.observation = kind;
  auto env = HanabiEnv::Create(options);
  EXPECT_TRUE(env.ok()) << env.status();
  return *std::move(env);
}

TEST(HanabiEnvTest, ActionsIncludeTheNoOpOfNonActingPlayers) {
  auto env = MakeEnv();
  env->Reset();
  EXPECT_EQ(env->NumActions(), 21);
  EXPECT_EQ(env->ObservationSize(), 838);
  EXPECT_EQ(env->AuxTargetSize(), 15);
  std::vector<float> mask(21);
  env->WriteLegalMask(1, absl::MakeSpan(mask));
  for (int a = 0; a < 20; ++a) EXPECT_EQ(mask[a], 0.0f);
  EXPECT_EQ(mask[20], 1.0f);
  env->WriteLegalMask(0, absl::MakeSpan(mask));
  EXPECT_EQ(mask[20], 0.0f) << "the acting player has no no-op";
  float legal = 0;
  for (float m : mask) legal += m;
  EXPECT_GT(legal, 0.0f);
  EXPECT_EQ(MakeEnv(3, 1, 80, ObservationKind::kBelief)->ObservationSize(), 1138 - 57);
  EXPECT_EQ(MakeEnv(4, 1, 80, ObservationKind::kCanonical)->ObservationSize(), 1041);
}

TEST(HanabiEnvTest, IllegalActionsAreRejectedAndChangeNothing) {
  auto env = MakeEnv();
  env->Reset();
  const std::string before = env->state().ToString();
  EXPECT_THAT(env->Step(0, 5).message(), HasSubstr("action 0 (Discard 0) is not legal"));
  EXPECT_THAT(env->Step(5, 0).message(), HasSubstr("greedy action 0"));
  EXPECT_THAT(env->Step(20, 5).message(), HasSubstr("action 20 is not legal"));
  EXPECT_THAT(env->Step(-1, 5).message(), HasSubstr("not legal"));
  EXPECT_EQ(env->state().ToString(), before);
  EXPECT_EQ(env->StepCount(), 0);
}

TEST(HanabiEnvTest, DealingStreamIsSeededOnceAndConsumedAcrossResets) {
  auto a = MakeEnv(2, 5);
  auto b = MakeEnv(2, 5);
  a->Reset();
  const std::vector<int> first = a->deals();
  a->Reset();
  const std::vector<int> second = a->deals();
  EXPECT_NE(first, second);
  b->Reset();
  EXPECT_EQ(b->deals(), first);
  b->Reset();
  EXPECT_EQ(b->deals(), second);
  auto c = MakeEnv(2, 6);
  c->Reset();
  EXPECT_NE(c->deals(), first);
}

TEST(HanabiEnvTest, SameSeedAndMovesGiveTheSameGame) {
  auto a = MakeEnv(3, 9, 0);
  auto b = MakeEnv(3, 9, 0);
  a->Reset();
  b->Reset();
  while (!a->Terminal()) {
    const int move = __builtin_ctzll(a->LegalActions(a->CurrentPlayer()));
    ASSERT_TRUE(a->Step(move, move).ok());
    ASSERT_TRUE(b->Step(move, move).ok());
    ASSERT_EQ(a->last_dealt(), b->last_dealt());
  }
  EXPECT_TRUE(b->Terminal());
  EXPECT_EQ(a->deals(), b->deals());
}

TEST(HanabiEnvTest, RewardsAreScoreDifferencesAndLosingTakesEverythingBack) {
  auto env = MakeEnv(2, 1, 0);
  // Player 0: R1 R2 R3 R4 R5; player 1: five cards it cannot play.
  ASSERT_TRUE(
      env->ResetWithDeals(0, {0, 1, 2, 3, 4, 24, 19, 14, 9, 23, 10, 11, 12, 13, 5, 6}).ok());
  float total = 0.0f;
  for (int round = 0; round < 3; ++round) {
    ASSERT_TRUE(env->Step(5, 5).ok());
    EXPECT_EQ(env->Reward(), 1.0f);
    total += env->Reward();
    ASSERT_TRUE(env->Step(5, 5).ok());
    total += env->Reward();
  }
  EXPECT_TRUE(env->Terminal());
  EXPECT_EQ(env->Reward(), -3.0f) << "the last life takes the score";
  EXPECT_EQ(total, 0.0f);
  EXPECT_EQ(env->Score(), 0);
}

TEST(HanabiEnvTest, CutOffEpisodeScoresAsLost) {
  auto env = MakeEnv(2, 1, /*max_len=*/4);
  ASSERT_TRUE(env->ResetWithDeals(0, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13}).ok());
  float total = 0.0f;
  for (int step = 0; step < 4; ++step) {
    ASSERT_FALSE(env->Terminal());
    ASSERT_TRUE(env->Step(5, 5).ok());  // every play scores: R1, Y1, R2, Y2
    total += env->Reward();
  }
  EXPECT_TRUE(env->Terminal());
  EXPECT_TRUE(env->CutOff());
  EXPECT_EQ(env->state().Score(), 4);
  EXPECT_EQ(env->Score(), 0);
  EXPECT_EQ(env->Reward(), 1.0f - 4.0f);
  EXPECT_EQ(total, 0.0f);
  EXPECT_THAT(env->Step(5, 5).message(), HasSubstr("episode has ended"));
  EXPECT_EQ(env->LegalActions(0), uint64_t{1} << 20) << "only the no-op once it has ended";
}

TEST(HanabiEnvTest, ScriptedDealsAreValidated) {
  auto env = MakeEnv();
  EXPECT_THAT(env->ResetWithDeals(0, {0, 1, 2}).message(), HasSubstr("initial deal needs 10"));
  EXPECT_THAT(env->ResetWithDeals(0, {4, 4, 0, 0, 0, 0, 1, 1, 2, 2}).message(),
              HasSubstr("entry 1 (card 4)"));
  EXPECT_THAT(env->ResetWithDeals(2, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9}).message(),
              HasSubstr("start player 2"));
  ASSERT_TRUE(env->ResetWithDeals(1, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9}).ok());
  EXPECT_EQ(env->CurrentPlayer(), 1);
  const std::string before = env->state().ToString();
  EXPECT_THAT(env->Step(5, 5).message(), HasSubstr("deal list ran out"));
  EXPECT_EQ(env->state().ToString(), before);
  EXPECT_TRUE(env->Step(15, 15).ok()) << "a hint needs no card";
}

TEST(HanabiEnvTest, PackedObservationUnpacksToTheObservation) {
  for (ObservationKind kind :
       {ObservationKind::kSad, ObservationKind::kBelief, ObservationKind::kCanonical}) {
    auto env = MakeEnv(4, 3, 80, kind);
    env->Reset();
    std::vector<uint64_t> packed(env->PackedObservationWords());
    std::vector<float> direct(env->ObservationSize()), unpacked(env->ObservationSize());
    std::vector<float> aux(env->AuxTargetSize());
    std::vector<float> all(env->NumPlayers() * env->ObservationSize());
    while (!env->Terminal()) {
      env->WriteAllObservations(absl::MakeSpan(all));
      for (int p = 0; p < env->NumPlayers(); ++p) {
        env->WriteObservation(p, absl::MakeSpan(direct));
        ASSERT_TRUE(std::equal(direct.begin(), direct.end(), all.begin() + p * direct.size()));
        env->WritePackedObservation(p, absl::MakeSpan(packed));
        env->UnpackObservation(packed, absl::MakeSpan(unpacked));
        ASSERT_EQ(direct, unpacked);
        env->WriteAuxTargets(p, absl::MakeSpan(aux));
      }
      const uint64_t legal = env->LegalActions(env->CurrentPlayer());
      const int move = 63 - __builtin_clzll(legal);
      ASSERT_TRUE(env->Step(move, __builtin_ctzll(legal)).ok());
    }
  }
}

}  // namespace
}  // namespace hanabi
