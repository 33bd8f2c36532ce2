#include "play/play_tool.h"

#include <chrono>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/base/status_macros.h"
#include "common/model/evaluation.h"
#include "common/rpc/host_port.h"
#include "common/rpc/port_file.h"
#include "learner/checkpoints.h"
#include "play/play_server.h"
#include "spdlog/spdlog.h"

namespace hanabi::play {

absl::Status PlayToolOptions::Validate() const {
  if (checkpoint.empty()) {
    return absl::InvalidArgumentError("--checkpoint is needed: the agent to play with");
  }
  if (seed < 0 || seed > 0xffffffffLL) {
    return absl::InvalidArgumentError("--seed must be 0 (random) to 4294967295");
  }
  RETURN_IF_ERROR(ParseHostPort(address).status());
  return security.CheckListen("--http_address", address);
}

absl::Status RunPlayTool(PlayToolOptions options, const std::atomic<bool>& stop) {
  RETURN_IF_ERROR(options.Validate());
  ASSIGN_OR_RETURN(learner::CheckpointPolicy policy,
                   learner::ReadCheckpointPolicy(options.checkpoint));
  policy.net->eval();
  PlayServerOptions server_options;
  server_options.address = options.address;
  server_options.games_dir = options.games_dir;
  server_options.game.game = policy.config.game();
  server_options.game.agent = policy.net;
  server_options.game.agent_name = absl::StrCat(policy.path, " (update ", policy.updates, ")");
  server_options.game.human_seat = options.seat;
  server_options.game.human_name = options.name;
  server_options.game.seed = static_cast<uint32_t>(options.seed);
  const bool tls = options.security.enabled();
  if (tls) {
    // People play: the viewer token, which the dashboard takes too.
    RETURN_IF_ERROR(options.security.AcceptTokens({Role::kViewer}));
    server_options.security.cert_file = options.security.File("server.pem");
    server_options.security.key_file = options.security.File("server.key");
    server_options.security.authorize = [security =
                                             options.security](const std::string& authorization) {
      return security.CheckCallerHeader(authorization, {Role::kViewer});
    };
  }
  ASSIGN_OR_RETURN(std::unique_ptr<PlayServer> server,
                   PlayServer::Create(std::move(server_options)));
  if (!options.port_file.empty()) RETURN_IF_ERROR(WritePortFile(options.port_file, server->port()));
  spdlog::info("play with {} at {}://{}:{}/{}", policy.path, tls ? "https" : "http",
               UrlHost(ParseHostPort(options.address)->host), server->port(),
               tls ? "#token=VIEWER_TOKEN" : "");
  // The signal handler only sets `stop`; a tenth of a second is soon enough to notice it.
  while (!stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  spdlog::info("play: stopping (the game in progress is kept in {})", options.games_dir);
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReplayReport(const std::string& path, const std::string& checkpoint) {
  ASSIGN_OR_RETURN(PlayRecord record, PlayRecord::Read(path));
  ASSIGN_OR_RETURN(ReplayOutcome outcome, Replay(record));
  std::string report = absl::StrFormat(
      "%s: seed %u, %d moves, %s, %d cards on the fireworks, score %d\n", path, record.seed,
      record.moves.size(), record.finished ? "finished" : "not finished", outcome.fireworks,
      outcome.score);
  if (checkpoint.empty()) return report;
  // The agent in every seat on the same deal, as evaluate --seed plays it.
  ASSIGN_OR_RETURN(learner::CheckpointPolicy policy, learner::ReadCheckpointPolicy(checkpoint));
  policy.net->eval();
  EvaluationOptions evaluation;
  evaluation.num_games = 1;
  evaluation.seed = record.seed;
  ASSIGN_OR_RETURN(EvaluationResult result, EvaluateGreedy(record.game, {policy.net}, evaluation));
  absl::StrAppendFormat(&report, "%s in every seat on the same deal: score %d\n", policy.path,
                        static_cast<int>(result.mean_score));
  return report;
}

}  // namespace hanabi::play
