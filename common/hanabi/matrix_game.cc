#include "common/hanabi/matrix_game.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

MatrixGameEnv::MatrixGameEnv(const MatrixGameOptions& options)
    : options_(options), rng_(options.seed) {
  Reset();
}

void MatrixGameEnv::Reset() {
  const int card0 = SampleUniformInt(2, &rng_);
  const int card1 = SampleUniformInt(2, &rng_);
  (void)ResetWithCards(card0, card1);
}

absl::Status MatrixGameEnv::ResetWithCards(int card0, int card1) {
  if (card0 < 0 || card0 > 1 || card1 < 0 || card1 > 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("matrix game cards must be 0 or 1, got ", card0, " and ", card1));
  }
  cards_[0] = card0;
  cards_[1] = card1;
  action0_ = -1;
  greedy0_ = -1;
  step_ = 0;
  score_ = 0;
  reward_ = 0.0f;
  return absl::OkStatus();
}

absl::Status MatrixGameEnv::Step(int action, int greedy_action) {
  if (Terminal()) return absl::InvalidArgumentError("the episode has ended; call Reset()");
  for (const int a : {action, greedy_action}) {
    if (a < 0 || a >= kNumActions) {
      return absl::InvalidArgumentError(absl::StrCat(a == action ? "action " : "greedy action ", a,
                                                     " is not legal for player ", step_,
                                                     " of the matrix game (legal: 0, 1, 2)"));
    }
  }
  if (step_ == 0) {
    action0_ = action;
    greedy0_ = greedy_action;
    reward_ = 0.0f;
  } else {
    score_ = kPayoff[cards_[0]][cards_[1]][action0_][action];
    reward_ = static_cast<float>(score_);
  }
  ++step_;
  return absl::OkStatus();
}

uint64_t MatrixGameEnv::LegalActions(int player) const {
  if (Terminal() || player != CurrentPlayer()) return uint64_t{1} << kNumActions;
  return (uint64_t{1} << kNumActions) - 1;
}

void MatrixGameEnv::WritePackedObservation(int player, absl::Span<uint64_t> out) const {
  uint64_t bits = (uint64_t{1} << cards_[player]) | (uint64_t{1} << (2 + player));
  if (action0_ >= 0) {
    bits |= uint64_t{1} << (4 + action0_);
    if (options_.greedy_action_input) bits |= uint64_t{1} << (7 + greedy0_);
  }
  out[0] = bits;
}

void MatrixGameEnv::UnpackObservation(absl::Span<const uint64_t> packed,
                                      absl::Span<float> out) const {
  for (int i = 0; i < kObservationSize; ++i) out[i] = (packed[0] >> i) & 1 ? 1.0f : 0.0f;
}

void MatrixGameEnv::WriteObservation(int player, absl::Span<float> out) const {
  uint64_t packed[1];
  WritePackedObservation(player, absl::MakeSpan(packed));
  UnpackObservation(packed, out);
}

}  // namespace hanabi
