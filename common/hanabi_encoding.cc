#include "common/hanabi_encoding.h"

#include <algorithm>
#include <array>
#include <cstring>

namespace hanabi {
namespace {

inline void SetBit(uint64_t* w, int i) { w[i >> 6] |= uint64_t{1} << (i & 63); }

inline bool GetBit(const uint64_t* w, int i) { return (w[i >> 6] >> (i & 63)) & 1; }

// Ors `value`, `width` <= 32 bits wide, into the bits starting at `offset`.
inline void OrBits(uint64_t* w, int offset, uint64_t value, int width) {
  const int word = offset >> 6;
  const int shift = offset & 63;
  w[word] |= value << shift;
  if (shift + width > 64) w[word + 1] |= value >> (64 - shift);
}

// Sets `count` consecutive bits from `offset` (a thermometer).
inline void SetRun(uint64_t* w, int offset, int count) {
  while (count > 0) {
    const int n = std::min(count, 32);
    OrBits(w, offset, (uint64_t{1} << n) - 1, n);
    offset += n;
    count -= n;
  }
}

// Reads `width` <= 32 bits starting at bit `offset`. A field never extends past the last
// packed word, so the second word is read only when the field reaches into it.
inline uint32_t ReadBits(const uint64_t* w, int offset, int width) {
  const int word = offset >> 6;
  const int shift = offset & 63;
  uint64_t v = w[word] >> shift;
  if (shift + width > 64) v |= w[word + 1] << (64 - shift);
  return static_cast<uint32_t>(v & ((uint64_t{1} << width) - 1));
}

// Portable popcount: the default build targets baseline x86-64, where __builtin_popcount is
// a library call.
inline int PopCount32(uint32_t x) {
  x = x - ((x >> 1) & 0x55555555u);
  x = (x & 0x33333333u) + ((x >> 2) & 0x33333333u);
  x = (x + (x >> 4)) & 0x0f0f0f0fu;
  return static_cast<int>((x * 0x01010101u) >> 24);
}

struct ByteTable {
  float values[256][8];
  ByteTable() {
    for (int b = 0; b < 256; ++b) {
      for (int i = 0; i < 8; ++i) values[b][i] = (b >> i) & 1 ? 1.0f : 0.0f;
    }
  }
};
const ByteTable kByteTable;

// Lane masks: bit i of a byte as 0 or 0xffffffff, for branch-free selects that vectorize.
struct ByteMaskTable {
  uint32_t values[256][8];
  ByteMaskTable() {
    for (int b = 0; b < 256; ++b) {
      for (int i = 0; i < 8; ++i) values[b][i] = (b >> i) & 1 ? 0xffffffffu : 0u;
    }
  }
};
const ByteMaskTable kByteMaskTable;

// The 32 low bits of `bits` as 32 lane masks.
inline void ExpandMask(uint32_t bits, uint32_t* out) {
  for (int k = 0; k < 4; ++k, bits >>= 8) {
    std::memcpy(out + 8 * k, kByteMaskTable.values[bits & 0xff], 8 * sizeof(uint32_t));
  }
}

// Writes `n` bits from bit `offset` as 0.0 / 1.0 floats, eight at a time from a table.
void ExpandBits(const uint64_t* w, int offset, int n, float* out) {
  int i = 0;
  if ((offset & 7) == 0) {
    // Byte-aligned: walk whole words.
    while (i + 64 <= n) {
      uint64_t v = w[(offset + i) >> 6] >> ((offset + i) & 63);
      const int take = 64 - ((offset + i) & 63);
      for (int k = 0; k < take; k += 8, v >>= 8) {
        std::memcpy(out + i + k, kByteTable.values[v & 0xff], 8 * sizeof(float));
      }
      i += take;
    }
  }
  for (; i + 8 <= n; i += 8) {
    std::memcpy(out + i, kByteTable.values[ReadBits(w, offset + i, 8)], 8 * sizeof(float));
  }
  if (i < n) {
    const uint32_t rest = ReadBits(w, offset + i, n - i);
    for (int k = 0; i + k < n; ++k) out[i + k] = (rest >> k) & 1 ? 1.0f : 0.0f;
  }
}

}  // namespace

EncodingLayout::EncodingLayout(const Game& game) {
  const int p = game.num_players();
  const int h = game.hand_size();
  const int b = game.num_card_types();
  const int c = game.num_colors();
  const int r = game.num_ranks();
  hands = 0;
  hands_len = (p - 1) * h * b + p;
  board = hands + hands_len;
  board_len = game.max_deck_size() - p * h + b + game.max_information_tokens() +
              game.max_life_tokens();
  discards = board + board_len;
  discards_len = game.max_deck_size();
  last_action = discards + discards_len;
  last_action_len = p + 4 + p + c + r + h + h + b + 2;
  knowledge = last_action + last_action_len;
  knowledge_len = p * h * (b + c + r);
  canonical_len = knowledge + knowledge_len;
  sad_own_hand_len = h * b;
  sad_no_greedy_len = canonical_len + sad_own_hand_len;
  sad_len = sad_no_greedy_len + last_action_len;
  packed_bits = canonical_len + last_action_len;
  packed_words = (packed_bits + 63) / 64;
}

std::string EncodingLayout::CanonicalSection(int index) const {
  if (index < 0) return "out_of_range";
  if (index < board) return "hands";
  if (index < discards) return "board";
  if (index < last_action) return "discards";
  if (index < knowledge) return "last_action";
  if (index < canonical_len) return "card_knowledge";
  return "out_of_range";
}

std::string EncodingLayout::SadSection(int index) const {
  if (index < 0) return "out_of_range";
  if (index < sad_own_hand_len + board) return "hands";
  if (index < sad_no_greedy_len) return CanonicalSection(index - sad_own_hand_len);
  if (index < sad_len) return "greedy_action";
  return "out_of_range";
}

ObservationEncoder::ObservationEncoder(const Game* game) : game_(game), layout_(*game) {
  int offset = layout_.discards;
  for (int card = 0; card < game->num_card_types(); ++card) {
    discard_offset_[card] = offset;
    offset += game->CardCopies(card);
  }
}

void ObservationEncoder::EncodeLastAction(const MoveRecord& rec, int observer, int offset,
                                          uint64_t* w) const {
  const Game& g = *game_;
  const int p = g.num_players();
  const int h = g.hand_size();
  const int relative = (rec.player - observer + p) % p;
  SetBit(w, offset + relative);
  offset += p;
  const MoveType type = rec.move.type;
  static constexpr int kTypeBit[] = {/*kDiscard=*/1, /*kPlay=*/0, /*kRevealColor=*/2,
                                     /*kRevealRank=*/3};
  SetBit(w, offset + kTypeBit[static_cast<int>(type)]);
  offset += 4;
  const bool hint = type == MoveType::kRevealColor || type == MoveType::kRevealRank;
  if (hint) SetBit(w, offset + (relative + rec.move.target_offset) % p);
  offset += p;
  if (type == MoveType::kRevealColor) SetBit(w, offset + rec.move.color);
  offset += g.num_colors();
  if (type == MoveType::kRevealRank) SetBit(w, offset + rec.move.rank);
  offset += g.num_ranks();
  if (hint) OrBits(w, offset, rec.reveal_bitmask, h);
  offset += h;
  if (!hint) {
    SetBit(w, offset + rec.move.card_index);
    SetBit(w, offset + h + g.CardIndex(rec.color, rec.rank));
  }
  offset += h + g.num_card_types();
  if (type == MoveType::kPlay) {
    if (rec.scored) SetBit(w, offset);
    if (rec.information_token) SetBit(w, offset + 1);
  }
}

void ObservationEncoder::EncodePacked(const State& s, int observer, const MoveRecord* greedy,
                                      absl::Span<uint64_t> out) const {
  const Game& g = *game_;
  const EncodingLayout& l = layout_;
  const int p = g.num_players();
  const int h = g.hand_size();
  const int b = g.num_card_types();
  uint64_t* w = out.data();
  std::fill(w, w + l.packed_words, uint64_t{0});

  // Hands of the other players, observer-relative order, then "hand is short" bits.
  int offset = l.hands;
  for (int rel = 1; rel < p; ++rel) {
    const int q = (observer + rel) % p;
    for (int i = 0; i < s.HandCount(q); ++i) SetBit(w, offset + i * b + s.Card(q, i));
    offset += h * b;
  }
  for (int rel = 0; rel < p; ++rel) {
    if (s.HandCount((observer + rel) % p) < h) SetBit(w, offset + rel);
  }
  offset += p;

  // Board: deck-size thermometer, one-hot fireworks, information and life thermometers.
  SetRun(w, offset, s.DeckSize());
  offset += g.max_deck_size() - p * h;
  for (int c = 0; c < g.num_colors(); ++c) {
    if (s.Firework(c) > 0) SetBit(w, offset + s.Firework(c) - 1);
    offset += g.num_ranks();
  }
  SetRun(w, offset, s.InformationTokens());
  offset += g.max_information_tokens();
  SetRun(w, offset, s.LifeTokens());

  // Discards: a thermometer per card type, as wide as its number of copies (at most 3).
  if (s.NumDiscards() > 0) {
    for (int card = 0; card < b; ++card) {
      const int n = s.DiscardCount(card);
      if (n > 0) OrBits(w, discard_offset_[card], (uint64_t{1} << n) - 1, n);
    }
  }

  if (s.LastMove().player >= 0) EncodeLastAction(s.LastMove(), observer, l.last_action, w);

  // Card knowledge: plausible card types, then the hinted color and rank.
  offset = l.knowledge;
  const int per_card = b + g.num_colors() + g.num_ranks();
  for (int rel = 0; rel < p; ++rel) {
    const int q = (observer + rel) % p;
    for (int i = 0; i < s.HandCount(q); ++i) {
      const CardKnowledge& k = s.Knowledge(q, i);
      const int base = offset + i * per_card;
      OrBits(w, base, g.PlausibilityPattern(k.color_plausible, k.rank_plausible), b);
      if (k.color >= 0) SetBit(w, base + b + k.color);
      if (k.rank >= 0) SetBit(w, base + b + g.num_colors() + k.rank);
    }
    offset += h * per_card;
  }

  if (greedy != nullptr && greedy->player >= 0) {
    EncodeLastAction(*greedy, observer, l.canonical_len, w);
  }
}

void ObservationEncoder::UnpackCanonical(absl::Span<const uint64_t> packed,
                                         absl::Span<float> out) const {
  ExpandBits(packed.data(), 0, layout_.canonical_len, out.data());
}

void ObservationEncoder::UnpackSad(absl::Span<const uint64_t> packed, bool with_greedy,
                                   absl::Span<float> out) const {
  const Game& g = *game_;
  const EncodingLayout& l = layout_;
  const uint64_t* w = packed.data();
  const int b = g.num_card_types();
  const int ranks = g.num_ranks();
  float* o = out.data();

  // Own-hand slot all zero, then the canonical sections up to the card knowledge.
  std::fill(o, o + l.sad_own_hand_len, 0.0f);
  o += l.sad_own_hand_len;
  ExpandBits(w, 0, l.knowledge, o);

  // Public count of each card type left: full deck minus discards minus fireworks. Both are
  // read back from the bits, so the belief is a function of the packed form alone.
  static constexpr uint8_t kOnes[8] = {0, 1, 1, 2, 1, 2, 2, 3};
  int count[kMaxCardTypes];
  for (int card = 0; card < b; ++card) {
    const int copies = g.CardCopies(card);
    count[card] = copies - kOnes[ReadBits(w, discard_offset_[card], copies)];
  }
  const int fireworks = l.board + g.max_deck_size() - g.num_players() * g.hand_size();
  for (int c = 0; c < g.num_colors(); ++c) {
    const uint32_t one_hot = ReadBits(w, fireworks + c * ranks, ranks);
    const int height = one_hot == 0 ? 0 : 32 - __builtin_clz(one_hot);
    for (int r = 0; r < height; ++r) --count[c * ranks + r];
  }
  // The counts as bit planes: bit i of at_least[k] is set when count_i > k.
  uint32_t at_least[3] = {0, 0, 0};
  for (int card = 0; card < b; ++card) {
    for (int k = 0; k < count[card]; ++k) at_least[k] |= 1u << card;
  }

  // V0 belief: plausibility times count, normalised per card, as SAD computes it in float:
  // v_i = float(count_i) / total with total the float sum of the plausible counts. Every
  // partial sum is a small integer, exact in float, so the integer sum is the same total; and
  // with counts of 0-3 each value is one of four quotients, computed once per card.
  // Absent cards keep an all-zero block. Cards with the same plausibility share one belief
  // (at the start of a game all of them do), so each distinct pattern is computed once.
  const int colors_and_ranks = g.num_colors() + g.num_ranks();
  const int per_card = b + colors_and_ranks;
  const int num_slots = g.num_players() * g.hand_size();
  uint32_t seen_pattern[kMaxPlayers * kMaxHandSize];
  const float* seen_belief[kMaxPlayers * kMaxHandSize];
  int num_seen = 0;
  float* belief = o + l.knowledge;
  for (int slot = 0; slot < num_slots; ++slot) {
    const int base = l.knowledge + slot * per_card;
    float* v = belief + slot * per_card;
    const uint32_t pattern = ReadBits(w, base, b);
    int k = 0;
    while (k < num_seen && seen_pattern[k] != pattern) ++k;
    if (k < num_seen) {
      std::memcpy(v, seen_belief[k], b * sizeof(float));
    } else {
      const int total = PopCount32(pattern & at_least[0]) + PopCount32(pattern & at_least[1]) +
                        PopCount32(pattern & at_least[2]);
      uint32_t quotient[4] = {0, 0, 0, 0};  // bits of the floats c / total
      if (total > 0) {
        for (int c = 1; c < 4; ++c) {
          const float q = static_cast<float>(c) / static_cast<float>(total);
          std::memcpy(&quotient[c], &q, sizeof(q));
        }
      }
      // Lane i takes quotient[count_i] where the card is plausible, else 0: the planes are
      // nested (count > 2 implies count > 1 implies count > 0), so exactly one term survives.
      uint32_t plane[3][32];
      for (int k = 0; k < 3; ++k) ExpandMask(pattern & at_least[k], plane[k]);
      uint32_t lanes[32];
      for (int i = 0; i < 32; ++i) {
        lanes[i] = (plane[0][i] & ~plane[1][i] & quotient[1]) |
                   (plane[1][i] & ~plane[2][i] & quotient[2]) | (plane[2][i] & quotient[3]);
      }
      std::memcpy(v, lanes, b * sizeof(float));
      seen_pattern[num_seen] = pattern;
      seen_belief[num_seen++] = v;
    }
    const uint32_t hinted = ReadBits(w, base + b, colors_and_ranks);
    std::memcpy(v + b, kByteTable.values[hinted & 0xff], std::min(8, colors_and_ranks) * sizeof(float));
    if (colors_and_ranks > 8) {
      std::memcpy(v + b + 8, kByteTable.values[hinted >> 8], (colors_and_ranks - 8) * sizeof(float));
    }
  }
  if (with_greedy) ExpandBits(w, l.canonical_len, l.last_action_len, o + l.canonical_len);
}

void ObservationEncoder::EncodeCanonical(const State& state, int observer,
                                         absl::Span<float> out) const {
  std::array<uint64_t, kMaxPackedWords> packed;
  EncodePacked(state, observer, nullptr, absl::MakeSpan(packed));
  UnpackCanonical(packed, out);
}

void ObservationEncoder::EncodeSad(const State& state, int observer, const MoveRecord* greedy,
                                   bool with_greedy, absl::Span<float> out) const {
  std::array<uint64_t, kMaxPackedWords> packed;
  EncodePacked(state, observer, greedy, absl::MakeSpan(packed));
  UnpackSad(packed, with_greedy, out);
}

void ObservationEncoder::EncodeCardStatus(const State& s, int observer,
                                          absl::Span<float> out) const {
  const Game& g = *game_;
  std::fill(out.begin(), out.begin() + 3 * g.hand_size(), 0.0f);
  for (int i = 0; i < s.HandCount(observer); ++i) {
    const int card = s.Card(observer, i);
    const int height = s.Firework(g.CardColor(card));
    const int rank = g.CardRank(card);
    out[3 * i + (rank == height ? 0 : (rank < height ? 1 : 2))] = 1.0f;
  }
}

void ObservationEncoder::EncodeOwnCards(const State& s, int observer, absl::Span<int> out) const {
  for (int i = 0; i < game_->hand_size(); ++i) {
    out[i] = i < s.HandCount(observer) ? s.Card(observer, i) : -1;
  }
}

}  // namespace hanabi
