// Exports games played through a HanabiEnv in hanab.live's JSON game format, the one its replay
// viewer loads ("Watch Specific Replay" from JSON), so that people can watch an agent's games
// there. (A https://hanab.live/shared-replay-json/... link carries a compressed form of the
// same game, packages/data/src/hypoCompress.ts, that keeps no names or options; this file does
// not write it.)
//
// The format (Hanabi-Live/hanabi-live misc/example_game_with_comments.jsonc, version 3.0.0;
// the server's checks are in server/src/command_replay_create.go, isJSONValid):
//   {"players": ["Player 0", ...],
//    "deck": [{"suitIndex": 0, "rank": 1}, ...],        // every card of the variant, top first
//    "actions": [{"type": 0, "target": 7}, ...],        // 0 play, 1 discard (target: card order),
//                                                       // 2 color clue, 3 rank clue (target:
//                                                       // player, value: suit or rank), 4 end
//    "options": {"variant": "No Variant"},
//    "seed": "..."}                                     // optional, informational
//
// How HLE maps onto it:
// - Suits: by index. HLE color c is hanab.live suitIndex c, so the variant's suit names replace
//   HLE's letters: 5 colors (R Y G W B) are "No Variant" (Red Yellow Green Blue Purple: W shows
//   as Blue, B as Purple), 4 colors (R Y G W) are "4 Suits" (Red Yellow Green Blue), 3 colors
//   (R Y G) are "3 Suits" (Red Green Blue). The rules treat colors alike, so only names change.
//   Ranks are 1-based on hanab.live: HLE rank r is rank r + 1, in cards and in rank clues.
// - Players: hanab.live's player 0 always moves first (its "startingPlayer" option only serves
//   games from before April 2020), so the JSON lists the players rotated: JSON player j is HLE
//   player (start + j) % players. Names are given by HLE player. With start player 0 (HLE's
//   default) the two numberings agree.
// - Deck and card orders: hanab.live deals its player 0's whole hand first, then player 1's,
//   and so on, then draws from the top; a card's "order" (the target of plays and discards) is
//   its index in the deck. The deck therefore starts with the start player's initial hand in
//   HLE slot order, then the other players' in turn order, then every later draw in the order
//   drawn. Cards never drawn follow, by card type (suit, then rank): HLE puts the undrawn cards
//   in no order (each draw is sampled from what is left), and no replayed action reaches them.
//   HLE's slot 0 is a hand's oldest card, which hanab.live shows rightmost.
// - Game end: hanab.live ends a game by the same rules as HLE (three strikes, the final round
//   after the last card, every firework complete) without an action. A game that did not end
//   by the rules (cut off at the episode-length limit, or stopped early) gets a last action
//   {"type": 4, "target": player to move, "value": 4} (endCondition "terminated by player").
// - Rules hanab.live must share: 5 ranks, 3 to 5 colors, 8 clue tokens, 3 strikes, and its
//   hand size (5 cards for 2-3 players, 4 for 4-5), or one more or one less through the
//   "oneExtraCard" and "oneLessCard" options. Any other game is refused.
//
// Not thread-safe; one recorder follows one environment's episodes.
#ifndef HANABI_SAD_COMMON_EXPORT_HANAB_LIVE_EXPORT_H_
#define HANABI_SAD_COMMON_EXPORT_HANAB_LIVE_EXPORT_H_

#include <array>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "common/hanabi/hanabi_env.h"
#include "common/hanabi/hanabi_game.h"

namespace hanabi {

// hanab.live's action types.
enum class HanabLiveActionType { kPlay = 0, kDiscard = 1, kColorClue = 2, kRankClue = 3, kEnd = 4 };

// hanab.live's endCondition of a game a player terminated.
inline constexpr int kHanabLiveTerminatedByPlayer = 4;

// The hanab.live variant and options that play like an HLE game.
struct HanabLiveVariant {
  std::string name;  // "No Variant", "4 Suits" or "3 Suits"
  bool one_extra_card = false;
  bool one_less_card = false;
};

// INVALID_ARGUMENT naming the first rule of `game` that hanab.live does not have.
absl::StatusOr<HanabLiveVariant> HanabLiveVariantFor(const Game& game);

class HanabLiveRecorder {
 public:
  struct Action {
    HanabLiveActionType type;
    int target;     // card order (play, discard) or JSON player index (clues, end)
    int value = 0;  // suit index (color clue), rank 1-5 (rank clue), endCondition (end)
  };

  // Starts recording the episode `env` has just been reset to (its initial deal).
  // INVALID_ARGUMENT when hanab.live has no variant for the game (HanabLiveVariantFor);
  // FAILED_PRECONDITION when `env` is not at the start of an episode.
  absl::Status Begin(const HanabiEnv& env);

  // Records the current player's `action` (a move uid); call it just before
  // env.Step(action, ...), with the same `env`. If that Step then fails, the recording is lost:
  // call Begin again. INVALID_ARGUMENT when the episode has ended or the action is not legal
  // for the current player; FAILED_PRECONDITION when Begin has not succeeded or `env` has taken
  // a different number of steps than were recorded.
  absl::Status RecordMove(const HanabiEnv& env, int action);

  // The episode as hanab.live JSON text, once its moves have been recorded and stepped (at the
  // end of the episode, or earlier: the game then ends with a terminate action). Names are
  // indexed by HLE player; empty gives "Player 0", "Player 1", ... `seed`, when not empty, is
  // written as the game's "seed". The recorder is unchanged; Begin starts the next episode.
  // INVALID_ARGUMENT when the names are not one non-empty, distinct UTF-8 name per player;
  // FAILED_PRECONDITION when Begin has not succeeded or `env` has taken a different number of
  // steps or dealt a different number of cards than were recorded.
  absl::StatusOr<std::string> Finish(const HanabiEnv& env,
                                     absl::Span<const std::string> player_names = {},
                                     absl::string_view seed = {}) const;

  // The actions recorded so far (without the terminate action Finish may add).
  const std::vector<Action>& actions() const { return actions_; }

 private:
  // JSON player index of HLE player `player`.
  int JsonPlayer(int player) const {
    return (player - start_player_ + num_players_) % num_players_;
  }
  absl::Status CheckInStep(const HanabiEnv& env) const;
  // Card types in deck order: every card of the game.
  std::vector<int> DeckInDrawOrder(const HanabiEnv& env) const;

  bool begun_ = false;
  const Game* game_ = nullptr;  // the game of the environment Begin saw
  HanabLiveVariant variant_;
  int num_players_ = 0;
  int hand_size_ = 0;
  int start_player_ = 0;
  int moves_ = 0;
  int next_order_ = 0;  // order of the next card drawn
  // The order of the card in each HLE slot, by HLE player.
  std::array<std::vector<int>, kMaxPlayers> hand_orders_;
  std::vector<Action> actions_;
};

// Writes `json` to `path` through a temporary file and a rename. INTERNAL when it cannot.
absl::Status WriteHanabLiveGame(const std::string& path, const std::string& json);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_EXPORT_HANAB_LIVE_EXPORT_H_
