// evaluate: greedy games of a trained agent, from a learner checkpoint or a running learner.
#include <algorithm>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/base/uncaught.h"
#include "common/rpc/security_flags.h"
#include "learner/evaluate_tool.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::vector<std::string>, checkpoint, {},
          "Learner checkpoint file or checkpoint directory (its newest); comma-separated, one "
          "per seat, for cross-play.");
ABSL_FLAG(std::string, learner, "",
          "Evaluate a running learner's newest weights (HOST:PORT; with --secrets DIR over TLS "
          "with DIR/actor.token).");
ABSL_FLAG(int, games, 1000, "Games to play.");
ABSL_FLAG(int, seed, 1,
          "Dealing seed: game i deals from seed + i, exactly as the reference's evaluation "
          "(eval.py) deals for the same seed.");
ABSL_FLAG(int, parallel, 100, "Games stepped in lockstep.");
ABSL_FLAG(int, max_steps, 0,
          "Cut each game off after this many moves, scored 0 as in training; 0 (default): no "
          "cap, the paper's protocol (the reference's eval.py plays with max_len = -1).");
ABSL_FLAG(std::string, export_dir, "",
          "Write games here in the hanab.live JSON replay format (Hanabi only).");
ABSL_FLAG(int, export_games, 20, "How many of the games to export with --export_dir.");
ABSL_FLAG(std::string, games_json, "",
          "Write every game here, one JSON object a line: game, seed, score, moves.");
ABSL_FLAG(std::string, action_matrix, "",
          "Draw the conditional action matrix of the games played (how often each move follows "
          "each of the partner's previous moves) into this PNG.");
ABSL_FLAG(std::vector<std::string>, cross_play, {},
          "Checkpoints (2 or more, comma-separated) to play every ordered pair of, --games games "
          "each: prints the table in the layout of the reference's op_raw_data.txt.");
ABSL_FLAG(std::string, cross_play_png, "", "With --cross_play: draw the table as a heatmap here.");
ABSL_FLAG(std::string, cross_play_json, "",
          "With --cross_play: write the means, standard errors and perfect rates here.");
ABSL_FLAG(int, jobs, 0, "With --cross_play: cells played at once (0: one per core).");

namespace {

int Main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Plays greedy games (epsilon 0) with a trained agent and prints the mean score +/- "
      "standard error, the perfect-game rate, the score histogram and a row in the layout of the "
      "paper's tables.\n"
      "  evaluate --checkpoint RUN_DIR/checkpoints [--games 1000] [--seed 1]\n"
      "  evaluate --checkpoint a.pt,b.pt          (cross-play: one checkpoint per seat)\n"
      "  evaluate --learner HOST:PORT             (a running learner's newest weights)\n"
      "  evaluate ... --export_dir DIR            (games as hanab.live JSON replays)\n"
      "  evaluate ... --games_json FILE           (every game's seed, score and moves)\n"
      "  evaluate ... --action_matrix FILE.png    (which move follows which of the partner's)\n"
      "  evaluate --cross_play a.pt,b.pt,c.pt [--cross_play_png F.png] [--cross_play_json F]");
  absl::ParseCommandLine(argc, argv);
  hanabi::learner::EvaluateToolOptions options;
  options.checkpoints = absl::GetFlag(FLAGS_checkpoint);
  options.learner = absl::GetFlag(FLAGS_learner);
  options.evaluation.num_games = absl::GetFlag(FLAGS_games);
  options.evaluation.seed = static_cast<uint32_t>(absl::GetFlag(FLAGS_seed));
  options.evaluation.parallel_games = absl::GetFlag(FLAGS_parallel);
  options.evaluation.max_steps = absl::GetFlag(FLAGS_max_steps);
  options.export_dir = absl::GetFlag(FLAGS_export_dir);
  options.export_games = absl::GetFlag(FLAGS_export_games);
  options.games_json = absl::GetFlag(FLAGS_games_json);
  options.action_matrix = absl::GetFlag(FLAGS_action_matrix);
  options.cross_play = absl::GetFlag(FLAGS_cross_play);
  options.cross_play_png = absl::GetFlag(FLAGS_cross_play_png);
  options.cross_play_json = absl::GetFlag(FLAGS_cross_play_json);
  options.jobs = absl::GetFlag(FLAGS_jobs) > 0
                     ? absl::GetFlag(FLAGS_jobs)
                     : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) {
    spdlog::error("{}", std::string(security.status().message()));
    return 2;
  }
  options.security = *std::move(security);
  auto report = hanabi::learner::RunEvaluateTool(std::move(options));
  if (!report.ok()) {
    const bool usage = absl::IsInvalidArgument(report.status());
    spdlog::error("{}{}", std::string(report.status().message()), usage ? " (see --help)" : "");
    return usage ? 2 : 1;
  }
  std::fputs(report->c_str(), stdout);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return hanabi::RunCatchingExceptions("evaluate", Main, argc, argv);
}
