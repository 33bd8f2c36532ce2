// play: a person plays Hanabi in a browser with a trained agent in every other seat.
#include <atomic>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "common/model/evaluation.h"
#include "common/rpc/host_port.h"
#include "common/rpc/port_file.h"
#include "common/rpc/security_flags.h"
#include "common/rpc/shutdown_signals.h"
#include "learner/checkpoints.h"
#include "play/play_server.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::string, checkpoint, "",
          "The agent: a learner checkpoint file, or a checkpoint directory (its newest). A "
          "reference agent (.pthw) plays after import_reference makes it a checkpoint.");
ABSL_FLAG(std::string, http_address, "127.0.0.1:7290",
          "Where the page is served (HOST:PORT; port 0 picks a free one).");
ABSL_FLAG(std::string, port_file, "", "Write the port actually bound here once serving.");
ABSL_FLAG(std::string, games_dir, "play-games",
          "Where games are saved (hanab.live JSON, the game record, the wire episode) and the "
          "game in progress is kept, to resume it after a restart.");
ABSL_FLAG(int64_t, seed, 0,
          "The first game's deal (the next games deal from the next seeds); 0: a random seed "
          "for each game. The page shows it: evaluate --seed S --games 1 deals the same game.");
ABSL_FLAG(int, seat, 0, "The person's seat, 0 to players - 1 (seat 0 moves first).");
ABSL_FLAG(std::string, name, "You", "The person's name in the moves and saved games.");
ABSL_FLAG(std::string, replay, "",
          "Instead of serving: replay a saved game record (GAME_ID.game.json) with the engine "
          "and print its score; with --checkpoint, also the score of that agent in every seat "
          "on the same deal.");

namespace {

int Fail(const absl::Status& status) {
  const bool usage = absl::IsInvalidArgument(status);
  spdlog::error("{}{}", std::string(status.message()), usage ? " (see --help)" : "");
  return usage ? 2 : 1;
}

// The agent of `checkpoint` in every seat on the deal of `record`, as evaluate --seed plays it.
int ReplayWithAgent(const hanabi::play::PlayRecord& record, const std::string& checkpoint) {
  auto policy = hanabi::learner::ReadCheckpointPolicy(checkpoint);
  if (!policy.ok()) return Fail(policy.status());
  policy->net->eval();
  hanabi::EvaluationOptions options;
  options.num_games = 1;
  options.seed = record.seed;
  auto result = hanabi::EvaluateGreedy(record.game, {policy->net}, options);
  if (!result.ok()) return Fail(result.status());
  std::printf("%s in every seat on the same deal: score %d\n", policy->path.c_str(),
              static_cast<int>(result->mean_score));
  return 0;
}

int Replay(const std::string& path, const std::string& checkpoint) {
  std::ifstream in(path);
  if (!in) return Fail(absl::NotFoundError("cannot read " + path));
  std::stringstream text;
  text << in.rdbuf();
  auto record = hanabi::play::PlayRecord::FromJson(text.str());
  if (!record.ok()) return Fail(record.status());
  auto outcome = hanabi::play::Replay(*record);
  if (!outcome.ok()) return Fail(outcome.status());
  std::printf("%s: seed %u, %zu moves, %s, %d cards on the fireworks, score %d\n", path.c_str(),
              record->seed, record->moves.size(), record->finished ? "finished" : "not finished",
              outcome->fireworks, outcome->score);
  return checkpoint.empty() ? 0 : ReplayWithAgent(*record, checkpoint);
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Serves a page where a person plays Hanabi with a trained agent (every other seat):\n"
      "  play --checkpoint RUN_DIR/checkpoints [--seat 0] [--seed S] [--secrets DIR]\n"
      "  play --replay play-games/GAME_ID.game.json   (replay a saved game: its score)\n"
      "  play --replay FILE --checkpoint CKPT          (and CKPT in every seat on its deal)\n"
      "Open the printed address in a browser (with --secrets: HTTPS, /#token=VIEWER_TOKEN).\n"
      "Every game is saved in --games_dir; a restarted play resumes the game in progress.\n"
      "Stops on SIGTERM or SIGINT.");
  absl::ParseCommandLine(argc, argv);
  if (const std::string replay = absl::GetFlag(FLAGS_replay); !replay.empty()) {
    return Replay(replay, absl::GetFlag(FLAGS_checkpoint));
  }
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) return Fail(security.status());
  const std::string address = absl::GetFlag(FLAGS_http_address);
  if (auto s = security->CheckListen("--http_address", address); !s.ok()) return Fail(s);
  if (absl::GetFlag(FLAGS_checkpoint).empty()) {
    return Fail(absl::InvalidArgumentError("--checkpoint is needed: the agent to play with"));
  }
  const int64_t seed = absl::GetFlag(FLAGS_seed);
  if (seed < 0 || seed > 0xffffffffLL) {
    return Fail(absl::InvalidArgumentError("--seed must be 0 (random) to 4294967295"));
  }
  auto policy = hanabi::learner::ReadCheckpointPolicy(absl::GetFlag(FLAGS_checkpoint));
  if (!policy.ok()) return Fail(policy.status());
  policy->net->eval();

  hanabi::play::PlayServerOptions options;
  options.address = address;
  options.games_dir = absl::GetFlag(FLAGS_games_dir);
  options.game.game = policy->config.game();
  options.game.agent = policy->net;
  options.game.agent_name = absl::StrCat(policy->path, " (update ", policy->updates, ")");
  options.game.human_seat = absl::GetFlag(FLAGS_seat);
  options.game.human_name = absl::GetFlag(FLAGS_name);
  options.game.seed = static_cast<uint32_t>(seed);
  if (security->enabled()) {
    // People play: the viewer token, which the dashboard takes too.
    if (auto s = security->AcceptTokens({hanabi::Role::kViewer}); !s.ok()) return Fail(s);
    options.security.cert_file = security->File("server.pem");
    options.security.key_file = security->File("server.key");
    options.security.authorize = [security = *security](const std::string& authorization) {
      return security.CheckCallerHeader(authorization, {hanabi::Role::kViewer});
    };
  }
  const std::atomic<bool>& stop = hanabi::StopOnSignals();
  auto server = hanabi::play::PlayServer::Create(std::move(options));
  if (!server.ok()) return Fail(server.status());
  if (const std::string path = absl::GetFlag(FLAGS_port_file); !path.empty()) {
    if (auto s = hanabi::WritePortFile(path, (*server)->port()); !s.ok()) return Fail(s);
  }
  const std::string host = hanabi::UrlHost(hanabi::ParseHostPort(address)->host);
  spdlog::info("play with {} at {}://{}:{}/{}", policy->path,
               security->enabled() ? "https" : "http", host, (*server)->port(),
               security->enabled() ? "#token=VIEWER_TOKEN" : "");
  while (!stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  spdlog::info("play: stopping (the game in progress is saved in {})",
               absl::GetFlag(FLAGS_games_dir));
  return 0;
}
