#include "common/hanabi/lever_game.h"

#include <numeric>
#include <utility>

#include "absl/strings/str_cat.h"

namespace hanabi {

LeverGameEnv::LeverGameEnv(const LeverGameOptions& options)
    : options_(options), rng_(options.seed) {
  Reset();
}

void LeverGameEnv::Reset() {
  for (auto& real : real_) std::iota(real.begin(), real.end(), 0);
  if (options_.shuffle_levers) {
    for (auto& real : real_) {
      for (int i = kLowLever - 1; i > 0; --i) {
        std::swap(real[i], real[SampleUniformInt(i + 1, &rng_)]);
      }
    }
    auto& keeps = real_[SampleUniformInt(2, &rng_)];
    std::iota(keeps.begin(), keeps.end(), 0);
  }
  pulled0_ = -1;
  step_ = 0;
  score_ = 0;
  reward_ = 0.0f;
}

absl::Status LeverGameEnv::Step(int action, int greedy_action) {
  if (Terminal()) return absl::InvalidArgumentError("the episode has ended; call Reset()");
  for (const int a : {action, greedy_action}) {
    if (a < 0 || a >= kLevers) {
      return absl::InvalidArgumentError(absl::StrCat(a == action ? "action " : "greedy action ", a,
                                                     " is not legal for player ", step_,
                                                     " of the lever game (legal: levers 0-9)"));
    }
  }
  const int real = real_[step_][action];
  if (step_ == 0) {
    pulled0_ = real;
    reward_ = 0.0f;
  } else {
    score_ = real != pulled0_ ? 0 : real == kLowLever ? 9 : 10;
    reward_ = static_cast<float>(score_);
  }
  ++step_;
  return absl::OkStatus();
}

uint64_t LeverGameEnv::LegalActions(int player) const {
  if (Terminal() || player != CurrentPlayer()) return uint64_t{1} << kLevers;
  return (uint64_t{1} << kLevers) - 1;
}

void LeverGameEnv::WritePackedObservation(int, absl::Span<uint64_t> out) const { out[0] = 1; }

void LeverGameEnv::UnpackObservation(absl::Span<const uint64_t> packed,
                                     absl::Span<float> out) const {
  for (int i = 0; i < kObservationSize; ++i) out[i] = (packed[0] >> i) & 1 ? 1.0f : 0.0f;
}

void LeverGameEnv::WriteObservation(int player, absl::Span<float> out) const {
  uint64_t packed[1];
  WritePackedObservation(player, absl::MakeSpan(packed));
  UnpackObservation(packed, out);
}

}  // namespace hanabi
