#include "common/hanabi/hanabi_encoding.h"

#include <algorithm>
#include <array>
#include <cstring>

#include "common/hanabi/bit_fields.h"

namespace hanabi {
namespace {

using bits::ExpandBits;
using bits::ReadBits;

// Where EncodeSections writes. Both sinks take canonical indices shifted by `shift` (the SAD
// encoding's own-hand slot moves every section along). Every card-knowledge block is written
// whole (SetKnowledge or ClearBlock), so a float caller zeroes only the other sections.
struct BitSink {
  uint64_t* w;  // zeroed by the caller
  void Set(int i) { bits::SetBit(w, i); }
  void SetBits(int offset, uint32_t value, int width) { bits::OrBits(w, offset, value, width); }
  void SetRun(int offset, int n) {
    for (; n > 0; offset += 32, n -= 32) {
      const int k = n < 32 ? n : 32;
      bits::OrBits(w, offset, (uint64_t{1} << k) - 1, k);
    }
  }
  void SetKnowledge(int base, const CardKnowledge& k, const Game& g) {
    const int b = g.num_card_types();
    bits::OrBits(w, base, g.PlausibilityPattern(k.color_plausible, k.rank_plausible), b);
    if (k.color >= 0) bits::SetBit(w, base + b + k.color);
    if (k.rank >= 0) bits::SetBit(w, base + b + g.num_colors() + k.rank);
  }
  void ClearBlock(int, int) {}
};

struct FloatSink {
  float* out;  // zeroed by the caller outside the card-knowledge section
  int size;    // floats in `out`
  // SAD writes the belief over the plausibility floats, so it need not write them first.
  bool write_plausibility = true;
  void Set(int i) { out[i] = 1.0f; }
  // Fields are written in ascending order, so whole 8-float chunks may run past a field into
  // later ones (which are written afterwards; the bits past `width` are zeros); only the
  // buffer's end is a limit.
  void SetBits(int offset, uint32_t value, int width) {
    if (offset + 32 <= size) {
      for (int k = 0; k < width; k += 8, value >>= 8) {
        std::memcpy(out + offset + k, bits::kTables.floats[value & 0xff], 8 * sizeof(float));
      }
    } else {
      bits::ExpandWord(value, width, out + offset);
    }
  }
  void SetRun(int offset, int n) { std::fill(out + offset, out + offset + n, 1.0f); }
  void SetKnowledge(int base, const CardKnowledge& k, const Game& g) {
    const int b = g.num_card_types();
    const int per_card = b + g.num_colors() + g.num_ranks();
    if (write_plausibility) {
      SetBits(base, g.PlausibilityPattern(k.color_plausible, k.rank_plausible), b);
    }
    uint32_t hinted = 0;
    if (k.color >= 0) hinted |= 1u << k.color;
    if (k.rank >= 0) hinted |= 1u << (g.num_colors() + k.rank);
    SetBits(base + b, hinted, per_card - b);
  }
  void ClearBlock(int base, int n) { std::fill(out + base, out + base + n, 0.0f); }
};

// The public count of each card type left (full deck minus discards minus fireworks) in the
// forms the V0 belief needs.
struct CardCounts {
  int count[kMaxCardTypes];
  uint32_t at_least[3];  // bit i of at_least[k]: count_i > k

  void Finish(int num_types) {
    at_least[0] = at_least[1] = at_least[2] = 0;
    for (int card = 0; card < num_types; ++card) {
      for (int k = 0; k < count[card]; ++k) at_least[k] |= 1u << card;
    }
  }
};

// Writes the V0 belief of one card with plausibility `pattern` into v[0, num_types): SAD's
// float computation v_i = float(count_i) / total, total the float sum of the plausible counts.
// Every partial sum is a small integer, exact in float, so the integer sum gives the same
// total; with counts of 0-3 each value is one of four quotients, selected per lane without
// branches (the planes are nested, so exactly one term survives).
void WriteBelief(uint32_t pattern, const CardCounts& counts, int num_types, float* v) {
  const int total = bits::PopCount32(pattern & counts.at_least[0]) +
                    bits::PopCount32(pattern & counts.at_least[1]) +
                    bits::PopCount32(pattern & counts.at_least[2]);
  uint32_t quotient[4] = {0, 0, 0, 0};  // bits of the floats c / total
  if (total > 0) {
    for (int c = 1; c < 4; ++c) {
      const float q = static_cast<float>(c) / static_cast<float>(total);
      std::memcpy(&quotient[c], &q, sizeof(q));
    }
  }
  uint32_t plane[3][32];
  for (int k = 0; k < 3; ++k) {
    uint32_t p = pattern & counts.at_least[k];
    for (int j = 0; j < 4; ++j, p >>= 8) {
      std::memcpy(plane[k] + 8 * j, bits::kTables.masks[p & 0xff], 8 * sizeof(uint32_t));
    }
  }
  uint32_t lanes[32];
  for (int i = 0; i < 32; ++i) {
    lanes[i] = (plane[0][i] & ~plane[1][i] & quotient[1]) |
               (plane[1][i] & ~plane[2][i] & quotient[2]) | (plane[2][i] & quotient[3]);
  }
  std::memcpy(v, lanes, num_types * sizeof(float));
}

// V0 beliefs by what they are a function of: the counts (CardCounts::at_least) and a card's
// plausibility pattern. A direct-mapped table per thread, 256 entries: the seats of one step
// share their counts and patterns, and from step to step of an episode few of them change, so
// most beliefs a batch of episodes needs were computed before (the learner's unpacking of
// 64 long episodes computes about one in ten; training_batch_benchmark).
class BeliefCache {
 public:
  // The belief of `pattern` under `counts` for `num_types` card types: computed on a miss.
  const float* Find(const CardCounts& counts, uint32_t pattern, int num_types) {
    // at_least uses the low num_types <= 25 bits, so no key of a real one is all ones; the
    // type count rides in the pattern word's high bits.
    const uint32_t key[4] = {counts.at_least[0], counts.at_least[1], counts.at_least[2],
                             pattern | (static_cast<uint32_t>(num_types) << 26)};
    const uint32_t hash =
        key[0] * 0x9E3779B1u ^ key[1] * 0x85EBCA77u ^ key[2] * 0xC2B2AE3Du ^ key[3] * 0x27D4EB2Fu;
    Entry& e = entries_[(hash ^ (hash >> 15)) & (kEntries - 1)];
    if (std::memcmp(e.key, key, sizeof(key)) != 0) {
      WriteBelief(pattern, counts, num_types, e.belief);
      std::memcpy(e.key, key, sizeof(key));
    }
    return e.belief;
  }

 private:
  static constexpr int kEntries = 256;
  struct Entry {
    uint32_t key[4] = {~0u, ~0u, ~0u, ~0u};
    alignas(16) float belief[kMaxCardTypes + 7];
  };
  Entry entries_[kEntries];
};

// Writes the V0 belief of every card slot to knowledge + slot * stride (over the plausibility
// floats of a SAD vector's card-knowledge section, or into a table). `pattern_of(slot)` gives
// each slot's plausibility bits; absent cards have pattern 0 and get all zeros.
template <typename PatternOf>
void WriteBeliefs(const Game& g, const CardCounts& counts, PatternOf pattern_of, int stride,
                  float* knowledge) {
  thread_local BeliefCache cache;
  const int b = g.num_card_types();
  const int num_slots = g.num_players() * g.hand_size();
  for (int slot = 0; slot < num_slots; ++slot) {
    std::memcpy(knowledge + slot * stride, cache.Find(counts, pattern_of(slot), b),
                b * sizeof(float));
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
  board_len =
      game.max_deck_size() - p * h + b + game.max_information_tokens() + game.max_life_tokens();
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

// The canonical sections, and the greedy-action block at canonical_len when `greedy` is given,
// all at `shift` + their canonical offsets. One definition of the layout for every output.
template <typename Sink>
void ObservationEncoder::EncodeSections(const State& s, int observer, const MoveRecord* greedy,
                                        int shift, Sink* sink) const {
  const Game& g = *game_;
  const EncodingLayout& l = layout_;
  const int p = g.num_players();
  const int h = g.hand_size();
  const int b = g.num_card_types();

  // Hands of the other players, observer-relative order, then "hand is short" bits.
  int offset = shift + l.hands;
  for (int rel = 1; rel < p; ++rel) {
    const int q = (observer + rel) % p;
    for (int i = 0; i < s.HandCount(q); ++i) sink->Set(offset + i * b + s.Card(q, i));
    offset += h * b;
  }
  for (int rel = 0; rel < p; ++rel) {
    if (s.HandCount((observer + rel) % p) < h) sink->Set(offset + rel);
  }
  offset += p;

  // Board: deck-size thermometer, one-hot fireworks, information and life thermometers.
  sink->SetRun(offset, s.DeckSize());
  offset += g.max_deck_size() - p * h;
  for (int c = 0; c < g.num_colors(); ++c) {
    if (s.Firework(c) > 0) sink->Set(offset + s.Firework(c) - 1);
    offset += g.num_ranks();
  }
  sink->SetRun(offset, s.InformationTokens());
  offset += g.max_information_tokens();
  sink->SetRun(offset, s.LifeTokens());

  // Discards: a thermometer per card type, as wide as its number of copies (at most 3).
  if (s.NumDiscards() > 0) {
    for (int card = 0; card < b; ++card) {
      const int n = s.DiscardCount(card);
      if (n > 0) sink->SetBits(shift + discard_offset_[card], (1u << n) - 1, n);
    }
  }

  if (s.LastMove().player >= 0)
    EncodeLastAction(s.LastMove(), observer, shift + l.last_action, sink);

  // Card knowledge: plausible card types, then the hinted color and rank; empty slots zero.
  offset = shift + l.knowledge;
  const int per_card = b + g.num_colors() + g.num_ranks();
  for (int rel = 0; rel < p; ++rel) {
    const int q = (observer + rel) % p;
    const int n = s.HandCount(q);
    for (int i = 0; i < n; ++i) sink->SetKnowledge(offset + i * per_card, s.Knowledge(q, i), g);
    if (n < h) sink->ClearBlock(offset + n * per_card, (h - n) * per_card);
    offset += h * per_card;
  }

  if (greedy != nullptr && greedy->player >= 0) {
    EncodeLastAction(*greedy, observer, shift + l.canonical_len, sink);
  }
}

template <typename Sink>
void ObservationEncoder::EncodeLastAction(const MoveRecord& rec, int observer, int offset,
                                          Sink* sink) const {
  const Game& g = *game_;
  const int p = g.num_players();
  const int h = g.hand_size();
  const int relative = (rec.player - observer + p) % p;
  sink->Set(offset + relative);
  offset += p;
  const MoveType type = rec.move.type;
  static constexpr int kTypeBit[] = {/*kDiscard=*/1, /*kPlay=*/0, /*kRevealColor=*/2,
                                     /*kRevealRank=*/3};
  sink->Set(offset + kTypeBit[static_cast<int>(type)]);
  offset += 4;
  const bool hint = type == MoveType::kRevealColor || type == MoveType::kRevealRank;
  if (hint) sink->Set(offset + (relative + rec.move.target_offset) % p);
  offset += p;
  if (type == MoveType::kRevealColor) sink->Set(offset + rec.move.color);
  offset += g.num_colors();
  if (type == MoveType::kRevealRank) sink->Set(offset + rec.move.rank);
  offset += g.num_ranks();
  if (hint) sink->SetBits(offset, rec.reveal_bitmask, h);
  offset += h;
  if (!hint) {
    sink->Set(offset + rec.move.card_index);
    sink->Set(offset + h + g.CardIndex(rec.color, rec.rank));
  }
  offset += h + g.num_card_types();
  if (type == MoveType::kPlay) {
    if (rec.scored) sink->Set(offset);
    if (rec.information_token) sink->Set(offset + 1);
  }
}

void ObservationEncoder::EncodePacked(const State& s, int observer, const MoveRecord* greedy,
                                      absl::Span<uint64_t> out) const {
  std::fill(out.begin(), out.begin() + layout_.packed_words, uint64_t{0});
  BitSink sink{out.data()};
  EncodeSections(s, observer, greedy, /*shift=*/0, &sink);
}

void ObservationEncoder::EncodeCanonical(const State& s, int observer,
                                         absl::Span<float> out) const {
  std::fill(out.begin(), out.begin() + layout_.knowledge, 0.0f);
  FloatSink sink{out.data(), layout_.canonical_len};
  EncodeSections(s, observer, nullptr, /*shift=*/0, &sink);
}

void ObservationEncoder::ComputeBeliefs(const State& s, float* beliefs) const {
  const Game& g = *game_;
  CardCounts counts;
  for (int card = 0; card < g.num_card_types(); ++card) {
    counts.count[card] = g.CardCopies(card) - s.DiscardCount(card) -
                         (s.Firework(g.CardColor(card)) > g.CardRank(card) ? 1 : 0);
  }
  counts.Finish(g.num_card_types());
  const int h = g.hand_size();
  WriteBeliefs(
      g, counts,
      [&](int slot) -> uint32_t {
        const int q = slot / h;
        if (slot % h >= s.HandCount(q)) return 0;
        const CardKnowledge& k = s.Knowledge(q, slot % h);
        return g.PlausibilityPattern(k.color_plausible, k.rank_plausible);
      },
      kMaxCardTypes, beliefs);
}

void ObservationEncoder::PlaceSad(const State& s, int observer, const MoveRecord* greedy,
                                  bool with_greedy, const float* beliefs, float* out) const {
  const Game& g = *game_;
  const EncodingLayout& l = layout_;
  const int size = with_greedy ? l.sad_len : l.sad_no_greedy_len;
  const int knowledge = l.sad_own_hand_len + l.knowledge;
  std::fill(out, out + knowledge, 0.0f);
  std::fill(out + knowledge + l.knowledge_len, out + size, 0.0f);
  FloatSink sink{out, size};
  sink.write_plausibility = false;
  EncodeSections(s, observer, with_greedy ? greedy : nullptr, l.sad_own_hand_len, &sink);
  // Each card's belief, in the observer's hand order; absent cards were cleared above.
  const int h = g.hand_size();
  const int p = g.num_players();
  const int per_card = g.num_card_types() + g.num_colors() + g.num_ranks();
  for (int rel = 0; rel < p; ++rel) {
    const int q = (observer + rel) % p;
    for (int i = 0; i < s.HandCount(q); ++i) {
      std::memcpy(out + knowledge + (rel * h + i) * per_card, beliefs + (q * h + i) * kMaxCardTypes,
                  g.num_card_types() * sizeof(float));
    }
  }
}

void ObservationEncoder::EncodeSad(const State& s, int observer, const MoveRecord* greedy,
                                   bool with_greedy, absl::Span<float> out) const {
  float beliefs[kMaxPlayers * kMaxHandSize * kMaxCardTypes];
  ComputeBeliefs(s, beliefs);
  PlaceSad(s, observer, greedy, with_greedy, beliefs, out.data());
}

void ObservationEncoder::EncodeSadAll(const State& s, const MoveRecord* greedy, bool with_greedy,
                                      absl::Span<float> out) const {
  float beliefs[kMaxPlayers * kMaxHandSize * kMaxCardTypes];
  ComputeBeliefs(s, beliefs);
  const int size = with_greedy ? layout_.sad_len : layout_.sad_no_greedy_len;
  for (int observer = 0; observer < game_->num_players(); ++observer) {
    PlaceSad(s, observer, greedy, with_greedy, beliefs, out.data() + observer * size);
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

  // Own-hand slot all zero, then the canonical sections with the card knowledge's bits; the
  // plausibility floats are then replaced by the belief.
  std::fill(o, o + l.sad_own_hand_len, 0.0f);
  o += l.sad_own_hand_len;
  ExpandBits(w, 0, l.canonical_len, o);

  // The counts, read back from the discard and firework bits: the belief is a function of the
  // packed form alone.
  static constexpr uint8_t kOnes[8] = {0, 1, 1, 2, 1, 2, 2, 3};
  CardCounts counts;
  for (int card = 0; card < b; ++card) {
    const int copies = g.CardCopies(card);
    counts.count[card] = copies - kOnes[ReadBits(w, discard_offset_[card], copies)];
  }
  const int fireworks = l.board + g.max_deck_size() - g.num_players() * g.hand_size();
  for (int c = 0; c < g.num_colors(); ++c) {
    const uint32_t one_hot = ReadBits(w, fireworks + c * ranks, ranks);
    const int height = one_hot == 0 ? 0 : 32 - __builtin_clz(one_hot);
    for (int r = 0; r < height; ++r) --counts.count[c * ranks + r];
  }
  counts.Finish(b);
  const int per_card = b + g.num_colors() + g.num_ranks();
  WriteBeliefs(
      g, counts, [&](int slot) { return ReadBits(w, l.knowledge + slot * per_card, b); }, per_card,
      o + l.knowledge);
  if (with_greedy) ExpandBits(w, l.canonical_len, l.last_action_len, o + l.canonical_len);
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
