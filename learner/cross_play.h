// Tables of agents playing together, as the Other-Play paper and the reference code publish
// them: the cross-play matrix (every ordered pair of agents, self-play on the diagonal; the
// reference's models/op_raw_data.txt) and an agent's conditional action matrix (how often
// each move follows each of the partner's previous moves; the reference's
// tools/action_matrix.py), as text, JSON and heatmap PNGs (drawn with gnuplot).
#ifndef HANABI_SAD_LEARNER_CROSS_PLAY_H_
#define HANABI_SAD_LEARNER_CROSS_PLAY_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "common/model/evaluation.h"
#include "common/model/r2d2_net.h"
#include "proto/run_config.pb.h"

namespace hanabi::learner {

struct CrossPlayTable {
  std::vector<std::string> agents;  // where each came from
  int games_per_cell = 0;
  uint32_t seed = 0;
  // [row][column]: the row's agent in seat 0, the column's in seat 1, on the same deals.
  std::vector<std::vector<EvaluationResult>> cells;
  double seconds = 0;  // wall time of the whole table
};

// Plays every ordered pair of `checkpoints` (files or directories, as evaluate takes them)
// options.num_games games each, from options.seed, on `jobs` threads (each with its own copy
// of every network; LibTorch's own threads are set to 1 so the jobs do not contend).
// FAILED_PRECONDITION when they play different games or a game of other than 2 players;
// INVALID_ARGUMENT for fewer than 2 checkpoints or jobs < 1.
absl::StatusOr<CrossPlayTable> PlayCrossPlay(const std::vector<std::string>& checkpoints,
                                             const EvaluationOptions& options, int jobs);

// The table in the layout of the reference's op_raw_data.txt (rows M0.., a mean column, two
// decimals), then which file each Mi is.
std::string CrossPlayText(const CrossPlayTable& table);
// {"agents": [...], "games_per_cell", "seed", "seconds", "games_per_s", "mean": [[...]],
//  "sem": [[...]], "perfect_rate": [[...]]}
std::string CrossPlayJson(const CrossPlayTable& table);
// A heatmap of the mean scores, each cell labelled. INTERNAL naming gnuplot's failure.
absl::Status DrawCrossPlay(const CrossPlayTable& table, const std::string& png);

// P(move | the partner's previous move) over the games' consecutive moves (the first move of a
// game has no previous one and is not counted). Rows are the previous move, columns the next.
struct ActionMatrix {
  std::vector<std::string> labels;         // one per move id
  std::vector<std::vector<double>> share;  // [previous][next], each row sums to 1 (or is 0)
  std::vector<int64_t> row_counts;         // how often each previous move occurred
};
ActionMatrix ConditionalActions(const std::vector<GameRecord>& games,
                                const hanabi_sad::GameConfig& game, int num_actions);
// The matrix as a heatmap with the moves named. INTERNAL naming gnuplot's failure.
absl::Status DrawActionMatrix(const ActionMatrix& matrix, const std::string& title,
                              const std::string& png);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_CROSS_PLAY_H_
