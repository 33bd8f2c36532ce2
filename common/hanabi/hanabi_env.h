// Hanabi as a learning environment: HLE's game and dealing stream (one Mersenne Twister,
// std::mt19937's sequence, per environment, seeded once and consumed across resets, as HLE's game
// object does), the chosen observation encoding, legal masks with the no-op, rewards, and the
// episode-length cut-off.
//
// With colour permutations (HanabiEnvOptions::shuffle_color, SetColorPermutations) each player
// sees the game in its own colours: LegalActions(p), the observations of p (plain and packed)
// and the moves that Step takes from the acting player are in p's space; the state, rewards
// and deals stay real. A packed observation is the rearrangement of the real one's bits, and
// UnpackObservation expands it to exactly the permuted floats (the encodings are equivariant
// under colour permutations), so stored episodes need no permutation to be read back.
#ifndef HANABI_SAD_COMMON_HANABI_HANABI_ENV_H_
#define HANABI_SAD_COMMON_HANABI_HANABI_ENV_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/hanabi/color_permutation.h"
#include "common/hanabi/environment.h"
#include "common/hanabi/hanabi_encoding.h"
#include "common/hanabi/hanabi_game.h"
#include "common/hanabi/hanabi_state.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

enum class ObservationKind {
  kCanonical,  // HLE's canonical encoding
  kBelief,     // SAD's encoding without the greedy-action block (the paper's IQL and VDN)
  kSad,        // SAD's encoding with the greedy-action block
};

struct HanabiEnvOptions {
  GameParameters params;
  ObservationKind observation = ObservationKind::kSad;
  int max_episode_length = 80;  // the paper's cut-off; 0: none
  // Raw draws from the dealing stream after each initial deal. The reference SAD code's
  // HanabiEnv::reset makes one per player (its epsilon choice, epsList_[rng() % n]) after
  // dealing, so its games deal their later cards from a stream this many values further on:
  // its evaluation's deals for a seed are HLE's with num_players draws here. 0: HLE's own.
  int draws_after_deal = 0;
  // Other-Play's colour shuffling (color_permutation.h; the reference's shuffle_color): each
  // Reset gives every player a random permutation of the colours and then keeps one player,
  // drawn at random, at the identity, as the reference's HanabiEnv::reset. The draws come from
  // a stream of their own, seeded from params.seed, so the deals stay HLE's.
  bool shuffle_color = false;

  absl::Status Validate() const;
};

class HanabiEnv final : public Environment {
 public:
  static absl::StatusOr<std::unique_ptr<HanabiEnv>> Create(const HanabiEnvOptions& options);

  int NumPlayers() const override { return game_->num_players(); }
  int ObservationSize() const override;
  int NumActions() const override { return game_->max_moves() + 1; }
  int PackedObservationWords() const override { return encoder_.layout().packed_words; }
  int AuxTargetSize() const override { return 3 * game_->hand_size(); }
  int MaxEpisodeLength() const override { return options_.max_episode_length; }
  int MaxScore() const override { return game_->max_score(); }

  void Reset() override;
  // Starts an episode with the given first mover whose cards come from `deals` in order (the
  // initial deal first, player 0's hand first) instead of the random stream, for replays and
  // tests; the stream is not touched. INVALID_ARGUMENT when the start player is out of range or
  // the list is not a possible deal; a later Step fails when the list runs out.
  absl::Status ResetWithDeals(int start_player, absl::Span<const int> deals);
  // Sets each player's colour permutation for the episode in progress (replays of recorded
  // Other-Play games, tests); the next Reset draws new ones (or the identity, without
  // shuffle_color). INVALID_ARGUMENT unless there is one permutation of the game's colours per
  // player.
  absl::Status SetColorPermutations(std::vector<ColorPermutation> perms);
  const ColorPermutation& color_permutation(int player) const { return perms_[player]; }
  // `action` and `greedy_action` in the acting player's colours.
  absl::Status Step(int action, int greedy_action) override;

  int CurrentPlayer() const override { return state_.CurrentPlayer(); }
  float Reward() const override { return reward_; }
  bool Terminal() const override { return cut_off_ || state_.IsTerminal(); }
  int Score() const override { return cut_off_ ? 0 : state_.Score(); }
  int StepCount() const override { return state_.MoveCount(); }
  bool CutOff() const override { return cut_off_; }

  void WriteObservation(int player, absl::Span<float> out) const override;
  void WriteAllObservations(absl::Span<float> out) const override;
  uint64_t LegalActions(int player) const override;
  void WritePackedObservation(int player, absl::Span<uint64_t> out) const override;
  void UnpackObservation(absl::Span<const uint64_t> packed, absl::Span<float> out) const override;
  void WriteAuxTargets(int player, absl::Span<float> out) const override;

  const Game& game() const { return *game_; }
  const State& state() const { return state_; }
  const ObservationEncoder& encoder() const { return encoder_; }
  // The greedy move record that the next observation's greedy-action block shows (player -1
  // before the first step).
  const MoveRecord& greedy_record() const { return greedy_record_; }
  int start_player() const { return start_player_; }
  // The card dealt after the last step, -1 if none.
  int last_dealt() const { return last_dealt_; }
  // Every card dealt this episode, in order.
  const std::vector<int>& deals() const { return deals_; }

 private:
  HanabiEnv(const HanabiEnvOptions& options, std::shared_ptr<const Game> game);
  int DealOne();
  void StartEpisode(int start_player);
  void DrawColorPermutations();
  // Rewrites `out`, the real view of an observation of player p (ObservationSize() floats),
  // in place into p's colours.
  void ToPlayerView(int p, absl::Span<float> out) const;

  HanabiEnvOptions options_;
  std::shared_ptr<const Game> game_;
  ObservationEncoder encoder_;
  Mt19937 rng_;
  Mt19937 color_rng_;
  // Per player: its permutation, where each observation element and each packed bit goes in
  // its view (empty for the identity).
  std::vector<ColorPermutation> perms_;
  std::vector<std::vector<int>> observation_index_, packed_index_;
  bool permuted_ = false;  // any player's permutation is not the identity
  mutable std::vector<float> view_scratch_;
  State state_;
  MoveRecord greedy_record_;
  int start_player_ = 0;
  float reward_ = 0.0f;
  bool cut_off_ = false;
  int last_dealt_ = -1;
  std::vector<int> deals_;
  // Explicit deal list of ResetWithDeals, empty for random deals.
  std::vector<int> scripted_deals_;
  bool scripted_ = false;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_HANABI_ENV_H_
