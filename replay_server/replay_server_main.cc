// replay_server: the prioritized episode replay of a hanabi-sad run.
#include <atomic>
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/synchronization/mutex.h"
#include "absl/strings/str_cat.h"
#include "common/base/uncaught.h"
#include "common/rpc/port_file.h"
#include "common/base/open_files.h"
#include "common/rpc/security_flags.h"
#include "common/rpc/shutdown_signals.h"
#include "common/wire/episode_digest.h"
#include "common/wire/run_config.h"
#include "replay_server/replay_server.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::string, config, "", "Run config file (text format, proto/run_config.proto).");
ABSL_FLAG(std::vector<std::string>, set, {},
          "Comma-separated field=value overrides of the config, e.g. "
          "--set=replay.capacity=65536,replay.min_size_to_sample=1000; repeated --set flags add "
          "up.");
ABSL_FLAG(std::string, listen, "", "Address to listen on (overrides replay.listen_address).");
ABSL_FLAG(std::string, port_file, "",
          "Write the port actually bound here once serving (for listen addresses with port 0).");
ABSL_FLAG(bool, list_episodes, false,
          "Print what a starting server would hold (the checkpoint with the write-ahead log over "
          "it), one line per episode: key, actor_id, incarnation (hex), sequence, priority and "
          "the digest of the episode's content (hex, as actor.acknowledged_log writes it); then "
          "exit without serving. For audits: it opens the store read-only (a torn tail is left "
          "for the server to cut) and refuses a store a running server holds.");

namespace {

int ListEpisodes(const hanabi_sad::RunConfig& config) {
  using hanabi::replay::ReplayServer;
  // The listing is stdout's; the log goes to stderr.
  spdlog::set_default_logger(spdlog::stderr_color_mt("replay_server"));
  hanabi::replay::ReplayBuffer buffer(ReplayServer::BufferOptions(config));
  // Read-only: a torn tail is left as it is, and a server holding the store refuses the audit.
  if (absl::Status s = ReplayServer::List(config, &buffer); !s.ok()) {
    spdlog::error("{}", std::string(s.message()));
    return 1;
  }
  hanabi_sad::Episode expanded;
  buffer.ForEachEpisode([&](uint64_t key, double priority, const hanabi::replay::StoredEpisode& e) {
    e.Expand(&expanded);
    std::printf("%llu %s %llx %llu %.9g %s\n", static_cast<unsigned long long>(key),
                e.rest.actor_id().c_str(), static_cast<unsigned long long>(e.rest.incarnation()),
                static_cast<unsigned long long>(e.rest.sequence()), priority,
                hanabi::EpisodeDigestHex(expanded).c_str());
  });
  return std::fflush(stdout) == 0 ? 0 : 1;
}

}  // namespace

namespace {

int Main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Serves the prioritized replay of whole episodes over gRPC (ReplayService): actors insert, "
      "the learner samples and updates priorities.\n  replay_server --config FILE [--set "
      "field=value,...] [--listen HOST:PORT] [--secrets DIR | --insecure]\nOff loopback it needs "
      "--secrets (TLS and tokens) or --insecure. --list_episodes prints what the checkpoint and "
      "write-ahead log hold instead of serving. Stops cleanly, with a final checkpoint, on "
      "SIGTERM "
      "or SIGINT.");
  absl::ParseCommandLine(argc, argv);
  // Lock-order tracking on every lock of every request (Debian's Abseil keeps it on): a few
  // percent of the insert path, for cycles the thread-safety analysis and the tests look for.
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  // Every connection takes a descriptor: a crowd of idle ones must not leave none for files.
  hanabi::RaiseOpenFileLimit();
  // Every --set adds up (absl would keep only the last): read from argv itself.
  std::vector<std::string> overrides = hanabi::ConfigOverridesFromArgs(argc, argv);
  if (!absl::GetFlag(FLAGS_listen).empty()) {
    overrides.push_back(absl::StrCat("replay.listen_address=", absl::GetFlag(FLAGS_listen)));
  }
  auto config = hanabi::ResolveRunConfig(absl::GetFlag(FLAGS_config), overrides);
  if (!config.ok()) {
    spdlog::error("{}", std::string(config.status().message()));
    return 2;
  }
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) {
    spdlog::error("{}", std::string(security.status().message()));
    return 2;
  }
  if (absl::GetFlag(FLAGS_list_episodes)) return ListEpisodes(*config);
  const std::atomic<bool>& stop = hanabi::StopOnSignals();
  auto server = hanabi::replay::ReplayServer::Create(*config, *std::move(security));
  if (!server.ok()) {
    spdlog::error("cannot start: {}", std::string(server.status().message()));
    return 1;
  }
  if (const std::string path = absl::GetFlag(FLAGS_port_file); !path.empty()) {
    if (auto s = hanabi::WritePortFile(path, (*server)->port()); !s.ok()) {
      spdlog::error("{}", std::string(s.message()));
      return 1;
    }
  }
  // A broken store (the write-ahead log's fsync failed) acknowledges nothing more: the server
  // stops with an error, so that its supervisor restarts it and the restart reads back what is
  // on disk (everything acknowledged was fsynced before its acknowledgement).
  absl::Status failure;
  while (!stop && (failure = (*server)->failure()).ok()) absl::SleepFor(absl::Milliseconds(100));
  if (!failure.ok()) {
    spdlog::error("stopping: the store failed: {}", std::string(failure.message()));
    (void)(*server)->Shutdown();
    return 1;
  }
  spdlog::info("signal received");
  const absl::Status s = (*server)->Shutdown();
  if (!s.ok()) {
    spdlog::error("shutdown: {}", std::string(s.message()));
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return hanabi::RunCatchingExceptions("replay_server", Main, argc, argv);
}
