#include "common/hanabi/hanabi_encoding.h"

#include <memory>
#include <random>
#include <vector>

#include "gtest/gtest.h"

namespace hanabi {
namespace {

std::shared_ptr<const Game> MakeGame(int players) {
  GameParameters params;
  params.players = players;
  return *Game::Create(params);
}

TEST(EncodingLayoutTest, SizesMatchHleAndSad) {
  const int canonical[] = {658, 956, 1041, 1280};
  const int sad[] = {838, 1138, 1198, 1439};
  for (int players = 2; players <= 5; ++players) {
    const EncodingLayout l(*MakeGame(players));
    EXPECT_EQ(l.canonical_len, canonical[players - 2]) << players;
    EXPECT_EQ(l.sad_len, sad[players - 2]) << players;
    EXPECT_EQ(l.last_action_len, players == 2 ? 55 : players == 5 ? 59 : 57);
  }
  const EncodingLayout two(*MakeGame(2));
  EXPECT_LE(two.packed_words * 8, 128) << "at most 128 bytes per 2-player step";
  EXPECT_EQ(two.CanonicalSection(0), "hands");
  EXPECT_EQ(two.CanonicalSection(252 - 125), "board");
  EXPECT_EQ(two.CanonicalSection(657), "card_knowledge");
  EXPECT_EQ(two.SadSection(837), "greedy_action");
  EXPECT_EQ(two.SadSection(433), "card_knowledge");
}

TEST(EncodingLayoutTest, PackedFormFitsForEveryValidParameterSet) {
  for (int players = 2; players <= 5; ++players) {
    for (int colors = 1; colors <= 5; ++colors) {
      for (int ranks = 1; ranks <= 5; ++ranks) {
        for (int hand = 1; hand <= kMaxHandSize; ++hand) {
          GameParameters p;
          p.players = players;
          p.colors = colors;
          p.ranks = ranks;
          p.hand_size = hand;
          p.max_information_tokens = 64;
          p.max_life_tokens = 64;
          auto game = Game::Create(p);
          if (!game.ok()) continue;
          EXPECT_LE(EncodingLayout(**game).packed_words, kMaxPackedWords);
        }
      }
    }
  }
}

// The SAD encoding computed directly from the state, independently of the packed form:
// what the SAD fork's encoder produces.
std::vector<float> ReferenceSad(const State& s, int observer, const ObservationEncoder& enc) {
  const Game& g = s.game();
  const EncodingLayout& l = enc.layout();
  std::vector<float> canonical(l.canonical_len);
  enc.EncodeCanonical(s, observer, absl::MakeSpan(canonical));
  std::vector<float> out(l.sad_no_greedy_len, 0.0f);
  std::copy(canonical.begin(), canonical.begin() + l.knowledge, out.begin() + l.sad_own_hand_len);
  std::vector<int> count(g.num_card_types());
  for (int card = 0; card < g.num_card_types(); ++card) {
    count[card] = g.CardCopies(card) - s.DiscardCount(card) -
                  (s.Firework(g.CardColor(card)) > g.CardRank(card) ? 1 : 0);
  }
  const int b = g.num_card_types();
  const int per_card = b + g.num_colors() + g.num_ranks();
  for (int rel = 0; rel < g.num_players(); ++rel) {
    const int q = (observer + rel) % g.num_players();
    for (int i = 0; i < s.HandCount(q); ++i) {
      const CardKnowledge& k = s.Knowledge(q, i);
      float* v =
          out.data() + l.sad_own_hand_len + l.knowledge + (rel * g.hand_size() + i) * per_card;
      float total = 0.0f;
      for (int card = 0; card < b; ++card) {
        const bool plausible = ((k.color_plausible >> g.CardColor(card)) & 1) &&
                               ((k.rank_plausible >> g.CardRank(card)) & 1);
        v[card] = plausible ? static_cast<float>(count[card]) : 0.0f;
        total += v[card];
      }
      for (int card = 0; card < b; ++card) v[card] /= total;
      if (k.color >= 0) v[b + k.color] = 1.0f;
      if (k.rank >= 0) v[b + g.num_colors() + k.rank] = 1.0f;
    }
  }
  return out;
}

TEST(ObservationEncoderTest, PackedFormReproducesTheSadEncodingExactly) {
  for (int players = 2; players <= 5; ++players) {
    auto game = MakeGame(players);
    const ObservationEncoder enc(game.get());
    const EncodingLayout& l = enc.layout();
    Mt19937 rng(players);
    std::vector<uint64_t> packed(l.packed_words);
    std::vector<float> sad(l.sad_len);
    std::vector<float> canonical(l.canonical_len);
    for (int episode = 0; episode < 30; ++episode) {
      State s(game.get(), 0);
      while (s.CardOwed()) s.DealRandomCard(&rng);
      MoveRecord greedy;
      while (!s.IsTerminal()) {
        for (int observer = 0; observer < players; ++observer) {
          enc.EncodePacked(s, observer, &greedy, absl::MakeSpan(packed));
          enc.UnpackSad(packed, /*with_greedy=*/true, absl::MakeSpan(sad));
          const std::vector<float> expected = ReferenceSad(s, observer, enc);
          for (int i = 0; i < l.sad_no_greedy_len; ++i) {
            ASSERT_EQ(sad[i], expected[i]) << "element " << i << " (" << l.SadSection(i) << ")";
          }
          for (int i = 0; i < l.sad_own_hand_len; ++i) ASSERT_EQ(sad[i], 0.0f);
        }
        const uint64_t legal = s.LegalMoves();
        const int n = __builtin_popcountll(legal);
        uint64_t bits = legal;
        for (int k = static_cast<int>(rng() % n); k > 0; --k) bits &= bits - 1;
        const int move = __builtin_ctzll(bits);
        const int greedy_move = __builtin_ctzll(legal);
        greedy = s.RecordFor(greedy_move);
        // The greedy block equals the last-action section of a copy that made the greedy move.
        State copy = s;
        ASSERT_TRUE(copy.ApplyMove(greedy_move).ok());
        ASSERT_TRUE(s.ApplyMove(move).ok());
        if (s.CardOwed()) s.DealRandomCard(&rng);
        for (int observer = 0; observer < players; ++observer) {
          enc.EncodeSad(s, observer, &greedy, /*with_greedy=*/true, absl::MakeSpan(sad));
          enc.EncodeCanonical(copy, observer, absl::MakeSpan(canonical));
          for (int i = 0; i < l.last_action_len; ++i) {
            ASSERT_EQ(sad[l.sad_no_greedy_len + i], canonical[l.last_action + i]) << i;
          }
        }
      }
    }
  }
}

TEST(ObservationEncoderTest, GreedyBlockIsZeroBeforeTheFirstMove) {
  auto game = MakeGame(2);
  const ObservationEncoder enc(game.get());
  Mt19937 rng(1);
  State s(game.get(), 0);
  while (s.CardOwed()) s.DealRandomCard(&rng);
  std::vector<float> sad(enc.layout().sad_len, 7.0f);
  enc.EncodeSad(s, 0, nullptr, true, absl::MakeSpan(sad));
  for (int i = enc.layout().sad_no_greedy_len; i < enc.layout().sad_len; ++i)
    EXPECT_EQ(sad[i], 0.0f);
}

TEST(ObservationEncoderTest, CardStatusAndOwnCards) {
  auto game = MakeGame(2);
  const ObservationEncoder enc(game.get());
  State s(game.get(), 0);
  // Player 0: R1 R1 R2 Y1 G5; player 1: R3 Y2 Y3 Y4 B5.
  for (int card : {0, 0, 1, 5, 14, 2, 6, 7, 8, 24}) ASSERT_TRUE(s.DealCard(card).ok());
  ASSERT_TRUE(s.ApplyMove(5).ok());  // player 0 plays R1
  ASSERT_TRUE(s.DealCard(10).ok());  // draws G1
  // Player 0 now holds R1 (discardable), R2 (playable), Y1 (playable), G5 (unknown), G1.
  std::vector<float> status(15, -1.0f);
  enc.EncodeCardStatus(s, 0, absl::MakeSpan(status));
  const std::vector<float> expected = {0, 1, 0, 1, 0, 0, 1, 0, 0, 0, 0, 1, 1, 0, 0};
  EXPECT_EQ(status, expected);
  std::vector<int> cards(5);
  enc.EncodeOwnCards(s, 0, absl::MakeSpan(cards));
  EXPECT_EQ(cards, (std::vector<int>{0, 1, 5, 14, 10}));
}

TEST(ObservationEncoderTest, ShortHandsLeaveEmptySlotsZero) {
  auto params = *GameParameters::FromPreset("Hanabi-Very-Small", 2);
  params.max_life_tokens = 3;
  auto game = *Game::Create(params);
  const ObservationEncoder enc(game.get());
  const EncodingLayout& l = enc.layout();
  Mt19937 rng(2);
  State s(game.get(), 0);
  while (s.CardOwed()) s.DealRandomCard(&rng);
  // Never play: discard when allowed, else hint, until a hand runs short.
  while (s.HandCount(0) == 2 && s.HandCount(1) == 2) {
    const uint64_t legal = s.LegalMoves();
    const uint64_t discards = legal & 0b11;
    ASSERT_TRUE(s.ApplyMove(__builtin_ctzll(discards ? discards : legal >> 4 << 4)).ok());
    if (s.CardOwed()) s.DealRandomCard(&rng);
  }
  const int short_player = s.HandCount(0) < 2 ? 0 : 1;
  std::vector<float> status(6, -1.0f);
  enc.EncodeCardStatus(s, short_player, absl::MakeSpan(status));
  EXPECT_EQ(status[3] + status[4] + status[5], 0.0f);
  EXPECT_EQ(status[0] + status[1] + status[2], 1.0f);
  std::vector<float> sad(l.sad_len);
  enc.EncodeSad(s, short_player, nullptr, true, absl::MakeSpan(sad));
  // The observer's "hand is short" bit, and an all-zero belief block for the empty slot.
  EXPECT_EQ(sad[l.sad_own_hand_len + l.hands_len - 2], 1.0f);
  const int per_card = game->num_card_types() + game->num_colors() + game->num_ranks();
  for (int i = 0; i < per_card; ++i) {
    EXPECT_EQ(sad[l.sad_own_hand_len + l.knowledge + per_card + i], 0.0f) << i;
  }
}

}  // namespace
}  // namespace hanabi
