// actor: plays the run's games with the learner's newest weights and streams the episodes
// to the replay server.
#include <atomic>
#include <string>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "actor/actor.h"
#include "common/base/open_files.h"
#include "common/base/uncaught.h"
#include "common/rpc/security_flags.h"
#include "common/rpc/shutdown_signals.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::string, learner, "", "The learner's gRPC address, HOST:PORT (required).");
ABSL_FLAG(std::string, replay, "", "The replay server's address, HOST:PORT (required).");
ABSL_FLAG(int, threads, -1, "Acting threads (default: the run config's actor.threads; 0: cores).");
ABSL_FLAG(int, games_per_thread, -1,
          "Games each thread steps in lockstep (default: actor.games_per_thread, 80).");
ABSL_FLAG(std::string, device, "",
          "Inference device: cpu, cuda or cuda:N (default: actor.device).");
ABSL_FLAG(std::string, actor_index, "lease",
          "This process's place among --num_actors for the Ape-X exploration rates, or 'lease' "
          "to lease a free one of the run's actor.num_actors slots from the learner.");
ABSL_FLAG(int, num_actors, 1,
          "Actor processes in the whole run, with a numeric --actor_index (unused with lease).");
ABSL_FLAG(std::string, actor_id, "", "Name in the learner's status (default: host:pid:time).");

namespace {

int Main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Plays the run's games with the learner's newest weights (epsilon-greedy, Ape-X rates) and "
      "streams whole episodes to the replay server.\n"
      "  actor --learner HOST:PORT --replay HOST:PORT [--threads N] [--games_per_thread K]\n"
      "        [--device cpu|cuda] [--actor_index lease|I --num_actors M] [--secrets DIR]\n"
      "The run config comes from the learner, and so does the exploration slot (a lease on one "
      "of actor.num_actors) unless --actor_index names one. Waits for both services while they "
      "are unreachable; on SIGTERM or SIGINT sends what is queued and exits 0.");
  absl::ParseCommandLine(argc, argv);
  // Every connection takes a descriptor: a crowd of idle ones must not leave none for files.
  hanabi::RaiseOpenFileLimit();
  hanabi::actor::ActorOptions options;
  options.learner_address = absl::GetFlag(FLAGS_learner);
  options.replay_address = absl::GetFlag(FLAGS_replay);
  options.threads = absl::GetFlag(FLAGS_threads);
  options.games_per_thread = absl::GetFlag(FLAGS_games_per_thread);
  options.device = absl::GetFlag(FLAGS_device);
  options.num_actors = absl::GetFlag(FLAGS_num_actors);
  options.actor_id = absl::GetFlag(FLAGS_actor_id);
  const std::string index = absl::GetFlag(FLAGS_actor_index);
  if (index == "lease") {
    options.actor_index = -1;
  } else if (!absl::SimpleAtoi(index, &options.actor_index) || options.actor_index < 0) {
    spdlog::error("--actor_index is '{}'; it must be a number >= 0 or lease", index);
    return 2;
  }
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) {
    spdlog::error("{}", std::string(security.status().message()));
    return 2;
  }
  options.security = *std::move(security);
  if (auto s = options.Validate(); !s.ok()) {
    spdlog::error("{}", std::string(s.message()));
    return 2;
  }
  const std::atomic<bool>& stop = hanabi::StopOnSignals();
  auto config = hanabi::actor::FetchRunConfig(options, stop);
  if (!config.ok()) {
    if (config.status().code() == absl::StatusCode::kCancelled) return 0;
    spdlog::error("{}", std::string(config.status().message()));
    return 2;
  }
  if (auto s = hanabi::actor::RunActor(options, *config, stop); !s.ok()) {
    spdlog::error("{}", std::string(s.message()));
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return hanabi::RunCatchingExceptions("actor", Main, argc, argv);
}
