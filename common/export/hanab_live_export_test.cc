#include "common/export/hanab_live_export.h"

#include <cstdint>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace hanabi {
namespace {

using Json = nlohmann::json;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

std::unique_ptr<HanabiEnv> MakeEnv(const GameParameters& params, int max_len = 0) {
  HanabiEnvOptions options;
  options.params = params;
  options.max_episode_length = max_len;
  auto env = HanabiEnv::Create(options);
  EXPECT_TRUE(env.ok()) << env.status();
  return *std::move(env);
}

GameParameters Params(int players, int64_t seed, bool random_start = false) {
  GameParameters params;
  params.players = players;
  params.seed = seed;
  params.random_start_player = random_start;
  return params;
}

// What the engine did at one move, taken before the step.
struct EngineMove {
  int uid;
  int player;  // HLE player
  int card;    // card type played or discarded, -1 for hints
};

// A uniformly random legal move; with `no_misplays`, one that plays a card only when it scores
// (looking at the card), so that games also run out of cards or complete the fireworks.
int RandomLegalMove(const State& state, bool no_misplays, std::mt19937_64* rng) {
  const Game& game = state.game();
  std::vector<int> legal;
  for (int uid = 0; uid < game.max_moves(); ++uid) {
    if (!state.MoveIsLegal(uid)) continue;
    const Move& move = game.GetMove(uid);
    if (no_misplays && move.type == MoveType::kPlay) {
      const int card = state.Card(state.CurrentPlayer(), move.card_index);
      if (state.Firework(game.CardColor(card)) != game.CardRank(card)) continue;
      return uid;  // always take a scoring play
    }
    legal.push_back(uid);
  }
  return legal[std::uniform_int_distribution<size_t>(0, legal.size() - 1)(*rng)];
}

// Plays random legal moves until the episode ends, recording each one.
std::vector<EngineMove> PlayRandomGame(HanabiEnv* env, HanabLiveRecorder* recorder,
                                       std::mt19937_64* rng, bool no_misplays = false) {
  std::vector<EngineMove> moves;
  while (!env->Terminal()) {
    const State& state = env->state();
    const int uid = RandomLegalMove(state, no_misplays, rng);
    const Move& move = env->game().GetMove(uid);
    const int p = state.CurrentPlayer();
    const bool card_move = move.type == MoveType::kPlay || move.type == MoveType::kDiscard;
    moves.push_back({uid, p, card_move ? state.Card(p, move.card_index) : -1});
    EXPECT_TRUE(recorder->RecordMove(*env, uid).ok());
    EXPECT_TRUE(env->Step(uid, uid).ok());
  }
  return moves;
}

bool SameCard(const Game& game, const Json& deck_card, int card) {
  return deck_card.at("suitIndex").get<int>() == game.CardColor(card) &&
         deck_card.at("rank").get<int>() == game.CardRank(card) + 1;
}

// Replays `json` by hanab.live's rules (its player 0 first, whole hands dealt in turn, draws
// from the top) next to the engine's moves and checks that both played the same game.
void ExpectReplaysAsPlayed(const std::string& text, const HanabiEnv& env,
                           const std::vector<EngineMove>& moves) {
  const Game& game = env.game();
  const int n = game.num_players();
  const int h = game.hand_size();
  const int start = env.start_player();
  const auto json_player = [&](int p) { return (p - start + n) % n; };
  const Json json = Json::parse(text);
  ASSERT_EQ(json.at("players").size(), static_cast<size_t>(n));
  const Json& deck = json.at("deck");
  ASSERT_EQ(deck.size(), static_cast<size_t>(game.max_deck_size()));
  std::vector<int> copies(game.num_card_types(), 0);
  for (const Json& c : deck) {
    ++copies[game.CardIndex(c.at("suitIndex").get<int>(), c.at("rank").get<int>() - 1)];
  }
  for (int card = 0; card < game.num_card_types(); ++card) {
    EXPECT_EQ(copies[card], game.CardCopies(card)) << "card type " << card;
  }
  const Json& actions = json.at("actions");
  const bool natural_end = env.state().IsTerminal();
  ASSERT_EQ(actions.size(), moves.size() + (natural_end ? 0 : 1));

  std::vector<std::vector<int>> hands(n);
  int next = 0;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < h; ++i) hands[j].push_back(next++);
  }
  std::vector<int> stacks(game.num_colors(), 0);
  int clues = 8, strikes = 0, score = 0, end_turn = -1;
  for (size_t k = 0; k < moves.size(); ++k) {
    SCOPED_TRACE(testing::Message() << "action " << k);
    ASSERT_FALSE(strikes == 3 || score == game.max_score() || static_cast<int>(k) == end_turn)
        << "hanab.live ended the game before this action";
    const Json& a = actions[k];
    const EngineMove& m = moves[k];
    const Move& move = game.GetMove(m.uid);
    const int actor = static_cast<int>(k) % n;
    ASSERT_EQ(actor, json_player(m.player));
    const int type = a.at("type").get<int>();
    if (m.card >= 0) {
      ASSERT_EQ(type, move.type == MoveType::kPlay ? 0 : 1);
      EXPECT_FALSE(a.contains("value"));
      const int order = a.at("target").get<int>();
      std::vector<int>& hand = hands[actor];
      ASSERT_EQ(hand[move.card_index], order) << "the card in the engine's slot";
      EXPECT_TRUE(SameCard(game, deck[order], m.card));
      hand.erase(hand.begin() + move.card_index);
      const int suit = deck[order].at("suitIndex").get<int>();
      const int rank = deck[order].at("rank").get<int>();
      if (type == 1) {
        ASSERT_LT(clues, 8) << "hanab.live allows no discard at 8 clues";
        ++clues;
      } else if (stacks[suit] + 1 == rank) {
        ++stacks[suit];
        ++score;
        if (rank == 5 && clues < 8) ++clues;
      } else {
        ++strikes;
      }
      if (next < static_cast<int>(deck.size())) {
        hand.push_back(next++);
        if (next == static_cast<int>(deck.size())) end_turn = static_cast<int>(k) + 1 + n;
      }
    } else {
      const bool color = move.type == MoveType::kRevealColor;
      ASSERT_EQ(type, color ? 2 : 3);
      const int target = a.at("target").get<int>();
      ASSERT_EQ(target, json_player((m.player + move.target_offset) % n));
      ASSERT_NE(target, actor);
      const int value = a.at("value").get<int>();
      ASSERT_EQ(value, color ? move.color : move.rank + 1);
      bool touches = false;
      for (const int order : hands[target]) {
        touches = touches || deck[order].at(color ? "suitIndex" : "rank").get<int>() == value;
      }
      EXPECT_TRUE(touches) << "hanab.live allows no empty clue";
      ASSERT_GT(clues, 0);
      --clues;
    }
  }
  const int turns = static_cast<int>(moves.size());
  const bool live_ended = strikes == 3 || score == game.max_score() || turns == end_turn;
  EXPECT_EQ(live_ended, natural_end) << "hanab.live ends the game where the engine did";
  if (!natural_end) {
    const Json& end = actions.back();
    EXPECT_EQ(end.at("type").get<int>(), 4);
    EXPECT_EQ(end.at("target").get<int>(), json_player(env.CurrentPlayer()));
    EXPECT_EQ(end.at("value").get<int>(), kHanabLiveTerminatedByPlayer);
  }
  // The hands the replay ends with are the engine's, slot by slot.
  for (int p = 0; p < n; ++p) {
    const std::vector<int>& hand = hands[json_player(p)];
    ASSERT_EQ(static_cast<int>(hand.size()), env.state().HandCount(p));
    for (int i = 0; i < env.state().HandCount(p); ++i) {
      EXPECT_TRUE(SameCard(game, deck[hand[i]], env.state().Card(p, i)))
          << "player " << p << " slot " << i;
    }
  }
}

TEST(HanabLiveExportTest, RandomGamesReplayAsPlayed) {
  std::mt19937_64 rng(7);
  std::map<EndStatus, int> ends;
  for (int players = 2; players <= 5; ++players) {
    for (const bool random_start : {false, true}) {
      auto env = MakeEnv(Params(players, 100 + players, random_start));
      HanabLiveRecorder recorder;
      for (int episode = 0; episode < 6; ++episode) {
        SCOPED_TRACE(testing::Message() << players << " players, random start " << random_start
                                        << ", episode " << episode);
        env->Reset();
        ASSERT_TRUE(recorder.Begin(*env).ok());
        const std::vector<EngineMove> moves =
            PlayRandomGame(env.get(), &recorder, &rng, /*no_misplays=*/episode % 2 == 1);
        ++ends[env->state().Status()];
        auto text = recorder.Finish(*env);
        ASSERT_TRUE(text.ok()) << text.status();
        ExpectReplaysAsPlayed(*text, *env, moves);
        const Json json = Json::parse(*text);
        EXPECT_EQ(json.at("options"), Json({{"variant", "No Variant"}}));
        EXPECT_EQ(json.at("players")[0], "Player " + std::to_string(env->start_player()));
      }
    }
  }
  // Every way a game ends was replayed.
  EXPECT_GT(ends[EndStatus::kOutOfLifeTokens], 0);
  EXPECT_GT(ends[EndStatus::kOutOfCards], 0);
  EXPECT_GT(ends[EndStatus::kCompletedFireworks], 0);
}

TEST(HanabLiveExportTest, CutOffGameEndsWithATerminateAction) {
  std::mt19937_64 rng(3);
  auto env = MakeEnv(Params(3, 11), /*max_len=*/10);
  HanabLiveRecorder recorder;
  env->Reset();
  ASSERT_TRUE(recorder.Begin(*env).ok());
  const std::vector<EngineMove> moves = PlayRandomGame(env.get(), &recorder, &rng);
  ASSERT_TRUE(env->CutOff());
  auto text = recorder.Finish(*env);
  ASSERT_TRUE(text.ok()) << text.status();
  ExpectReplaysAsPlayed(*text, *env, moves);
  EXPECT_EQ(Json::parse(*text).at("actions").size(), 11u);
  EXPECT_EQ(recorder.actions().size(), 10u);
}

TEST(HanabLiveExportTest, UnfinishedGameEndsWithATerminateAction) {
  auto env = MakeEnv(Params(2, 1));
  HanabLiveRecorder recorder;
  env->Reset();
  ASSERT_TRUE(recorder.Begin(*env).ok());
  auto text = recorder.Finish(*env);
  ASSERT_TRUE(text.ok()) << text.status();
  ExpectReplaysAsPlayed(*text, *env, {});
}

TEST(HanabLiveExportTest, StartPlayerMovesFirstAndDealsFirst) {
  auto env = MakeEnv(Params(2, 1));
  // Player 0: R1 R2 R3 R4 R5 (cards 0-4); player 1: Y1 Y2 Y3 Y4 Y5 (5-9); then G1, G2.
  ASSERT_TRUE(env->ResetWithDeals(1, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}).ok());
  HanabLiveRecorder recorder;
  ASSERT_TRUE(recorder.Begin(*env).ok());
  const Game& game = env->game();
  const int h = game.hand_size();
  const int play_slot_2 = h + 2;                            // (Play 2)
  const int reveal_rank_2 = 2 * h + game.num_colors() + 1;  // (Reveal player +1 rank 2)
  const int reveal_color_y = 2 * h + 1;                     // (Reveal player +1 color Y)
  for (const int uid : {play_slot_2, reveal_rank_2, play_slot_2, reveal_color_y}) {
    ASSERT_TRUE(recorder.RecordMove(*env, uid).ok()) << game.MoveString(uid);
    ASSERT_TRUE(env->Step(uid, uid).ok()) << game.MoveString(uid);
  }
  auto text = recorder.Finish(*env, {"Alice", "Bob"}, "hle-1");
  ASSERT_TRUE(text.ok()) << text.status();
  const Json json = Json::parse(*text);
  EXPECT_THAT(json.at("players"), ElementsAre("Bob", "Alice"));
  const Json& deck = json.at("deck");
  EXPECT_EQ(deck[0], Json({{"suitIndex", 1}, {"rank", 1}})) << "Bob's hand is dealt first";
  EXPECT_EQ(deck[5], Json({{"suitIndex", 0}, {"rank", 1}}));
  EXPECT_EQ(deck[10], Json({{"suitIndex", 2}, {"rank", 1}})) << "the first card drawn";
  EXPECT_EQ(deck[11], Json({{"suitIndex", 2}, {"rank", 2}}));
  // Bob misplays Y3 (order 2) and draws G1 (order 10); Alice clues Bob's 2; Bob misplays Y4,
  // now in his slot 2 (order 3), and draws G2; Alice clues Bob's yellows; Bob is to move.
  EXPECT_EQ(json.at("actions"), Json::parse(R"([{"type": 0, "target": 2},
                            {"type": 3, "target": 0, "value": 2},
                            {"type": 0, "target": 3},
                            {"type": 2, "target": 0, "value": 1},
                            {"type": 4, "target": 0, "value": 4}])"));
  EXPECT_EQ(json.at("seed"), "hle-1");
}

TEST(HanabLiveExportTest, VariantsFollowColorsAndHandSize) {
  struct Case {
    int players, colors, hand_size;
    const char* name;
    bool extra, less;
  };
  for (const Case& c :
       {Case{2, 5, 0, "No Variant", false, false}, Case{3, 4, 0, "4 Suits", false, false},
        Case{4, 3, 0, "3 Suits", false, false}, Case{2, 5, 6, "No Variant", true, false},
        Case{5, 5, 3, "No Variant", false, true}}) {
    GameParameters params = Params(c.players, 1);
    params.colors = c.colors;
    params.hand_size = c.hand_size;
    auto game = Game::Create(params);
    ASSERT_TRUE(game.ok()) << game.status();
    auto variant = HanabLiveVariantFor(**game);
    ASSERT_TRUE(variant.ok()) << variant.status();
    EXPECT_EQ(variant->name, c.name);
    EXPECT_EQ(variant->one_extra_card, c.extra);
    EXPECT_EQ(variant->one_less_card, c.less);
  }
}

TEST(HanabLiveExportTest, SmallVariantsReplayAsPlayed) {
  std::mt19937_64 rng(5);
  GameParameters params = Params(2, 9);
  params.colors = 3;
  params.hand_size = 4;
  auto env = MakeEnv(params);
  HanabLiveRecorder recorder;
  env->Reset();
  ASSERT_TRUE(recorder.Begin(*env).ok());
  const std::vector<EngineMove> moves = PlayRandomGame(env.get(), &recorder, &rng);
  auto text = recorder.Finish(*env);
  ASSERT_TRUE(text.ok()) << text.status();
  ExpectReplaysAsPlayed(*text, *env, moves);
  EXPECT_EQ(Json::parse(*text).at("options"),
            Json({{"variant", "3 Suits"}, {"oneLessCard", true}}));
}

TEST(HanabLiveExportTest, GamesHanabLiveCannotReplayAreRefused) {
  const auto refusal = [](GameParameters params) {
    auto env = MakeEnv(params);
    env->Reset();
    HanabLiveRecorder recorder;
    const absl::Status status = recorder.Begin(*env);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    return std::string(status.message());
  };
  GameParameters params = Params(2, 1);
  params.ranks = 4;
  EXPECT_THAT(refusal(params), HasSubstr("no variant with 4 ranks"));
  params = Params(2, 1);
  params.colors = 2;
  EXPECT_THAT(refusal(params), HasSubstr("no variant with 2 colors"));
  params = Params(2, 1);
  params.max_information_tokens = 3;
  EXPECT_THAT(refusal(params), HasSubstr("this game has 3 information tokens"));
  params = Params(2, 1);
  params.max_life_tokens = 1;
  EXPECT_THAT(refusal(params), HasSubstr("this game has 1 life tokens"));
  params = Params(2, 1);
  params.hand_size = 3;
  EXPECT_THAT(refusal(params), HasSubstr("this game deals 3"));
  auto small = GameParameters::FromPreset("Hanabi-Small", 2);
  ASSERT_TRUE(small.ok());
  EXPECT_THAT(refusal(*small), HasSubstr("2 colors"));
}

TEST(HanabLiveExportTest, MisuseIsRejected) {
  auto env = MakeEnv(Params(2, 1));
  env->Reset();
  HanabLiveRecorder recorder;
  EXPECT_EQ(recorder.RecordMove(*env, 5).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(recorder.Finish(*env).status().code(), absl::StatusCode::kFailedPrecondition);
  ASSERT_TRUE(recorder.Begin(*env).ok());
  EXPECT_THAT(recorder.RecordMove(*env, 0).message(), HasSubstr("action 0 is not legal"));
  EXPECT_EQ(recorder.RecordMove(*env, 99).code(), absl::StatusCode::kInvalidArgument);
  auto other = MakeEnv(Params(2, 1));
  other->Reset();
  EXPECT_THAT(recorder.RecordMove(*other, 5).message(), HasSubstr("not the one Begin recorded"));

  ASSERT_TRUE(env->Step(5, 5).ok());  // not recorded
  EXPECT_THAT(recorder.RecordMove(*env, 5).message(),
              HasSubstr("has taken 1 steps but 0 moves were recorded"));
  EXPECT_EQ(recorder.Finish(*env).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(recorder.Begin(*env).message(), HasSubstr("just reset"));

  env->Reset();
  ASSERT_TRUE(recorder.Begin(*env).ok());
  const std::vector<std::string> one = {"Alice"};
  EXPECT_THAT(recorder.Finish(*env, one).status().message(), HasSubstr("1 player names"));
  const std::vector<std::string> twice = {"Alice", "Alice"};
  EXPECT_THAT(recorder.Finish(*env, twice).status().message(), HasSubstr("appears twice"));
  const std::vector<std::string> empty = {"Alice", ""};
  EXPECT_THAT(recorder.Finish(*env, empty).status().message(), HasSubstr("empty"));
  const std::vector<std::string> latin1 = {"Alice", "Jos\xe9"};
  EXPECT_THAT(recorder.Finish(*env, latin1).status().message(), HasSubstr("not UTF-8"));
  const std::vector<std::string> utf8 = {"Alice", "Jos\xc3\xa9"};
  EXPECT_TRUE(recorder.Finish(*env, utf8).ok());
}

TEST(HanabLiveExportTest, WritesTheGameToAFile) {
  const std::string path = testing::TempDir() + "/hanab_live_game.json";
  ASSERT_TRUE(WriteHanabLiveGame(path, R"({"players": []})").ok());
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(text.str(), "{\"players\": []}\n");
  const absl::Status missing = WriteHanabLiveGame("/nonexistent-dir/game.json", "{}");
  EXPECT_EQ(missing.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(missing.message(), HasSubstr("/nonexistent-dir/game.json.tmp"));
}

}  // namespace
}  // namespace hanabi
