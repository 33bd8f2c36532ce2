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
// alternating with the first server, so that the two rates come from the same minutes; that
// server is filled to the capacity, stopped (its final checkpoint timed) and started again (its
// restore, validation included, timed).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/clock.h"
#include "actor/episode_sender.h"
#include "common/hanabi/hanabi_env.h"
#include "common/rpc/grpc_security.h"
#include "grpcpp/grpcpp.h"
#include "proto/replay_service.grpc.pb.h"
#include "spdlog/spdlog.h"
#include "tests/child_process.h"
#include "tests/episode_fixtures.h"

ABSL_FLAG(std::string, server, "", "replay_server executable (default: next to replay_bench)");
ABSL_FLAG(int64_t, capacity, 1 << 17, "Replay capacity; the buffer is filled to it for memory.");
ABSL_FLAG(int, rate_episodes, 20000, "Episodes per insert-rate measurement.");
ABSL_FLAG(int, batch_size, 64, "Episodes per sampled batch.");
ABSL_FLAG(int, sample_batches, 400, "Batches read for the sampling rate.");
ABSL_FLAG(int, latency_batches, 200, "Single-batch round trips timed for the latency.");
ABSL_FLAG(int, window, 8, "The EpisodeSender's requests in flight (the actor's default).");
ABSL_FLAG(int, request_episodes, 256,
          "The EpisodeSender's episodes per request at most (the actor's default).");
ABSL_FLAG(int, delay_ms, 25, "One-way delay of the proxy for the network figures.");
ABSL_FLAG(int, delayed_episodes, 10000, "Episodes per insert-rate measurement via the proxy.");
ABSL_FLAG(int, durable_rounds, 2,
          "Rounds of the durability comparison (each: 1 stream without a store, then with one).");
ABSL_FLAG(bool, durable_restart, true,
          "Fill the durable server to --capacity and time its final checkpoint and its restart.");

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

// A TCP proxy on 127.0.0.1 that delivers every byte `delay` after it arrived, both ways: a
// network with a round trip of twice `delay` and no bandwidth limit.
class DelayProxy {
 public:
  DelayProxy(int target_port, absl::Duration delay) : target_port_(target_port), delay_(delay) {
    listener_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof(addr);
    if (bind(listener_, reinterpret_cast<sockaddr*>(&addr), len) != 0 ||
        listen(listener_, 16) != 0 ||
        getsockname(listener_, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
      std::perror("replay_bench: proxy");
      std::exit(1);
    }
    port_ = ntohs(addr.sin_port);
    threads_.emplace_back([this] { Accept(); });
  }
  ~DelayProxy() {
    {
      absl::MutexLock lock(&mu_);
      closing_ = true;
      for (int fd : sockets_) shutdown(fd, SHUT_RDWR);
    }
    shutdown(listener_, SHUT_RDWR);
    close(listener_);
    for (std::thread& t : threads_) t.join();
    for (int fd : sockets_) close(fd);
  }
  int port() const { return port_; }

 private:
  struct Chunk {
    absl::Time due;
    std::string bytes;
  };
  struct Line {  // one direction of one connection
    absl::Mutex mu;
    std::deque<Chunk> chunks;
    bool closed = false;
  };

  void Accept() {
    while (true) {
      const int client = accept(listener_, nullptr, nullptr);
      if (client < 0) return;
      const int server = socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in addr{};
      addr.sin_family = AF_INET;
      addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      addr.sin_port = htons(static_cast<uint16_t>(target_port_));
      if (connect(server, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
        close(client);
        close(server);
        continue;
      }
      for (int fd : {client, server}) {
        int one = 1;
        setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
      }
      absl::MutexLock lock(&mu_);
      if (closing_) {
        close(client);
        close(server);
        return;
      }
      sockets_.push_back(client);
      sockets_.push_back(server);
      for (const auto& [source, sink] : {std::pair{client, server}, std::pair{server, client}}) {
        // Copies: C++17 lambdas cannot capture structured bindings.
        const int from = source, to = sink;
        auto line = std::make_shared<Line>();
        threads_.emplace_back([this, from, line] { Read(from, *line); });
        threads_.emplace_back([to, line] { Deliver(to, *line); });
      }
    }
  }
  void Read(int from, Line& line) {
    char buffer[1 << 16];
    while (true) {
      const ssize_t n = read(from, buffer, sizeof(buffer));
      absl::MutexLock lock(&line.mu);
      if (n <= 0) {
        line.closed = true;
        return;
      }
      line.chunks.push_back({absl::Now() + delay_, std::string(buffer, n)});
    }
  }
  static void Deliver(int to, Line& line) {
    while (true) {
      Chunk chunk;
      {
        absl::MutexLock lock(&line.mu);
        auto ready = [&line]() { return line.closed || !line.chunks.empty(); };
        line.mu.Await(absl::Condition(&ready));
        if (line.chunks.empty()) {
          shutdown(to, SHUT_WR);
          return;
        }
        chunk = std::move(line.chunks.front());
        line.chunks.pop_front();
      }
      absl::SleepFor(chunk.due - absl::Now());
      for (size_t done = 0; done < chunk.bytes.size();) {
        const ssize_t n =
            send(to, chunk.bytes.data() + done, chunk.bytes.size() - done, MSG_NOSIGNAL);
        if (n <= 0) return;
        done += n;
      }
    }
  }

  const int target_port_;
  const absl::Duration delay_;
  int listener_ = -1;
  int port_ = 0;
  absl::Mutex mu_;
  bool closing_ = false;
  std::vector<int> sockets_;
  std::vector<std::thread> threads_;  // Accept adds to it; joined after it has returned
};

// Inserts `count` episodes from the pool through `streams` EpisodeSenders (the actor's own,
// with `window` requests in flight) to `address`; returns episodes/s, from the first Send to
// the last acknowledgement.
double InsertRate(const std::string& address, const std::vector<Episode>& pool, int streams,
                  int window, int64_t count, std::atomic<uint64_t>* next_sequence,
                  std::atomic<int64_t>* rejected) {
  const absl::Time start = absl::Now();
  std::vector<std::thread> threads;
  for (int t = 0; t < streams; ++t) {
    threads.emplace_back([&, t] {
      const int64_t mine = count / streams + (t < count % streams ? 1 : 0);
      hanabi::actor::EpisodeSenderOptions options;
      options.replay_address = address;
      // The actor's channel: its message limit, no TLS (common/rpc/grpc_security.h).
      options.channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(),
                                                  hanabi::ClientChannelArguments(64 << 20));
      options.queue_episodes = static_cast<int>(std::max<int64_t>(1, mine));
      options.window = window;
      options.max_batch_episodes = absl::GetFlag(FLAGS_request_episodes);
      hanabi::actor::EpisodeSender sender(options);
      for (int64_t i = 0; i < mine; ++i) {
        const uint64_t seq = (*next_sequence)++;
        Episode e = pool[seq % pool.size()];
        e.set_sequence(seq);
        if (!sender.Send(std::move(e))) break;
      }
      (void)sender.Stop(absl::Minutes(10));
      *rejected += sender.stats().rejected;
    });
  }
  for (auto& t : threads) t.join();
  return count / absl::ToDoubleSeconds(absl::Now() - start);
}

// A replay_server child on 127.0.0.1 and its address; `set` is its --set.
struct Server {
  std::optional<hanabi::test_support::ChildProcess> child;
  std::string address;
};
Server StartServer(const std::string& binary, const std::string& dir, const std::string& set) {
  const std::string port_file = dir + "/port";
  std::filesystem::create_directories(dir);
  std::filesystem::remove(port_file);
  auto child = hanabi::test_support::ChildProcess::Start(
      {binary, "--listen=127.0.0.1:0", "--port_file=" + port_file, "--set=" + set},
      dir + "/replay_server.log");
  if (!child.ok()) {
    std::fprintf(stderr, "replay_bench: %s\n", std::string(child.status().message()).c_str());
    std::exit(1);
  }
  auto port = hanabi::test_support::WaitForPort(port_file, absl::Minutes(30));
  if (!port.ok()) {
    std::fprintf(stderr, "replay_bench: the server did not start (%s)\n", dir.c_str());
    std::exit(1);
  }
  Server server;
  server.child.emplace(*std::move(child));
  server.address = absl::StrCat("127.0.0.1:", *port);
  return server;
}

int64_t StoredEpisodes(const std::string& address) {
  auto stub = hanabi_sad::ReplayService::NewStub(
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  hanabi_sad::GetStatsResponse stats;
  (void)stub->GetStats(&context, {}, &stats);
  return stats.stats().size();
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage(
      "Measures a real replay_server over loopback and prints JSON: insert episodes/s through the "
      "actor's EpisodeSender from 1 and 8 streams, pipelined and stop-and-wait, also through a "
      "proxy delaying each way by --delay_ms; sampled batches/s and single-batch latency; "
      "resident bytes per stored episode.");
  absl::ParseCommandLine(argc, argv);
  spdlog::set_level(spdlog::level::warn);  // the senders' connection lines
  std::string server_path = absl::GetFlag(FLAGS_server);
  if (server_path.empty()) {
    server_path = (std::filesystem::path(argv[0]).parent_path() / "replay_server").string();
  }
  const int64_t capacity = absl::GetFlag(FLAGS_capacity);
  const std::string dir = (std::filesystem::temp_directory_path() / "replay_bench").string();
  std::filesystem::create_directories(dir);
  const std::string port_file = dir + "/port";
  std::filesystem::remove(port_file);
  auto child = hanabi::test_support::ChildProcess::Start(
      {server_path, "--listen=127.0.0.1:0", "--port_file=" + port_file,
       absl::StrCat("--set=replay.capacity=", capacity,
                    ",replay.min_size_to_sample=1,replay.stats_log_interval_s=3600")},
      dir + "/replay_server.log");
  if (!child.ok()) {
    std::fprintf(stderr, "replay_bench: %s\n", std::string(child.status().message()).c_str());
    return 1;
  }
  auto port = hanabi::test_support::WaitForPort(port_file, absl::Seconds(30));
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
    pool.push_back(hanabi::test_support::RecordLongEpisode(env.get(), &rng, "bench", i));
    steps += pool.back().num_steps();
    bytes += static_cast<double>(pool.back().ByteSizeLong());
  }
  const int64_t base_rss = ResidentBytes(server_pid);
  std::atomic<uint64_t> sequence{0};
  std::atomic<int64_t> rejected{0};
  const int rate_episodes = absl::GetFlag(FLAGS_rate_episodes);
  const int window = absl::GetFlag(FLAGS_window);
  const double insert_1 = InsertRate(address, pool, 1, window, rate_episodes, &sequence, &rejected);
  const double insert_1_stop_and_wait =
      InsertRate(address, pool, 1, 1, rate_episodes, &sequence, &rejected);
  const double insert_8 = InsertRate(address, pool, 8, window, rate_episodes, &sequence, &rejected);
  // Through a delaying proxy: a network with a round trip of 2 x --delay_ms.
  double delayed = 0, delayed_stop_and_wait = 0;
  {
    DelayProxy proxy(*port, absl::Milliseconds(absl::GetFlag(FLAGS_delay_ms)));
    const std::string via = absl::StrCat("127.0.0.1:", proxy.port());
    const int64_t n = absl::GetFlag(FLAGS_delayed_episodes);
    delayed = InsertRate(via, pool, 1, window, n, &sequence, &rejected);
    delayed_stop_and_wait = InsertRate(via, pool, 1, 1, n, &sequence, &rejected);
  }
  const int64_t remaining = capacity - static_cast<int64_t>(sequence.load());
  if (remaining > 0) InsertRate(address, pool, 8, window, remaining, &sequence, &rejected);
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

  // Durability on beside it: a second server with a store, the log fsynced before every
  // acknowledgement; rounds of 1 stream without, then with.
  const std::string durable_dir = dir + "/durable";
  std::filesystem::remove_all(durable_dir);
  const std::string durable_set =
      absl::StrCat("replay.capacity=", capacity,
                   ",replay.min_size_to_sample=1,replay.stats_log_interval_s=3600,"
                   "replay.checkpoint_interval_s=86400,replay.wal_sync_interval_ms=0,"
                   "replay.checkpoint_path=",
                   durable_dir, "/replay.ckpt");
  Server durable = StartServer(server_path, durable_dir, durable_set);
  std::vector<double> off_rates, on_rates;
  for (int round = 0; round < absl::GetFlag(FLAGS_durable_rounds); ++round) {
    // The memory-only server is full: a second one without a store, of the same capacity.
    Server memory = StartServer(server_path, dir + "/memory",
                                absl::StrCat("replay.capacity=", capacity,
                                             ",replay.min_size_to_sample=1,"
                                             "replay.stats_log_interval_s=3600"));
    off_rates.push_back(
        InsertRate(memory.address, pool, 1, window, rate_episodes, &sequence, &rejected));
    memory.child->Signal(SIGTERM);
    (void)memory.child->Wait(absl::Seconds(60));
    on_rates.push_back(
        InsertRate(durable.address, pool, 1, window, rate_episodes, &sequence, &rejected));
  }
  const double durable_8 =
      InsertRate(durable.address, pool, 8, window, rate_episodes, &sequence, &rejected);
  double checkpoint_s = 0, restart_s = 0;
  int64_t restored = 0;
  if (absl::GetFlag(FLAGS_durable_restart)) {
    const int64_t missing = capacity - StoredEpisodes(durable.address);
    if (missing > 0) InsertRate(durable.address, pool, 8, window, missing, &sequence, &rejected);
    const absl::Time stop = absl::Now();
    durable.child->Signal(SIGTERM);
    (void)durable.child->Wait(absl::Minutes(30));
    checkpoint_s = absl::ToDoubleSeconds(absl::Now() - stop);
    const absl::Time start = absl::Now();
    Server again = StartServer(server_path, durable_dir, durable_set);
    restart_s = absl::ToDoubleSeconds(absl::Now() - start);
    restored = StoredEpisodes(again.address);
    again.child->Signal(SIGTERM);
    (void)again.child->Wait(absl::Minutes(30));
  } else {
    durable.child->Signal(SIGTERM);
    (void)durable.child->Wait(absl::Minutes(30));
  }
  std::filesystem::remove_all(durable_dir);
  auto join = [](const std::vector<double>& v) {
    std::string out;
    for (double x : v) absl::StrAppend(&out, out.empty() ? "" : ", ", static_cast<int64_t>(x));
    return absl::StrCat("[", out, "]");
  };

  child->Signal(SIGTERM);
  const auto code = child->Wait(absl::Seconds(60));

  const int64_t size = stats.stats().size();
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
      "  \"insert_episodes_per_s_8_streams_durable\": %.0f,\n"
      "  \"durable_final_checkpoint_s\": %.2f,\n  \"durable_restart_s\": %.2f,\n"
      "  \"durable_restored_episodes\": %lld\n}\n",
      steps / pool.size(), bytes / pool.size(), insert_1, insert_1_stop_and_wait, insert_8,
      absl::GetFlag(FLAGS_delay_ms), delayed, delayed_stop_and_wait, window, batches_per_s, batch,
      latency_ms[latency_ms.size() / 2], latency_ms[latency_ms.size() * 99 / 100],
      static_cast<long long>(size),
      size > 0 ? static_cast<double>(full_rss - base_rss) / size : 0.0,
      static_cast<long long>(rejected.load()), code.ok() ? *code : -1, join(off_rates).c_str(),
      join(on_rates).c_str(), durable_8, checkpoint_s, restart_s, static_cast<long long>(restored));
  return 0;
}
