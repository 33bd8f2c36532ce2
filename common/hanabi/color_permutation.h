// Other-Play's colour shuffling (Hu et al., ICML 2020; the reference SAD code's
// `shuffle_color`): a player sees real colour c as colour perm[c]. This is the mapping of moves
// between the real space and a player's permuted space, as the reference's HanabiEnv maps
// them: only reveal-colour moves change, uid 2H + (o-1)C + c <-> 2H + (o-1)C + perm[c] (H the
// hand size, o the target offset, C the colours); discards, plays, rank hints and the no-op
// are the same in both spaces.
#ifndef HANABI_SAD_COMMON_HANABI_COLOR_PERMUTATION_H_
#define HANABI_SAD_COMMON_HANABI_COLOR_PERMUTATION_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/hanabi/hanabi_game.h"

namespace hanabi {

class ColorPermutation {
 public:
  // INVALID_ARGUMENT naming the problem when `perm` is not a permutation of 0..n-1.
  static absl::StatusOr<ColorPermutation> Create(std::vector<int> perm);
  static ColorPermutation Identity(int colors);

  int size() const { return static_cast<int>(perm_.size()); }
  bool is_identity() const { return identity_; }
  // The colour a player sees for real colour `real`, and back.
  int Apply(int real) const { return perm_[real]; }
  int Invert(int seen) const { return inverse_[seen]; }
  const std::vector<int>& perm() const { return perm_; }

 private:
  explicit ColorPermutation(std::vector<int> perm);
  std::vector<int> perm_, inverse_;
  bool identity_ = true;
};

// A move uid of `game` (max_moves() is the learning environments' no-op) in the player's
// space, and back. `perm` must have game.num_colors() entries.
int ToPermutedMove(const Game& game, const ColorPermutation& perm, int uid);
int FromPermutedMove(const Game& game, const ColorPermutation& perm, int uid);

// A legal-move bit mask (bit = move uid, the no-op included) mapped into the player's space.
uint64_t ToPermutedMask(const Game& game, const ColorPermutation& perm, uint64_t mask);

// Where each element of a SAD observation (with its greedy-action block: EncodingLayout's
// sad_len) goes when its observer sees the colours through `perm`: out[index[i]] = plain[i].
// The reference's colour-shuffled view is a rearrangement of the plain one, values moved, not
// recomputed: every element tied to real colour c moves to colour perm[c]'s place (card
// blocks c*R + r of the hands, the last action, the card knowledge's beliefs and the greedy
// action; fireworks and discard blocks of colour c; revealed and hinted colour bits) and
// everything else stays (shared/conformance/README.md, Other-Play).
std::vector<int> SadObservationIndex(const Game& game, const ColorPermutation& perm);
// `plain` rearranged by `index` into `out` (both of index.size() floats).
void PermuteObservation(const std::vector<int>& index, absl::Span<const float> plain,
                        absl::Span<float> out);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_COLOR_PERMUTATION_H_
