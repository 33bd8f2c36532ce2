// actor_swarm: what N actors cost the learner and the replay server. A real replay_server and
// a real learner (child processes, training on this machine) and N simulated actors in this
// process (tests/simulated_actor.h), each with its own two connections and every call a real
// actor makes: the run config from both services, its own lease (registered, renewed every
// lease_s / 4), its weights polled every actor.weights_poll_s (the learner publishes every
// learner.publish_interval updates), the replay's stats every actor.log_interval_s and its own
// episode stream (EpisodeSender) of recorded episodes of the config's game at --episodes_per_s. First the learner trains alone for
// --seconds (the N = 0 baseline, on a replay filled to min_size_to_sample), then with the
// swarm for --seconds. Prints one JSON object:
//   actors, seconds, episodes_per_s_per_actor, inserts_per_s, ack_p50_ms, ack_p99_ms
//   (request written to its acknowledgement), weights_pulls, weights_bytes_per_s,
//   weights_bytes_per_pull (one version's size on the wire), weights_bytes_per_version (all the
//   actors' pulls of one version), weights_versions, learner_updates_per_s,
//   learner_updates_per_s_alone, replay_rss_mb / learner_rss_mb (before the swarm, with it),
//   replay_kb_per_connection / learner_kb_per_connection, lease_calls (grants and renewals),
//   swarm_cpu_s (this process's CPU: it shares the machine), errors (every failed call) and
//   errors_by_kind (lease: registrations and renewals; weights: pulls; send: episodes the
//   sender would not take; rejected: episodes the replay refused; broken_streams).
//
// The replay's rate limiter is off by default (replay.samples_per_insert=0): the swarm measures
// what the system carries, and the N = 0 baseline needs sampling without inserts. --set turns
// it, or anything else, back on.
//
//   actor_swarm --actors N --seconds S [--config FILE] [--set k=v,...] [--episodes_per_s R]
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "tests/simulated_actor.h"
#include "common/base/open_files.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hanabi_env.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "proto/learner_service.grpc.pb.h"
#include "spdlog/spdlog.h"
#include "tests/child_process.h"
#include "tests/episode_fixtures.h"
#include "tests/poll_until.h"
#include "tests/process_figures.h"
#include "tests/replay_test_client.h"

ABSL_FLAG(int, actors, 16, "Simulated actors (0: the learner alone).");
ABSL_FLAG(double, seconds, 30, "Seconds of each phase (the learner alone, then with the swarm).");
ABSL_FLAG(std::string, config, "deploy/configs/sad_2p_cpu.textproto",
          "Run config (text format) of the learner and the replay server.");
ABSL_FLAG(std::vector<std::string>, set, {},
          "Overrides of the config, k=v, comma-separated; repeated flags add up (read with "
          "hanabi::ConfigOverridesFromArgs).");
ABSL_FLAG(double, episodes_per_s, 1, "Episodes each simulated actor sends per second.");
ABSL_FLAG(std::string, bin_dir, "",
          "The build directory holding replay_server/ and learner/ (default: ../ of this).");

namespace {

using hanabi::test_support::ServiceChild;
using hanabi::test_support::StartService;

using hanabi::test_support::ProcessCpuSeconds;

// Resident memory of process `pid` in MB, 0 when unreadable.
double RssMb(pid_t pid) {
  return std::max<double>(0, static_cast<double>(hanabi::test_support::ResidentBytes(pid))) /
         (1 << 20);
}

// A channel of its own: gRPC shares one connection between channels of equal arguments, and
// each simulated actor must cost what a separate actor process costs.
std::shared_ptr<grpc::Channel> OwnChannel(const std::string& address, int max_bytes, int id) {
  grpc::ChannelArguments args = hanabi::ClientChannelArguments(max_bytes);
  args.SetInt("hanabi.swarm_actor", id);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

using hanabi::test_support::SimulatedActor;
using hanabi::test_support::SimulatedActorOptions;
using Counters = hanabi::test_support::SimulatedActorCounters;

absl::StatusOr<hanabi_sad::LearnerStatus> LearnerStatus(hanabi_sad::LearnerService::Stub& stub) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  hanabi_sad::GetStatusResponse response;
  if (grpc::Status s = stub.GetStatus(&context, {}, &response); !s.ok()) {
    return absl::UnavailableError(absl::StrCat("learner GetStatus: ", s.error_message()));
  }
  return response.status();
}

// Episodes of the config's game to replay: long ones (about as long as a trained agent's) for
// Hanabi, random play otherwise.
std::vector<hanabi_sad::Episode> RecordEpisodes(const hanabi_sad::RunConfig& config, int count) {
  auto env = *hanabi::CreateEnvironment(config.game(), 1);
  std::mt19937_64 rng(7);
  std::vector<hanabi_sad::Episode> out;
  auto* hanabi_env = dynamic_cast<hanabi::HanabiEnv*>(env.get());
  for (int i = 0; i < count; ++i) {
    out.push_back(hanabi_env != nullptr
                      ? hanabi::test_support::RecordLongEpisode(hanabi_env, &rng, "fill", i)
                      : hanabi::test_support::RecordRandomEpisode(env.get(), &rng, "fill", i));
  }
  return out;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

// The replay server and the learner as children, on free ports of 127.0.0.1.
struct Services {
  std::optional<ServiceChild> replay, learner;
};

// Starts the replay server, fills it to where sampling starts (so that the learner trains
// alone first), then starts the learner.
absl::StatusOr<Services> StartServices(const std::string& bin_dir, const std::string& dir,
                                       const hanabi_sad::RunConfig& config, const std::string& set,
                                       const std::vector<hanabi_sad::Episode>& episodes) {
  Services s;
  const std::string config_flag = "--config=" + absl::GetFlag(FLAGS_config);
  ASSIGN_OR_RETURN(ServiceChild replay, StartService({bin_dir + "/replay_server/replay_server",
                                                      config_flag, set, "--listen=127.0.0.1:0"},
                                                     dir, "replay", absl::Seconds(60)));
  s.replay.emplace(std::move(replay));
  std::vector<hanabi_sad::Episode> fill;
  for (int i = 0; i < config.replay().min_size_to_sample(); ++i) {
    fill.push_back(episodes[i % episodes.size()]);
    fill.back().set_sequence(i);
  }
  auto stub = hanabi_sad::ReplayService::NewStub(
      OwnChannel(s.replay->address(), config.replay().max_message_bytes(), -1));
  RETURN_IF_ERROR(hanabi::test_support::InsertAll(*stub, fill));
  ASSIGN_OR_RETURN(ServiceChild learner,
                   StartService({bin_dir + "/learner/learner", config_flag, set,
                                 "--set=learner.listen_address=127.0.0.1:0",
                                 "--set=learner.replay_address=" + s.replay->address()},
                                dir, "learner", absl::Seconds(120)));
  s.learner.emplace(std::move(learner));
  return s;
}

// The learner's updates/s alone over `seconds`, once it trains.
absl::StatusOr<double> LearnerAlone(hanabi_sad::LearnerService::Stub& stub, double seconds) {
  int64_t updates = 0;
  absl::Status failure;
  const bool trains = hanabi::test_support::PollUntil(
      absl::Minutes(5),
      [&] {
        auto s = LearnerStatus(stub);
        if (!s.ok()) failure = s.status();
        updates = s.ok() ? s->updates() : 0;
        return !s.ok() || updates > 0;
      },
      absl::Milliseconds(500));
  RETURN_IF_ERROR(failure);
  if (!trains) return absl::DeadlineExceededError("the learner does not train");
  const absl::Time start = absl::Now();
  absl::SleepFor(absl::Seconds(seconds));
  ASSIGN_OR_RETURN(auto alone, LearnerStatus(stub));
  return (alone.updates() - updates) / absl::ToDoubleSeconds(absl::Now() - start);
}

// What the swarm's measured phase saw.
struct SwarmFigures {
  int actors = 0;
  double elapsed = 0, rate = 0, alone_rate = 0, swarm_cpu = 0;
  int64_t acked = 0, weights_bytes = 0, pulls = 0, versions = 0, updates = 0;
  double replay_rss_before = 0, replay_rss = 0, learner_rss_before = 0, learner_rss = 0;
  std::vector<double> latencies;
  int64_t rejected = 0, broken_streams = 0;
};

// The swarm's N actors, every one leased before the measured phase starts; then `seconds`
// measured; then joined.
absl::Status MeasureSwarm(const hanabi_sad::RunConfig& config, const Services& services,
                          const std::vector<hanabi_sad::Episode>& episodes,
                          hanabi_sad::LearnerService::Stub& status_stub, double seconds,
                          Counters& counters, SwarmFigures* f) {
  std::atomic<bool> stop{false};
  std::vector<std::unique_ptr<SimulatedActor>> actors;
  for (int i = 0; i < f->actors; ++i) {
    SimulatedActorOptions options;
    options.id = i;
    options.config = &config;
    options.learner =
        OwnChannel(services.learner->address(), config.replay().max_message_bytes(), i);
    options.replay = OwnChannel(services.replay->address(), config.replay().max_message_bytes(), i);
    options.replay_address = services.replay->address();
    options.episodes = &episodes;
    options.episodes_per_s = f->rate;
    options.counters = &counters;
    actors.push_back(std::make_unique<SimulatedActor>(options));
    actors.back()->Start(stop);
  }
  auto leased = [&] {
    return static_cast<int>(
        std::count_if(actors.begin(), actors.end(), [](const auto& a) { return a->leased(); }));
  };
  auto join = [&] {
    stop = true;
    for (auto& a : actors) a->Join();
  };
  if (!hanabi::test_support::PollUntil(
          absl::Minutes(2), [&] { return leased() == f->actors; }, absl::Milliseconds(200))) {
    join();
    return absl::DeadlineExceededError(
        absl::StrCat(leased(), " of ", f->actors, " actors leased a slot"));
  }
  ASSIGN_OR_RETURN(auto before, LearnerStatus(status_stub));
  for (const auto& a : actors) f->acked -= a->acknowledged();
  const int64_t bytes_before = counters.weights_bytes, pulls_before = counters.weights_pulls;
  const double cpu_before = ProcessCpuSeconds();
  const absl::Time start = absl::Now();
  absl::SleepFor(absl::Seconds(seconds));
  f->elapsed = absl::ToDoubleSeconds(absl::Now() - start);
  ASSIGN_OR_RETURN(auto after, LearnerStatus(status_stub));
  for (const auto& a : actors) f->acked += a->acknowledged();
  f->weights_bytes = counters.weights_bytes - bytes_before;
  f->pulls = counters.weights_pulls - pulls_before;
  f->swarm_cpu = ProcessCpuSeconds() - cpu_before;
  f->replay_rss = RssMb(services.replay->process.pid());
  f->learner_rss = RssMb(services.learner->process.pid());
  f->versions = after.weights_version() - before.weights_version();
  f->updates = after.updates() - before.updates();
  join();
  for (auto& a : actors) {
    f->latencies.insert(f->latencies.end(), a->latencies().begin(), a->latencies().end());
    f->rejected += a->final_stats().rejected;
    f->broken_streams += a->final_stats().reconnects;
  }
  return absl::OkStatus();
}

void PrintSwarm(const hanabi_sad::RunConfig& config, const SwarmFigures& f,
                const Counters& counters) {
  const int64_t errors = counters.lease_errors + counters.weights_errors + counters.send_errors +
                         counters.config_errors + f.rejected + f.broken_streams;
  const int publish = std::max(1, config.learner().publish_interval());
  auto per_connection = [&f](double after_mb, double before_mb) {
    return f.actors == 0 ? 0.0 : 1024 * (after_mb - before_mb) / f.actors;
  };
  const double elapsed = f.elapsed;
  std::printf(
      "{\"actors\": %d, \"seconds\": %.1f, \"episodes_per_s_per_actor\": %.2f, "
      "\"inserts_per_s\": %.1f, \"ack_p50_ms\": %.2f, \"ack_p99_ms\": %.2f, "
      "\"weights_encoding\": \"%s\", \"weights_pulls\": %lld, \"weights_bytes_per_s\": %.0f, "
      "\"weights_bytes_per_pull\": %.0f, \"weights_bytes_per_version\": %.0f, "
      "\"weights_versions\": %lld, "
      "\"learner_updates_per_s\": %.3f, \"learner_updates_per_s_alone\": %.3f, "
      "\"replay_rss_mb\": [%.1f, %.1f], \"learner_rss_mb\": [%.1f, %.1f], "
      "\"replay_kb_per_connection\": %.1f, \"learner_kb_per_connection\": %.1f, "
      "\"lease_calls\": %lld, \"swarm_cpu_s\": %.1f, \"errors_by_kind\": {\"lease\": %lld, "
      "\"weights\": %lld, \"send\": %lld, \"config_and_stats\": %lld, \"rejected\": %lld, "
      "\"broken_streams\": %lld}, \"errors\": %lld}\n",
      f.actors, elapsed, f.rate, f.acked / elapsed, Percentile(f.latencies, 0.5),
      Percentile(f.latencies, 0.99), config.actor().weights_encoding().c_str(),
      static_cast<long long>(f.pulls), f.weights_bytes / elapsed,
      f.pulls > 0 ? static_cast<double>(f.weights_bytes) / f.pulls : 0.0,
      f.versions > 0 ? static_cast<double>(f.weights_bytes) / (f.versions / publish) : 0.0,
      static_cast<long long>(f.versions / publish), f.updates / elapsed, f.alone_rate,
      f.replay_rss_before, f.replay_rss, f.learner_rss_before, f.learner_rss,
      per_connection(f.replay_rss, f.replay_rss_before),
      per_connection(f.learner_rss, f.learner_rss_before),
      static_cast<long long>(counters.lease_calls.load()), f.swarm_cpu,
      static_cast<long long>(counters.lease_errors.load()),
      static_cast<long long>(counters.weights_errors.load()),
      static_cast<long long>(counters.send_errors.load()),
      static_cast<long long>(counters.config_errors.load()), static_cast<long long>(f.rejected),
      static_cast<long long>(f.broken_streams), static_cast<long long>(errors));
}

absl::Status Swarm(const std::string& bin_dir, const std::vector<std::string>& user_overrides) {
  SwarmFigures f;
  f.actors = absl::GetFlag(FLAGS_actors);
  f.rate = absl::GetFlag(FLAGS_episodes_per_s);
  const double seconds = absl::GetFlag(FLAGS_seconds);
  if (f.actors < 0 || !(seconds > 0) || !(f.rate > 0)) {
    return absl::InvalidArgumentError("--actors >= 0, --seconds > 0 and --episodes_per_s > 0");
  }
  const std::string dir =
      (std::filesystem::temp_directory_path() / absl::StrCat("actor_swarm.", getpid())).string();
  std::filesystem::create_directories(dir);
  std::vector<std::string> overrides = {"replay.samples_per_insert=0",
                                        "replay.checkpoint_path=",
                                        "learner.eval_interval=0",
                                        "learner.http_address=",
                                        "learner.checkpoint_dir=",
                                        "learner.run_dir=",
                                        absl::StrCat("actor.num_actors=", std::max(f.actors, 1))};
  overrides.insert(overrides.end(), user_overrides.begin(), user_overrides.end());
  ASSIGN_OR_RETURN(auto config, hanabi::ResolveRunConfig(absl::GetFlag(FLAGS_config), overrides));
  const std::string set = absl::StrCat("--set=", absl::StrJoin(overrides, ","));
  const std::vector<hanabi_sad::Episode> episodes = RecordEpisodes(config, 64);
  ASSIGN_OR_RETURN(Services services, StartServices(bin_dir, dir, config, set, episodes));
  auto status_stub = hanabi_sad::LearnerService::NewStub(
      OwnChannel(services.learner->address(), config.replay().max_message_bytes(), -2));
  ASSIGN_OR_RETURN(f.alone_rate, LearnerAlone(*status_stub, seconds));
  f.replay_rss_before = RssMb(services.replay->process.pid());
  f.learner_rss_before = RssMb(services.learner->process.pid());
  Counters counters;
  RETURN_IF_ERROR(MeasureSwarm(config, services, episodes, *status_stub, seconds, counters, &f));
  services.replay->process.Signal(SIGTERM);
  services.learner->process.Signal(SIGTERM);
  (void)services.learner->process.Wait(absl::Seconds(30));
  (void)services.replay->process.Wait(absl::Seconds(30));
  PrintSwarm(config, f, counters);
  std::filesystem::remove_all(dir);
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Simulates N actors (own connections, leases, weights polling, episode streams) against a "
      "real replay_server and learner on this machine; prints one JSON object.\n"
      "  actor_swarm --actors N --seconds S [--config FILE] [--set k=v,...] "
      "[--episodes_per_s R]");
  const std::vector<std::string> overrides = hanabi::ConfigOverridesFromArgs(argc, argv);
  absl::ParseCommandLine(argc, argv);
  hanabi::RaiseOpenFileLimit();  // two connections an actor, and thousands of actors
  spdlog::set_level(spdlog::level::err);
  std::string bin_dir = absl::GetFlag(FLAGS_bin_dir);
  if (bin_dir.empty()) {
    bin_dir = std::filesystem::path(argv[0]).parent_path().parent_path().string();
    if (bin_dir.empty()) bin_dir = "..";
  }
  if (absl::Status s = Swarm(bin_dir, overrides); !s.ok()) {
    std::fprintf(stderr, "actor_swarm: %s\n", std::string(s.message()).c_str());
    return 1;
  }
  return 0;
}
