// What the `evaluate` command does, as a library: the agents to evaluate (learner checkpoints,
// one per seat for cross-play, or a running learner's newest weights), the export of played
// games to hanab.live JSON, and the report it prints (mean +/- s.e.m., the histogram, a row
// of the paper's tables). learner/evaluate_main.cc maps flags to these.
#ifndef HANABI_SAD_LEARNER_EVALUATE_TOOL_H_
#define HANABI_SAD_LEARNER_EVALUATE_TOOL_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "common/export/hanab_live_export.h"
#include "common/model/evaluation.h"
#include "common/model/r2d2_net.h"
#include "common/rpc/grpc_security.h"
#include "proto/run_config.pb.h"

namespace hanabi::learner {

struct Agents {
  hanabi_sad::RunConfig config;  // of the (first) checkpoint, or the learner's
  std::vector<R2d2Net> seats;    // one for all seats, or one per seat
  std::string source;            // where they came from, for the report
};

// One checkpoint (file, or directory: its newest) per seat, or one for all. Errors as
// ReadCheckpointPolicy; FAILED_PRECONDITION when the seats' checkpoints play different games or
// their number is neither 1 nor the game's players.
absl::StatusOr<Agents> AgentsFromCheckpoints(const std::vector<std::string>& paths);
// A running learner's newest weights, read as an actor reads them (its token under
// `security`). UNAVAILABLE when it cannot be reached or has no weights yet.
absl::StatusOr<Agents> AgentsFromLearner(const std::string& address, const Security& security);

// Writes the first `limit` games an evaluation plays into `dir` as game-N.json (hanab.live's
// replay format), through the evaluation's hooks.
class GameExporter {
 public:
  // INVALID_ARGUMENT when the game is not Hanabi or hanab.live has no variant for it (fewer
  // than 3 colours); INTERNAL when `dir` cannot be made.
  static absl::StatusOr<std::unique_ptr<GameExporter>> Create(const hanabi_sad::GameConfig& game,
                                                              const std::string& dir, int limit);
  // Sets options->on_reset, on_move and on_end. The exporter must outlive the evaluation.
  void Attach(EvaluationOptions* options);
  // The first failure of the hooks (they stop exporting after it).
  const absl::Status& status() const { return status_; }
  int exported() const { return exported_; }

 private:
  GameExporter(std::string dir, int limit) : dir_(std::move(dir)), limit_(limit) {}
  const std::string dir_;
  const int limit_;
  std::vector<HanabLiveRecorder> recorders_;  // one per parallel game
  int exported_ = 0;
  absl::Status status_;
};

// The report `evaluate` prints: the agent, the game, the protocol, the mean score +/- s.e.m.
// and the perfect rate, the score histogram, and the row of the paper's tables (one column per
// player count).
std::string EvaluationReport(const Agents& agents, const EvaluationOptions& options,
                             const EvaluationResult& result);

// Writes `games` to `path` as EvaluateToolOptions::games_json describes.
absl::Status WriteGamesJson(const std::string& path, std::vector<GameRecord> games);
// Writes `text` to a temporary file renamed to `path`; UNAVAILABLE when it cannot.
absl::Status WriteTextFile(const std::string& path, const std::string& text);

// The whole `evaluate` command, from its flags.
struct EvaluateToolOptions {
  std::vector<std::string> checkpoints;  // AgentsFromCheckpoints, or
  std::string learner;                   // AgentsFromLearner: exactly one of the two
  Security security;                     // for `learner`
  EvaluationOptions evaluation;
  std::string export_dir;  // empty: no export
  int export_games = 20;
  // When set, every game as one JSON object a line, in game order: {"game", "seed", "score",
  // "moves"} (the moves are the acting seats' move ids), to compare game by game.
  std::string games_json;
  // When set, the conditional action matrix of the games played, drawn here (a PNG).
  std::string action_matrix;
  // Instead of the above: the cross-play table of these checkpoints (every ordered pair),
  // printed, and drawn / written when the paths are set; `jobs` threads play the cells.
  std::vector<std::string> cross_play;
  std::string cross_play_png;
  std::string cross_play_json;
  int jobs = 1;

  // INVALID_ARGUMENT naming the flag that is wrong.
  absl::Status Validate() const;
};

// Loads the agents, plays, exports, and returns the report to print (EvaluationReport, and the
// export's line). INVALID_ARGUMENT for bad options or a game the export cannot write; the
// errors of the steps otherwise.
absl::StatusOr<std::string> RunEvaluateTool(EvaluateToolOptions options);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_EVALUATE_TOOL_H_
