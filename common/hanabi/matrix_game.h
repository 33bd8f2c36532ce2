// The two-step, two-player matrix game of the Bayesian Action Decoder paper, which the SAD paper
// uses as its proof of principle.
//
// Each player privately holds a card in {0, 1}, uniform and independent. Player 0 acts first
// (3 actions), then player 1 (3 actions), seeing its own card and player 0's action. The team
// reward is kPayoff[card0][card1][action0][action1]. Always playing the middle action scores 8;
// a policy that communicates the card through action0 scores 10 on every deal.
//
// Observation of player p (kObservationSize floats):
//   [0, 2)  one-hot of p's own card
//   [2, 4)  one-hot of p's seat: with parameter sharing one network plays both seats, and
//           nothing else tells them apart (both see a card and player 0's action)
//   [4, 7)  one-hot of player 0's executed action, once it has acted
//   [7, 10) one-hot of player 0's greedy action, once it has acted (SAD's greedy-action
//           input; all zero when `greedy_action_input` is off)
#ifndef HANABI_SAD_COMMON_HANABI_MATRIX_GAME_H_
#define HANABI_SAD_COMMON_HANABI_MATRIX_GAME_H_

#include <cstdint>
#include <memory>

#include "absl/status/statusor.h"
#include "common/hanabi/environment.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

struct MatrixGameOptions {
  uint32_t seed = 1;
  bool greedy_action_input = true;
};

class MatrixGameEnv final : public Environment {
 public:
  static constexpr int kNumActions = 3;
  static constexpr int kObservationSize = 10;
  // [card0][card1][action0][action1]
  static constexpr int kPayoff[2][2][3][3] = {
      {{{10, 0, 0}, {4, 8, 4}, {10, 0, 0}}, {{0, 0, 10}, {4, 8, 4}, {0, 0, 10}}},
      {{{0, 0, 10}, {4, 8, 4}, {0, 0, 0}}, {{10, 0, 0}, {4, 8, 4}, {10, 0, 0}}},
  };

  explicit MatrixGameEnv(const MatrixGameOptions& options);

  int NumPlayers() const override { return 2; }
  int ObservationSize() const override { return kObservationSize; }
  int NumActions() const override { return kNumActions + 1; }
  int PackedObservationWords() const override { return 1; }
  int AuxTargetSize() const override { return 0; }
  int MaxEpisodeLength() const override { return 2; }
  int MaxScore() const override { return 10; }

  void Reset() override;
  // Starts an episode with the given cards instead of random ones (tests, evaluation over
  // every deal). INVALID_ARGUMENT unless both are 0 or 1.
  absl::Status ResetWithCards(int card0, int card1);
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

  int card(int player) const { return cards_[player]; }

 private:
  MatrixGameOptions options_;
  Mt19937 rng_;
  int cards_[2] = {0, 0};
  int action0_ = -1;
  int greedy0_ = -1;
  int step_ = 0;
  int score_ = 0;
  float reward_ = 0.0f;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_MATRIX_GAME_H_
