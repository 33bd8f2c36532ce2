// Hostile clients against the whole system with TLS and tokens, as processes on 127.0.0.1: 64
// parallel calls without a token, each carrying a 60 MB request, to the replay server's unary
// methods (whose requests gRPC reads and parses whole before a handler could look at the
// token). They must be refused from their headers: the replay's resident memory stays within
// 100 MB of where it was, and the learner keeps training meanwhile.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <memory>
#include <atomic>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/base/open_files.h"
#include "absl/synchronization/blocking_counter.h"
#include "absl/time/clock.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "httplib.h"
#include "gtest/gtest.h"
#include "tests/http_clients.h"
#include "tests/integration/system_fixture.h"
#include "tests/poll_until.h"
#include "tests/process_figures.h"

namespace hanabi {
namespace {

using test_support::PollUntil;
using test_support::ResidentBytes;

// A request of `bytes` that parses as any of the service's request messages: one field its
// schema does not know (number 15, length-delimited), so the server would have to read it all.
std::string LargeRequest(size_t bytes) {
  std::string out;
  out.push_back(static_cast<char>((15 << 3) | 2));
  size_t length = bytes;
  do {
    uint8_t byte = length & 0x7f;
    length >>= 7;
    if (length != 0) byte |= 0x80;
    out.push_back(static_cast<char>(byte));
  } while (length != 0);
  out.append(bytes, 'x');
  return out;
}

class HostileClientTest : public SystemTest {};

size_t CountOf(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST_F(HostileClientTest, UnauthenticatedLargeCallsCostTheReplayNothingAndTrainingGoesOn) {
  ASSERT_NO_FATAL_FAILURE(MakeSecrets());
  const std::string config =
      std::string(HANABI_SOURCE_DIR) + "/deploy/configs/sad_2p_cpu.textproto";
  const std::string set =
      "game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=4096,"
      "replay.min_size_to_sample=64,replay.samples_per_insert=0,learner.batch_size=16,"
      "learner.eval_interval=0,learner.log_interval_s=2,actor.log_interval_s=2";
  ASSERT_NO_FATAL_FAILURE(StartReplay(config, set, "127.0.0.1:0"));
  ASSERT_NO_FATAL_FAILURE(StartLearner(config, set));
  ASSERT_NO_FATAL_FAILURE(StartActor("--games_per_thread=8"));
  PollUntil(
      absl::Seconds(120), [&] { return LearnerStatus().updates() >= 20; }, absl::Milliseconds(200));
  const int64_t updates_before = LearnerStatus().updates();
  ASSERT_GE(updates_before, 20) << Log("learner.log") << Log("replay.log");

  // Let the replay's memory settle, then take the baseline as the highest of a few readings.
  absl::SleepFor(absl::Seconds(2));
  int64_t baseline = 0;
  for (int i = 0; i < 5; ++i) {
    baseline = std::max(baseline, ResidentBytes(replay_->pid()));
    absl::SleepFor(absl::Milliseconds(100));
  }
  ASSERT_GT(baseline, 0);

  // The flood: 64 connections of their own, TLS verified (so the calls get past the handshake)
  // but no token, each sending one 60 MB request, half to UpdatePriorities and half to
  // SampleEpisodes. One payload, shared by every call.
  constexpr int kCalls = 64;
  constexpr size_t kBytes = 60 * 1000 * 1000;
  const std::string payload = LargeRequest(kBytes);
  grpc::Slice slice(payload.data(), payload.size(), grpc::Slice::STATIC_SLICE);
  grpc::SslCredentialsOptions tls;
  {
    std::ifstream ca(secrets_ + "/ca.pem");
    tls.pem_root_certs.assign(std::istreambuf_iterator<char>(ca), {});
  }
  std::atomic<int> refused{0}, other{0};
  std::atomic<bool> flooding{true};
  int64_t peak = baseline;
  std::thread watcher([&] {
    while (flooding) {
      peak = std::max(peak, ResidentBytes(replay_->pid()));
      absl::SleepFor(absl::Milliseconds(20));
    }
  });
  const absl::Time start = absl::Now();
  {
    std::vector<std::unique_ptr<grpc::GenericStub>> stubs;
    std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
    std::vector<grpc::ByteBuffer> requests(kCalls), responses(kCalls);
    absl::BlockingCounter done(kCalls);
    for (int i = 0; i < kCalls; ++i) {
      grpc::ChannelArguments args;
      args.SetMaxSendMessageSize(64 << 20);
      args.SetInt("hostile_client_test.connection", i);  // a connection of its own each
      stubs.push_back(std::make_unique<grpc::GenericStub>(grpc::CreateCustomChannel(
          absl::StrCat("127.0.0.1:", replay_port_), grpc::SslCredentials(tls), args)));
      contexts.push_back(std::make_unique<grpc::ClientContext>());
      contexts.back()->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
      requests[i] = grpc::ByteBuffer(&slice, 1);
      const char* method = i % 2 == 0 ? "/hanabi_sad.ReplayService/UpdatePriorities"
                                      : "/hanabi_sad.ReplayService/SampleEpisodes";
      stubs.back()->UnaryCall(contexts.back().get(), method, grpc::StubOptions(), &requests[i],
                              &responses[i], [&](grpc::Status status) {
                                if (status.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
                                  ++refused;
                                } else {
                                  ++other;
                                }
                                done.DecrementCount();
                              });
    }
    done.Wait();
  }
  const double seconds = absl::ToDoubleSeconds(absl::Now() - start);
  absl::SleepFor(absl::Milliseconds(500));
  flooding = false;
  watcher.join();
  std::printf(
      "64 unauthenticated 60 MB calls: refused %d (other outcomes %d) in %.2f s; replay "
      "resident memory %.1f MB before, at most %.1f MB during (+%.1f MB)\n",
      refused.load(), other.load(), seconds, baseline / 1e6, peak / 1e6, (peak - baseline) / 1e6);
  EXPECT_EQ(refused, kCalls);
  EXPECT_LT(peak - baseline, 100 * 1000 * 1000) << "the replay read what it refused";

  // The learner trained on meanwhile and goes on.
  PollUntil(
      absl::Seconds(60), [&] { return LearnerStatus().updates() >= updates_before + 20; },
      absl::Milliseconds(200));
  EXPECT_GE(LearnerStatus().updates(), updates_before + 20) << Log("learner.log");
  ASSERT_TRUE(replay_->running());
}

// A crowd on the learner's HTTP port, without a token, against a learner held to 1,024 open
// files: 16 clients sending a header byte every 300 ms and 1,100 connections that send nothing.
// Before, eight slow clients held every worker (each byte within the read timeout kept them),
// /status went unanswered, the idle connections took the learner's descriptors, and its next
// checkpoint could not open its file, which ended training. Now /status answers within 2 s
// throughout, training goes on through a checkpoint, and the learner is up at the end.
TEST_F(HostileClientTest, ACrowdOnTheLearnersHttpPortCostsItNothing) {
  // This test's own 1,100 connections need more than the usual soft limit of 1,024.
  if (RaiseOpenFileLimit() < 1300) {
    GTEST_SKIP() << "this machine's hard open-file limit (" << OpenFileLimit()
                 << ") leaves no room for the test's own 1,100 connections";
  }
  const std::string config =
      std::string(HANABI_SOURCE_DIR) + "/deploy/configs/sad_2p_cpu.textproto";
  const std::string set =
      "game.preset=Hanabi-Very-Small,model.hidden_size=32,replay.capacity=4096,"
      "replay.min_size_to_sample=64,replay.samples_per_insert=0,learner.batch_size=16,"
      "learner.eval_interval=0,learner.log_interval_s=2,actor.log_interval_s=2,"
      "learner.checkpoint_interval_s=5";
  ASSERT_NO_FATAL_FAILURE(StartReplay(config, set, "127.0.0.1:0"));
  ASSERT_NO_FATAL_FAILURE(
      StartLearner(config, set, 0, {"/usr/bin/prlimit", "--nofile=1024:1024", "--"}));
  ASSERT_NO_FATAL_FAILURE(StartActor("--games_per_thread=8"));
  PollUntil(
      absl::Seconds(120), [&] { return LearnerStatus().updates() >= 20; }, absl::Milliseconds(200));
  ASSERT_GE(LearnerStatus().updates(), 20) << Log("learner.log");
  auto checkpoints = [&] {
    int n = 0;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(dir_ + "/checkpoints", ec)) {
      n += absl::EndsWith(e.path().string(), ".pt");
      (void)e;
    }
    return n;
  };
  const int64_t updates_before = LearnerStatus().updates();
  const std::string checkpoint_log = "checkpoint at update";
  const size_t checkpoints_logged = CountOf(Log("learner.log"), checkpoint_log);

  std::vector<std::unique_ptr<test_support::SlowHttpClient>> slow;
  for (int i = 0; i < 16; ++i) {
    slow.push_back(std::make_unique<test_support::SlowHttpClient>(http_port_));
  }
  std::vector<int> idle;
  for (int i = 0; i < 1100; ++i) idle.push_back(test_support::ConnectLoopback(http_port_));
  const int connected = static_cast<int>(std::count_if(idle.begin(), idle.end(),
                                                       [](int fd) { return fd >= 0; }));
  EXPECT_EQ(connected, 1100) << "the backlog took every connection";
  // For 12 s (two checkpoint intervals), /status every second, each answered within 2 s.
  int answered = 0;
  double slowest = 0;
  httplib::Client http("127.0.0.1", http_port_);
  http.set_connection_timeout(5);
  http.set_read_timeout(5);
  for (int i = 0; i < 12; ++i) {
    const absl::Time start = absl::Now();
    httplib::Result result = http.Get("/status");
    const double took = absl::ToDoubleSeconds(absl::Now() - start);
    slowest = std::max(slowest, took);
    if (result && result->status == 200 && took < 2) ++answered;
    absl::SleepFor(absl::Seconds(1) - (absl::Now() - start));
  }
  std::printf("/status under 16 slow and %d idle connections: %d of 12 within 2 s (slowest "
              "%.2f s)\n",
              connected, answered, slowest);
  EXPECT_EQ(answered, 12);
  // Training went on, through a checkpoint, and the learner is up.
  EXPECT_GT(LearnerStatus().updates(), updates_before) << Log("learner.log");
  EXPECT_GT(CountOf(Log("learner.log"), checkpoint_log), checkpoints_logged) << Log("learner.log");
  EXPECT_EQ(LearnerStatus().checkpoints_failed(), 0);
  EXPECT_GT(checkpoints(), 0);
  EXPECT_TRUE(learner_->running());
  slow.clear();
  for (int fd : idle) {
    if (fd >= 0) ::close(fd);
  }
}

}  // namespace
}  // namespace hanabi
