// replay_bench: drives a real replay_server over loopback and prints its figures as JSON.
//
// It starts the replay_server executable on 127.0.0.1 (a free port), inserts realistic
// 2-player Hanabi episodes (a policy that plays the playable card it sees, hints and discards,
// so games run about as long as a trained agent's) through the actor's EpisodeSender from 1 and
// from 8 streams, pipelined and stop-and-wait, directly and through a proxy that delays every
// byte (a network with a round trip), fills the buffer to its capacity to measure resident
// memory per stored episode, then samples batches over one stream and times single-batch round
// trips. Then the same inserts with durability on, against a second server with a store
// (replay.checkpoint_path, the write-ahead log fsynced before every acknowledgement), in rounds
// alternating with the first server, so that the two rates come from the same minutes, and
// from --durable_streams streams (a group commit shares each fsync between them); that server
// is filled to the capacity, stopped (its final checkpoint timed) and started again (its
// restore, validation included, timed).
//
//   replay_bench                                  # every figure (several minutes)
//   replay_bench --episodes_per_request 1 --durable_restart=false   # what each request costs
//   replay_bench --log_restart_gb 2               # a restart over a 2 GB log: peak memory
#include <signal.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "actor/episode_sender.h"
#include "bench/delaying_proxy.h"
#include "common/base/status_macros.h"
#include "common/hanabi/hanabi_env.h"
#include "common/rpc/grpc_security.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"
#include "spdlog/spdlog.h"
#include "tests/child_process.h"
#include "tests/episode_fixtures.h"
#include "tests/process_figures.h"

ABSL_FLAG(std::string, server, "",
          "replay_server executable (default: the build's, replay_server/replay_server beside "
          "bench/)");
ABSL_FLAG(int64_t, capacity, 1 << 17, "Replay capacity; the buffer is filled to it for memory.");
ABSL_FLAG(int, rate_episodes, 20000, "Episodes per insert-rate measurement.");
ABSL_FLAG(int, batch_size, 64, "Episodes per sampled batch.");
ABSL_FLAG(int, sample_batches, 400, "Batches read for the sampling rate.");
ABSL_FLAG(int, latency_batches, 200, "Single-batch round trips timed for the latency.");
ABSL_FLAG(int, window, 8, "The EpisodeSender's requests in flight (the actor's default).");
ABSL_FLAG(int, episodes_per_request, 256,
          "The EpisodeSender's episodes per request at most (the actor's default); a real actor "
          "sends a few, so 1 measures the cost of each request.");
ABSL_FLAG(std::vector<std::string>, durable_streams, std::vector<std::string>({"1", "8", "32"}),
          "Insert streams of the durable runs (each request's log records fsynced before its "
          "acknowledgement, one fsync shared by the streams waiting: a group commit).");
ABSL_FLAG(int, delay_ms, 25, "One-way delay of the proxy for the network figures.");
ABSL_FLAG(int, delayed_episodes, 10000, "Episodes per insert-rate measurement via the proxy.");
ABSL_FLAG(int, durable_rounds, 2,
          "Rounds of the durability comparison (each: 1 stream without a store, then with one).");
ABSL_FLAG(bool, durable_restart, true,
          "Fill the durable server to --capacity and time its final checkpoint and its restart.");
ABSL_FLAG(double, log_restart_gb, 0,
          "Instead of every other figure: insert into a durable server that never checkpoints "
          "until its write-ahead log holds this many GB, SIGKILL it, start it again over the "
          "log, and print its peak resident memory during the restart beside its memory once "
          "restored (the bound: the restored buffer plus 100 MB).");

namespace {

using hanabi::test_support::ServiceChild;
using hanabi_sad::Episode;

// A replay_server child in `dir` with `--set=set` on a free port of 127.0.0.1.
absl::StatusOr<ServiceChild> StartServer(const std::string& binary, const std::string& dir,
                                         const std::string& set) {
  return hanabi::test_support::StartService({binary, "--listen=127.0.0.1:0", "--set=" + set}, dir,
                                            "replay_server", absl::Minutes(30));
}

// SIGTERM, then its exit code (-1 when it did not stop within `timeout`).
int StopServer(ServiceChild& server, absl::Duration timeout) {
  server.process.Signal(SIGTERM);
  const absl::StatusOr<int> code = server.process.Wait(timeout);
  return code.ok() ? *code : -1;
}

std::unique_ptr<hanabi_sad::ReplayService::Stub> StubOf(const std::string& address) {
  return hanabi_sad::ReplayService::NewStub(grpc::CreateCustomChannel(
      address, grpc::InsecureChannelCredentials(), hanabi::ClientChannelArguments(64 << 20)));
}

int64_t StoredEpisodes(const std::string& address) {
  grpc::ClientContext context;
  hanabi_sad::GetStatsResponse stats;
  (void)StubOf(address)->GetStats(&context, {}, &stats);
  return stats.stats().size();
}

// The replay settings of every server: capacity, sampling from the first episode, quiet stats.
std::string BaseSet(int64_t capacity) {
  return absl::StrCat("replay.capacity=", capacity,
                      ",replay.min_size_to_sample=1,replay.stats_log_interval_s=3600");
}

std::string JoinRates(const std::vector<double>& rates) {
  std::string out;
  for (double x : rates) absl::StrAppend(&out, out.empty() ? "" : ", ", static_cast<int64_t>(x));
  return absl::StrCat("[", out, "]");
}

// {"1": rate, "8": rate, ...}'s inside.
std::string ByStreams(const std::vector<std::pair<int, double>>& rates) {
  std::string out;
  for (const auto& [streams, rate] : rates) {
    absl::StrAppend(&out, out.empty() ? "" : ", ", "\"", streams, "\": ", static_cast<int64_t>(rate));
  }
  return out;
}

// Every figure the bench prints.
struct Figures {
  double episode_mean_steps = 0, episode_mean_wire_bytes = 0;
  double insert_1 = 0, insert_1_stop_and_wait = 0, insert_8 = 0;
  double delayed = 0, delayed_stop_and_wait = 0;
  double batches_per_s = 0, latency_p50_ms = 0, latency_p99_ms = 0;
  int64_t stored = 0;
  double resident_bytes_per_episode = 0;
  int server_exit_code = -1;
  std::vector<double> without_store_rates, durable_rates;
  std::vector<std::pair<int, double>> durable_by_streams;  // streams, episodes/s
  std::vector<std::pair<int, double>> memory_by_streams;   // the same without a store
  double checkpoint_s = 0, restart_s = 0;
  int64_t restored = 0;
};

class ReplayBench {
 public:
  ReplayBench(std::string server_path, std::string dir)
      : server_path_(std::move(server_path)),
        dir_(std::move(dir)),
        capacity_(absl::GetFlag(FLAGS_capacity)),
        window_(absl::GetFlag(FLAGS_window)),
        rate_episodes_(absl::GetFlag(FLAGS_rate_episodes)) {}

  // Every phase, in order, against fresh servers; the figures on stdout as JSON.
  absl::Status Run();

 private:
  void MakePool();
  // Inserts `count` episodes of the pool through `streams` EpisodeSenders (the actor's own,
  // with `window` requests in flight) to `address`; episodes/s, from the first Send to the
  // last acknowledgement.
  double InsertRate(const std::string& address, int streams, int window, int64_t count);
  // Inserts from 1 and 8 streams, pipelined and stop-and-wait, directly and through a proxy
  // delaying every byte by --delay_ms; then fills the server to its capacity.
  absl::Status MeasureInserts(const ServiceChild& server);
  void MeasureSampling(const std::string& address);
  // Durability on beside it: a server with a store, the log fsynced before every
  // acknowledgement; rounds of 1 stream without a store, then with one; then its final
  // checkpoint and its restart when full.
  absl::Status MeasureDurability();
  void Print() const;
  // --log_restart_gb: the restart over a long log, with its own JSON.
  absl::Status MeasureLogRestart(double gigabytes);

  const std::string server_path_, dir_;
  const int64_t capacity_;
  const int window_, rate_episodes_;
  std::vector<Episode> pool_;
  std::atomic<uint64_t> sequence_{0};
  std::atomic<uint64_t> channel_id_{0};
  std::atomic<int64_t> rejected_{0};
  Figures figures_;
};

void ReplayBench::MakePool() {
  hanabi::HanabiEnvOptions options;
  options.params.players = 2;
  options.params.seed = 1;
  auto env = *hanabi::HanabiEnv::Create(options);
  std::mt19937_64 rng(7);
  double steps = 0, bytes = 0;
  for (int i = 0; i < 512; ++i) {
    pool_.push_back(hanabi::test_support::RecordLongEpisode(env.get(), &rng, "bench", i));
    steps += pool_.back().num_steps();
    bytes += static_cast<double>(pool_.back().ByteSizeLong());
  }
  figures_.episode_mean_steps = steps / pool_.size();
  figures_.episode_mean_wire_bytes = bytes / pool_.size();
}

double ReplayBench::InsertRate(const std::string& address, int streams, int window, int64_t count) {
  const absl::Time start = absl::Now();
  std::vector<std::thread> threads;
  for (int t = 0; t < streams; ++t) {
    threads.emplace_back([&, t] {
      const int64_t mine = count / streams + (t < count % streams ? 1 : 0);
      hanabi::actor::EpisodeSenderOptions options;
      options.replay_address = address;
      // The actor's channel: its message limit, no TLS (common/rpc/grpc_security.h). A
      // connection of its own, as each actor process has (gRPC shares one between channels of
      // equal arguments, and the server allows a few insert streams a connection).
      grpc::ChannelArguments args = hanabi::ClientChannelArguments(64 << 20);
      args.SetInt("hanabi.bench_stream", static_cast<int>(channel_id_++));
      options.channel =
          grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
      options.queue_episodes = static_cast<int>(std::max<int64_t>(1, mine));
      options.window = window;
      options.max_batch_episodes = absl::GetFlag(FLAGS_episodes_per_request);
      hanabi::actor::EpisodeSender sender(options);
      for (int64_t i = 0; i < mine; ++i) {
        const uint64_t seq = sequence_++;
        Episode e = pool_[seq % pool_.size()];
        e.set_sequence(seq);
        if (!sender.Send(std::move(e))) break;
      }
      (void)sender.Stop(absl::Minutes(10));
      rejected_ += sender.stats().rejected;
    });
  }
  for (auto& t : threads) t.join();
  return count / absl::ToDoubleSeconds(absl::Now() - start);
}

absl::Status ReplayBench::MeasureInserts(const ServiceChild& server) {
  figures_.insert_1 = InsertRate(server.address(), 1, window_, rate_episodes_);
  figures_.insert_1_stop_and_wait = InsertRate(server.address(), 1, 1, rate_episodes_);
  figures_.insert_8 = InsertRate(server.address(), 8, window_, rate_episodes_);
  {
    ASSIGN_OR_RETURN(auto proxy,
                     hanabi::bench::DelayingProxy::Create(
                         server.port, absl::Milliseconds(absl::GetFlag(FLAGS_delay_ms))));
    const std::string via = absl::StrCat("127.0.0.1:", proxy->port());
    const int64_t n = absl::GetFlag(FLAGS_delayed_episodes);
    figures_.delayed = InsertRate(via, 1, window_, n);
    figures_.delayed_stop_and_wait = InsertRate(via, 1, 1, n);
  }
  const int64_t remaining = capacity_ - static_cast<int64_t>(sequence_.load());
  if (remaining > 0) InsertRate(server.address(), 8, window_, remaining);
  return absl::OkStatus();
}

void ReplayBench::MeasureSampling(const std::string& address) {
  auto stub = StubOf(address);
  const int batch = absl::GetFlag(FLAGS_batch_size);
  auto sample = [&](int max_batches) {
    grpc::ClientContext context;
    hanabi_sad::SampleEpisodesRequest request;
    request.set_batch_size(batch);
    request.set_max_batches(max_batches);
    auto reader = stub->SampleEpisodes(&context, request);
    hanabi_sad::SampleEpisodesResponse response;
    int n = 0;
    while (reader->Read(&response)) ++n;
    (void)reader->Finish();
    return n;
  };
  const absl::Time start = absl::Now();
  const int n = sample(absl::GetFlag(FLAGS_sample_batches));
  figures_.batches_per_s = n / absl::ToDoubleSeconds(absl::Now() - start);
  std::vector<double> latency_ms;
  for (int i = 0; i < absl::GetFlag(FLAGS_latency_batches); ++i) {
    const absl::Time t0 = absl::Now();
    sample(1);
    latency_ms.push_back(absl::ToDoubleMilliseconds(absl::Now() - t0));
  }
  std::sort(latency_ms.begin(), latency_ms.end());
  if (latency_ms.empty()) return;
  figures_.latency_p50_ms = latency_ms[latency_ms.size() / 2];
  figures_.latency_p99_ms = latency_ms[latency_ms.size() * 99 / 100];
}

absl::Status ReplayBench::MeasureDurability() {
  const std::string durable_dir = dir_ + "/durable";
  std::filesystem::remove_all(durable_dir);
  const std::string durable_set = absl::StrCat(
      BaseSet(capacity_), ",replay.checkpoint_interval_s=86400,replay.wal_sync_interval_ms=0,",
      "replay.checkpoint_path=", durable_dir, "/replay.ckpt");
  ASSIGN_OR_RETURN(ServiceChild durable, StartServer(server_path_, durable_dir, durable_set));
  for (int round = 0; round < absl::GetFlag(FLAGS_durable_rounds); ++round) {
    // The first server is full: a second one without a store, of the same capacity.
    ASSIGN_OR_RETURN(ServiceChild memory,
                     StartServer(server_path_, dir_ + "/memory", BaseSet(capacity_)));
    figures_.without_store_rates.push_back(
        InsertRate(memory.address(), 1, window_, rate_episodes_));
    StopServer(memory, absl::Seconds(60));
    figures_.durable_rates.push_back(InsertRate(durable.address(), 1, window_, rate_episodes_));
  }
  for (const std::string& streams : absl::GetFlag(FLAGS_durable_streams)) {
    int n = 0;
    if (!absl::SimpleAtoi(streams, &n) || n < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("--durable_streams: '", streams, "' is not a number of streams >= 1"));
    }
    figures_.durable_by_streams.emplace_back(
        n, InsertRate(durable.address(), n, window_, rate_episodes_));
    // The same streams against a server without a store, in the same minutes: what the
    // durability costs at this number of streams.
    ASSIGN_OR_RETURN(ServiceChild memory,
                     StartServer(server_path_, dir_ + "/memory", BaseSet(capacity_)));
    figures_.memory_by_streams.emplace_back(
        n, InsertRate(memory.address(), n, window_, rate_episodes_));
    StopServer(memory, absl::Seconds(60));
  }
  if (absl::GetFlag(FLAGS_durable_restart)) {
    const int64_t missing = capacity_ - StoredEpisodes(durable.address());
    if (missing > 0) InsertRate(durable.address(), 8, window_, missing);
    const absl::Time stop = absl::Now();
    StopServer(durable, absl::Minutes(30));
    figures_.checkpoint_s = absl::ToDoubleSeconds(absl::Now() - stop);
    const absl::Time start = absl::Now();
    ASSIGN_OR_RETURN(ServiceChild again, StartServer(server_path_, durable_dir, durable_set));
    figures_.restart_s = absl::ToDoubleSeconds(absl::Now() - start);
    figures_.restored = StoredEpisodes(again.address());
    StopServer(again, absl::Minutes(30));
  } else {
    StopServer(durable, absl::Minutes(30));
  }
  std::filesystem::remove_all(durable_dir);
  return absl::OkStatus();
}

hanabi_sad::ReplayStats StatsOf(const std::string& address) {
  grpc::ClientContext context;
  hanabi_sad::GetStatsResponse stats;
  (void)StubOf(address)->GetStats(&context, {}, &stats);
  return stats.stats();
}

absl::Status ReplayBench::MeasureLogRestart(double gigabytes) {
  const std::string dir = dir_ + "/long_log";
  std::filesystem::remove_all(dir);
  // No checkpoint while it fills (a day's interval), so the whole log is read at the restart;
  // segments of the default 64 MiB.
  const std::string set = absl::StrCat(
      BaseSet(capacity_), ",replay.checkpoint_interval_s=86400,replay.wal_sync_interval_ms=0,",
      "replay.checkpoint_path=", dir, "/replay.ckpt");
  ASSIGN_OR_RETURN(ServiceChild server, StartServer(server_path_, dir, set));
  const int64_t target = static_cast<int64_t>(gigabytes * 1e9);
  const absl::Time fill_start = absl::Now();
  while (StatsOf(server.address()).log_bytes() < target) {
    InsertRate(server.address(), 8, window_, 20000);
  }
  const double fill_s = absl::ToDoubleSeconds(absl::Now() - fill_start);
  const hanabi_sad::ReplayStats before = StatsOf(server.address());
  const int64_t rss_before = hanabi::test_support::ResidentBytes(server.process.pid());
  server.process.Signal(SIGKILL);
  (void)server.process.Wait(absl::Seconds(30));
  const absl::Time start = absl::Now();
  ASSIGN_OR_RETURN(ServiceChild again, StartServer(server_path_, dir, set));
  const hanabi_sad::ReplayStats after = StatsOf(again.address());  // answers once restored
  const double restart_s = absl::ToDoubleSeconds(absl::Now() - start);
  const int64_t rss = hanabi::test_support::ResidentBytes(again.process.pid());
  const int64_t peak = hanabi::test_support::PeakResidentBytes(again.process.pid());
  StopServer(again, absl::Minutes(30));
  std::filesystem::remove_all(dir);
  std::printf(
      "{\n  \"log_bytes\": %lld,\n  \"log_segments\": %lld,\n  \"inserted\": %lld,\n"
      "  \"fill_s\": %.1f,\n  \"stored_before_kill\": %lld,\n  \"resident_bytes_before_kill\": %lld,\n"
      "  \"restored_episodes\": %lld,\n  \"restored_bytes_held\": %lld,\n  \"restart_s\": %.1f,\n"
      "  \"resident_bytes_restored\": %lld,\n  \"peak_resident_bytes_restart\": %lld,\n"
      "  \"peak_above_restored_bytes\": %lld\n}\n",
      static_cast<long long>(before.log_bytes()), static_cast<long long>(before.log_segments()),
      static_cast<long long>(before.inserted()), fill_s, static_cast<long long>(before.size()),
      static_cast<long long>(rss_before), static_cast<long long>(after.size()),
      static_cast<long long>(after.bytes_held()), restart_s, static_cast<long long>(rss),
      static_cast<long long>(peak), static_cast<long long>(peak - rss));
  if (after.size() != before.size()) {
    return absl::DataLossError(absl::StrCat("restored ", after.size(), " episodes of ",
                                            before.size(), " stored before the kill"));
  }
  return absl::OkStatus();
}

absl::Status ReplayBench::Run() {
  MakePool();
  if (const double gb = absl::GetFlag(FLAGS_log_restart_gb); gb > 0) return MeasureLogRestart(gb);
  ASSIGN_OR_RETURN(ServiceChild server, StartServer(server_path_, dir_, BaseSet(capacity_)));
  const int64_t base_rss = hanabi::test_support::ResidentBytes(server.process.pid());
  RETURN_IF_ERROR(MeasureInserts(server));
  figures_.stored = StoredEpisodes(server.address());
  if (figures_.stored > 0) {
    figures_.resident_bytes_per_episode =
        static_cast<double>(hanabi::test_support::ResidentBytes(server.process.pid()) - base_rss) /
        static_cast<double>(figures_.stored);
  }
  MeasureSampling(server.address());
  RETURN_IF_ERROR(MeasureDurability());
  figures_.server_exit_code = StopServer(server, absl::Seconds(60));
  Print();
  return absl::OkStatus();
}

void ReplayBench::Print() const {
  const Figures& f = figures_;
  std::printf(
      "{\n  \"episode_mean_steps\": %.1f,\n  \"episode_mean_wire_bytes\": %.0f,\n"
      "  \"insert_episodes_per_s_1_stream\": %.0f,\n"
      "  \"insert_episodes_per_s_1_stream_stop_and_wait\": %.0f,\n"
      "  \"insert_episodes_per_s_8_streams\": %.0f,\n"
      "  \"delay_ms_each_way\": %d,\n  \"insert_episodes_per_s_delayed\": %.0f,\n"
      "  \"insert_episodes_per_s_delayed_stop_and_wait\": %.0f,\n  \"window\": %d,\n"
      "  \"sample_batches_per_s\": %.1f,\n  \"sample_batch_size\": %d,\n"
      "  \"sample_latency_ms_p50\": %.2f,\n  \"sample_latency_ms_p99\": %.2f,\n"
      "  \"stored_episodes\": %lld,\n  \"resident_bytes_per_stored_episode\": %.0f,\n"
      "  \"rejected_inserts\": %lld,\n  \"server_exit_code\": %d,\n"
      "  \"insert_episodes_per_s_1_stream_by_round\": {\"without_store\": %s, "
      "\"durable\": %s},\n"
      "  \"episodes_per_request\": %d,\n"
      "  \"durable_insert_episodes_per_s_by_streams\": {%s},\n"
      "  \"without_store_insert_episodes_per_s_by_streams\": {%s},\n"
      "  \"durable_final_checkpoint_s\": %.2f,\n  \"durable_restart_s\": %.2f,\n"
      "  \"durable_restored_episodes\": %lld\n}\n",
      f.episode_mean_steps, f.episode_mean_wire_bytes, f.insert_1, f.insert_1_stop_and_wait,
      f.insert_8, absl::GetFlag(FLAGS_delay_ms), f.delayed, f.delayed_stop_and_wait, window_,
      f.batches_per_s, absl::GetFlag(FLAGS_batch_size), f.latency_p50_ms, f.latency_p99_ms,
      static_cast<long long>(f.stored), f.resident_bytes_per_episode,
      static_cast<long long>(rejected_.load()), f.server_exit_code,
      JoinRates(f.without_store_rates).c_str(), JoinRates(f.durable_rates).c_str(),
      absl::GetFlag(FLAGS_episodes_per_request), ByStreams(f.durable_by_streams).c_str(),
      ByStreams(f.memory_by_streams).c_str(),
      f.checkpoint_s, f.restart_s, static_cast<long long>(f.restored));
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Measures a real replay_server over loopback and prints JSON: insert episodes/s through the "
      "actor's EpisodeSender from 1 and 8 streams, pipelined and stop-and-wait, also through a "
      "proxy delaying each way by --delay_ms; sampled batches/s and single-batch latency; "
      "resident bytes per stored episode; the same inserts with durability on.");
  absl::ParseCommandLine(argc, argv);
  spdlog::set_level(spdlog::level::warn);  // the senders' connection lines
  std::string server_path = absl::GetFlag(FLAGS_server);
  if (server_path.empty()) {
    server_path = (std::filesystem::path(argv[0]).parent_path().parent_path() / "replay_server" /
                   "replay_server")
                      .string();
  }
  ReplayBench bench(server_path,
                    (std::filesystem::temp_directory_path() / "replay_bench").string());
  if (absl::Status s = bench.Run(); !s.ok()) {
    std::fprintf(stderr, "replay_bench: %s\n", std::string(s.message()).c_str());
    return 1;
  }
  return 0;
}
