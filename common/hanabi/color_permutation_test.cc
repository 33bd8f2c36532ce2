#include "common/hanabi/color_permutation.h"

#include <algorithm>
#include <set>
#include <sstream>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/data_files.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

TEST(ColorPermutationTest, RefusesWhatIsNoPermutation) {
  for (const std::vector<int>& bad : {std::vector<int>{0, 0}, {1, 2}, {-1, 0}}) {
    auto p = ColorPermutation::Create(bad);
    EXPECT_EQ(p.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(p.status().message(), HasSubstr("is not a permutation"));
  }
  auto p = ColorPermutation::Create({2, 0, 1});
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->Apply(0), 2);
  EXPECT_EQ(p->Invert(2), 0);
  EXPECT_FALSE(p->is_identity());
  EXPECT_TRUE(ColorPermutation::Identity(3).is_identity());
}

// Every preset and player count, every permutation of its colours: the mapping is a bijection
// of the moves (the no-op included), the inverse undoes it, only colour hints move and they
// move to the permuted colour of the same target, the observation's rearrangement is a
// permutation of its elements, and the identity changes nothing.
TEST(ColorPermutationTest, IsABijectionForEveryPermutationOfEveryPresetsColours) {
  int games = 0, permutations = 0;
  for (const char* preset : {"Hanabi-Full", "Hanabi-Small", "Hanabi-Very-Small"}) {
    for (int players = 2; players <= 5; ++players) {
      auto params = GameParameters::FromPreset(preset, players);
      if (!params.ok()) continue;
      auto game = Game::Create(*params);
      if (!game.ok()) continue;
      ++games;
      const Game& g = **game;
      const int moves = g.max_moves() + 1;  // with the no-op
      std::vector<int> perm(g.num_colors());
      for (int c = 0; c < g.num_colors(); ++c) perm[c] = c;
      do {
        ++permutations;
        const ColorPermutation p = *ColorPermutation::Create(perm);
        std::set<int> images;
        uint64_t all = 0;
        for (int uid = 0; uid < moves; ++uid) {
          const int mapped = ToPermutedMove(g, p, uid);
          ASSERT_GE(mapped, 0);
          ASSERT_LT(mapped, moves);
          images.insert(mapped);
          all |= uint64_t{1} << uid;
          EXPECT_EQ(FromPermutedMove(g, p, mapped), uid);
          if (p.is_identity()) EXPECT_EQ(mapped, uid);
          if (uid == g.max_moves()) {
            EXPECT_EQ(mapped, uid) << "the no-op";
            continue;
          }
          const Move& before = g.GetMove(uid);
          const Move& after = g.GetMove(mapped);
          EXPECT_EQ(after.type, before.type);
          EXPECT_EQ(after.target_offset, before.target_offset);
          EXPECT_EQ(after.card_index, before.card_index);
          EXPECT_EQ(after.rank, before.rank);
          EXPECT_EQ(after.color,
                    before.type == MoveType::kRevealColor ? perm[before.color] : before.color);
        }
        EXPECT_EQ(static_cast<int>(images.size()), moves) << preset << " " << players;
        EXPECT_EQ(ToPermutedMask(g, p, all), all);
        // The observation's rearrangement is a permutation of its elements too.
        const std::vector<int> index = SadObservationIndex(g, p);
        std::vector<int> sorted = index;
        std::sort(sorted.begin(), sorted.end());
        for (int i = 0; i < static_cast<int>(sorted.size()); ++i) {
          ASSERT_EQ(sorted[i], i) << preset << " " << players;
          if (p.is_identity()) ASSERT_EQ(index[i], i);
        }
      } while (std::next_permutation(perm.begin(), perm.end()));
    }
  }
  EXPECT_EQ(games, 12);
  EXPECT_EQ(permutations, 4 * 120 + 4 * 2 + 4 * 1);
}

// The reference's own mapping, recorded (shared/conformance/traces/sad_op_*): each acting
// player's legal moves, move and greedy move in its permuted space.
TEST(ColorPermutationTest, MapsMovesAsTheReferenceTracesDo) {
  auto files = ListDataFiles(HANABI_TRACES_DIR, {".jsonl.gz", ".jsonl"}, "traces");
  ASSERT_TRUE(files.ok()) << files.status();
  int traces = 0, steps = 0;
  for (const std::string& file : *files) {
    if (file.find("/sad_op_") == std::string::npos) continue;
    ++traces;
    auto text = ReadDataFile(file);
    ASSERT_TRUE(text.ok()) << text.status();
    std::istringstream lines(*text);
    std::string line;
    std::shared_ptr<const Game> game;
    std::vector<ColorPermutation> perms;
    while (std::getline(lines, line)) {
      const nlohmann::json j = nlohmann::json::parse(line);
      if (j["type"] == "config") {
        auto params = GameParameters::FromPreset(j["preset"].get<std::string>(), j["players"]);
        ASSERT_TRUE(params.ok()) << params.status();
        game = *Game::Create(*params);
      } else if (j["type"] == "game") {
        perms.clear();
        for (const auto& p : j["color_permute"]) {
          perms.push_back(*ColorPermutation::Create(p.get<std::vector<int>>()));
        }
      } else if (j["type"] == "step") {
        const ColorPermutation& p = perms.at(j["player"].get<int>());
        std::vector<int> legal;
        for (int uid : j["legal"]) legal.push_back(ToPermutedMove(*game, p, uid));
        std::sort(legal.begin(), legal.end());
        EXPECT_EQ(legal, j["legal_perm"].get<std::vector<int>>())
            << file << " " << line.substr(0, 60);
        EXPECT_EQ(FromPermutedMove(*game, p, j["move_perm"]), j["move"].get<int>());
        EXPECT_EQ(FromPermutedMove(*game, p, j["greedy_move_perm"]), j["greedy_move"].get<int>());
        ++steps;
      }
    }
  }
  EXPECT_GE(traces, 1);
  EXPECT_GT(steps, 100);
  std::printf("%d sad_op traces, %d steps\n", traces, steps);
}

}  // namespace
}  // namespace hanabi
