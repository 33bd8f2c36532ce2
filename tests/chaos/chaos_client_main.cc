// chaos_client: the hostile clients of tests/deploy/chaos_test.sh, one fault per run, each
// ending with one line of JSON on stdout saying what it did and what the service answered.
//
//   chaos_client --poison --replay ADDR --config FILE [--set k=v,...]
//       two episodes of the run's game that no policy of it plays: a finite reward of 1e30,
//       and an initial priority of 1e300; {"sent": 2, "refused": N, "stored": M}
//   chaos_client --idle_streams N --replay ADDR --seconds S
//       N insert streams (N/4 connections) opened and left idle for S seconds
//   chaos_client --http_crowd PORT --slow N --idle M --seconds S
//       N clients sending a request head a byte every 300 ms and M idle connections to
//       127.0.0.1:PORT for S seconds
//
// A test tool (it links the test support library); never part of a deployment.
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/base/open_files.h"
#include "common/rpc/grpc_support.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/episode_fixtures.h"
#include "tests/http_clients.h"

ABSL_FLAG(bool, poison, false, "Send the two poison episodes to --replay.");
ABSL_FLAG(int, idle_streams, 0, "Open this many idle insert streams to --replay.");
ABSL_FLAG(int, http_crowd, 0, "The HTTP port to crowd (127.0.0.1).");
ABSL_FLAG(std::string, replay, "", "The replay server's address (host:port).");
ABSL_FLAG(std::string, config, "", "The run's config (for the poison episodes' game).");
ABSL_FLAG(std::vector<std::string>, set, {}, "Overrides of --config, as the services take.");
ABSL_FLAG(int, slow, 16, "Slow-header HTTP clients of --http_crowd.");
ABSL_FLAG(int, idle, 1000, "Idle connections of --http_crowd.");
ABSL_FLAG(double, seconds, 60, "How long the streams or the crowd are held.");

namespace {

std::shared_ptr<grpc::Channel> ChannelTo(const std::string& address, int connection) {
  grpc::ChannelArguments args = hanabi::ClientChannelArguments(64 << 20);
  args.SetInt("hanabi.chaos_connection", connection);  // a connection of its own
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

int Poison() {
  auto config = hanabi::ResolveRunConfig(absl::GetFlag(FLAGS_config),
                                         absl::GetFlag(FLAGS_set));
  if (!config.ok()) {
    std::fprintf(stderr, "chaos_client: %s\n", std::string(config.status().message()).c_str());
    return 2;
  }
  auto env = hanabi::CreateEnvironment(config->game(), 17);
  if (!env.ok()) {
    std::fprintf(stderr, "chaos_client: %s\n", std::string(env.status().message()).c_str());
    return 2;
  }
  std::mt19937_64 rng(absl::ToUnixNanos(absl::Now()));
  const uint64_t incarnation = rng();
  hanabi_sad::InsertEpisodesRequest request;
  hanabi_sad::Episode huge_reward =
      hanabi::test_support::RecordRandomEpisode(env->get(), &rng, "chaos-poison", 0);
  const float reward = 1e30f;
  std::memcpy(huge_reward.mutable_rewards()->mutable_data()->data(), &reward, sizeof(reward));
  huge_reward.set_incarnation(incarnation);
  hanabi_sad::Episode huge_priority =
      hanabi::test_support::RecordRandomEpisode(env->get(), &rng, "chaos-poison", 1);
  huge_priority.set_initial_priority(1e300);
  huge_priority.set_incarnation(incarnation);
  *request.add_episodes() = huge_reward;
  *request.add_episodes() = huge_priority;
  auto stub = hanabi_sad::ReplayService::NewStub(ChannelTo(absl::GetFlag(FLAGS_replay), 0));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  auto stream = stub->InsertEpisodes(&context);
  hanabi_sad::InsertEpisodesResponse response;
  const bool sent = stream->Write(request);
  const bool answered = sent && stream->Read(&response);
  stream->WritesDone();
  const grpc::Status status = stream->Finish();
  int refused = 0, stored = 0;
  for (const auto& r : response.results()) (r.error().empty() ? stored : refused)++;
  std::printf("{\"sent\": 2, \"answered\": %s, \"refused\": %d, \"stored\": %d, \"status\": %d}\n",
              answered ? "true" : "false", refused, stored, static_cast<int>(status.error_code()));
  return stored == 0 ? 0 : 1;
}

int IdleStreams(int n) {
  struct Held {
    std::unique_ptr<hanabi_sad::ReplayService::Stub> stub;
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<hanabi_sad::InsertEpisodesRequest,
                                             hanabi_sad::InsertEpisodesResponse>>
        stream;
  };
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<Held>> held;
  for (int i = 0; i < n; ++i) {
    if (i % 4 == 0) channels.push_back(ChannelTo(absl::GetFlag(FLAGS_replay), i / 4));
    auto h = std::make_unique<Held>();
    h->stub = hanabi_sad::ReplayService::NewStub(channels.back());
    h->stream = h->stub->InsertEpisodes(&h->context);
    held.push_back(std::move(h));
  }
  absl::SleepFor(absl::Seconds(absl::GetFlag(FLAGS_seconds)));
  int ended = 0;
  for (auto& h : held) {
    h->context.TryCancel();
    const grpc::Status s = h->stream->Finish();
    // Streams the server ended on its own (idle, over the quota) are not CANCELLED by us.
    ended += s.error_code() != grpc::StatusCode::CANCELLED;
  }
  std::printf("{\"streams\": %d, \"connections\": %zu, \"ended_by_the_server\": %d}\n", n,
              channels.size(), ended);
  return 0;
}

int HttpCrowd(int port) {
  std::vector<std::unique_ptr<hanabi::test_support::SlowHttpClient>> slow;
  for (int i = 0; i < absl::GetFlag(FLAGS_slow); ++i) {
    slow.push_back(std::make_unique<hanabi::test_support::SlowHttpClient>(port));
  }
  std::vector<int> idle;
  int connected = 0;
  for (int i = 0; i < absl::GetFlag(FLAGS_idle); ++i) {
    idle.push_back(hanabi::test_support::ConnectLoopback(port));
    connected += idle.back() >= 0;
  }
  absl::SleepFor(absl::Seconds(absl::GetFlag(FLAGS_seconds)));
  slow.clear();
  for (int fd : idle) {
    if (fd >= 0) ::close(fd);
  }
  std::printf("{\"slow\": %d, \"idle\": %d, \"idle_connected\": %d}\n", absl::GetFlag(FLAGS_slow),
              absl::GetFlag(FLAGS_idle), connected);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "The hostile clients of tests/deploy/chaos_test.sh: --poison, --idle_streams N or "
      "--http_crowd PORT (see the source's header).");
  absl::ParseCommandLine(argc, argv);
  hanabi::RaiseOpenFileLimit();  // a crowd of a thousand connections
  if (absl::GetFlag(FLAGS_poison)) return Poison();
  if (const int n = absl::GetFlag(FLAGS_idle_streams); n > 0) return IdleStreams(n);
  if (const int port = absl::GetFlag(FLAGS_http_crowd); port > 0) return HttpCrowd(port);
  std::fprintf(stderr, "chaos_client: give --poison, --idle_streams N or --http_crowd PORT\n");
  return 2;
}
