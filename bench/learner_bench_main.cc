// learner_bench: learner updates/s against a real replay_server on loopback, next to the same
// training step on a preloaded batch (the compute ceiling), the share of the training
// thread's time spent waiting for data, and where the CPU goes: per update, the process's CPU
// time and that of each pipeline thread (sampler, unpacker, updater). Ceiling and pipeline
// phases alternate (--rounds; with several --unpacking modes, each round's ceiling is followed
// by one pipeline phase per mode). Prints JSON: each round's figures on stderr as they come,
// the means on stdout, with the pipeline cost's standard error over the rounds.
#include <signal.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hanabi_env.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "learner/learner.h"
#include "learner/training_batch.h"
#include "proto/replay_service.grpc.pb.h"
#include "spdlog/spdlog.h"
#include "tests/child_process.h"
#include "tests/episode_fixtures.h"
#include "tests/process_figures.h"
#include "tests/replay_test_client.h"

ABSL_FLAG(std::string, server, "",
          "replay_server executable (default: ../replay_server/ next to this)");
ABSL_FLAG(int, paper_updates, 4, "Updates measured with the paper's network (0: left out).");
ABSL_FLAG(int, small_updates, 100, "Updates measured with the small CPU profile (0: left out).");
ABSL_FLAG(int, episodes, 1024, "Episodes inserted before training.");
ABSL_FLAG(int, rounds, 2, "Ceiling-then-pipeline rounds per profile.");
ABSL_FLAG(std::vector<std::string>, unpacking, {"auto"},
          "learner.unpacking for the pipeline phases (auto, ahead, in_step); several, "
          "comma-separated, are measured in turn after each round's ceiling.");

namespace {

using hanabi::test_support::ProcessCpuSeconds;

// One ceiling phase and one pipeline phase.
struct Round {
  double ceiling_updates_per_s = 0;
  double ceiling_cpu_ms = 0;  // process CPU per update
  double pipeline_updates_per_s = 0;
  double waiting_fraction = 0;
  hanabi::learner::Learner::Timing timing;
};

std::string RoundJson(const Round& r) {
  const double n = static_cast<double>(std::max<int64_t>(1, r.timing.updates));
  return absl::StrFormat(
      "{\"ceiling_updates_per_s\": %.3f, \"updates_per_s\": %.3f, \"waiting_for_data\": %.3f, "
      "\"cpu_ms_per_update\": {\"ceiling_process\": %.1f, \"process\": %.1f, \"sampler\": %.1f, "
      "\"unpacker\": %.1f, \"updater\": %.1f}, \"unpack_in_step_ms_per_update\": %.2f}",
      r.ceiling_updates_per_s, r.pipeline_updates_per_s, r.waiting_fraction, r.ceiling_cpu_ms,
      1e3 * r.timing.process_cpu_s / n, 1e3 * r.timing.sampler_cpu_s / n,
      1e3 * r.timing.unpacker_cpu_s / n, 1e3 * r.timing.updater_cpu_s / n,
      1e3 * r.timing.unpacking_s / n);
}

// The ceiling: the training step alone, `updates` times on one preloaded batch.
absl::Status MeasureCeiling(const hanabi_sad::RunConfig& config,
                            hanabi_sad::ReplayService::Stub& stub, int updates, Round* round) {
  grpc::ClientContext context;
  hanabi_sad::SampleEpisodesRequest request;
  request.set_batch_size(config.learner().batch_size());
  request.set_max_batches(1);
  auto reader = stub.SampleEpisodes(&context, request);
  hanabi_sad::SampleEpisodesResponse response;
  reader->Read(&response);
  hanabi_sad::SampleEpisodesResponse rest;
  while (reader->Read(&rest)) {
  }
  (void)reader->Finish();
  std::vector<const hanabi_sad::Episode*> episodes;
  std::vector<uint64_t> keys;
  std::vector<double> probabilities;
  for (const auto& s : response.episodes()) {
    episodes.push_back(&s.episode());
    keys.push_back(s.key());
    probabilities.push_back(s.probability());
  }
  auto game_env = *hanabi::CreateEnvironment(config.game(), 1);
  ASSIGN_OR_RETURN(auto batch, hanabi::learner::MakeTrainingBatch(
                                   *game_env, *hanabi::SequenceShapeOf(config), episodes, keys,
                                   probabilities, response.replay_size(), 0.6));
  ASSIGN_OR_RETURN(auto trainer, hanabi::learner::Trainer::Create(config));
  (void)trainer->Step(batch);  // warm-up
  const absl::Time start = absl::Now();
  const double cpu = ProcessCpuSeconds();
  for (int i = 0; i < updates; ++i) {
    if (auto s = trainer->Step(batch); !s.ok()) return s.status();
  }
  round->ceiling_cpu_ms = 1e3 * (ProcessCpuSeconds() - cpu) / updates;
  round->ceiling_updates_per_s = updates / absl::ToDoubleSeconds(absl::Now() - start);
  return absl::OkStatus();
}

// The learner as it runs: sampling from the replay server, unpacking, training, priorities.
absl::Status MeasurePipeline(const hanabi_sad::RunConfig& config, Round* round) {
  ASSIGN_OR_RETURN(auto learner, hanabi::learner::Learner::Create(config));
  std::atomic<bool> stop{false};
  RETURN_IF_ERROR(learner->Run(stop));
  round->timing = learner->timing();
  round->pipeline_updates_per_s = round->timing.updates / round->timing.total_s;
  round->waiting_fraction = round->timing.waiting_for_data_s / round->timing.total_s;
  return absl::OkStatus();
}

// Realistic episodes, about as long as a trained agent's.
std::vector<hanabi_sad::Episode> RecordEpisodes(int episodes) {
  hanabi::HanabiEnvOptions options;
  options.params.players = 2;
  options.params.seed = 1;
  auto env = *hanabi::HanabiEnv::Create(options);
  std::mt19937_64 rng(3);
  std::vector<hanabi_sad::Episode> pool;
  for (int i = 0; i < episodes; ++i) {
    pool.push_back(hanabi::test_support::RecordLongEpisode(env.get(), &rng, "b", i));
  }
  return pool;
}

// Ceiling and pipeline phases alternate, `rounds` times, so a machine whose speed drifts
// during the run does not favour one side.
// One list of rounds per unpacking mode; a round's ceiling is shared by the modes.
absl::StatusOr<std::vector<std::vector<Round>>> Measure(const std::string& server,
                                                        const std::vector<std::string>& profile,
                                                        int updates, int episodes, int rounds,
                                                        const std::vector<std::string>& modes) {
  std::string set = "--set=replay.capacity=4096,replay.min_size_to_sample=256";
  for (const auto& p : profile) absl::StrAppend(&set, ",", p);
  ASSIGN_OR_RETURN(hanabi::test_support::ServiceChild replay,
                   hanabi::test_support::StartService(
                       {server, "--listen=127.0.0.1:0", set},
                       (std::filesystem::temp_directory_path() / "learner_bench").string(),
                       "replay", absl::Seconds(30)));
  const std::string address = replay.address();
  std::vector<std::string> overrides = {"replay.capacity=4096",
                                        "replay.min_size_to_sample=256",
                                        "learner.listen_address=127.0.0.1:0",
                                        "learner.http_address=",
                                        "learner.eval_interval=0",
                                        "learner.replay_address=" + address,
                                        absl::StrCat("learner.max_updates=", updates)};
  overrides.insert(overrides.end(), profile.begin(), profile.end());
  ASSIGN_OR_RETURN(auto config, hanabi::ResolveRunConfig("", overrides));
  auto stub = hanabi_sad::ReplayService::NewStub(grpc::CreateCustomChannel(
      address, grpc::InsecureChannelCredentials(), hanabi::ClientChannelArguments(64 << 20)));
  RETURN_IF_ERROR(hanabi::test_support::InsertAll(*stub, RecordEpisodes(episodes)));

  // Untimed first: the process's first training steps pay LibTorch's and OpenBLAS's start-up
  // (thread pools, first-touch memory), which would count against the first ceiling only.
  Round warm_up;
  RETURN_IF_ERROR(MeasureCeiling(config, *stub, std::min(updates, 10), &warm_up));
  std::vector<std::vector<Round>> result(modes.size(), std::vector<Round>(rounds));
  for (int r = 0; r < rounds; ++r) {
    Round ceiling;
    RETURN_IF_ERROR(MeasureCeiling(config, *stub, updates, &ceiling));
    for (size_t m = 0; m < modes.size(); ++m) {
      Round& round = result[m][r];
      round = ceiling;
      hanabi_sad::RunConfig with_mode = config;
      with_mode.mutable_learner()->set_unpacking(modes[m]);
      RETURN_IF_ERROR(hanabi::ValidateRunConfig(with_mode));
      RETURN_IF_ERROR(MeasurePipeline(with_mode, &round));
      std::fprintf(stderr, "%s: %s\n", modes[m].c_str(), RoundJson(round).c_str());
    }
  }
  replay.process.Signal(SIGTERM);
  (void)replay.process.Wait(absl::Seconds(30));
  return result;
}

// One profile's rounds in one unpacking mode, averaged, as one JSON entry named `name`.
std::string ProfileJson(const std::string& name, const std::string& mode,
                        const std::vector<Round>& rounds) {
  const double count = static_cast<double>(rounds.size());
  double unpack_wall = 0;
  double ceiling = 0, pipeline = 0, waiting = 0, process = 0, sampler = 0, unpacker = 0,
         updater = 0, ceiling_cpu = 0, n = 0, cost_sum = 0, cost_sq = 0;
  std::string round_list;
  for (const Round& round : rounds) {
    const double cost = 1.0 - round.pipeline_updates_per_s / round.ceiling_updates_per_s;
    cost_sum += cost;
    cost_sq += cost * cost;
    ceiling += round.ceiling_updates_per_s;
    pipeline += round.pipeline_updates_per_s;
    waiting += round.waiting_fraction;
    ceiling_cpu += round.ceiling_cpu_ms;
    process += round.timing.process_cpu_s;
    sampler += round.timing.sampler_cpu_s;
    unpacker += round.timing.unpacker_cpu_s;
    unpack_wall += round.timing.unpacking_s;
    updater += round.timing.updater_cpu_s;
    n += static_cast<double>(round.timing.updates);
    absl::StrAppend(&round_list, round_list.empty() ? "" : ", ", RoundJson(round));
  }
  // The cost's standard error over the rounds: the machine's speed moves between phases.
  const double cost_mean = cost_sum / count;
  const double cost_sem =
      count > 1 ? std::sqrt(std::max(0.0, (cost_sq - count * cost_mean * cost_mean) / (count - 1)) /
                            count)
                : 0.0;
  // The pipeline's threads' CPU as a share of the process's: on a machine with no idle core
  // this is about what they take from the training step.
  return absl::StrFormat(
      "  \"%s\": {\"unpacking\": \"%s\", \"updates_per_s\": %.3f, "
      "\"ceiling_updates_per_s\": %.3f, \"pipeline_cost\": %.3f, \"pipeline_cost_sem\": %.3f, "
      "\"waiting_for_data\": %.3f, "
      "\"cpu_ms_per_update\": {\"ceiling_process\": %.1f, \"process\": %.1f, "
      "\"sampler\": %.1f, \"unpacker\": %.1f, \"updater\": %.1f}, "
      "\"unpack_in_step_ms_per_update\": %.2f, \"pipeline_threads_cpu_share\": %.3f, "
      "\"rounds\": [%s]}",
      name, mode, pipeline / count, ceiling / count, 1.0 - pipeline / ceiling, cost_sem,
      waiting / count, ceiling_cpu / count, 1e3 * process / n, 1e3 * sampler / n,
      1e3 * unpacker / n, 1e3 * updater / n, 1e3 * unpack_wall / n,
      (sampler + unpacker + updater) / process, round_list);
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Measures learner updates/s against a real replay_server on loopback, the compute ceiling "
      "on a preloaded batch, and the time spent waiting for data. Prints JSON.");
  absl::ParseCommandLine(argc, argv);
  spdlog::set_level(spdlog::level::warn);
  std::string server = absl::GetFlag(FLAGS_server);
  if (server.empty()) {
    server = (std::filesystem::path(argv[0]).parent_path().parent_path() / "replay_server" /
              "replay_server")
                 .string();
  }
  const std::vector<std::pair<std::string, std::vector<std::string>>> profiles = {
      {"paper_network_batch_64", {}},
      {"small_profile_batch_64", {"model.hidden_size=128", "model.lstm_layers=1"}}};
  const int rounds = absl::GetFlag(FLAGS_rounds);
  if (rounds < 1) {
    std::fprintf(stderr, "learner_bench: --rounds must be at least 1\n");
    return 2;
  }
  const std::vector<std::string> modes = absl::GetFlag(FLAGS_unpacking);
  if (modes.empty()) {
    std::fprintf(stderr, "learner_bench: --unpacking needs at least one mode\n");
    return 2;
  }
  std::vector<std::string> entries;
  for (size_t i = 0; i < profiles.size(); ++i) {
    const int updates =
        i == 0 ? absl::GetFlag(FLAGS_paper_updates) : absl::GetFlag(FLAGS_small_updates);
    if (updates <= 0) continue;  // that profile left out
    auto by_mode =
        Measure(server, profiles[i].second, updates, absl::GetFlag(FLAGS_episodes), rounds, modes);
    if (!by_mode.ok()) {
      std::fprintf(stderr, "learner_bench: %s\n", std::string(by_mode.status().message()).c_str());
      return 1;
    }
    for (size_t m = 0; m < modes.size(); ++m) {
      entries.push_back(ProfileJson(
          modes.size() == 1 ? profiles[i].first : absl::StrCat(profiles[i].first, "/", modes[m]),
          modes[m], (*by_mode)[m]));
    }
  }
  std::printf("{\n%s\n", absl::StrJoin(entries, ",\n").c_str());
  std::printf("}\n");
  return 0;
}
