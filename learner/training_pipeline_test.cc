// The TrainingPipeline against a replay service in this process that misbehaves as a test
// makes it.
#include "learner/training_pipeline.h"

#include <atomic>
#include <memory>

#include "absl/time/clock.h"
#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"

namespace hanabi::learner {
namespace {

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
  const absl::Time deadline = absl::Now() + absl::Seconds(20);
  while (next.ok() && absl::Now() < deadline) next = (*pipeline)->Next(absl::Milliseconds(100));
  EXPECT_EQ(next.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(next.status().message(), HasSubstr("refuses this learner's sampling"));
  EXPECT_THAT(next.status().message(), HasSubstr("needs the learner token"));
  EXPECT_EQ(service.streams_, 1) << "it did not retry";
  (*pipeline)->Stop();
  server->Shutdown();
}

}  // namespace
}  // namespace hanabi::learner
