#include "learner/evaluate_tool.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <system_error>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hanabi_env.h"
#include "common/model/model_weights.h"
#include "common/model/net_options.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "learner/checkpoints.h"
#include "learner/cross_play.h"
#include "proto/learner_service.grpc.pb.h"

namespace hanabi::learner {
namespace {

int PlayersOf(const hanabi_sad::GameConfig& game) {
  return game.kind() == hanabi_sad::GameConfig::HANABI ? game.players() : 2;
}

const HanabiEnv& AsHanabi(const Environment& env) { return static_cast<const HanabiEnv&>(env); }

}  // namespace

absl::StatusOr<Agents> AgentsFromCheckpoints(const std::vector<std::string>& paths) {
  Agents agents;
  for (size_t i = 0; i < paths.size(); ++i) {
    ASSIGN_OR_RETURN(auto policy, ReadCheckpointPolicy(paths[i]));
    if (i == 0) {
      agents.config = policy.config;
    } else if (!SameGame(policy.config.game(), agents.config.game())) {
      return absl::FailedPreconditionError(absl::StrCat(
          "checkpoint for seat ", i, " (", policy.path, ") plays another game: ",
          GameIdentity(policy.config.game()), " vs ", GameIdentity(agents.config.game())));
    }
    agents.seats.push_back(policy.net);
    absl::StrAppend(&agents.source, i ? ", " : "", policy.path, " (update ", policy.updates, ")");
  }
  const int players = PlayersOf(agents.config.game());
  if (agents.seats.size() != 1 && static_cast<int>(agents.seats.size()) != players) {
    return absl::FailedPreconditionError(absl::StrCat(
        agents.seats.size(), " checkpoints for ", players, " seats: give one, or one per seat"));
  }
  return agents;
}

absl::StatusOr<Agents> AgentsFromLearner(const std::string& address, const Security& security) {
  ASSIGN_OR_RETURN(auto channel, OpenChannel(address, security, Role::kActor, 64 << 20));
  auto stub = hanabi_sad::LearnerService::NewStub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  hanabi_sad::GetConfigResponse response;
  if (grpc::Status s = stub->GetConfig(&context, {}, &response); !s.ok()) {
    return absl::UnavailableError(absl::StrCat("learner at ", address, ": ", s.error_message()));
  }
  Agents agents;
  agents.config = response.config();
  ASSIGN_OR_RETURN(auto options, NetOptionsFor(agents.config));
  R2d2Net net(options);
  hanabi_sad::GetWeightsRequest request;
  request.set_have_version(-1);
  request.set_actor_id("evaluate");
  ASSIGN_OR_RETURN(auto weights, PullWeights(*stub, request));
  if (!weights.has_value()) return absl::UnavailableError("the learner has no weights yet");
  RETURN_IF_ERROR(ImportWeights(weights->tensors, net));
  net->eval();
  agents.seats.push_back(net);
  agents.source = absl::StrCat("learner ", address, " weights v", weights->version);
  return agents;
}

absl::StatusOr<std::unique_ptr<GameExporter>> GameExporter::Create(
    const hanabi_sad::GameConfig& game, const std::string& dir, int limit) {
  if (game.kind() != hanabi_sad::GameConfig::HANABI) {
    return absl::InvalidArgumentError("--export_dir needs a Hanabi game");
  }
  // Before any game is played: hanab.live has no variant for some small games.
  ASSIGN_OR_RETURN(auto env, CreateEnvironment(game, 1));
  if (auto variant = HanabLiveVariantFor(AsHanabi(*env).game()); !variant.ok()) {
    return variant.status();
  }
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat("cannot create ", dir, ": ", ec.message()));
  return std::unique_ptr<GameExporter>(new GameExporter(dir, limit));
}

void GameExporter::Attach(EvaluationOptions* options) {
  recorders_.resize(std::min(options->num_games, options->parallel_games));
  options->on_reset = [this](int slot, const Environment& env) {
    if (status_.ok()) status_ = recorders_[slot].Begin(AsHanabi(env));
  };
  options->on_move = [this](int slot, const Environment& env, int action) {
    if (status_.ok()) status_ = recorders_[slot].RecordMove(AsHanabi(env), action);
  };
  options->on_end = [this](int slot, const Environment& env) {
    if (!status_.ok() || exported_ >= limit_) return;
    auto json = recorders_[slot].Finish(AsHanabi(env));
    if (!json.ok()) {
      status_ = json.status();
      return;
    }
    status_ = WriteHanabLiveGame(absl::StrCat(dir_, "/game-", exported_++, ".json"), *json);
  };
}

std::string EvaluationReport(const Agents& agents, const EvaluationOptions& options,
                             const EvaluationResult& result) {
  const hanabi_sad::GameConfig& game = agents.config.game();
  const std::string protocol =
      options.max_steps == 0
          ? std::string("no step cap, as the paper evaluates")
          : absl::StrCat("cut off after ", options.max_steps, " moves, scored 0");
  std::string out = absl::StrCat("agent: ", agents.source, "\ngame: ", GameIdentity(game),
                                 "\nprotocol: greedy (epsilon 0), ", protocol, "\n");
  absl::StrAppendFormat(
      &out, "%d games, seed %d: mean score %.2f +/- %.2f (s.e.m.), perfect (%d) %.2f%%\n",
      result.games, options.seed, result.mean_score, result.sem, result.max_score,
      100 * result.perfect_rate);
  absl::StrAppend(&out, "score histogram:\n");
  int most = 1;
  for (int n : result.histogram) most = std::max(most, n);
  for (int s = result.max_score; s >= 0; --s) {
    absl::StrAppendFormat(&out, "  %2d %6d %s\n", s, result.histogram[s],
                          std::string(50 * result.histogram[s] / most, '#'));
  }
  // The paper's tables: one column per player count, "score +/- sem, perfect rate".
  const std::string method =
      hanabi_sad::LearnerConfig::Method_Name(agents.config.learner().method());
  std::string row = absl::StrCat("| ", method, agents.seats.size() > 1 ? " (cross-play)" : "");
  for (int p = 2; p <= 5; ++p) {
    absl::StrAppend(&row, " | ",
                    p == PlayersOf(game)
                        ? absl::StrFormat("%.2f +/- %.2f, %.2f%%", result.mean_score, result.sem,
                                          100 * result.perfect_rate)
                        : "");
  }
  absl::StrAppend(&out, "paper table row (2 | 3 | 4 | 5 players; ", protocol, "):\n", row, " |\n");
  return out;
}

absl::Status EvaluateToolOptions::Validate() const {
  if (!cross_play.empty()) {
    if (!checkpoints.empty() || !learner.empty()) {
      return absl::InvalidArgumentError(
          "--cross_play takes the place of --checkpoint and --learner");
    }
    if (cross_play.size() < 2)
      return absl::InvalidArgumentError("--cross_play needs 2 or more checkpoints");
    if (jobs < 1) return absl::InvalidArgumentError("--jobs must be at least 1");
  } else if (!cross_play_png.empty() || !cross_play_json.empty()) {
    return absl::InvalidArgumentError("--cross_play_png and --cross_play_json need --cross_play");
  }
  if (!cross_play.empty()) {
    if (evaluation.num_games < 1 || evaluation.parallel_games < 1 || evaluation.max_steps < 0) {
      return absl::InvalidArgumentError(
          "--games and --parallel must be at least 1, --max_steps at least 0");
    }
    return absl::OkStatus();
  }
  if (checkpoints.empty() == learner.empty()) {
    return absl::InvalidArgumentError("give exactly one of --checkpoint and --learner");
  }
  if (evaluation.num_games < 1 || evaluation.parallel_games < 1 || evaluation.max_steps < 0) {
    return absl::InvalidArgumentError(
        "--games and --parallel must be at least 1, --max_steps at least 0");
  }
  if (!export_dir.empty() && export_games < 0) {
    return absl::InvalidArgumentError("--export_games must be at least 0");
  }
  return absl::OkStatus();
}

absl::Status WriteGamesJson(const std::string& path, std::vector<GameRecord> games) {
  std::sort(games.begin(), games.end(),
            [](const GameRecord& a, const GameRecord& b) { return a.game < b.game; });
  std::string text;
  for (const GameRecord& g : games) {
    absl::StrAppend(&text, "{\"game\": ", g.game, ", \"seed\": ", g.seed, ", \"score\": ", g.score,
                    ", \"moves\": [", absl::StrJoin(g.moves, ", "), "]}\n");
  }
  return WriteTextFile(path, text);
}

absl::Status WriteTextFile(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  std::error_code ec;
  if (!out) return absl::UnavailableError(absl::StrCat("cannot write ", path));
  std::filesystem::rename(tmp, path, ec);
  if (ec) return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", ec.message()));
  return absl::OkStatus();
}

absl::StatusOr<std::string> RunEvaluateTool(EvaluateToolOptions options) {
  RETURN_IF_ERROR(options.Validate());
  if (!options.cross_play.empty()) {
    ASSIGN_OR_RETURN(CrossPlayTable table,
                     PlayCrossPlay(options.cross_play, options.evaluation, options.jobs));
    std::string report = CrossPlayText(table);
    const int n = static_cast<int>(table.cells.size());
    absl::StrAppendFormat(
        &report, "%d games in %.1f s (%.0f games/s, %d jobs)\n", n * n * table.games_per_cell,
        table.seconds, n * n * table.games_per_cell / std::max(table.seconds, 1e-9), options.jobs);
    if (!options.cross_play_json.empty()) {
      RETURN_IF_ERROR(WriteTextFile(options.cross_play_json, CrossPlayJson(table)));
      absl::StrAppend(&report, "wrote ", options.cross_play_json, "\n");
    }
    if (!options.cross_play_png.empty()) {
      RETURN_IF_ERROR(DrawCrossPlay(table, options.cross_play_png));
      absl::StrAppend(&report, "drew ", options.cross_play_png, "\n");
    }
    return report;
  }
  ASSIGN_OR_RETURN(const Agents agents, options.checkpoints.empty()
                                            ? AgentsFromLearner(options.learner, options.security)
                                            : AgentsFromCheckpoints(options.checkpoints));
  std::unique_ptr<GameExporter> exporter;
  if (!options.export_dir.empty()) {
    ASSIGN_OR_RETURN(exporter, GameExporter::Create(agents.config.game(), options.export_dir,
                                                    options.export_games));
    exporter->Attach(&options.evaluation);
  }
  std::vector<GameRecord> games;
  if (!options.games_json.empty() || !options.action_matrix.empty()) {
    options.evaluation.games = &games;
  }
  ASSIGN_OR_RETURN(const EvaluationResult result,
                   EvaluateGreedy(agents.config.game(), agents.seats, options.evaluation));
  std::string report = EvaluationReport(agents, options.evaluation, result);
  if (!options.action_matrix.empty()) {
    ASSIGN_OR_RETURN(GameShape shape, ShapeOf(agents.config.game()));
    const ActionMatrix matrix = ConditionalActions(games, agents.config.game(), shape.num_actions);
    RETURN_IF_ERROR(DrawActionMatrix(
        matrix,
        absl::StrCat("P(move | the partner's previous move), ", result.games,
                     " games: ", std::filesystem::path(agents.source).filename().string()),
        options.action_matrix));
    absl::StrAppend(&report, "drew the action matrix to ", options.action_matrix, "\n");
  }
  if (!options.games_json.empty()) {
    RETURN_IF_ERROR(WriteGamesJson(options.games_json, std::move(games)));
    absl::StrAppend(&report, "wrote ", result.games, " games to ", options.games_json, "\n");
  }
  if (exporter != nullptr) {
    if (!exporter->status().ok()) {
      return absl::Status(exporter->status().code(),
                          absl::StrCat("export: ", exporter->status().message()));
    }
    absl::StrAppend(&report, "exported ", exporter->exported(), " games to ", options.export_dir,
                    "\n");
  }
  return report;
}

}  // namespace hanabi::learner
