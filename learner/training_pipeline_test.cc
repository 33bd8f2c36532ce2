// The TrainingPipeline against a replay service in this process that misbehaves as a test
// makes it.
#include "learner/training_pipeline.h"

#include <atomic>
#include <memory>
#include <random>
#include <vector>

#include "absl/time/clock.h"
#include "common/hanabi/hanabi_env.h"
#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/episode_fixtures.h"
#include "tests/poll_until.h"

namespace hanabi::learner {
namespace {

using test_support::PollUntil;
using ::testing::HasSubstr;

// Refuses every sample stream as a server refuses a revoked or rotated token.
class RefusingReplay final : public hanabi_sad::ReplayService::Service {
 public:
  grpc::Status SampleEpisodes(grpc::ServerContext*, const hanabi_sad::SampleEpisodesRequest*,
                              grpc::ServerWriter<hanabi_sad::SampleEpisodesResponse>*) override {
    ++streams_;
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        "injected: this call needs the learner token");
  }
  std::atomic<int> streams_{0};
};

TEST(TrainingPipelineTest, ARefusedTokenStopsTheSamplerAndEndsTraining) {
  RefusingReplay service;
  grpc::ServerBuilder builder;
  builder.RegisterService(&service);
  auto server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  auto stub = hanabi_sad::ReplayService::NewStub(server->InProcessChannel({}));
  auto config = ResolveRunConfig(
      "", {"game.preset=Hanabi-Very-Small", "replay.capacity=100", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(config.ok()) << config.status();
  auto pipeline = TrainingPipeline::Create(*config, stub.get());
  ASSERT_TRUE(pipeline.ok()) << pipeline.status();
  absl::StatusOr<std::optional<TrainingPipeline::Prepared>> next = std::nullopt;
  // Next waits up to 100 ms itself: no pause between the calls.
  PollUntil(
      absl::Seconds(20),
      [&] {
        next = (*pipeline)->Next(absl::Milliseconds(100));
        return !next.ok();
      },
      absl::ZeroDuration());
  EXPECT_EQ(next.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(next.status().message(), HasSubstr("refuses this learner's sampling"));
  EXPECT_THAT(next.status().message(), HasSubstr("needs the learner token"));
  EXPECT_EQ(service.streams_, 1) << "it did not retry";
  (*pipeline)->Stop();
  server->Shutdown();
}

// Serves the same batch of recorded episodes on every stream.
class FixedReplay final : public hanabi_sad::ReplayService::Service {
 public:
  explicit FixedReplay(std::vector<hanabi_sad::Episode> episodes)
      : episodes_(std::move(episodes)) {}
  grpc::Status SampleEpisodes(
      grpc::ServerContext* context, const hanabi_sad::SampleEpisodesRequest* request,
      grpc::ServerWriter<hanabi_sad::SampleEpisodesResponse>* writer) override {
    hanabi_sad::SampleEpisodesResponse response;
    response.set_replay_size(static_cast<int64_t>(episodes_.size()));
    for (int i = 0; i < request->batch_size(); ++i) {
      auto* sampled = response.add_episodes();
      *sampled->mutable_episode() = episodes_[i % episodes_.size()];
      sampled->set_key(i);
      sampled->set_probability(1.0 / episodes_.size());
    }
    while (!context->IsCancelled() && writer->Write(response))
      absl::SleepFor(absl::Milliseconds(5));
    return grpc::Status::OK;
  }

 private:
  const std::vector<hanabi_sad::Episode> episodes_;
};

// Unpacked ahead on the pipeline's thread or in Next on the caller's (split over LibTorch's
// threads): the same tensors, and only in Next does the caller spend time unpacking.
TEST(TrainingPipelineTest, BothUnpackingModesGiveTheSameBatch) {
  HanabiEnvOptions env_options;
  env_options.params.players = 2;
  auto env = *HanabiEnv::Create(env_options);
  std::mt19937_64 rng(5);
  std::vector<hanabi_sad::Episode> episodes;
  for (int i = 0; i < 6; ++i)
    episodes.push_back(test_support::RecordLongEpisode(env.get(), &rng, "a", i));
  FixedReplay service(episodes);
  grpc::ServerBuilder builder;
  builder.RegisterService(&service);
  auto server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  auto stub = hanabi_sad::ReplayService::NewStub(server->InProcessChannel(args));
  auto config = ResolveRunConfig(
      "", {"learner.batch_size=5", "replay.capacity=100", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(config.ok()) << config.status();
  std::vector<TrainingPipeline::Prepared> got;
  for (auto mode : {TrainingPipeline::Unpacking::kAhead, TrainingPipeline::Unpacking::kInNext}) {
    auto pipeline = TrainingPipeline::Create(*config, stub.get(), mode);
    ASSERT_TRUE(pipeline.ok()) << pipeline.status();
    absl::StatusOr<std::optional<TrainingPipeline::Prepared>> next = std::nullopt;
    PollUntil(
        absl::Seconds(20),
        [&] {
          next = (*pipeline)->Next(absl::Milliseconds(100));
          return !next.ok() || next->has_value();
        },
        absl::ZeroDuration());
    ASSERT_TRUE(next.ok() && next->has_value()) << next.status();
    got.push_back(**std::move(next));
    (*pipeline)->Stop();
  }
  EXPECT_TRUE(torch::equal(got[0].batch.obs, got[1].batch.obs));
  EXPECT_TRUE(torch::equal(got[0].batch.legal, got[1].batch.legal));
  EXPECT_TRUE(torch::equal(got[0].batch.actions, got[1].batch.actions));
  EXPECT_EQ(got[0].batch.keys, got[1].batch.keys);
  EXPECT_EQ(got[0].unpack_s, 0);
  EXPECT_GT(got[1].unpack_s, 0);
  server->Shutdown();
}

}  // namespace
}  // namespace hanabi::learner
