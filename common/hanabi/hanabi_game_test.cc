#include "common/hanabi/hanabi_game.h"

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

TEST(GameParametersTest, PresetsMatchHle) {
  auto full = GameParameters::FromPreset("Hanabi-Full", 2);
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(full->colors, 5);
  EXPECT_EQ(full->ranks, 5);
  EXPECT_EQ(full->EffectiveHandSize(), 5);
  EXPECT_EQ(full->max_information_tokens, 8);
  EXPECT_EQ(full->max_life_tokens, 3);

  auto small = GameParameters::FromPreset("Hanabi-Small", 3);
  ASSERT_TRUE(small.ok());
  EXPECT_EQ(small->colors, 2);
  EXPECT_EQ(small->EffectiveHandSize(), 2);
  EXPECT_EQ(small->max_information_tokens, 3);
  EXPECT_EQ(small->max_life_tokens, 1);

  auto very_small = GameParameters::FromPreset("hanabi-very-small", 2);
  ASSERT_TRUE(very_small.ok());
  EXPECT_EQ(very_small->colors, 1);
  EXPECT_EQ(very_small->ranks, 5);
  EXPECT_EQ(very_small->EffectiveHandSize(), 2);
  EXPECT_EQ(very_small->max_information_tokens, 3);
  EXPECT_EQ(very_small->max_life_tokens, 1);

  EXPECT_THAT(GameParameters::FromPreset("Hanabi-Huge", 2).status().message(),
              HasSubstr("unknown Hanabi preset 'Hanabi-Huge'"));
}

TEST(GameParametersTest, DefaultHandSizeDependsOnPlayers) {
  for (int players = 2; players <= 5; ++players) {
    GameParameters p;
    p.players = players;
    EXPECT_EQ(p.EffectiveHandSize(), players <= 3 ? 5 : 4) << players;
  }
}

TEST(GameParametersTest, InvalidParametersNameTheField) {
  struct Case {
    GameParameters params;
    const char* field;
  };
  auto with = [](auto mutate) {
    GameParameters p;
    mutate(p);
    return p;
  };
  const Case cases[] = {
      {with([](GameParameters& p) { p.players = 1; }), "'players' is 1"},
      {with([](GameParameters& p) { p.players = 6; }), "'players' is 6"},
      {with([](GameParameters& p) { p.colors = 0; }), "'colors' is 0"},
      {with([](GameParameters& p) { p.colors = 6; }), "'colors' is 6"},
      {with([](GameParameters& p) { p.ranks = 0; }), "'ranks' is 0"},
      {with([](GameParameters& p) { p.hand_size = 9; }), "'hand_size' is 9"},
      {with([](GameParameters& p) { p.max_information_tokens = 0; }), "'max_information_tokens'"},
      {with([](GameParameters& p) { p.max_life_tokens = -2; }), "'max_life_tokens'"},
      {with([](GameParameters& p) { p.seed = -5; }), "'seed' is -5"},
      {with([](GameParameters& p) {
         p.colors = 1;
         p.players = 5;
         p.hand_size = 3;
       }),
       "need more cards than the deck"},
  };
  for (const Case& c : cases) {
    const absl::Status s = c.params.Validate();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.field;
    EXPECT_THAT(s.message(), HasSubstr(c.field));
    EXPECT_FALSE(Game::Create(c.params).ok()) << c.field;
  }
}

TEST(GameParametersTest, FromMapParsesHleParameters) {
  auto p = GameParameters::FromMap({{"players", "3"},
                                    {"colors", "2"},
                                    {"hand_size", "2"},
                                    {"seed", "42"},
                                    {"random_start_player", "true"},
                                    {"observation_type", "1"}});
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->players, 3);
  EXPECT_EQ(p->colors, 2);
  EXPECT_EQ(p->seed, 42);
  EXPECT_TRUE(p->random_start_player);

  EXPECT_THAT(GameParameters::FromMap({{"players", "two"}}).status().message(),
              HasSubstr("'players' is 'two'"));
  EXPECT_THAT(GameParameters::FromMap({{"colour", "5"}}).status().message(),
              HasSubstr("unknown game parameter 'colour'"));
  EXPECT_THAT(GameParameters::FromMap({{"observation_type", "2"}}).status().message(),
              HasSubstr("observation_type"));
  EXPECT_THAT(GameParameters::FromMap({{"random_start_player", "maybe"}}).status().message(),
              HasSubstr("random_start_player"));
}

TEST(GameTest, CardCopies) {
  auto game = Game::Create(GameParameters{});
  ASSERT_TRUE(game.ok());
  const Game& g = **game;
  for (int color = 0; color < 5; ++color) {
    EXPECT_EQ(g.CardCopies(g.CardIndex(color, 0)), 3);
    EXPECT_EQ(g.CardCopies(g.CardIndex(color, 1)), 2);
    EXPECT_EQ(g.CardCopies(g.CardIndex(color, 2)), 2);
    EXPECT_EQ(g.CardCopies(g.CardIndex(color, 3)), 2);
    EXPECT_EQ(g.CardCopies(g.CardIndex(color, 4)), 1);
  }
  EXPECT_EQ(g.max_deck_size(), 50);
  EXPECT_EQ(g.max_score(), 25);

  GameParameters three_ranks;
  three_ranks.ranks = 3;
  three_ranks.colors = 2;
  auto small = Game::Create(three_ranks);
  ASSERT_TRUE(small.ok());
  EXPECT_EQ((*small)->max_deck_size(), 2 * (3 + 2 + 1));
  EXPECT_EQ((*small)->max_score(), 6);

  GameParameters one_rank;
  one_rank.ranks = 1;
  one_rank.hand_size = 2;
  auto tiny = Game::Create(one_rank);
  ASSERT_TRUE(tiny.ok());
  EXPECT_EQ((*tiny)->CardCopies(0), 3);  // HLE tests rank 0 before the top rank
}

TEST(GameTest, MoveUidsAndStringsFollowHle) {
  GameParameters params;
  params.players = 3;
  auto game = Game::Create(params);
  ASSERT_TRUE(game.ok());
  const Game& g = **game;
  // 2 * 5 + 2 * 5 + 2 * 5
  ASSERT_EQ(g.max_moves(), 30);
  EXPECT_EQ(g.MoveString(0), "(Discard 0)");
  EXPECT_EQ(g.MoveString(4), "(Discard 4)");
  EXPECT_EQ(g.MoveString(5), "(Play 0)");
  EXPECT_EQ(g.MoveString(10), "(Reveal player +1 color R)");
  EXPECT_EQ(g.MoveString(14), "(Reveal player +1 color B)");
  EXPECT_EQ(g.MoveString(15), "(Reveal player +2 color R)");
  EXPECT_EQ(g.MoveString(20), "(Reveal player +1 rank 1)");
  EXPECT_EQ(g.MoveString(29), "(Reveal player +2 rank 5)");
  for (int uid = 0; uid < g.max_moves(); ++uid) EXPECT_EQ(g.MoveUid(g.GetMove(uid)), uid);

  auto two = Game::Create(GameParameters{});
  ASSERT_TRUE(two.ok());
  EXPECT_EQ((*two)->max_moves(), 20);  // + the no-op: 21 actions
}

}  // namespace
}  // namespace hanabi
