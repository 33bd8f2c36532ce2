// evaluate: greedy games of a trained agent, from a learner checkpoint or a running learner.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/evaluation.h"
#include "common/hanab_live_export.h"
#include "common/hanabi_env.h"
#include "common/model_weights.h"
#include "common/net_options.h"
#include "common/run_config.h"
#include "common/security_flags.h"
#include "grpcpp/grpcpp.h"
#include "learner/checkpoints.h"
#include "proto/learner_service.grpc.pb.h"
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

namespace {

struct Agents {
  hanabi_sad::RunConfig config;
  std::vector<hanabi::R2d2Net> seats;
  std::string source;
};

absl::StatusOr<Agents> FromCheckpoints(const std::vector<std::string>& paths) {
  Agents agents;
  for (size_t i = 0; i < paths.size(); ++i) {
    auto policy = hanabi::learner::ReadCheckpointPolicy(paths[i]);
    if (!policy.ok()) return policy.status();
    if (i == 0) {
      agents.config = policy->config;
    } else if (!hanabi::SameGame(policy->config.game(), agents.config.game())) {
      return absl::FailedPreconditionError(
          absl::StrCat("checkpoint for seat ", i, " (", policy->path,
                       ") plays another game: ", hanabi::GameIdentity(policy->config.game()),
                       " vs ", hanabi::GameIdentity(agents.config.game())));
    }
    agents.seats.push_back(policy->net);
    absl::StrAppend(&agents.source, i ? ", " : "", policy->path, " (update ", policy->updates, ")");
  }
  return agents;
}

// Reads the weights as an actor does (with the actor token under --secrets).
absl::StatusOr<Agents> FromLearner(const std::string& address) {
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) return security.status();
  auto channel = hanabi::OpenChannel(address, *security, hanabi::Role::kActor, 64 << 20);
  if (!channel.ok()) return channel.status();
  auto stub = hanabi_sad::LearnerService::NewStub(*channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  hanabi_sad::GetConfigResponse response;
  if (grpc::Status s = stub->GetConfig(&context, {}, &response); !s.ok()) {
    return absl::UnavailableError(absl::StrCat("learner at ", address, ": ", s.error_message()));
  }
  Agents agents;
  agents.config = response.config();
  auto options = hanabi::NetOptionsFor(agents.config);
  if (!options.ok()) return options.status();
  hanabi::R2d2Net net(*options);
  hanabi_sad::GetWeightsRequest request;
  request.set_have_version(-1);
  request.set_actor_id("evaluate");
  auto weights = hanabi::PullWeights(*stub, request);
  if (!weights.ok()) return weights.status();
  if (!weights->has_value()) return absl::UnavailableError("the learner has no weights yet");
  if (auto s = hanabi::ImportWeights((*weights)->tensors, net); !s.ok()) return s;
  net->eval();
  agents.seats.push_back(net);
  agents.source = absl::StrCat("learner ", address, " weights v", (*weights)->version);
  return agents;
}

}  // namespace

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
  if (absl::GetFlag(FLAGS_games) < 1 || absl::GetFlag(FLAGS_parallel) < 1 ||
      absl::GetFlag(FLAGS_max_steps) < 0) {
    spdlog::error("--games and --parallel must be at least 1, --max_steps at least 0");
    return 2;
  }
  auto agents = paths.empty() ? FromLearner(learner) : FromCheckpoints(paths);
  if (!agents.ok()) {
    spdlog::error("{}", std::string(agents.status().message()));
    return 1;
  }
  const hanabi_sad::GameConfig& game = agents->config.game();
  const int players = game.kind() == hanabi_sad::GameConfig::MATRIX ? 2 : game.players();
  if (agents->seats.size() != 1 && static_cast<int>(agents->seats.size()) != players) {
    spdlog::error("{} checkpoints for {} seats: give one, or one per seat", agents->seats.size(),
                  players);
    return 2;
  }

  hanabi::EvaluationOptions options;
  options.num_games = absl::GetFlag(FLAGS_games);
  options.seed = static_cast<uint32_t>(absl::GetFlag(FLAGS_seed));
  options.parallel_games = absl::GetFlag(FLAGS_parallel);
  options.max_steps = absl::GetFlag(FLAGS_max_steps);
  const std::string export_dir = absl::GetFlag(FLAGS_export_dir);
  std::vector<hanabi::HanabLiveRecorder> recorders;
  int exported = 0;
  absl::Status export_error;
  if (!export_dir.empty()) {
    if (game.kind() != hanabi_sad::GameConfig::HANABI) {
      spdlog::error("--export_dir needs a Hanabi game");
      return 2;
    }
    std::filesystem::create_directories(export_dir);
    recorders.resize(std::min(options.num_games, options.parallel_games));
    auto hanabi_env = [](const hanabi::Environment& env) -> const hanabi::HanabiEnv& {
      return static_cast<const hanabi::HanabiEnv&>(env);
    };
    options.on_reset = [&](int slot, const hanabi::Environment& env) {
      if (export_error.ok()) export_error = recorders[slot].Begin(hanabi_env(env));
    };
    options.on_move = [&](int slot, const hanabi::Environment& env, int action) {
      if (export_error.ok()) export_error = recorders[slot].RecordMove(hanabi_env(env), action);
    };
    const int limit = absl::GetFlag(FLAGS_export_games);
    options.on_end = [&](int slot, const hanabi::Environment& env) {
      if (!export_error.ok() || exported >= limit) return;
      auto json = recorders[slot].Finish(hanabi_env(env));
      if (!json.ok()) {
        export_error = json.status();
        return;
      }
      export_error = hanabi::WriteHanabLiveGame(
          absl::StrCat(export_dir, "/game-", exported++, ".json"), *json);
    };
  }
  auto result = hanabi::EvaluateGreedy(game, agents->seats, options);
  if (!result.ok()) {
    spdlog::error("{}", std::string(result.status().message()));
    return 1;
  }
  if (!export_error.ok()) {
    spdlog::error("export: {}", std::string(export_error.message()));
    return 1;
  }
  const std::string method =
      hanabi_sad::LearnerConfig::Method_Name(agents->config.learner().method());
  std::printf("agent: %s\n", agents->source.c_str());
  std::printf("game: %s\n", hanabi::GameIdentity(game).c_str());
  const std::string protocol =
      options.max_steps == 0
          ? std::string("no step cap, as the paper evaluates")
          : absl::StrCat("cut off after ", options.max_steps, " moves, scored 0");
  std::printf("protocol: greedy (epsilon 0), %s\n", protocol.c_str());
  std::printf("%d games, seed %d: mean score %.2f +/- %.2f (s.e.m.), perfect (%d) %.2f%%\n",
              result->games, absl::GetFlag(FLAGS_seed), result->mean_score, result->sem,
              result->max_score, 100 * result->perfect_rate);
  std::printf("score histogram:\n");
  int most = 1;
  for (int n : result->histogram) most = std::max(most, n);
  for (int s = result->max_score; s >= 0; --s) {
    std::printf("  %2d %6d %s\n", s, result->histogram[s],
                std::string(50 * result->histogram[s] / most, '#').c_str());
  }
  // The paper's tables: one column per player count, "score +/- sem, perfect rate".
  std::string row = absl::StrCat("| ", method, agents->seats.size() > 1 ? " (cross-play)" : "");
  for (int p = 2; p <= 5; ++p) {
    absl::StrAppend(&row, " | ",
                    p == players ? absl::StrFormat("%.2f +/- %.2f, %.2f%%", result->mean_score,
                                                   result->sem, 100 * result->perfect_rate)
                                 : "");
  }
  std::printf("paper table row (2 | 3 | 4 | 5 players; %s):\n%s |\n", protocol.c_str(),
              row.c_str());
  if (!export_dir.empty()) std::printf("exported %d games to %s\n", exported, export_dir.c_str());
  return 0;
}
