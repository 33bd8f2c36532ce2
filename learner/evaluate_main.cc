// evaluate: greedy games of a trained agent, from a learner checkpoint or a running learner.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/security_flags.h"
#include "learner/evaluate_tool.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::vector<std::string>, checkpoint, {},
          "Learner checkpoint file or checkpoint directory (its newest); comma-separated, one "
          "per seat, for cross-play.");
ABSL_FLAG(std::string, learner, "",
          "Evaluate a running learner's newest weights (HOST:PORT; with --secrets DIR over TLS "
          "with DIR/actor.token).");
ABSL_FLAG(int, games, 1000, "Games to play.");
ABSL_FLAG(int, seed, 1, "Dealing seed: parallel game g deals from seed + g.");
ABSL_FLAG(int, parallel, 100, "Games stepped in lockstep.");
ABSL_FLAG(int, max_steps, 0,
          "Cut each game off after this many moves, scored 0 as in training; 0 (default): no "
          "cap, the paper's protocol (the reference's eval.py plays with max_len = -1).");
ABSL_FLAG(std::string, export_dir, "",
          "Write games here in the hanab.live JSON replay format (Hanabi only).");
ABSL_FLAG(int, export_games, 20, "How many of the games to export with --export_dir.");

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Plays greedy games (epsilon 0) with a trained agent and prints the mean score +/- "
      "standard error, the perfect-game rate, the score histogram and a row in the layout of the "
      "paper's tables.\n"
      "  evaluate --checkpoint RUN_DIR/checkpoints [--games 1000] [--seed 1]\n"
      "  evaluate --checkpoint a.pt,b.pt          (cross-play: one checkpoint per seat)\n"
      "  evaluate --learner HOST:PORT             (a running learner's newest weights)\n"
      "  evaluate ... --export_dir DIR            (games as hanab.live JSON replays)");
  absl::ParseCommandLine(argc, argv);
  const auto paths = absl::GetFlag(FLAGS_checkpoint);
  const std::string learner = absl::GetFlag(FLAGS_learner);
  if (paths.empty() == learner.empty()) {
    spdlog::error("give exactly one of --checkpoint and --learner (see --help)");
    return 2;
  }
  hanabi::EvaluationOptions options;
  options.num_games = absl::GetFlag(FLAGS_games);
  options.seed = static_cast<uint32_t>(absl::GetFlag(FLAGS_seed));
  options.parallel_games = absl::GetFlag(FLAGS_parallel);
  options.max_steps = absl::GetFlag(FLAGS_max_steps);
  if (options.num_games < 1 || options.parallel_games < 1 || options.max_steps < 0) {
    spdlog::error("--games and --parallel must be at least 1, --max_steps at least 0");
    return 2;
  }
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) {
    spdlog::error("{}", std::string(security.status().message()));
    return 2;
  }
  auto agents = paths.empty() ? hanabi::learner::AgentsFromLearner(learner, *security)
                              : hanabi::learner::AgentsFromCheckpoints(paths);
  if (!agents.ok()) {
    spdlog::error("{}", std::string(agents.status().message()));
    return 1;
  }
  std::unique_ptr<hanabi::learner::GameExporter> exporter;
  if (const std::string dir = absl::GetFlag(FLAGS_export_dir); !dir.empty()) {
    auto created = hanabi::learner::GameExporter::Create(agents->config.game(), dir,
                                                         absl::GetFlag(FLAGS_export_games));
    if (!created.ok()) {
      spdlog::error("{}", std::string(created.status().message()));
      return 2;
    }
    exporter = *std::move(created);
    exporter->Attach(&options);
  }
  auto result = hanabi::EvaluateGreedy(agents->config.game(), agents->seats, options);
  if (!result.ok()) {
    spdlog::error("{}", std::string(result.status().message()));
    return 1;
  }
  if (exporter != nullptr && !exporter->status().ok()) {
    spdlog::error("export: {}", std::string(exporter->status().message()));
    return 1;
  }
  std::fputs(hanabi::learner::EvaluationReport(*agents, options, *result).c_str(), stdout);
  if (exporter != nullptr) {
    std::printf("exported %d games to %s\n", exporter->exported(),
                absl::GetFlag(FLAGS_export_dir).c_str());
  }
  return 0;
}
