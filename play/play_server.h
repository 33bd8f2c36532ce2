// The play page's server: a person plays Hanabi in a browser with a trained agent in every
// other seat (play/play_session.h), over HTTP on the address given (127.0.0.1 by default).
//
//   GET  /           the page (play/play_page.h); static, holds no game data
//   GET  /page_token.js   the page's token script (common/http/page_token.h)
//   GET  /api/game   application/json: the game in progress as the person may see it
//   POST /api/move   body {"turn": T, "uid": U}: the person's move U (an HLE move id) on the
//                    state of turn T (the number of moves made, as /api/game showed it); the
//                    agents then move until it is the person's turn again or the game ends.
//                    Answers the new game view, or
//                      400 {"error": ...} for a body that is not such JSON or a move that is
//                          not legal now (naming it and why), the game unchanged;
//                      409 {"error": ...} when the game is past turn T (another tab or a
//                          reload moved first): the move is not made, the page reloads the game.
//   POST /api/new    body {} or {"seed": S}: ends the game in progress (saved, as abandoned, if
//                    it had a move) and deals a new one from seed S, or from the next seed.
//                    Answers the new game view; 400 {"error": ...} for a bad body.
// and 404 for anything else. A request body over kMaxPayloadBytes gets 413.
//
// With HttpSecurity (the tool's --secrets) it serves HTTPS and /api/* need
// "Authorization: Bearer VIEWER_TOKEN" (401 without it: play accepts no other role's token);
// the page takes the token from its address's fragment (/#token=T) with
// /page_token.js, as the learner's dashboard does.
//
// The game view (GET /api/game, and the answer of each POST):
//   {"game_id": "...",            // this game's file stem in the games directory
//    "seed": S,                   // the deal: evaluate --seed S --games 1 deals it again
//    "players": P, "you": Y,      // seats 0..P-1; Y is the person's
//    "names": ["You", "Agent 1", ...],
//    "turn": T,                   // moves made so far
//    "current_player": C, "your_turn": bool,
//    "finished": bool, "end": "" | text saying how the game ended,
//    "score": N, "max_score": M,
//    "clues": N, "max_clues": 8, "lives": N, "max_lives": 3, "deck": N,
//    "colors": ["R", "Y", ...], "color_names": ["red", "yellow", ...], "ranks": 5,
//    "fireworks": [n, ...],       // per colour: cards played (0 to ranks)
//    "discards": ["R1", ...],     // in the order discarded (misplays included)
//    "hands": [{"player": p, "name": ..., "cards": [
//        {"card": "G2" | null,    // null for the person's own cards: never sent
//         "hint_color": "G" | null, "hint_rank": 2 | null,   // what hints revealed
//         "colors": "RYGWB", "ranks": "12345"}]}],          // what is still possible
//                                 // (slot order: oldest card first, as HLE keeps them)
//    "moves": [{"turn": t, "player": p, "name": ..., "text": "Agent 1 played G2 (card 3) ...",
//               "q": [{"text": "Play card 3", "q": 1.25}, ...]}],  // agents: top 3 legal Q
//    "legal": [{"uid": U, "kind": "play" | "discard" | "hint", "text": "Play card 1"}],
//                                 // the person's legal moves; empty when it is not their turn
//    "saved": {"hanab_live": path, "game": path, "episode": path} | null}   // once finished
//
// Games are saved in games_dir: each finished or abandoned game as GAME_ID.game.json (a
// PlayRecord: seed, moves, score; `play --replay` replays it), GAME_ID.hanab-live.json
// (hanab.live's replay format) and GAME_ID.episode.pb (the wire episode, proto/episode.proto,
// binary), and the game in progress as current.json after every move, from which a restarted
// server resumes it.
#ifndef HANABI_SAD_PLAY_PLAY_SERVER_H_
#define HANABI_SAD_PLAY_PLAY_SERVER_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/http/http_server.h"
#include "play/game_view.h"
#include "play/play_game.h"

namespace hanabi::play {

struct PlayServerOptions {
  std::string address = "127.0.0.1:7290";
  std::string games_dir = "play-games";
  // The agent and the person's seat; game.seed is the first game's seed, and each new game's
  // is the next one. 0: every game's seed is drawn at random (and shown).
  PlayGameOptions game;
  HttpSecurity security;

  // INVALID_ARGUMENT naming the option that is wrong; PlayGameOptions::Validate's errors.
  absl::Status Validate() const;
};

class PlayServer {
  // Bytes of request body accepted (413 beyond): a move is a few dozen.
  static constexpr size_t kMaxPayloadBytes = 4096;

 public:
  // Resumes the game in progress of options.games_dir (current.json) or deals a new one, and
  // serves. Errors: Validate's; INTERNAL when games_dir cannot be made; HttpServer::Create's.
  // A current.json that cannot be resumed (another agent, another game) is kept as
  // current.json.unresumed, said in the log, and a new game is dealt.
  static absl::StatusOr<std::unique_ptr<PlayServer>> Create(PlayServerOptions options);
  // Stops serving (the game in progress is on disk already).
  ~PlayServer() = default;

  int port() const { return http_->port(); }

  // The routes' bodies, for tests without HTTP (thread-safe).
  HttpResponse GameView() ABSL_LOCKS_EXCLUDED(mu_);
  HttpResponse Move(const std::string& body) ABSL_LOCKS_EXCLUDED(mu_);
  HttpResponse NewGame(const std::string& body) ABSL_LOCKS_EXCLUDED(mu_);

 private:
  explicit PlayServer(PlayServerOptions options) : options_(std::move(options)) {}
  absl::Status StartFirstGame() ABSL_LOCKS_EXCLUDED(mu_);
  absl::Status Deal(uint32_t seed) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  uint32_t NextSeed() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // game-DATE-TIME-seedS, with -2, -3, ... when games_dir already holds that game.
  std::string UniqueGameId(uint32_t seed) const;
  // After each move: current.json, or the saved game once it is over.
  absl::Status Persist() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status Save() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // The game's record, with its id.
  PlayRecord Record() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  HttpResponse ViewLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const PlayServerOptions options_;
  absl::Mutex mu_;
  std::unique_ptr<PlayGame> game_ ABSL_GUARDED_BY(mu_);
  std::string game_id_ ABSL_GUARDED_BY(mu_);
  std::unique_ptr<SavedFiles> saved_ ABSL_GUARDED_BY(mu_);  // null until game_ is saved
  uint32_t last_seed_ ABSL_GUARDED_BY(mu_) = 0;
  std::unique_ptr<HttpServer> http_;  // last: stopped first
};

}  // namespace hanabi::play

#endif  // HANABI_SAD_PLAY_PLAY_SERVER_H_
