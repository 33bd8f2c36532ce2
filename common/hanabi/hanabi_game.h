// The rules' constants of one Hanabi variant and its move table, exactly as the Hanabi Learning
// Environment (HLE, deepmind/hanabi-learning-environment) defines them.
//
// A `Game` is immutable once created and shared (by const pointer) by every `State` of that
// variant; any thread may read it.
#ifndef HANABI_SAD_COMMON_HANABI_HANABI_GAME_H_
#define HANABI_SAD_COMMON_HANABI_HANABI_GAME_H_

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace hanabi {

inline constexpr int kMinPlayers = 2;
inline constexpr int kMaxPlayers = 5;
inline constexpr int kMaxColors = 5;
inline constexpr int kMaxRanks = 5;
// HLE stores a hint's outcome as a uint8_t bit mask over hand slots, so hands hold at most 8.
inline constexpr int kMaxHandSize = 8;
inline constexpr int kMaxCardTypes = kMaxColors * kMaxRanks;
inline constexpr int kMaxDeckSize = kMaxColors * 10;  // 3 + 2 + 2 + 2 + 1 copies per color.
// 2 * 8 + 4 * 5 + 4 * 5 = 56 moves at most, so a legal-move set fits in one 64-bit word
// together with the extra no-op action.
inline constexpr int kMaxMoves = 2 * kMaxHandSize + 2 * (kMaxPlayers - 1) * kMaxColors;

// HLE's parameters. `hand_size` 0 means HLE's default: 5 for 2-3 players, 4 for 4-5.
struct GameParameters {
  int players = 2;
  int colors = 5;
  int ranks = 5;
  int hand_size = 0;
  int max_information_tokens = 8;
  int max_life_tokens = 3;
  // Seeds the game's dealing stream (std::mt19937, taken modulo 2^32 as HLE does). HLE's -1
  // ("seed from std::random_device") is accepted and resolved when the game is created.
  int64_t seed = -1;
  bool random_start_player = false;

  // Errors name the offending field: INVALID_ARGUMENT.
  absl::Status Validate() const;
  int EffectiveHandSize() const;

  // HLE's presets: "Hanabi-Full", "Hanabi-Small", "Hanabi-Very-Small" (case-insensitive; the
  // spellings of HLE's rl_env, such as "Hanabi-Full-CardKnowledge", are accepted too).
  static absl::StatusOr<GameParameters> FromPreset(absl::string_view name, int players);
  // HLE's parameter map ({"players": "2", "colors": "5", ...}). Unknown keys and values that do
  // not parse are errors; "observation_type" must be "1" (card knowledge), the only one used.
  static absl::StatusOr<GameParameters> FromMap(const std::map<std::string, std::string>& params);
};

enum class MoveType : uint8_t { kDiscard, kPlay, kRevealColor, kRevealRank };

struct Move {
  MoveType type = MoveType::kDiscard;
  int8_t card_index = -1;     // play and discard
  int8_t target_offset = -1;  // hints: 1..players-1, relative to the acting player
  int8_t color = -1;          // color hints
  int8_t rank = -1;           // rank hints
};

class Game {
 public:
  // INVALID_ARGUMENT when the parameters are invalid or the deck cannot fill every hand.
  static absl::StatusOr<std::shared_ptr<const Game>> Create(const GameParameters& params);

  const GameParameters& params() const { return params_; }
  int num_players() const { return params_.players; }
  int num_colors() const { return params_.colors; }
  int num_ranks() const { return params_.ranks; }
  int hand_size() const { return hand_size_; }
  int max_information_tokens() const { return params_.max_information_tokens; }
  int max_life_tokens() const { return params_.max_life_tokens; }
  uint32_t seed() const { return seed_; }
  bool random_start_player() const { return params_.random_start_player; }
  int num_card_types() const { return params_.colors * params_.ranks; }
  int max_deck_size() const { return max_deck_size_; }
  int max_score() const { return params_.colors * params_.ranks; }
  // Number of moves, without the no-op that the learning environments add.
  int max_moves() const { return max_moves_; }

  // Card type index = color * ranks + rank, both 0-based.
  int CardIndex(int color, int rank) const { return color * params_.ranks + rank; }
  int CardColor(int card) const { return card_color_[card]; }
  int CardRank(int card) const { return card_rank_[card]; }
  // Copies of a card in the full deck: rank 0 x3, the top rank x1, the others x2.
  int CardCopies(int card) const { return card_copies_[card]; }

  // Move uids: [0, H) discard slot i, [H, 2H) play slot i, then color hints (target offset
  // major, color minor), then rank hints likewise.
  const Move& GetMove(int uid) const { return moves_[uid]; }
  int MoveUid(const Move& move) const;
  // HLE's strings: "(Discard 0)", "(Play 1)", "(Reveal player +1 color R)", "(Reveal player +2 rank
  // 3)".
  const std::string& MoveString(int uid) const { return move_strings_[uid]; }

  // Bits of a card's plausibility pattern (card-type bits set for every plausible color and
  // rank) for the given color and rank plausibility masks.
  uint32_t PlausibilityPattern(uint32_t color_mask, uint32_t rank_mask) const {
    return plausibility_[color_mask][rank_mask];
  }

 private:
  explicit Game(const GameParameters& params);

  GameParameters params_;
  int hand_size_;
  uint32_t seed_;
  int max_deck_size_ = 0;
  int max_moves_;
  std::array<uint8_t, kMaxCardTypes> card_color_{};
  std::array<uint8_t, kMaxCardTypes> card_rank_{};
  std::array<uint8_t, kMaxCardTypes> card_copies_{};
  std::vector<Move> moves_;
  std::vector<std::string> move_strings_;
  std::array<std::array<uint32_t, 1 << kMaxRanks>, 1 << kMaxColors> plausibility_{};
};

char ColorChar(int color);  // "RYGWB", 'X' otherwise
char RankChar(int rank);    // "12345", 'X' otherwise

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_HANABI_HANABI_GAME_H_
