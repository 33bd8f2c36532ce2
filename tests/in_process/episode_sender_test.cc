#include "actor/episode_sender.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <random>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/episode_digest.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "replay_server/replay_server.h"
#include "tests/episode_fixtures.h"
#include "tests/poll_until.h"

namespace hanabi::actor {
namespace {

using test_support::PollUntil;

hanabi_sad::RunConfig Config(int port) {
  auto config = ResolveRunConfig(
      "", {"game.preset=Hanabi-Very-Small", "replay.min_size_to_sample=1", "replay.capacity=1000",
           absl::StrCat("replay.listen_address=127.0.0.1:", port)});
  EXPECT_TRUE(config.ok()) << config.status();
  return *config;
}

class EpisodeSenderTest : public ::testing::Test {
 protected:
  hanabi_sad::Episode Next() {
    hanabi_sad::Episode e =
        test_support::RecordRandomEpisode(env_.get(), &rng_, "sender-test", sequence_++);
    e.set_incarnation(0xabc);
    digests_.push_back(EpisodeDigestHex(e));
    return e;
  }
  // Waits (up to 20 s) for `n` acknowledgements.
  bool WaitAcknowledged(const EpisodeSender& sender, int64_t n) {
    return PollUntil(
        absl::Seconds(20), [&] { return sender.stats().acknowledged >= n; },
        absl::Milliseconds(50));
  }
  std::unique_ptr<Environment> env_ = *CreateEnvironment(Config(0).game(), 3);
  std::mt19937_64 rng_{5};
  uint64_t sequence_ = 0;
  std::vector<std::string> digests_;  // of every episode Next made
};

TEST_F(EpisodeSenderTest, DeliversEveryEpisode) {
  auto server = replay::ReplayServer::Create(Config(0));
  ASSERT_TRUE(server.ok()) << server.status();
  EpisodeSenderOptions options;
  options.channel = (*server)->InProcessChannel();
  options.replay_address = "the in-process replay server";
  EpisodeSender sender(options);
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(sender.Send(Next()));
  EXPECT_EQ(sender.Stop(absl::Seconds(10)), 0);
  EXPECT_EQ(sender.stats().acknowledged, 50);
  EXPECT_EQ((*server)->buffer().size(), 50);
}

TEST_F(EpisodeSenderTest, LogsEveryAcknowledgedEpisode) {
  auto server = replay::ReplayServer::Create(Config(0));
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string path = ::testing::TempDir() + "/acknowledged.log";
  std::remove(path.c_str());
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  ASSERT_GE(fd, 0);
  EpisodeSenderOptions options;
  options.channel = (*server)->InProcessChannel();
  options.replay_address = "the in-process replay server";
  options.acknowledged_log_fd = fd;
  EpisodeSender sender(options);
  for (int i = 0; i < 30; ++i) ASSERT_TRUE(sender.Send(Next()));
  EXPECT_EQ(sender.Stop(absl::Seconds(10)), 0);
  ::close(fd);
  std::ifstream in(path);
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    // The identity and the digest of the content, in the order acknowledged.
    EXPECT_EQ(line, absl::StrCat("sender-test abc ", n, " ", digests_.at(n)));
    ++n;
  }
  EXPECT_EQ(n, 30);
}

// The sender over loopback TCP, as in production, for what an in-process channel cannot show:
// a server stopped and restarted on the same port, and requests that the transport buffers
// while the server does not read them. Registered as its own test, label `integration`
// (actor/CMakeLists.txt).
class EpisodeSenderTcpTest : public EpisodeSenderTest {
 protected:
  // The actor's channel to 127.0.0.1:port, without TLS.
  static std::shared_ptr<grpc::Channel> ChannelTo(int port) {
    return grpc::CreateCustomChannel(absl::StrCat("127.0.0.1:", port),
                                     grpc::InsecureChannelCredentials(),
                                     ClientChannelArguments(64 << 20));
  }
};

TEST_F(EpisodeSenderTcpTest, KeepsEpisodesWhileTheServerIsDownAndDeliversThemWhenItIsBack) {
  int port;
  {
    auto probe = replay::ReplayServer::Create(Config(0));
    ASSERT_TRUE(probe.ok());
    port = (*probe)->port();
  }
  auto server = replay::ReplayServer::Create(Config(port));
  ASSERT_TRUE(server.ok()) << server.status();
  EpisodeSenderOptions options;
  options.replay_address = absl::StrCat("127.0.0.1:", port);
  options.channel = ChannelTo(port);
  options.max_backoff = absl::Milliseconds(200);
  EpisodeSender sender(options);
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(sender.Send(Next()));
  ASSERT_TRUE(WaitAcknowledged(sender, 10));
  ASSERT_TRUE((*server)->Shutdown().ok());
  server->reset();
  const int64_t reconnects = sender.stats().reconnects;
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(sender.Send(Next()));
  // Two failed attempts on the stopped server (the first may be the broken stream's).
  PollUntil(
      absl::Seconds(10), [&] { return sender.stats().reconnects >= reconnects + 2; },
      absl::Milliseconds(10));
  EXPECT_GE(sender.stats().reconnects, reconnects + 2);
  EXPECT_EQ(sender.stats().acknowledged, 10);
  EXPECT_FALSE(sender.stats().connected);
  auto back = replay::ReplayServer::Create(Config(port));
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(WaitAcknowledged(sender, 20));
  EXPECT_EQ(sender.Stop(absl::Seconds(5)), 0);
  // The restarted server (no checkpoint here) got the ten sent while it was down.
  EXPECT_EQ((*back)->buffer().size(), 10);
}

// After a replay server was down long enough for every back-off to reach its cap, the actor's
// episodes are acknowledged again within 2 s of it being back (the sender's back-off and the
// channel's reconnect back-off are both capped at a second). Before, gRPC's reconnect
// back-off (1 s growing to 5 s) and the sender's (to 5 s) left actors away for up to ten
// seconds, and tens of seconds were seen.
TEST_F(EpisodeSenderTcpTest, AfterTheServerIsBackItsEpisodesAreAcknowledgedWithinTwoSeconds) {
  int port;
  {
    auto probe = replay::ReplayServer::Create(Config(0));
    ASSERT_TRUE(probe.ok());
    port = (*probe)->port();
  }
  auto server = replay::ReplayServer::Create(Config(port));
  ASSERT_TRUE(server.ok()) << server.status();
  EpisodeSenderOptions options;  // the actor's back-off
  options.replay_address = absl::StrCat("127.0.0.1:", port);
  options.channel = ChannelTo(port);
  EpisodeSender sender(options);
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(sender.Send(Next()));
  ASSERT_TRUE(WaitAcknowledged(sender, 5));
  ASSERT_TRUE((*server)->Shutdown().ok());
  server->reset();
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(sender.Send(Next()));
  absl::SleepFor(absl::Seconds(8));  // the outage itself: every back-off at its cap
  auto back = replay::ReplayServer::Create(Config(port));
  ASSERT_TRUE(back.ok()) << back.status();
  const absl::Time up = absl::Now();
  ASSERT_TRUE(WaitAcknowledged(sender, 10));
  const absl::Duration away = absl::Now() - up;
  std::printf("acknowledged again %.2f s after the server was back\n",
              absl::ToDoubleSeconds(away));
  EXPECT_LT(away, absl::Seconds(2));
  EXPECT_EQ(sender.Stop(absl::Seconds(5)), 0);
}

// A stream the server ends for being idle (replay.insert_stream_idle_s) is no failure: the
// sender opens the next one when it has an episode to send, at once, without backing off.
TEST_F(EpisodeSenderTcpTest, AStreamEndedForBeingIdleIsOpenedAgainWhenThereIsAnEpisode) {
  hanabi_sad::RunConfig config = Config(0);
  ASSERT_TRUE(ApplyOverride("replay.insert_stream_idle_s=1", &config).ok());
  auto server = replay::ReplayServer::Create(config);
  ASSERT_TRUE(server.ok()) << server.status();
  EpisodeSenderOptions options;
  options.replay_address = absl::StrCat("127.0.0.1:", (*server)->port());
  options.channel = ChannelTo((*server)->port());
  EpisodeSender sender(options);
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(sender.Send(Next()));
  ASSERT_TRUE(WaitAcknowledged(sender, 5));
  auto idled = [&] {
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    auto stub = hanabi_sad::ReplayService::NewStub(options.channel);
    return stub->GetStats(&context, {}, &stats).ok() ? stats.stats().insert_streams_idled() : 0;
  };
  ASSERT_TRUE(PollUntil(absl::Seconds(10), [&] { return idled() >= 1; }, absl::Milliseconds(50)));
  const absl::Time send = absl::Now();
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(sender.Send(Next()));
  ASSERT_TRUE(WaitAcknowledged(sender, 10));
  EXPECT_LT(absl::Now() - send, absl::Seconds(1)) << "no back-off after an idle end";
  EXPECT_EQ(sender.stats().rejected, 0);
  EXPECT_EQ(sender.Stop(absl::Seconds(5)), 0);
  EXPECT_EQ((*server)->buffer().size(), 10);
}

TEST_F(EpisodeSenderTcpTest, KeepsAWindowOfRequestsInFlight) {
  // The rate limiter holds inserts (and so acknowledgements) back once a few are in: the
  // sender goes on writing until `window` requests are unacknowledged, and no further.
  auto config = ResolveRunConfig(
      "", {"game.preset=Hanabi-Very-Small", "replay.min_size_to_sample=1", "replay.capacity=1000",
           "replay.listen_address=127.0.0.1:0", "replay.samples_per_insert=1",
           "replay.samples_per_insert_tolerance=2", "learner.batch_size=1"});
  ASSERT_TRUE(config.ok()) << config.status();
  auto server = replay::ReplayServer::Create(*config);
  ASSERT_TRUE(server.ok()) << server.status();
  EpisodeSenderOptions options;
  options.replay_address = absl::StrCat("127.0.0.1:", (*server)->port());
  options.channel = ChannelTo((*server)->port());
  options.max_batch_episodes = 1;
  options.window = 4;
  EpisodeSender sender(options);
  for (int i = 0; i < 20; ++i) ASSERT_TRUE(sender.Send(Next()));
  EpisodeSender::Stats stats;
  PollUntil(absl::Seconds(10), [&] {
    stats = sender.stats();
    return stats.requests >= stats.acknowledged + 4;
  });
  EXPECT_EQ(stats.requests, stats.acknowledged + 4) << "4 requests in flight";
  EXPECT_LT(stats.acknowledged, 20) << "the limiter held some back";
  // Sampling releases the limiter; every episode arrives, each once.
  std::atomic<bool> sampling{true};
  std::thread sampler([&] {
    while (sampling) (void)(*server)->buffer().Sample(1, absl::Milliseconds(50), nullptr);
  });
  EXPECT_EQ(sender.Stop(absl::Seconds(20)), 0);
  sampling = false;
  sampler.join();
  EXPECT_EQ(sender.stats().acknowledged, 20);
  EXPECT_EQ((*server)->buffer().size(), 20);
  EXPECT_EQ(sender.stats().requests, 20);
}

TEST_F(EpisodeSenderTest, FullQueueBlocksSendUntilStop) {
  EpisodeSenderOptions options;
  // Nothing listens there.
  options.channel = grpc::CreateChannel("unix:" + ::testing::TempDir() + "/sender_nothing_listens",
                                        grpc::InsecureChannelCredentials());
  options.replay_address = "nowhere";
  options.queue_episodes = 2;
  EpisodeSender sender(options);
  ASSERT_TRUE(sender.Send(Next()));
  ASSERT_TRUE(sender.Send(Next()));
  std::atomic<bool> returned{false};
  bool accepted = true;
  std::thread blocked([&] {
    accepted = sender.Send(Next());
    returned = true;
  });
  PollUntil(
      absl::Seconds(10), [&] { return sender.stats().waiting_senders >= 1; },
      absl::Milliseconds(10));
  EXPECT_EQ(sender.stats().waiting_senders, 1) << "a full queue pauses the caller";
  EXPECT_FALSE(returned);
  EXPECT_EQ(sender.Stop(absl::Milliseconds(200)), 2);  // two could not be sent
  blocked.join();
  EXPECT_FALSE(accepted);
}

// An in-process server of `service` (a fake replay), and a sender's options for it.
std::unique_ptr<grpc::Server> Serve(grpc::Service* service) {
  grpc::ServerBuilder builder;
  builder.RegisterService(service);
  return builder.BuildAndStart();
}
EpisodeSenderOptions FakeReplayOptions(grpc::Server& server, const std::string& name) {
  EpisodeSenderOptions options;
  options.channel = server.InProcessChannel(grpc::ChannelArguments());
  options.replay_address = name;
  options.min_backoff = absl::Milliseconds(10);
  return options;
}

// Answers each request with the results of the one before it (out of order) on the first
// stream, correctly on the next ones.
class MisorderingReplay final : public hanabi_sad::ReplayService::Service {
 public:
  grpc::Status InsertEpisodes(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<hanabi_sad::InsertEpisodesResponse,
                               hanabi_sad::InsertEpisodesRequest>* stream) override {
    const bool misorder = streams_++ == 0;
    hanabi_sad::InsertEpisodesRequest request;
    while (stream->Read(&request)) {
      hanabi_sad::InsertEpisodesResponse response;
      for (const auto& e : request.episodes()) {
        hanabi_sad::InsertResult* r = response.add_results();
        r->set_actor_id(e.actor_id());
        r->set_incarnation(e.incarnation());
        r->set_sequence(misorder ? e.sequence() + 1 : e.sequence());
        if (!misorder) received_.push_back(e.sequence());
      }
      if (!stream->Write(response)) break;
    }
    return grpc::Status::OK;
  }
  std::atomic<int> streams_{0};
  std::vector<uint64_t> received_;  // read after the sender stopped
};

TEST_F(EpisodeSenderTest, AcknowledgementsThatDoNotMatchBreakTheStreamAndEverythingIsResent) {
  MisorderingReplay service;
  auto server = Serve(&service);
  ASSERT_NE(server, nullptr);
  EpisodeSender sender(FakeReplayOptions(*server, "the misordering replay"));
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(sender.Send(Next()));
  EXPECT_EQ(sender.Stop(absl::Seconds(10)), 0);
  server->Shutdown();
  EXPECT_GE(service.streams_, 2);
  EXPECT_EQ(sender.stats().acknowledged, 5);
  EXPECT_GE(sender.stats().resent, 1);
  EXPECT_EQ(service.received_, (std::vector<uint64_t>{0, 1, 2, 3, 4}));
}

// Refuses every insert stream as a server refuses a revoked token.
class RefusingReplay final : public hanabi_sad::ReplayService::Service {
 public:
  grpc::Status InsertEpisodes(
      grpc::ServerContext*, grpc::ServerReaderWriter<hanabi_sad::InsertEpisodesResponse,
                                                     hanabi_sad::InsertEpisodesRequest>*) override {
    ++streams_;
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED, "injected: not the actor token");
  }
  std::atomic<int> streams_{0};
};

TEST_F(EpisodeSenderTest, ARefusedTokenStopsTheSenderForGood) {
  RefusingReplay service;
  auto server = Serve(&service);
  ASSERT_NE(server, nullptr);
  EpisodeSender sender(FakeReplayOptions(*server, "the refusing replay"));
  ASSERT_TRUE(sender.Send(Next()));
  PollUntil(absl::Seconds(20), [&] { return !sender.failure().ok(); });
  EXPECT_EQ(sender.failure().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(sender.failure().message().find("not the actor token"), std::string::npos)
      << sender.failure();
  EXPECT_FALSE(sender.Send(Next())) << "a refused sender takes no more episodes";
  absl::SleepFor(absl::Milliseconds(200));
  EXPECT_EQ(service.streams_, 1) << "it did not retry";
  EXPECT_EQ(sender.Stop(absl::Seconds(1)), 1);
  server->Shutdown();
}

}  // namespace
}  // namespace hanabi::actor
