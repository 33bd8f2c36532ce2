#include "replay_server/stored_episode.h"

#include <random>

#include "common/episode_recorder.h"
#include "common/run_config.h"
#include "gtest/gtest.h"

namespace hanabi::replay {
namespace {

TEST(StoredEpisodeTest, ExpandsToTheOriginalForEveryGame) {
  const std::vector<std::vector<std::string>> games = {
      {},
      {"game.players=5"},
      {"game.preset=Hanabi-Small", "game.players=3"},
      {"game.kind=MATRIX", "replay.min_size_to_sample=1"}};
  for (const auto& overrides : games) {
    auto config = ResolveRunConfig("", overrides);
    ASSERT_TRUE(config.ok()) << config.status();
    auto env = CreateEnvironment(config->game(), 2);
    ASSERT_TRUE(env.ok());
    std::mt19937_64 rng(3);
    for (int i = 0; i < 20; ++i) {
      const hanabi_sad::Episode original = RecordRandomEpisode(env->get(), &rng, "a", i);
      auto stored = StoredEpisode::Compact(original);
      hanabi_sad::Episode expanded;
      stored->Expand(&expanded);
      ASSERT_EQ(expanded.SerializeAsString(), original.SerializeAsString());
      if (original.observations().shape(2) > 1) {  // Hanabi: smaller than the raw words
        EXPECT_LT(stored->observations.size(), original.observations().data().size());
      }
      auto parsed = StoredEpisode::Parse(stored->Serialize());
      ASSERT_TRUE(parsed.ok()) << parsed.status();
      hanabi_sad::Episode again;
      (*parsed)->Expand(&again);
      ASSERT_EQ(again.SerializeAsString(), original.SerializeAsString());
    }
  }
}

TEST(StoredEpisodeTest, MalformedBytesAreDataLoss) {
  auto config = ResolveRunConfig("", {});
  auto env = CreateEnvironment(config->game(), 2);
  std::mt19937_64 rng(3);
  const std::string good =
      StoredEpisode::Compact(RecordRandomEpisode(env->get(), &rng, "a", 0))->Serialize();
  EXPECT_EQ(StoredEpisode::Parse("ab").status().code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(StoredEpisode::Parse(good.substr(0, good.size() - 3)).status().code(),
            absl::StatusCode::kDataLoss);
  EXPECT_EQ(StoredEpisode::Parse(good + "x").status().code(), absl::StatusCode::kDataLoss);
}

}  // namespace
}  // namespace hanabi::replay
