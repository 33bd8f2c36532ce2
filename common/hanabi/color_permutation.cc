#include "common/hanabi/color_permutation.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/hanabi/hanabi_encoding.h"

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

std::vector<int> SadObservationIndex(const Game& game, const ColorPermutation& perm) {
  const EncodingLayout layout(game);
  const int P = game.num_players(), H = game.hand_size(), C = game.num_colors();
  const int R = game.num_ranks(), B = game.num_card_types();
  std::vector<int> index(layout.sad_len);
  for (int i = 0; i < layout.sad_len; ++i) index[i] = i;
  // A card block (c * R + r) starting at `at`.
  auto card_block = [&](int at) {
    for (int c = 0; c < C; ++c) {
      for (int r = 0; r < R; ++r) index[at + c * R + r] = at + perm.Apply(c) * R + r;
    }
  };
  auto colour_bits = [&](int at) {
    for (int c = 0; c < C; ++c) index[at + c] = at + perm.Apply(c);
  };
  // The last-action layout (also the greedy-action block's): player, type, target, colour,
  // rank, revealed cards, position, card, scored and information bits.
  auto last_action = [&](int at) {
    colour_bits(at + P + 4 + P);
    card_block(at + P + 4 + P + C + R + H + H);
  };
  const int shift = layout.sad_own_hand_len;  // the own hand's zero slot comes first
  for (int card = 0; card < P * H; ++card) card_block(card * B);  // own slot, then the others'
  // Board: deck thermometer, fireworks (a block of R per colour), information, life.
  const int fireworks = shift + layout.board + game.max_deck_size() - P * H;
  for (int c = 0; c < C; ++c) {
    for (int r = 0; r < R; ++r) index[fireworks + c * R + r] = fireworks + perm.Apply(c) * R + r;
  }
  // Discards: a block per colour of its cards' copies.
  const int per_colour = layout.discards_len / C;
  for (int c = 0; c < C; ++c) {
    for (int k = 0; k < per_colour; ++k) {
      index[shift + layout.discards + c * per_colour + k] =
          shift + layout.discards + perm.Apply(c) * per_colour + k;
    }
  }
  last_action(shift + layout.last_action);
  // Card knowledge: per card the belief (a card block), the hinted colours, the hinted ranks.
  for (int card = 0; card < P * H; ++card) {
    const int at = shift + layout.knowledge + card * (B + C + R);
    card_block(at);
    colour_bits(at + B);
  }
  last_action(layout.sad_no_greedy_len);
  return index;
}

void PermuteObservation(const std::vector<int>& index, absl::Span<const float> plain,
                        absl::Span<float> out) {
  for (size_t i = 0; i < index.size(); ++i) out[index[i]] = plain[i];
}

}  // namespace hanabi
