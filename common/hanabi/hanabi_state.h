// One Hanabi game in progress, with HLE's rules.
//
// A State is a small value type (a few hundred bytes, no heap), cheap to copy. It never draws
// random numbers itself: after a play or discard the acting player is owed a card
// (`CardOwed()`), which the caller deals from a random stream (`DealRandomCard`) or from a
// recorded deal list (`DealCard`). `HanabiEnv` wraps this into the learning environment.
// Not thread-safe; copy it to share.
#ifndef HANABI_SAD_COMMON_HANABI_HANABI_STATE_H_
#define HANABI_SAD_COMMON_HANABI_HANABI_STATE_H_

#include <array>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "common/hanabi/hanabi_game.h"
#include "common/hanabi/hle_random.h"

namespace hanabi {

// What a player knows of one card from the hints so far.
struct CardKnowledge {
  uint8_t color_plausible = 0;  // bit c: the card may have color c
  uint8_t rank_plausible = 0;   // bit r: the card may have rank r
  int8_t color = -1;            // color revealed by a hint, -1 if none
  int8_t rank = -1;             // rank revealed by a hint, -1 if none
};

// HLE's history item for a non-deal move: what the last-action encoding shows.
struct MoveRecord {
  Move move;
  int8_t player = -1;  // absolute index of the acting player; -1: no move yet
  int8_t color = -1;   // card played or discarded
  int8_t rank = -1;
  uint8_t reveal_bitmask = 0;      // hint: slots of the target's hand that match
  bool scored = false;             // play: added to a firework
  bool information_token = false;  // play/discard: an information token was regained
};

enum class EndStatus { kNotFinished, kOutOfLifeTokens, kOutOfCards, kCompletedFireworks };

class State {
 public:
  // A game with empty hands whose first mover is `start_player`; deal the hands with
  // DealRandomCard/DealCard (player 0's hand first, as HLE does) before the first move.
  State(const Game* game, int start_player);

  const Game& game() const { return *game_; }
  int CurrentPlayer() const { return cur_player_; }
  int HandCount(int player) const { return hand_count_[player]; }
  int Card(int player, int slot) const { return cards_[player][slot]; }
  const CardKnowledge& Knowledge(int player, int slot) const { return knowledge_[player][slot]; }
  int InformationTokens() const { return information_; }
  int LifeTokens() const { return life_; }
  int Firework(int color) const { return fireworks_[color]; }
  int DeckSize() const { return deck_size_; }
  int DeckCount(int card) const { return deck_count_[card]; }
  int DiscardCount(int card) const { return discard_count_[card]; }
  int NumDiscards() const { return num_discards_; }
  int DiscardedCard(int i) const { return discard_pile_[i]; }
  // HLE's score: the fireworks' sum, or 0 once every life is lost.
  int Score() const { return life_ <= 0 ? 0 : fireworks_sum_; }
  int MoveCount() const { return move_count_; }
  // The most recent non-deal move (player -1 before the first).
  const MoveRecord& LastMove() const { return last_move_; }

  EndStatus Status() const { return status_; }
  bool IsTerminal() const { return status_ != EndStatus::kNotFinished; }

  // Who is owed a card: -1 when nobody is or the deck is empty. During the initial deal it is
  // the first player with a short hand, afterwards the player who just played or discarded.
  int PlayerToDeal() const;
  bool CardOwed() const { return PlayerToDeal() >= 0; }
  // Deals to PlayerToDeal(). DealCard: INVALID_ARGUMENT when no card is owed or the card is
  // not left in the deck. DealRandomCard must only be called when CardOwed().
  absl::Status DealCard(int card);
  int DealRandomCard(Mt19937* rng);
  // Deals every hand from `rng` (player 0's first), the same cards as PlayerToDeal() rounds of
  // DealRandomCard, in one pass. Only on a state with empty hands.
  void DealInitialHands(Mt19937* rng);

  // The current player's legal move uids as a bit set (bit uid), empty when terminal or while
  // a card is owed. HLE's order is ascending uid order. Kept up to date by every change, so
  // asking is free.
  uint64_t LegalMoves() const { return legal_; }
  bool MoveIsLegal(int uid) const { return uid >= 0 && uid < kMaxMoves && ((legal_ >> uid) & 1); }

  // The history record of `uid` by the current player as if it were applied now; the state
  // is not changed. This is what SAD's greedy-action input encodes.
  MoveRecord RecordFor(int uid) const;

  // Applies a legal move of the current player. INVALID_ARGUMENT for an illegal move.
  absl::Status ApplyMove(int uid);
  // Applies RecordFor(uid) of a uid the caller has checked is legal in this very state; the
  // fast path of ApplyMove for callers that already hold both.
  void Apply(const MoveRecord& record);

  // HLE's HanabiState::ToString(): tokens, fireworks, hands with card knowledge, deck size and
  // the discard pile.
  std::string ToString() const;

 private:
  void AddToHand(int player, int card);
  void RemoveFromHand(int player, int slot);
  void UpdateHandMasks(int player);
  void UpdateStatusAndLegalMoves();

  const Game* game_;
  std::array<std::array<uint8_t, kMaxHandSize>, kMaxPlayers> cards_{};
  std::array<std::array<CardKnowledge, kMaxHandSize>, kMaxPlayers> knowledge_{};
  std::array<uint8_t, kMaxPlayers> hand_count_{};
  // Bit c / bit r set when the player's hand holds a card of color c / rank r.
  std::array<uint8_t, kMaxPlayers> hand_colors_{};
  std::array<uint8_t, kMaxPlayers> hand_ranks_{};
  std::array<uint8_t, kCountsBuffer> deck_count_{};  // zero-padded for SampleCardType
  std::array<uint8_t, kMaxCardTypes> discard_count_{};
  std::array<uint8_t, kMaxDeckSize> discard_pile_{};
  std::array<uint8_t, kMaxColors> fireworks_{};
  MoveRecord last_move_;
  int8_t cur_player_;
  int8_t deal_to_ = -1;  // player owed a card after a play/discard, -1 if none
  bool initial_deal_done_ = false;
  uint8_t information_;
  uint8_t life_;
  uint8_t deck_size_;
  uint8_t num_discards_ = 0;
  uint8_t fireworks_sum_ = 0;
  int8_t turns_to_play_;  // counts down once the deck is empty
  int16_t move_count_ = 0;
  EndStatus status_ = EndStatus::kNotFinished;
  uint64_t legal_ = 0;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_HANABI_STATE_H_
