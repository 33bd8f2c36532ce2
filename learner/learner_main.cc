// learner: trains the run's agents from the replay server and serves their weights.
#include <atomic>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "common/base/uncaught.h"
#include "common/rpc/port_file.h"
#include "common/base/open_files.h"
#include "common/rpc/security_flags.h"
#include "common/rpc/shutdown_signals.h"
#include "common/wire/run_config.h"
#include "learner/learner.h"
#include "spdlog/spdlog.h"

ABSL_FLAG(std::string, config, "", "Run config file (text format, proto/run_config.proto).");
ABSL_FLAG(std::vector<std::string>, set, {},
          "Comma-separated field=value overrides of the config, e.g. "
          "--set=learner.batch_size=32,learner.device=cuda; repeated --set flags add up.");
ABSL_FLAG(std::string, port_file, "",
          "Write the port actually bound here once serving (for listen addresses with port 0).");
ABSL_FLAG(std::string, http_port_file, "",
          "Write the HTTP status port actually bound here (for http_address with port 0).");

namespace {

int Main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Trains IQL / VDN / SAD / SAD+aux from the replay server's prioritized batches and serves "
      "the weights to actors (LearnerService).\n  learner --config FILE [--set field=value,...] "
      "[--secrets DIR | --insecure]\n"
      "Off loopback it needs --secrets (TLS and tokens) or --insecure.\n"
      "Serves GET /status (JSON) and GET /metrics (Prometheus) on learner.http_address, writes\n"
      "metrics.jsonl and TensorBoard event files to learner.run_dir, checkpoints to\n"
      "learner.checkpoint_dir (and resumes from them). Waits for the replay server while it is\n"
      "unreachable; stops cleanly (final checkpoint) on SIGTERM or SIGINT.");
  absl::ParseCommandLine(argc, argv);
  // Every connection takes a descriptor: a crowd of idle ones must not leave none for files.
  hanabi::RaiseOpenFileLimit();
  // Every --set adds up (absl would keep only the last): read from argv itself.
  auto config = hanabi::ResolveRunConfig(absl::GetFlag(FLAGS_config),
                                         hanabi::ConfigOverridesFromArgs(argc, argv));
  if (!config.ok()) {
    spdlog::error("{}", std::string(config.status().message()));
    return 2;
  }
  auto security = hanabi::SecurityFromFlags();
  if (!security.ok()) {
    spdlog::error("{}", std::string(security.status().message()));
    return 2;
  }
  const std::atomic<bool>& stop = hanabi::StopOnSignals();
  auto learner = hanabi::learner::Learner::Create(*config, *std::move(security));
  if (!learner.ok()) {
    spdlog::error("cannot start: {}", std::string(learner.status().message()));
    return 1;
  }
  if (const std::string path = absl::GetFlag(FLAGS_port_file); !path.empty()) {
    if (auto s = hanabi::WritePortFile(path, (*learner)->port()); !s.ok()) {
      spdlog::error("{}", std::string(s.message()));
      return 1;
    }
  }
  if (const std::string path = absl::GetFlag(FLAGS_http_port_file); !path.empty()) {
    if (auto s = hanabi::WritePortFile(path, (*learner)->http_port()); !s.ok()) {
      spdlog::error("{}", std::string(s.message()));
      return 1;
    }
  }
  const absl::Status s = (*learner)->Run(stop);
  if (!s.ok()) {
    spdlog::error("{}", std::string(s.message()));
    return 1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  return hanabi::RunCatchingExceptions("learner", Main, argc, argv);
}
