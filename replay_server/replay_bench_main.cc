// replay_bench: drives a real replay_server over loopback and prints its figures as JSON.
//
// It starts the replay_server executable on 127.0.0.1 (a free port), inserts realistic
// 2-player Hanabi episodes (a policy that plays known-playable cards, hints and discards, so
// games run about as long as a trained agent's) from 1 and from 8 streams, fills the buffer to
// its capacity to measure resident memory per stored episode, then samples batches over one
// stream and times single-batch round trips.
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "common/episode_recorder.h"
#include "common/hanabi_env.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/child_process.h"

ABSL_FLAG(std::string, server, "", "replay_server executable (default: next to replay_bench)");
ABSL_FLAG(int64_t, capacity, 1 << 17, "Replay capacity; the buffer is filled to it for memory.");
ABSL_FLAG(int, rate_episodes, 20000, "Episodes per insert-rate measurement.");
ABSL_FLAG(int, batch_size, 64, "Episodes per sampled batch.");
ABSL_FLAG(int, sample_batches, 400, "Batches read for the sampling rate.");
ABSL_FLAG(int, latency_batches, 200, "Single-batch round trips timed for the latency.");

namespace {

using hanabi_sad::Episode;

int64_t ResidentBytes(pid_t pid) {
  std::ifstream in(absl::StrCat("/proc/", pid, "/status"));
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      int64_t kb = 0;
      (void)absl::SimpleAtoi(absl::StripAsciiWhitespace(absl::StripSuffix(line.substr(6), "kB")),
                             &kb);
      return kb * 1024;
    }
  }
  return 0;
}

// Inserts `count` episodes from the pool over `streams` concurrent streams, pipelined:
// each stream's writer runs ahead of its acknowledgement reader. Returns episodes/s.
double InsertRate(hanabi_sad::ReplayService::Stub* stub, const std::vector<Episode>& pool,
                  int streams, int64_t count, std::atomic<uint64_t>* next_sequence,
                  std::atomic<int64_t>* rejected) {
  constexpr int kPerRequest = 8;
  const absl::Time start = absl::Now();
  std::vector<std::thread> threads;
  for (int t = 0; t < streams; ++t) {
    threads.emplace_back([&, t] {
      grpc::ClientContext context;
      auto stream = stub->InsertEpisodes(&context);
      const int64_t mine = count / streams + (t < count % streams ? 1 : 0);
      const int64_t requests = (mine + kPerRequest - 1) / kPerRequest;
      std::thread reader([&] {
        hanabi_sad::InsertEpisodesResponse response;
        for (int64_t r = 0; r < requests && stream->Read(&response); ++r) {
          for (const auto& result : response.results()) *rejected += result.error_code() != 0;
        }
      });
      int64_t sent = 0;
      for (int64_t r = 0; r < requests; ++r) {
        hanabi_sad::InsertEpisodesRequest request;
        for (int k = 0; k < kPerRequest && sent < mine; ++k, ++sent) {
          const uint64_t seq = (*next_sequence)++;
          Episode* e = request.add_episodes();
          *e = pool[seq % pool.size()];
          e->set_sequence(seq);
        }
        if (!stream->Write(request)) break;
      }
      stream->WritesDone();
      reader.join();
      (void)stream->Finish();
    });
  }
  for (auto& t : threads) t.join();
  return count / absl::ToDoubleSeconds(absl::Now() - start);
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Measures a real replay_server over loopback and prints JSON: insert episodes/s from 1 and "
      "8 streams, sampled batches/s and single-batch latency, resident bytes per stored episode.");
  absl::ParseCommandLine(argc, argv);
  std::string server_path = absl::GetFlag(FLAGS_server);
  if (server_path.empty()) {
    server_path = (std::filesystem::path(argv[0]).parent_path() / "replay_server").string();
  }
  const int64_t capacity = absl::GetFlag(FLAGS_capacity);
  const std::string dir = (std::filesystem::temp_directory_path() / "replay_bench").string();
  std::filesystem::create_directories(dir);
  const std::string port_file = dir + "/port";
  std::filesystem::remove(port_file);
  auto child = hanabi::testing::ChildProcess::Start(
      {server_path, "--listen=127.0.0.1:0", "--port_file=" + port_file,
       absl::StrCat("--set=replay.capacity=", capacity,
                    ",replay.min_size_to_sample=1,replay.stats_log_interval_s=3600")},
      dir + "/replay_server.log");
  if (!child.ok()) {
    std::fprintf(stderr, "replay_bench: %s\n", std::string(child.status().message()).c_str());
    return 1;
  }
  auto port = hanabi::testing::WaitForPort(port_file, absl::Seconds(30));
  if (!port.ok()) {
    std::fprintf(stderr, "replay_bench: the server did not start (%s)\n", dir.c_str());
    return 1;
  }
  const std::string address = absl::StrCat("127.0.0.1:", *port);
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  auto stub = hanabi_sad::ReplayService::NewStub(
      grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
  const pid_t server_pid = child->pid();

  hanabi::HanabiEnvOptions options;
  options.params.players = 2;
  options.params.seed = 1;
  auto env = *hanabi::HanabiEnv::Create(options);
  std::mt19937_64 rng(7);
  std::vector<Episode> pool;
  double steps = 0, bytes = 0;
  for (int i = 0; i < 512; ++i) {
    pool.push_back(hanabi::RecordLongEpisode(env.get(), &rng, "bench", i));
    steps += pool.back().num_steps();
    bytes += static_cast<double>(pool.back().ByteSizeLong());
  }
  const int64_t base_rss = ResidentBytes(server_pid);
  std::atomic<uint64_t> sequence{0};
  std::atomic<int64_t> rejected{0};
  const int rate_episodes = absl::GetFlag(FLAGS_rate_episodes);
  const double insert_1 = InsertRate(stub.get(), pool, 1, rate_episodes, &sequence, &rejected);
  const double insert_8 = InsertRate(stub.get(), pool, 8, rate_episodes, &sequence, &rejected);
  const int64_t remaining = capacity - static_cast<int64_t>(sequence.load());
  if (remaining > 0) InsertRate(stub.get(), pool, 8, remaining, &sequence, &rejected);
  hanabi_sad::GetStatsResponse stats;
  {
    grpc::ClientContext context;
    (void)stub->GetStats(&context, {}, &stats);
  }
  const int64_t full_rss = ResidentBytes(server_pid);

  const int batch = absl::GetFlag(FLAGS_batch_size);
  double batches_per_s = 0;
  {
    grpc::ClientContext context;
    hanabi_sad::SampleEpisodesRequest request;
    request.set_batch_size(batch);
    request.set_max_batches(absl::GetFlag(FLAGS_sample_batches));
    const absl::Time start = absl::Now();
    auto reader = stub->SampleEpisodes(&context, request);
    hanabi_sad::SampleEpisodesResponse response;
    int n = 0;
    while (reader->Read(&response)) ++n;
    (void)reader->Finish();
    batches_per_s = n / absl::ToDoubleSeconds(absl::Now() - start);
  }
  std::vector<double> latency_ms;
  for (int i = 0; i < absl::GetFlag(FLAGS_latency_batches); ++i) {
    grpc::ClientContext context;
    hanabi_sad::SampleEpisodesRequest request;
    request.set_batch_size(batch);
    request.set_max_batches(1);
    const absl::Time start = absl::Now();
    auto reader = stub->SampleEpisodes(&context, request);
    hanabi_sad::SampleEpisodesResponse response;
    while (reader->Read(&response)) {
    }
    (void)reader->Finish();
    latency_ms.push_back(absl::ToDoubleMilliseconds(absl::Now() - start));
  }
  std::sort(latency_ms.begin(), latency_ms.end());
  child->Signal(SIGTERM);
  const auto code = child->Wait(absl::Seconds(60));

  const int64_t size = stats.stats().size();
  std::printf(
      "{\n  \"episode_mean_steps\": %.1f,\n  \"episode_mean_wire_bytes\": %.0f,\n"
      "  \"insert_episodes_per_s_1_stream\": %.0f,\n  \"insert_episodes_per_s_8_streams\": %.0f,\n"
      "  \"sample_batches_per_s\": %.1f,\n  \"sample_batch_size\": %d,\n"
      "  \"sample_latency_ms_p50\": %.2f,\n  \"sample_latency_ms_p99\": %.2f,\n"
      "  \"stored_episodes\": %lld,\n  \"resident_bytes_per_stored_episode\": %.0f,\n"
      "  \"rejected_inserts\": %lld,\n  \"server_exit_code\": %d\n}\n",
      steps / pool.size(), bytes / pool.size(), insert_1, insert_8, batches_per_s, batch,
      latency_ms[latency_ms.size() / 2], latency_ms[latency_ms.size() * 99 / 100],
      static_cast<long long>(size),
      size > 0 ? static_cast<double>(full_rss - base_rss) / size : 0.0,
      static_cast<long long>(rejected.load()), code.ok() ? *code : -1);
  return 0;
}
