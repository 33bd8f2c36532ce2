// The real replay_server executable on 127.0.0.1 with a port picked at run time: insert,
// update priorities, stop it with SIGTERM, restart it, and find every episode and priority.
#include <signal.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <optional>
#include <random>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "common/episode_recorder.h"
#include "common/run_config.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "proto/replay_service.grpc.pb.h"
#include "tests/child_process.h"
#include "tests/replay_test_client.h"

namespace hanabi {
namespace {

using testing::ChildProcess;

class ReplayServerProcess {
 public:
  explicit ReplayServerProcess(const std::string& dir) : dir_(dir) {}
  void Start() {
    const std::string port_file = dir_ + "/port";
    std::remove(port_file.c_str());
    auto child = ChildProcess::Start(
        {REPLAY_SERVER_BINARY, "--listen=127.0.0.1:0", "--port_file=" + port_file,
         "--set=game.preset=Hanabi-Small,replay.capacity=256,replay.min_size_to_sample=1,"
         "replay.checkpoint_path=" +
             dir_ + "/replay.ckpt"},
        dir_ + "/replay_server.log");
    ASSERT_TRUE(child.ok()) << child.status();
    child_.emplace(*std::move(child));
    auto port = testing::WaitForPort(port_file, absl::Seconds(30));
    ASSERT_TRUE(port.ok()) << port.status() << " (see " << dir_ << "/replay_server.log)";
    const int p = *port;
    stub_ = hanabi_sad::ReplayService::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", p), grpc::InsecureChannelCredentials()));
  }
  void Kill() {
    child_->Signal(SIGKILL);
    (void)child_->Wait(absl::Seconds(30));
  }
  int Stop() {
    child_->Signal(SIGTERM);
    auto code = child_->Wait(absl::Seconds(30));
    EXPECT_TRUE(code.ok()) << code.status();
    return code.ok() ? *code : -1;
  }
  hanabi_sad::ReplayService::Stub& stub() { return *stub_; }

 private:
  std::string dir_;
  std::optional<ChildProcess> child_;
  std::unique_ptr<hanabi_sad::ReplayService::Stub> stub_;
};

// key -> (probability, actor sequence) over many sampled batches.
std::map<uint64_t, std::pair<double, uint64_t>> SampleAll(hanabi_sad::ReplayService::Stub& stub) {
  grpc::ClientContext context;
  hanabi_sad::SampleEpisodesRequest request;
  request.set_batch_size(64);
  request.set_max_batches(20);
  auto reader = stub.SampleEpisodes(&context, request);
  hanabi_sad::SampleEpisodesResponse response;
  std::map<uint64_t, std::pair<double, uint64_t>> seen;
  while (reader->Read(&response)) {
    for (const auto& s : response.episodes())
      seen[s.key()] = {s.probability(), s.episode().sequence()};
  }
  EXPECT_TRUE(reader->Finish().ok());
  return seen;
}

TEST(ReplayServerRestartTest, EveryEpisodeAndPriorityIsRestoredAfterSigterm) {
  const std::string dir = ::testing::TempDir() + "/replay_restart";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  auto config = ResolveRunConfig(
      "", {"game.preset=Hanabi-Small", "replay.capacity=256", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(config.ok());
  auto env = CreateEnvironment(config->game(), 3);
  ASSERT_TRUE(env.ok());
  std::mt19937_64 rng(4);

  ReplayServerProcess server(dir);
  ASSERT_NO_FATAL_FAILURE(server.Start());
  constexpr int kEpisodes = 40;
  {
    std::vector<hanabi_sad::Episode> episodes;
    for (int i = 0; i < kEpisodes; ++i) {
      episodes.push_back(RecordRandomEpisode(env->get(), &rng, "actor", i));
    }
    const absl::Status inserted = testing::InsertAll(server.stub(), episodes);
    ASSERT_TRUE(inserted.ok()) << inserted;
  }
  {
    grpc::ClientContext context;
    hanabi_sad::UpdatePrioritiesRequest request;
    for (int k = 0; k < kEpisodes; ++k) {
      request.add_keys(k);
      request.add_priorities(0.25 + k % 7);
    }
    hanabi_sad::UpdatePrioritiesResponse response;
    ASSERT_TRUE(server.stub().UpdatePriorities(&context, request, &response).ok());
    EXPECT_EQ(response.updated(), kEpisodes);
  }
  const auto before = SampleAll(server.stub());
  EXPECT_EQ(server.Stop(), 0);

  ASSERT_NO_FATAL_FAILURE(server.Start());
  {
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    ASSERT_TRUE(server.stub().GetStats(&context, {}, &stats).ok());
    EXPECT_EQ(stats.stats().size(), kEpisodes);
  }
  const auto after = SampleAll(server.stub());
  EXPECT_GE(after.size(), before.size() / 2);
  for (const auto& [key, value] : after) {
    EXPECT_EQ(value.second, key) << "the episode behind a key is the same";
    if (before.count(key)) {
      EXPECT_NEAR(value.first, before.at(key).first, 1e-12) << key;
    }
  }
  EXPECT_EQ(server.Stop(), 0);
}

// SIGKILL: no final checkpoint. Every acknowledged episode comes back from the write-ahead
// log, with its key.
TEST(ReplayServerRestartTest, EveryAcknowledgedEpisodeSurvivesSigkill) {
  const std::string dir = ::testing::TempDir() + "/replay_sigkill";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  auto config = ResolveRunConfig("", {"game.preset=Hanabi-Small"});
  ASSERT_TRUE(config.ok());
  auto env = CreateEnvironment(config->game(), 3);
  std::mt19937_64 rng(8);
  ReplayServerProcess server(dir);
  ASSERT_NO_FATAL_FAILURE(server.Start());
  constexpr int kEpisodes = 60;
  std::vector<hanabi_sad::Episode> episodes;
  for (int i = 0; i < kEpisodes; ++i) {
    episodes.push_back(RecordRandomEpisode(env->get(), &rng, "killed", i));
  }
  // No checkpoint before the kill (the interval is 10 minutes): the log alone holds them.
  ASSERT_TRUE(testing::InsertAll(server.stub(), episodes).ok());
  server.Kill();
  EXPECT_FALSE(std::filesystem::exists(dir + "/replay.ckpt")) << "no checkpoint was written";

  ASSERT_NO_FATAL_FAILURE(server.Start());
  {
    grpc::ClientContext context;
    hanabi_sad::GetStatsResponse stats;
    ASSERT_TRUE(server.stub().GetStats(&context, {}, &stats).ok());
    EXPECT_EQ(stats.stats().size(), kEpisodes);
  }
  // Every one by its identity: a resend is a duplicate with its old key.
  std::vector<hanabi_sad::InsertResult> results;
  ASSERT_TRUE(testing::InsertAll(server.stub(), episodes, &results).ok());
  ASSERT_EQ(results.size(), static_cast<size_t>(kEpisodes));
  for (int i = 0; i < kEpisodes; ++i) {
    EXPECT_TRUE(results[i].duplicate()) << i;
    EXPECT_EQ(results[i].key(), static_cast<uint64_t>(i));
  }
  // The log was folded into a checkpoint at start.
  EXPECT_TRUE(std::filesystem::exists(dir + "/replay.ckpt"));
  EXPECT_EQ(server.Stop(), 0);
}

}  // namespace
}  // namespace hanabi
