// Observation encodings of a Hanabi state, written into caller buffers.
//
// - Canonical: HLE's CanonicalObservationEncoder, bit-exact (658 / 956 / 1041 / 1280 values for
//   2-5 players in the full game): hands of the other players, board, discards, last action,
//   card knowledge.
// - SAD: the encoding of the SAD paper's HLE fork: the hands section keeps an all-zero slot for
//   the observer's own hand, card knowledge becomes the "V0 belief" (each card's plausibility
//   mask times the public count of each card type left, normalised; the hinted color and rank
//   bits kept), and the greedy-action block (the last-action encoding of the acting player's
//   greedy move) is appended: 838 values for 2 players.
// - Packed: the canonical bits followed by the greedy-action block's bits, in 64-bit words
//   (96 bytes for 2 players). Both float encodings are expanded from it, so an observation
//   stored packed reproduces exactly what the actor fed the network.
//
// An ObservationEncoder is immutable; any thread may use it.
#ifndef HANABI_SAD_COMMON_HANABI_HANABI_ENCODING_H_
#define HANABI_SAD_COMMON_HANABI_HANABI_ENCODING_H_

#include <cstdint>
#include <string>

#include "absl/types/span.h"
#include "common/hanabi/hanabi_game.h"
#include "common/hanabi/hanabi_state.h"

namespace hanabi {

// Packed words of the largest variant (5 players, 8 cards, 64 tokens each): 2,592 bits.
inline constexpr int kMaxPackedWords = 41;

// Offsets and lengths of the canonical encoding's sections and of the SAD additions.
struct EncodingLayout {
  int hands = 0, hands_len = 0;
  int board = 0, board_len = 0;
  int discards = 0, discards_len = 0;
  int last_action = 0, last_action_len = 0;
  int knowledge = 0, knowledge_len = 0;
  int canonical_len = 0;
  int sad_own_hand_len = 0;   // the all-zero own-hand slot inserted before the hands section
  int sad_len = 0;            // with the greedy-action block
  int sad_no_greedy_len = 0;  // the V0-belief encoding without the greedy-action block
  int packed_bits = 0;        // canonical bits + greedy-action block bits
  int packed_words = 0;

  explicit EncodingLayout(const Game& game);
  EncodingLayout() = default;

  // The name of the canonical section holding element `index` ("hands", "board", "discards",
  // "last_action", "card_knowledge"); for SAD vectors also "greedy_action".
  std::string CanonicalSection(int index) const;
  std::string SadSection(int index) const;
};

class ObservationEncoder {
 public:
  explicit ObservationEncoder(const Game* game);

  const Game& game() const { return *game_; }
  const EncodingLayout& layout() const { return layout_; }

  // `greedy` is the acting player's greedy move record (State::RecordFor) of the step that led
  // here, or nullptr before the first step: its block is then all zero. `out` holds
  // layout().packed_words words.
  void EncodePacked(const State& state, int observer, const MoveRecord* greedy,
                    absl::Span<uint64_t> out) const;

  // Expansions of a packed observation. `out` holds canonical_len, sad_len or
  // sad_no_greedy_len floats respectively.
  void UnpackCanonical(absl::Span<const uint64_t> packed, absl::Span<float> out) const;
  void UnpackSad(absl::Span<const uint64_t> packed, bool with_greedy, absl::Span<float> out) const;

  // The same floats straight from the state, without the packed form in between (what the
  // actor feeds the network): equal to the expansions of EncodePacked, element for element.
  void EncodeCanonical(const State& state, int observer, absl::Span<float> out) const;
  void EncodeSad(const State& state, int observer, const MoveRecord* greedy, bool with_greedy,
                 absl::Span<float> out) const;
  // Every player's SAD encoding, player p's at out[p * length]: what an actor needs each step.
  // The beliefs are the same for every observer, so they are computed once.
  void EncodeSadAll(const State& state, const MoveRecord* greedy, bool with_greedy,
                    absl::Span<float> out) const;

  // Auxiliary-task targets for the observer's own hand, hand_size * 3 floats: per slot a
  // one-hot of [playable, discardable, unknown]. Playable: the firework of its color is at its
  // rank; discardable: a card of that color and rank is already on the fireworks; unknown: any
  // other card. Empty slots (a short hand at the end) are all zero.
  void EncodeCardStatus(const State& state, int observer, absl::Span<float> out) const;
  // The true card index in each own-hand slot, -1 for an empty slot; hand_size ints.
  void EncodeOwnCards(const State& state, int observer, absl::Span<int> out) const;

 private:
  // The V0 belief of every card, player-major: beliefs[(p * hand_size + i) * kMaxCardTypes].
  void ComputeBeliefs(const State& state, float* beliefs) const;
  void PlaceSad(const State& state, int observer, const MoveRecord* greedy, bool with_greedy,
                const float* beliefs, float* out) const;
  template <typename Sink>
  void EncodeSections(const State& state, int observer, const MoveRecord* greedy, int shift,
                      Sink* sink) const;
  template <typename Sink>
  void EncodeLastAction(const MoveRecord& record, int observer, int offset, Sink* sink) const;

  const Game* game_;
  EncodingLayout layout_;
  int discard_offset_[kMaxCardTypes];  // start of each card type's discard thermometer
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_HANABI_ENCODING_H_
