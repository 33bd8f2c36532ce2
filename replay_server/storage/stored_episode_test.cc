#include "replay_server/storage/stored_episode.h"

#include <array>
#include <random>
#include <vector>

#include "common/wire/run_config.h"
#include "gtest/gtest.h"
#include "tests/episode_fixtures.h"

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
      const hanabi_sad::Episode original =
          test_support::RecordRandomEpisode(env->get(), &rng, "a", i);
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
      StoredEpisode::Compact(test_support::RecordRandomEpisode(env->get(), &rng, "a", 0))
          ->Serialize();
  EXPECT_EQ(StoredEpisode::Parse("ab").status().code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(StoredEpisode::Parse(good.substr(0, good.size() - 3)).status().code(),
            absl::StatusCode::kDataLoss);
  EXPECT_EQ(StoredEpisode::Parse(good + "x").status().code(), absl::StatusCode::kDataLoss);
}

// Found by tests/fuzz/replay_checkpoint_fuzzer: a stored form claiming more than 64 words per
// observation made Parse copy a mask of more than 8 bytes into its uint64 (a stack overflow
// under AddressSanitizer). Shapes the code cannot hold, or with more records than bytes, are
// refused.
TEST(StoredEpisodeTest, ImpossibleObservationShapesAreDataLoss) {
  const auto bytes_with_shape = [](int64_t steps, int64_t seats, int64_t words, size_t code) {
    hanabi_sad::Episode rest;
    for (int64_t d : {steps, seats, words}) rest.mutable_observations()->add_shape(d);
    const std::string rest_bytes = rest.SerializeAsString();
    const uint32_t n = static_cast<uint32_t>(rest_bytes.size());
    return std::string(reinterpret_cast<const char*>(&n), 4) + rest_bytes +
           std::string(code, '\xff');
  };
  for (const auto& [steps, seats, words] : std::vector<std::array<int64_t, 3>>{
           {1, 1, 100}, {1, 1, 65}, {-1, 2, 4}, {3, 0, 4}, {int64_t{1} << 40, 1 << 30, 4}}) {
    const auto parsed = StoredEpisode::Parse(bytes_with_shape(steps, seats, words, 64));
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kDataLoss)
        << steps << " x " << seats << " x " << words;
  }
  // 64 words, every one changed: a full mask and 64 deltas, which parses.
  EXPECT_TRUE(StoredEpisode::Parse(bytes_with_shape(1, 1, 64, 8 + 64 * 8)).ok());
}

}  // namespace
}  // namespace hanabi::replay
