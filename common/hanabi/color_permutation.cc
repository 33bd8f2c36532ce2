#include "common/hanabi/color_permutation.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace hanabi {
namespace {

// The colour-hint uid's position in its block of C, or -1 for other moves.
int ColorOf(const Game& game, int uid, int* block_start) {
  const int first = 2 * game.hand_size();
  const int colors = game.num_colors();
  const int end = first + (game.num_players() - 1) * colors;
  if (uid < first || uid >= end) return -1;
  *block_start = first + (uid - first) / colors * colors;
  return (uid - first) % colors;
}

int MapColorMove(const Game& game, int uid, const std::vector<int>& table) {
  int block = 0;
  const int color = ColorOf(game, uid, &block);
  return color < 0 ? uid : block + table[color];
}

}  // namespace

ColorPermutation::ColorPermutation(std::vector<int> perm)
    : perm_(std::move(perm)), inverse_(perm_.size()) {
  for (size_t c = 0; c < perm_.size(); ++c) {
    inverse_[perm_[c]] = static_cast<int>(c);
    identity_ = identity_ && perm_[c] == static_cast<int>(c);
  }
}

absl::StatusOr<ColorPermutation> ColorPermutation::Create(std::vector<int> perm) {
  std::vector<bool> seen(perm.size(), false);
  for (int c : perm) {
    if (c < 0 || c >= static_cast<int>(perm.size()) || seen[c]) {
      return absl::InvalidArgumentError(
          absl::StrCat("colour permutation [", absl::StrJoin(perm, ", "),
                       "] is not a permutation of 0..", perm.size() - 1));
    }
    seen[c] = true;
  }
  return ColorPermutation(std::move(perm));
}

ColorPermutation ColorPermutation::Identity(int colors) {
  std::vector<int> perm(colors);
  for (int c = 0; c < colors; ++c) perm[c] = c;
  return ColorPermutation(std::move(perm));
}

int ToPermutedMove(const Game& game, const ColorPermutation& perm, int uid) {
  return MapColorMove(game, uid, perm.perm());
}

int FromPermutedMove(const Game& game, const ColorPermutation& perm, int uid) {
  int block = 0;
  const int color = ColorOf(game, uid, &block);
  return color < 0 ? uid : block + perm.Invert(color);
}

uint64_t ToPermutedMask(const Game& game, const ColorPermutation& perm, uint64_t mask) {
  if (perm.is_identity()) return mask;
  uint64_t out = 0;
  for (uint64_t m = mask; m != 0; m &= m - 1) {
    out |= uint64_t{1} << ToPermutedMove(game, perm, __builtin_ctzll(m));
  }
  return out;
}

}  // namespace hanabi
