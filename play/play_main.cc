// play: a person plays Hanabi in a browser with a trained agent in every other seat.
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/base/open_files.h"
#include "common/base/uncaught.h"
#include "common/rpc/security_flags.h"
#include "common/rpc/shutdown_signals.h"
#include "play/play_tool.h"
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

int Main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Serves a page where a person plays Hanabi with a trained agent (every other seat):\n"
      "  play --checkpoint RUN_DIR/checkpoints [--seat 0] [--seed S] [--secrets DIR]\n"
      "  play --replay play-games/GAME_ID.game.json   (replay a saved game: its score)\n"
      "  play --replay FILE --checkpoint CKPT          (and CKPT in every seat on its deal)\n"
      "Open the printed address in a browser (with --secrets: HTTPS, /#token=VIEWER_TOKEN).\n"
      "Every game is saved in --games_dir; a restarted play resumes the game in progress.\n"
      "Stops on SIGTERM or SIGINT.");
  absl::ParseCommandLine(argc, argv);
  // Every connection takes a descriptor: a crowd of idle ones must not leave none for files.
  hanabi::RaiseOpenFileLimit();
  absl::Status status;
  if (const std::string replay = absl::GetFlag(FLAGS_replay); !replay.empty()) {
    auto report = hanabi::play::ReplayReport(replay, absl::GetFlag(FLAGS_checkpoint));
    if (report.ok()) std::fputs(report->c_str(), stdout);
    status = report.status();
  } else if (auto security = hanabi::SecurityFromFlags(); !security.ok()) {
    status = security.status();
  } else {
    hanabi::play::PlayToolOptions options;
    options.checkpoint = absl::GetFlag(FLAGS_checkpoint);
    options.address = absl::GetFlag(FLAGS_http_address);
    options.port_file = absl::GetFlag(FLAGS_port_file);
    options.games_dir = absl::GetFlag(FLAGS_games_dir);
    options.seed = absl::GetFlag(FLAGS_seed);
    options.seat = absl::GetFlag(FLAGS_seat);
    options.name = absl::GetFlag(FLAGS_name);
    options.security = *std::move(security);
    status = hanabi::play::RunPlayTool(std::move(options), hanabi::StopOnSignals());
  }
  if (status.ok()) return 0;
  const bool usage = absl::IsInvalidArgument(status);
  spdlog::error("{}{}", std::string(status.message()), usage ? " (see --help)" : "");
  return usage ? 2 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  return hanabi::RunCatchingExceptions("play", Main, argc, argv);
}
