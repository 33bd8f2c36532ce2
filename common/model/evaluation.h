// Greedy evaluation: play games with epsilon 0 (the executed action, which is then the greedy
// one, fills SAD's greedy-action slot, as at test time in the paper) and summarise the scores.
// Used by the learner's periodic evaluation and by the `evaluate` tool.
#ifndef HANABI_SAD_COMMON_MODEL_EVALUATION_H_
#define HANABI_SAD_COMMON_MODEL_EVALUATION_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/hanabi/environment.h"
#include "common/model/r2d2_net.h"
#include "proto/run_config.pb.h"

namespace hanabi {

// One evaluated game: its number, the seed it dealt from, its score and the moves played.
struct GameRecord {
  int64_t game = 0;
  uint32_t seed = 0;
  int score = 0;
  std::vector<int> moves;  // the acting seat's move at each step
};

struct EvaluationOptions {
  int num_games = 1000;
  // Game i (0 .. num_games - 1) deals from its own stream seeded seed + i, with the reference's
  // draws after the deal, exactly as the reference's eval.py deals (one HanabiEnv per game,
  // seeded seed + i; see HanabiEnvOptions::draws_after_deal): the same seed plays the same
  // deals here and there, whatever parallel_games is.
  uint32_t seed = 1;
  // Games stepped in lockstep (one forward pass per seat and step covers all of them).
  int parallel_games = 100;
  // Moves after which a game is cut off and scored 0 (the training cut-off); 0: none, the
  // paper's protocol (the reference's eval.py plays with max_len = -1). The game config's own
  // max_episode_length is for training and is not used here.
  int max_steps = 0;
  // Recorder hooks (see GameGroupOptions): called for every move and (re)set.
  std::function<void(int, const Environment&, int)> on_move;
  std::function<void(int, const Environment&)> on_reset;
  std::function<void(int, const Environment&)> on_end;
  // When set and true, the evaluation stops early with CANCELLED (shutdown).
  const std::atomic<bool>* cancel = nullptr;
  // When set, every game is appended here, in the order they end.
  std::vector<GameRecord>* games = nullptr;
};

struct EvaluationResult {
  int games = 0;
  double mean_score = 0;
  double sem = 0;           // standard error of the mean
  double perfect_rate = 0;  // share of games at the maximum score
  int max_score = 0;
  std::vector<int> histogram;  // games per score 0..max_score
};

// The environment evaluation deals game i from: `game` cut off after `max_steps` moves (0: none)
// with its dealing stream seeded `seed` (options.seed + i) and the reference's draws after the
// deal. Its first Reset() deals game i (GameGroup resets it). The play tool deals a person's
// game from it, so a seed deals the same game there and here. Errors as CreateEnvironment.
absl::StatusOr<std::unique_ptr<Environment>> EvaluationEnvironment(
    const hanabi_sad::GameConfig& game, uint32_t seed, int max_steps);

// Plays options.num_games greedy games of `game`. `seat_nets` holds one network for every seat
// (cross-play) or a single one that plays all seats; each must fit the game's observations
// and actions (FAILED_PRECONDITION naming the seat otherwise). The networks are used on their
// own device, under no-grad, by this thread only while the call runs.
absl::StatusOr<EvaluationResult> EvaluateGreedy(const hanabi_sad::GameConfig& game,
                                                const std::vector<R2d2Net>& seat_nets,
                                                const EvaluationOptions& options);

// Summary statistics of a list of scores.
EvaluationResult SummariseScores(const std::vector<int>& scores, int max_score);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_EVALUATION_H_
