// One game of Hanabi between a person and a trained agent: the person holds one seat, the agent
// (one network, as in self-play) every other. The agent plays as `evaluate` plays it: greedy,
// each agent seat with its own recurrent state that observes every state of the game once, and
// the executed move (the person's too) in SAD's greedy-action input, as at test time in the
// paper. The deal comes from `seed` exactly as evaluate's game 0 with --seed seed deals (the
// reference's eval.py dealing), so `evaluate --seed S --games 1` replays the deal with the agent
// in every seat.
//
// The game records itself three ways: its moves (a PlayRecord, this project's form of a game:
// seed, moves, score, which `play --replay` and evaluate's --games_json share), hanab.live's JSON
// replay format (common/export/hanab_live_export.h) and the wire episode the replay server
// stores (common/wire/episode_recorder.h).
//
// Not thread-safe: the play server calls it under its lock.
#ifndef HANABI_SAD_PLAY_PLAY_GAME_H_
#define HANABI_SAD_PLAY_PLAY_GAME_H_

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/export/hanab_live_export.h"
#include "common/hanabi/hanabi_env.h"
#include "common/model/r2d2_net.h"
#include "common/wire/episode_recorder.h"
#include "proto/episode.pb.h"
#include "proto/run_config.pb.h"

namespace hanabi::play {

// A move the agent weighed: its Q value and the move in words.
struct WeighedMove {
  int uid = 0;
  float q = 0;
  std::string text;
};

// A move made, in words, with the agent's top three moves when an agent made it.
struct PlayedMove {
  int turn = 0;
  int player = 0;
  int uid = 0;
  std::string text;
  std::vector<WeighedMove> considered;  // empty for the person's moves
};

// The game as it is saved and replayed (the "game" file): the deal's seed and the moves.
struct PlayRecord {
  hanabi_sad::GameConfig game;
  uint32_t seed = 0;
  int human_seat = 0;
  std::vector<std::string> names;
  std::vector<int> moves;  // HLE move uids, in order
  int score = 0;
  bool finished = false;  // false: abandoned, or in progress
  std::string agent;      // where the agent came from (the checkpoint), for people
  std::string game_id;    // the play server's name for the game; empty when it has none

  // One JSON object: {"seed", "score", "moves", "finished", "human_seat", "names", "agent",
  // "game" (the GameConfig in text format), "game_id" (when set)}; "seed", "score" and "moves"
  // as evaluate's --games_json lines have them.
  std::string ToJson() const;
  // INVALID_ARGUMENT naming what is missing or malformed.
  static absl::StatusOr<PlayRecord> FromJson(const std::string& text);
  // The record in the file at `path`: NOT_FOUND when it cannot be read; FromJson's errors.
  static absl::StatusOr<PlayRecord> Read(const std::string& path);
};

// Where a record's moves lead: its score, and the cards on the fireworks (which a game lost to
// three strikes keeps, while its score is 0).
struct ReplayOutcome {
  int score = 0;
  int fireworks = 0;
};
// Replays `record`'s moves from its seed with the engine alone.
// INVALID_ARGUMENT when a move is not legal where the record plays it; FAILED_PRECONDITION
// when the score reached differs from the record's (for a finished record).
absl::StatusOr<ReplayOutcome> Replay(const PlayRecord& record);

struct PlayGameOptions {
  hanabi_sad::GameConfig game;  // Hanabi, as the agent was trained
  R2d2Net agent{nullptr};       // plays every seat but the person's
  std::string agent_name;       // where it came from, for the record
  int human_seat = 0;
  std::string human_name = "You";
  uint32_t seed = 1;

  // INVALID_ARGUMENT for a game that is not Hanabi, a seat out of range or no agent;
  // FAILED_PRECONDITION when the agent does not fit the game's observations and moves.
  absl::Status Validate() const;
};

class PlayGame {
 public:
  // Deals, and lets the agents move until it is the person's turn (or the game is over).
  // Errors: Validate's; INTERNAL when the network fails.
  static absl::StatusOr<std::unique_ptr<PlayGame>> Create(PlayGameOptions options);
  // The game of `record` played again to where the record ends: the person's moves from the
  // record, the agent's from the network, which must choose as recorded.
  // FAILED_PRECONDITION when it does not (other weights) or the record is of another game;
  // INVALID_ARGUMENT when a recorded move is not legal.
  static absl::StatusOr<std::unique_ptr<PlayGame>> Resume(PlayGameOptions options,
                                                          const PlayRecord& record);

  // The person's move `uid` (an HLE move id), then the agents' until the person's turn or the
  // end. INVALID_ARGUMENT, naming the move and why, when it is not the person's turn, the game
  // is over or the move is not legal; the game is then unchanged.
  absl::Status HumanMove(int uid);

  const HanabiEnv& env() const { return *env_; }
  const PlayGameOptions& options() const { return options_; }
  bool finished() const { return env_->Terminal(); }
  bool your_turn() const { return !finished() && env_->CurrentPlayer() == options_.human_seat; }
  const std::vector<PlayedMove>& moves() const { return moves_; }
  const std::vector<std::string>& names() const { return names_; }
  // How the game ended, in words; empty while it goes on.
  std::string EndText() const;
  // The person's legal moves with their words (empty when it is not their turn).
  std::vector<WeighedMove> LegalMoves() const;

  // The game so far in its three saved forms. hanab.live's JSON ends an unfinished game with
  // a terminate action; INVALID_ARGUMENT for a game hanab.live has no variant for (it is then
  // not saved in that form), INTERNAL when the export fails.
  PlayRecord Record() const;
  absl::StatusOr<std::string> HanabLiveJson() const;
  hanabi_sad::Episode Episode() const;

 private:
  PlayGame(PlayGameOptions options, std::unique_ptr<HanabiEnv> env);
  absl::Status Start();
  // Every agent seat's network on the state now (once per state): its Q values.
  absl::Status Observe();
  // OK when `uid` is a legal move of the person now; HumanMove's errors otherwise.
  absl::Status CheckHumanMove(int uid) const;
  // The agents move until it is the person's turn or the game is over.
  absl::Status AgentsMove();
  // Records and makes the current player's move `uid` (legal), then observes the new state.
  absl::Status Make(int uid, std::vector<WeighedMove> considered);
  // The agent seat's legal moves by Q, best first, at most `count`.
  std::vector<WeighedMove> TopMoves(int seat, int count) const;

  PlayGameOptions options_;
  std::unique_ptr<HanabiEnv> env_;
  std::vector<std::string> names_;
  std::vector<R2d2Hidden> hidden_;     // by seat; the person's unused
  std::vector<std::vector<float>> q_;  // by seat: Q of the state now
  std::vector<PlayedMove> moves_;
  std::vector<int> uids_;
  bool exports_hanab_live_ = false;
  HanabLiveRecorder hanab_live_;
  std::unique_ptr<EpisodeRecorder> episode_;
};

// Moves in words, for a game between `names` (by seat): the move `record` just made (the
// state after it), and what a move would do if the current player made it now.
std::string MadeMoveText(const State& after, const MoveRecord& record,
                         const std::vector<std::string>& names);
std::string MoveIntentText(const State& state, int uid, const std::vector<std::string>& names);
// HLE's colour c in words: "red", "yellow", "green", "white", "blue".
std::string ColorName(int color);
// A card as HLE writes it: colour letter and rank from 1, "R3".
std::string CardText(const Game& game, int card);

}  // namespace hanabi::play

#endif  // HANABI_SAD_PLAY_PLAY_GAME_H_
