// The lever game of the Other-Play paper (Hu, Lerer, Peysakhovich, Foerster, ICML 2020), its
// first example of zero-shot coordination: two players each pull one of 10 levers at once. The
// same lever pays 1.0 for levers 0-8 and 0.9 for lever 9; different levers pay 0. Self-play
// agents agree on an arbitrary 1.0 lever, which agents of another seed do not share; agents
// trained with Other-Play, for which the nine 1.0 levers are interchangeable, agree on lever 9.
//
// Turn-based as every Environment: player 0 picks at step 0, player 1 at step 1 without seeing
// the pick, so the game is simultaneous. Scores and rewards are in tenths of the paper's
// payoffs (10, 9 or 0: Environment scores are integers); the tools that report the paper's
// units divide by 10.
//
// Observation (kObservationSize floats): the constant 1, the same for both players. The game
// gives them nothing to see, and its seats are interchangeable, so the one network that plays
// both seats under parameter sharing plays them as one agent (a tabular agent: one row of
// Q-values for both), as the paper's symmetric players. There is no greedy-action input: no
// player sees another's pick.
//
// Other-Play (LeverGameOptions::shuffle_levers): at each Reset every player gets a random
// permutation of levers 0-8 (lever 9 is the only 0.9 lever: no symmetry moves it) and one player,
// drawn at random, keeps the identity, as HanabiEnv's colours. A player's actions are then
// levers in its own numbering; the payoff is of the real levers.
#ifndef HANABI_SAD_COMMON_HANABI_LEVER_GAME_H_
#define HANABI_SAD_COMMON_HANABI_LEVER_GAME_H_

#include <array>
#include <cstdint>

#include "absl/status/status.h"
#include "common/hanabi/environment.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

struct LeverGameOptions {
  uint32_t seed = 1;
  bool shuffle_levers = false;
};

class LeverGameEnv final : public Environment {
 public:
  static constexpr int kLevers = 10;
  static constexpr int kLowLever = 9;  // pays 0.9; the others 1.0
  static constexpr int kObservationSize = 1;

  explicit LeverGameEnv(const LeverGameOptions& options);

  int NumPlayers() const override { return 2; }
  int ObservationSize() const override { return kObservationSize; }
  int NumActions() const override { return kLevers + 1; }
  int PackedObservationWords() const override { return 1; }
  int AuxTargetSize() const override { return 0; }
  int MaxEpisodeLength() const override { return 2; }
  int MaxScore() const override { return 10; }

  void Reset() override;
  absl::Status Step(int action, int greedy_action) override;

  int CurrentPlayer() const override { return step_ < 2 ? step_ : 0; }
  float Reward() const override { return reward_; }
  bool Terminal() const override { return step_ >= 2; }
  int Score() const override { return score_; }
  int StepCount() const override { return step_; }
  bool CutOff() const override { return false; }

  void WriteObservation(int player, absl::Span<float> out) const override;
  uint64_t LegalActions(int player) const override;
  void WritePackedObservation(int player, absl::Span<uint64_t> out) const override;
  void UnpackObservation(absl::Span<const uint64_t> packed, absl::Span<float> out) const override;
  void WriteAuxTargets(int, absl::Span<float>) const override {}

  // The real lever behind lever `seen` of `player`'s numbering this episode.
  int RealLever(int player, int seen) const { return real_[player][seen]; }
  // The real lever player 0 pulled, -1 before it has.
  int pulled0() const { return pulled0_; }

 private:
  LeverGameOptions options_;
  Mt19937 rng_;
  std::array<std::array<int, kLevers>, 2> real_{};
  int pulled0_ = -1;
  int step_ = 0;
  int score_ = 0;
  float reward_ = 0.0f;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_LEVER_GAME_H_
