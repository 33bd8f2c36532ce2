#include "actor/episode_sender.h"

#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "common/episode_recorder.h"
#include "common/run_config.h"
#include "gtest/gtest.h"
#include "replay_server/replay_server.h"

namespace hanabi::actor {
namespace {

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
    return RecordRandomEpisode(env_.get(), &rng_, "sender-test", sequence_++);
  }
  // Waits (up to 20 s) for `n` acknowledgements.
  bool WaitAcknowledged(const EpisodeSender& sender, int64_t n) {
    for (int i = 0; i < 400 && sender.stats().acknowledged < n; ++i) {
      absl::SleepFor(absl::Milliseconds(50));
    }
    return sender.stats().acknowledged >= n;
  }
  std::unique_ptr<Environment> env_ = *CreateEnvironment(Config(0).game(), 3);
  std::mt19937_64 rng_{5};
  uint64_t sequence_ = 0;
};

TEST_F(EpisodeSenderTest, DeliversEveryEpisode) {
  auto server = replay::ReplayServer::Create(Config(0));
  ASSERT_TRUE(server.ok()) << server.status();
  EpisodeSenderOptions options;
  options.replay_address = absl::StrCat("127.0.0.1:", (*server)->port());
  EpisodeSender sender(options);
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(sender.Send(Next()));
  EXPECT_EQ(sender.Stop(absl::Seconds(10)), 0);
  EXPECT_EQ(sender.stats().acknowledged, 50);
  EXPECT_EQ((*server)->buffer().size(), 50);
}

TEST_F(EpisodeSenderTest, KeepsEpisodesWhileTheServerIsDownAndDeliversThemWhenItIsBack) {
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
  options.max_backoff = absl::Milliseconds(200);
  EpisodeSender sender(options);
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(sender.Send(Next()));
  ASSERT_TRUE(WaitAcknowledged(sender, 10));
  ASSERT_TRUE((*server)->Shutdown().ok());
  server->reset();
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(sender.Send(Next()));
  absl::SleepFor(absl::Milliseconds(500));
  EXPECT_EQ(sender.stats().acknowledged, 10);
  EXPECT_FALSE(sender.stats().connected);
  auto back = replay::ReplayServer::Create(Config(port));
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_TRUE(WaitAcknowledged(sender, 20));
  EXPECT_EQ(sender.Stop(absl::Seconds(5)), 0);
  // The restarted server (no checkpoint here) got the ten sent while it was down.
  EXPECT_EQ((*back)->buffer().size(), 10);
}

TEST_F(EpisodeSenderTest, FullQueueBlocksSendUntilStop) {
  EpisodeSenderOptions options;
  options.replay_address = "127.0.0.1:1";  // nothing listens there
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
  absl::SleepFor(absl::Milliseconds(300));
  EXPECT_FALSE(returned) << "a full queue pauses the caller";
  EXPECT_EQ(sender.Stop(absl::Milliseconds(200)), 2);  // two could not be sent
  blocked.join();
  EXPECT_FALSE(accepted);
}

}  // namespace
}  // namespace hanabi::actor
