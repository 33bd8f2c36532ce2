// HanabiEnv's Other-Play view (shuffle_color): each player's observations, packed
// observations, legal moves and moves are the real game's seen through its colour permutation,
// and the game itself (deals, state, rewards) is the one a plain environment plays.
#include <algorithm>
#include <memory>
#include <set>
#include <vector>

#include "common/hanabi/color_permutation.h"
#include "common/hanabi/hanabi_env.h"
#include "common/hanabi/hle_random.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

std::unique_ptr<HanabiEnv> MakeEnv(const GameParameters& params, ObservationKind kind,
                                   bool shuffle) {
  HanabiEnvOptions options;
  options.params = params;
  options.observation = kind;
  options.shuffle_color = shuffle;
  auto env = HanabiEnv::Create(options);
  EXPECT_TRUE(env.ok()) << env.status();
  return *std::move(env);
}

std::vector<float> Observation(const HanabiEnv& env, int p) {
  std::vector<float> out(env.ObservationSize());
  env.WriteObservation(p, absl::MakeSpan(out));
  return out;
}

// The plain view of `p` rearranged as the reference's shuffled view (SadObservationIndex, its
// prefix for BELIEF, and the canonical elements' places for CANONICAL).
std::vector<float> Permuted(const HanabiEnv& plain, const ColorPermutation& perm, int p,
                            ObservationKind kind) {
  const EncodingLayout& l = plain.encoder().layout();
  std::vector<int> sad = SadObservationIndex(plain.game(), perm);
  std::vector<int> index;
  if (kind == ObservationKind::kCanonical) {
    for (int j = 0; j < l.canonical_len; ++j)
      index.push_back(sad[j + l.sad_own_hand_len] - l.sad_own_hand_len);
  } else {
    index.assign(sad.begin(), sad.begin() + plain.ObservationSize());
  }
  std::vector<float> out(index.size());
  PermuteObservation(index, Observation(plain, p), absl::MakeSpan(out));
  return out;
}

// Plays `games` random games in a plain and a shuffled environment of the same seed, the
// shuffled one taking each move in its acting player's colours, and checks every view.
void CheckAgainstPlain(const GameParameters& params, ObservationKind kind, int games) {
  auto plain = MakeEnv(params, kind, false);
  auto shuffled = MakeEnv(params, kind, true);
  const Game& g = plain->game();
  Mt19937 moves(17);
  const int size = plain->ObservationSize();
  std::vector<float> all(size * g.num_players()), unpacked(size);
  std::vector<uint64_t> packed(shuffled->PackedObservationWords());
  for (int game = 0; game < games; ++game) {
    plain->Reset();
    shuffled->Reset();
    int identities = 0;
    for (int p = 0; p < g.num_players(); ++p) {
      identities += shuffled->color_permutation(p).is_identity();
    }
    ASSERT_GE(identities, 1) << "one player keeps the real colours";
    ASSERT_EQ(shuffled->deals(), plain->deals()) << "the dealing stream is HLE's";
    while (!plain->Terminal()) {
      ASSERT_FALSE(shuffled->Terminal());
      shuffled->WriteAllObservations(absl::MakeSpan(all));
      for (int p = 0; p < g.num_players(); ++p) {
        const ColorPermutation& perm = shuffled->color_permutation(p);
        const std::vector<float> view = Observation(*shuffled, p);
        ASSERT_EQ(view, Permuted(*plain, perm, p, kind)) << "player " << p << " game " << game;
        ASSERT_TRUE(std::equal(view.begin(), view.end(), all.begin() + p * size));
        shuffled->WritePackedObservation(p, absl::MakeSpan(packed));
        shuffled->UnpackObservation(packed, absl::MakeSpan(unpacked));
        ASSERT_EQ(unpacked, view) << "the packed view expands to the view, player " << p;
        ASSERT_EQ(shuffled->LegalActions(p), ToPermutedMask(g, perm, plain->LegalActions(p)));
      }
      const int acting = plain->CurrentPlayer();
      std::vector<int> legal;
      for (uint64_t m = plain->state().LegalMoves(); m != 0; m &= m - 1) {
        legal.push_back(__builtin_ctzll(m));
      }
      const int move = legal[SampleUniformInt(static_cast<int>(legal.size()), &moves)];
      const int greedy = legal[SampleUniformInt(static_cast<int>(legal.size()), &moves)];
      ASSERT_TRUE(plain->Step(move, greedy).ok());
      const ColorPermutation& perm = shuffled->color_permutation(acting);
      ASSERT_TRUE(
          shuffled->Step(ToPermutedMove(g, perm, move), ToPermutedMove(g, perm, greedy)).ok());
      ASSERT_EQ(shuffled->state().ToString(), plain->state().ToString());
      ASSERT_EQ(shuffled->Reward(), plain->Reward());
    }
    ASSERT_TRUE(shuffled->Terminal());
    ASSERT_EQ(shuffled->Score(), plain->Score());
  }
}

TEST(HanabiEnvShuffleTest, EveryViewIsThePlainOneInThePlayersColours) {
  for (int players = 2; players <= 5; ++players) {
    SCOPED_TRACE(players);
    GameParameters params;
    params.players = players;
    params.seed = 40 + players;
    params.random_start_player = players == 3;
    CheckAgainstPlain(params, ObservationKind::kSad, 6);
    CheckAgainstPlain(params, ObservationKind::kBelief, 2);
    CheckAgainstPlain(params, ObservationKind::kCanonical, 2);
  }
  for (const char* preset : {"Hanabi-Small", "Hanabi-Very-Small"}) {
    SCOPED_TRACE(preset);
    auto params = GameParameters::FromPreset(preset, 2);
    ASSERT_TRUE(params.ok()) << params.status();
    params->seed = 5;
    CheckAgainstPlain(*params, ObservationKind::kSad, 6);
  }
}

TEST(HanabiEnvShuffleTest, PermutationsAreDrawnPerEpisodeWithOneRandomPlayerAtTheIdentity) {
  GameParameters params;
  params.players = 3;
  params.seed = 11;
  auto env = MakeEnv(params, ObservationKind::kSad, true);
  std::set<std::vector<int>> seen;
  std::vector<int> identity_player(3, 0), shuffled_player(3, 0);
  for (int game = 0; game < 300; ++game) {
    env->Reset();
    for (int p = 0; p < 3; ++p) {
      seen.insert(env->color_permutation(p).perm());
      (env->color_permutation(p).is_identity() ? identity_player : shuffled_player)[p]++;
    }
  }
  EXPECT_GT(seen.size(), 100u) << "of the 120 permutations of 5 colours";
  for (int p = 0; p < 3; ++p) {
    EXPECT_GT(identity_player[p], 60)
        << "player " << p << " keeps the real colours a third of the time";
    EXPECT_GT(shuffled_player[p], 150) << "player " << p;
  }
  // The same seed draws the same permutations; without shuffle_color every one is the identity.
  auto again = MakeEnv(params, ObservationKind::kSad, true);
  auto first = MakeEnv(params, ObservationKind::kSad, true);
  auto plain = MakeEnv(params, ObservationKind::kSad, false);
  for (int game = 0; game < 5; ++game) {
    again->Reset();
    first->Reset();
    plain->Reset();
    for (int p = 0; p < 3; ++p) {
      EXPECT_EQ(again->color_permutation(p).perm(), first->color_permutation(p).perm());
      EXPECT_TRUE(plain->color_permutation(p).is_identity());
    }
  }
}

TEST(HanabiEnvShuffleTest, IdentityPermutationsChangeNothing) {
  GameParameters params;
  params.seed = 12;
  auto plain = MakeEnv(params, ObservationKind::kSad, false);
  auto set = MakeEnv(params, ObservationKind::kSad, false);
  plain->Reset();
  set->Reset();
  ASSERT_TRUE(
      set->SetColorPermutations(std::vector<ColorPermutation>(2, ColorPermutation::Identity(5)))
          .ok());
  for (int p = 0; p < 2; ++p) {
    EXPECT_EQ(Observation(*set, p), Observation(*plain, p));
    EXPECT_EQ(set->LegalActions(p), plain->LegalActions(p));
  }
}

TEST(HanabiEnvShuffleTest, MovesAreTakenInTheActingPlayersColoursAndBadOnesRefused) {
  GameParameters params;
  params.seed = 13;
  auto env = MakeEnv(params, ObservationKind::kSad, false);
  env->Reset();
  const Game& g = env->game();
  // A colour player 1 holds (its hint is legal) and one it does not.
  const int reveal = 2 * g.hand_size();  // reveal colour 0 to the next player
  const uint64_t real_legal = env->state().LegalMoves();
  int present = -1, missing = -1;
  for (int c = 0; c < g.num_colors(); ++c)
    ((real_legal >> (reveal + c)) & 1 ? present : missing) = c;
  ASSERT_TRUE(present >= 0 && missing >= 0) << "seed 13 deals player 1 fewer than 5 colours";
  std::vector<int> swap(g.num_colors());
  for (int c = 0; c < g.num_colors(); ++c) swap[c] = c;
  std::swap(swap[present], swap[missing]);
  auto perm = ColorPermutation::Create(swap);
  ASSERT_TRUE(perm.ok());
  ASSERT_TRUE(env->SetColorPermutations({*perm, ColorPermutation::Identity(5)}).ok());
  // Player 0 sees the real `present` as `missing` and the other way round.
  EXPECT_TRUE((env->LegalActions(0) >> (reveal + missing)) & 1);
  EXPECT_FALSE((env->LegalActions(0) >> (reveal + present)) & 1);
  const std::string before = env->state().ToString();
  EXPECT_THAT(env->Step(reveal + present, reveal + present).message(),
              HasSubstr("(in the player's colours) is not legal for player 0"));
  EXPECT_EQ(env->state().ToString(), before) << "a refused move changes nothing";
  ASSERT_TRUE(env->Step(reveal + missing, reveal + missing).ok());
  EXPECT_EQ(env->state().LastMove().move.color, present) << "the real colour was hinted";
  EXPECT_THAT(env->SetColorPermutations({*perm}).message(),
              HasSubstr("1 colour permutations for 2 players"));
  EXPECT_THAT(env->SetColorPermutations({*perm, ColorPermutation::Identity(4)}).message(),
              HasSubstr("player 1's colour permutation has 4 colours; the game has 5"));
  // Reset without shuffle_color returns to the real colours.
  env->Reset();
  EXPECT_TRUE(env->color_permutation(0).is_identity());
}

}  // namespace
}  // namespace hanabi
