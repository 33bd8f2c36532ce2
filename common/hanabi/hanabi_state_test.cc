#include "common/hanabi/hanabi_state.h"

#include <memory>
#include <random>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

// Card indices of the full game: color * 5 + rank.
constexpr int kR1 = 0, kR2 = 1, kR3 = 2, kR4 = 3, kR5 = 4;
constexpr int kY1 = 5, kY2 = 6, kY3 = 7, kY4 = 8, kY5 = 9;
constexpr int kG1 = 10, kG2 = 11, kG3 = 12, kG4 = 13, kG5 = 14;
constexpr int kW5 = 19, kB4 = 23, kB5 = 24;

class StateTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto game = Game::Create(GameParameters{});
    ASSERT_TRUE(game.ok());
    game_ = *std::move(game);
  }

  // A 2-player game with the given initial deal (player 0's hand first).
  State Deal(const std::vector<int>& cards) {
    State s(game_.get(), 0);
    for (int card : cards) EXPECT_TRUE(s.DealCard(card).ok());
    EXPECT_FALSE(s.CardOwed());
    return s;
  }

  // Applies `uid` and deals `card` if one is owed.
  void Apply(State* s, int uid, int card = -1) {
    ASSERT_TRUE(s->ApplyMove(uid).ok()) << game_->MoveString(uid);
    if (s->CardOwed()) {
      ASSERT_TRUE(s->DealCard(card).ok()) << card;
    }
  }

  static constexpr int kPlay0 = 5;
  static constexpr int kDiscard0 = 0;
  std::shared_ptr<const Game> game_;
};

TEST_F(StateTest, DiscardIsIllegalAtMaxInformationTokens) {
  State s = Deal({kR1, kR2, kR3, kR4, kR5, kY1, kY2, kY3, kY4, kY5});
  ASSERT_EQ(s.InformationTokens(), 8);
  EXPECT_EQ(s.LegalMoves() & 0x1f, 0u) << "no discard at 8 tokens";
  EXPECT_EQ(s.ApplyMove(kDiscard0).code(), absl::StatusCode::kInvalidArgument);
  Apply(&s, 11);  // player 0: reveal color Y to player 1
  EXPECT_EQ(s.InformationTokens(), 7);
  EXPECT_EQ(s.LegalMoves() & 0x1f, 0x1fu) << "discards legal below the maximum";
}

TEST_F(StateTest, HintMustTouchAtLeastOneCard) {
  State s = Deal({kR1, kR2, kR3, kR4, kR5, kY1, kY2, kY3, kY4, kY5});
  const uint64_t legal = s.LegalMoves();
  // Color hints to player 1 are uids 10..14 (R Y G W B): only yellow touches a card.
  for (int color = 0; color < 5; ++color) {
    EXPECT_EQ((legal >> (10 + color)) & 1, color == 1 ? 1u : 0u) << color;
  }
  for (int rank = 0; rank < 5; ++rank) EXPECT_TRUE((legal >> (15 + rank)) & 1) << rank;
  EXPECT_THAT(s.ApplyMove(10).message(), HasSubstr("(Reveal player +1 color R) is not legal"));
}

TEST_F(StateTest, CompletingAFireworkReturnsATokenOnlyBelowTheMaximum) {
  for (const bool spend_a_token : {true, false}) {
    State s = Deal({kR1, kR2, kR3, kR4, kR5, kY1, kY2, kY3, kY4, kY5});
    const std::vector<int> draws = {kG1, kG2, kG3, kG4, kG5, kB4, kB5, kW5};
    size_t next = 0;
    Apply(&s, kPlay0, draws[next++]);  // R1
    if (spend_a_token) {
      Apply(&s, 10);  // player 1 hints red
    } else {
      Apply(&s, kPlay0, draws[next++]);  // player 1 plays Y1
    }
    for (int i = 0; i < 3; ++i) {  // R2, R3, R4 with player 1 playing in between
      Apply(&s, kPlay0, draws[next++]);
      Apply(&s, kPlay0, draws[next++]);
    }
    const int tokens_before = s.InformationTokens();
    const MoveRecord record = s.RecordFor(kPlay0);  // R5 completes red
    EXPECT_TRUE(record.scored);
    EXPECT_EQ(record.information_token, spend_a_token);
    Apply(&s, kPlay0, kG1);
    EXPECT_EQ(s.Firework(0), 5);
    EXPECT_EQ(s.InformationTokens(), spend_a_token ? tokens_before + 1 : 8);
    EXPECT_EQ(s.InformationTokens(), 8);
  }
}

TEST_F(StateTest, LosingTheLastLifeEndsTheGameWithScoreZero) {
  // Player 0 holds R1 R2 R3..., player 1 only fives it cannot play.
  State s = Deal({kR1, kR2, kR3, kR4, kR5, kB5, kW5, kG5, kY5, kB4});
  const std::vector<int> draws = {kG1, kG2, kG3, kG4, kY1, kY2};
  size_t next = 0;
  for (int round = 0; round < 3; ++round) {
    Apply(&s, kPlay0, draws[next++]);  // player 0 scores
    EXPECT_EQ(s.Score(), round + 1);
    Apply(&s, kPlay0, draws[next++]);  // player 1 misplays
    EXPECT_EQ(s.LifeTokens(), 2 - round);
  }
  EXPECT_TRUE(s.IsTerminal());
  EXPECT_EQ(s.Status(), EndStatus::kOutOfLifeTokens);
  EXPECT_EQ(s.Score(), 0);
  EXPECT_EQ(s.LegalMoves(), 0u);
  EXPECT_EQ(s.NumDiscards(), 3);
}

// Plays until the end with a policy that never plays a card (discard if possible, else hint),
// so every game runs the deck out; checks HLE's last round.
TEST_F(StateTest, EveryPlayerGetsExactlyOneTurnAfterTheLastCardIsDrawn) {
  for (int players = 2; players <= 5; ++players) {
    GameParameters params;
    params.players = players;
    auto game = Game::Create(params);
    ASSERT_TRUE(game.ok());
    Mt19937 rng(players);
    State s(game->get(), 0);
    while (s.CardOwed()) s.DealRandomCard(&rng);
    int drew_last = -1;
    std::vector<int> movers_after;
    while (!s.IsTerminal()) {
      const uint64_t legal = s.LegalMoves();
      const uint64_t discards = legal & ((uint64_t{1} << (*game)->hand_size()) - 1);
      const uint64_t hints = legal & ~((uint64_t{1} << (2 * (*game)->hand_size())) - 1);
      const int move = __builtin_ctzll(discards ? discards : hints);
      const int mover = s.CurrentPlayer();
      ASSERT_TRUE(s.ApplyMove(move).ok());
      if (drew_last >= 0) movers_after.push_back(mover);
      if (s.CardOwed()) {
        s.DealRandomCard(&rng);
        if (s.DeckSize() == 0) drew_last = mover;
      }
    }
    EXPECT_EQ(s.Status(), EndStatus::kOutOfCards);
    ASSERT_GE(drew_last, 0);
    ASSERT_EQ(static_cast<int>(movers_after.size()), players) << players;
    for (int i = 0; i < players; ++i) {
      EXPECT_EQ(movers_after[i], (drew_last + 1 + i) % players);
    }
    EXPECT_EQ(movers_after.back(), drew_last) << "the player who drew last moves last";
  }
}

TEST_F(StateTest, RandomPlayoutsKeepTheRulesInvariants) {
  for (int players = 2; players <= 5; ++players) {
    GameParameters params;
    params.players = players;
    auto game = Game::Create(params);
    ASSERT_TRUE(game.ok());
    const Game& g = **game;
    Mt19937 rng(1000 + players);
    for (int episode = 0; episode < 200; ++episode) {
      State s(&g, episode % players);
      while (s.CardOwed()) s.DealRandomCard(&rng);
      while (!s.IsTerminal()) {
        const uint64_t legal = s.LegalMoves();
        ASSERT_NE(legal, 0u) << "legal moves never empty before the end";
        ASSERT_EQ(legal >> g.max_moves(), 0u);
        // Every card is somewhere: deck, hands, discards or fireworks.
        for (int card = 0; card < g.num_card_types(); ++card) {
          int in_hands = 0;
          for (int p = 0; p < players; ++p) {
            for (int i = 0; i < s.HandCount(p); ++i) in_hands += s.Card(p, i) == card;
          }
          const int on_fireworks = s.Firework(g.CardColor(card)) > g.CardRank(card) ? 1 : 0;
          ASSERT_EQ(s.DeckCount(card) + in_hands + s.DiscardCount(card) + on_fireworks,
                    g.CardCopies(card));
        }
        ASSERT_LE(s.InformationTokens(), g.max_information_tokens());
        const int n = __builtin_popcountll(legal);
        uint64_t bits = legal;
        for (int k = static_cast<int>(rng() % n); k > 0; --k) bits &= bits - 1;
        ASSERT_TRUE(s.ApplyMove(__builtin_ctzll(bits)).ok());
        if (s.CardOwed()) s.DealRandomCard(&rng);
      }
    }
  }
}

TEST_F(StateTest, DealInitialHandsDealsWhatCardByCardDealingDeals) {
  for (int players = 2; players <= 5; ++players) {
    GameParameters params;
    params.players = players;
    auto game = Game::Create(params);
    ASSERT_TRUE(game.ok());
    Mt19937 a(players), b(players);
    for (int episode = 0; episode < 50; ++episode) {
      State one_pass(game->get(), 0), card_by_card(game->get(), 0);
      one_pass.DealInitialHands(&a);
      while (card_by_card.CardOwed()) card_by_card.DealRandomCard(&b);
      ASSERT_EQ(one_pass.ToString(), card_by_card.ToString());
      ASSERT_EQ(one_pass.LegalMoves(), card_by_card.LegalMoves());
    }
    EXPECT_EQ(a(), b());
  }
}

TEST_F(StateTest, RecordForDoesNotChangeTheState) {
  State s = Deal({kR1, kR2, kR3, kR4, kR5, kY1, kY2, kY3, kY4, kY5});
  const std::string before = s.ToString();
  const MoveRecord hint = s.RecordFor(16);  // reveal rank 2 to player 1
  EXPECT_EQ(hint.reveal_bitmask, 0b00010);
  const MoveRecord play = s.RecordFor(kPlay0 + 1);  // R2: not playable
  EXPECT_FALSE(play.scored);
  EXPECT_EQ(play.color, 0);
  EXPECT_EQ(play.rank, 1);
  EXPECT_EQ(s.ToString(), before);
}

TEST_F(StateTest, DealCardRejectsCardsNotInTheDeck) {
  State s(game_.get(), 0);
  ASSERT_TRUE(s.DealCard(kR5).ok());
  EXPECT_THAT(s.DealCard(kR5).message(), HasSubstr("card 4 cannot be dealt"));
  EXPECT_EQ(s.DealCard(25).code(), absl::StatusCode::kInvalidArgument);
  State full = Deal({kR1, kR2, kR3, kR4, kR5, kY1, kY2, kY3, kY4, kY5});
  EXPECT_THAT(full.DealCard(kG1).message(), HasSubstr("no card is owed"));
}

TEST_F(StateTest, ToStringMatchesHle) {
  State s = Deal({kR1, kR2, kR3, kR4, kR5, kY1, kY2, kY3, kY4, kG5});
  Apply(&s, 11);      // player 0 reveals yellow to player 1
  Apply(&s, 10);      // player 1 reveals red to player 0
  Apply(&s, 1, kG1);  // player 0 discards R2
  EXPECT_EQ(s.ToString(),
            "Life tokens: 3\n"
            "Info tokens: 7\n"
            "Fireworks: R0 Y0 G0 W0 B0 \n"
            "Hands:\n"
            "R1 || RX|R12345\n"
            "R3 || RX|R12345\n"
            "R4 || RX|R12345\n"
            "R5 || RX|R12345\n"
            "G1 || XX|RYGWB12345\n"
            "-----\n"
            "Cur player\n"
            "Y1 || YX|Y12345\n"
            "Y2 || YX|Y12345\n"
            "Y3 || YX|Y12345\n"
            "Y4 || YX|Y12345\n"
            "G5 || XX|RGWB12345\n"
            "Deck size: 39\n"
            "Discards: R2");
}

}  // namespace
}  // namespace hanabi
