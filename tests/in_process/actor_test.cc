// The Actor against the real services in this process: a ReplayServer and the learner's
// LearnerService (weights published once, as a learner does when it starts), reached over
// in-process channels (ActorOptions::learner_channel, replay_channel).
#include "actor/actor.h"

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/time/clock.h"
#include "common/model/net_options.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "learner/learner_service.h"
#include "replay_server/replay_server.h"
#include "tests/poll_until.h"

namespace hanabi::actor {
namespace {

using test_support::PollUntil;

class ActorTest : public ::testing::Test {
 protected:
  // Overrides of the run config after the fixture's own.
  virtual std::vector<std::string> MoreConfig() const { return {}; }
  void SetUp() override {
    std::vector<std::string> overrides = {"game.preset=Hanabi-Very-Small",
                                          "model.hidden_size=16",
                                          "replay.capacity=1000",
                                          "replay.min_size_to_sample=1",
                                          "replay.listen_address=127.0.0.1:0",
                                          "actor.threads=2",
                                          "actor.games_per_thread=2",
                                          "actor.log_interval_s=1",
                                          "actor.weights_poll_s=1"};
    for (const std::string& more : MoreConfig()) overrides.push_back(more);
    auto config = ResolveRunConfig("", overrides);
    ASSERT_TRUE(config.ok()) << config.status();
    config_ = *config;
    auto replay = replay::ReplayServer::Create(config_);
    ASSERT_TRUE(replay.ok()) << replay.status();
    replay_ = *std::move(replay);

    learner_ = std::make_unique<learner::LearnerServiceImpl>(config_, 1 << 20, &security_);
    R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config_));
    EXPECT_TRUE(learner_->Publish(net, 0).ok());
    grpc::ServerBuilder builder;
    builder.RegisterService(learner_.get());
    learner_server_ = builder.BuildAndStart();
    ASSERT_NE(learner_server_, nullptr);

    options_.learner_address = "in-process learner";
    options_.learner_channel = learner_server_->InProcessChannel(
        ClientChannelArguments(config_.replay().max_message_bytes()));
    options_.replay_address = "in-process replay";
    options_.replay_channel = replay_->InProcessChannel();
    options_.actor_index = 0;
    options_.actor_id = "actor-test";
  }
  void TearDown() override {
    if (learner_server_ != nullptr) learner_server_->Shutdown();
  }

  hanabi_sad::RunConfig config_;
  Security security_;
  std::unique_ptr<replay::ReplayServer> replay_;
  std::unique_ptr<learner::LearnerServiceImpl> learner_;
  std::unique_ptr<grpc::Server> learner_server_;
  ActorOptions options_;
};

TEST_F(ActorTest, ActsUntilStoppedThenSendsWhatIsQueued) {
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  ASSERT_TRUE(actor.ok()) << actor.status();
  absl::Status result;
  std::thread run([&] { result = (*actor)->Run(stop); });
  PollUntil(
      absl::Seconds(30), [&] { return replay_->buffer().size() >= 20; }, absl::Milliseconds(50));
  stop = true;
  run.join();
  EXPECT_TRUE(result.ok()) << result;
  EXPECT_GE(replay_->buffer().size(), 20);
}

// A forward pass that throws (as LibTorch does on a device fault): Run ends with the error, its
// threads joined, instead of the process ending or the actor acting on without inference.
TEST_F(ActorTest, AFailingForwardPassEndsRunWithTheError) {
  std::atomic<int> passes{0};
  options_.before_pass = [&] { TORCH_CHECK(++passes < 5, "injected device fault"); };
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  ASSERT_TRUE(actor.ok()) << actor.status();
  const absl::Time start = absl::Now();
  const absl::Status result = (*actor)->Run(stop);
  EXPECT_EQ(result.code(), absl::StatusCode::kInternal);
  EXPECT_EQ(result.message(), "forward pass: injected device fault");
  EXPECT_LT(absl::Now() - start, absl::Seconds(30));
  EXPECT_FALSE(stop);
}

TEST_F(ActorTest, CreateEndsWithCancelledWhenStoppedWhileWaiting) {
  // Nothing listens there.
  options_.replay_channel =
      grpc::CreateChannel("unix:" + ::testing::TempDir() + "/actor_test_nothing_listens",
                          grpc::InsecureChannelCredentials());
  std::atomic<bool> stop{false};
  std::thread stopper([&] {
    absl::SleepFor(absl::Milliseconds(300));
    stop = true;
  });
  auto actor = Actor::Create(options_, config_, stop);
  stopper.join();
  EXPECT_EQ(actor.status().code(), absl::StatusCode::kCancelled);
  EXPECT_TRUE(RunActor(options_, config_, stop).ok()) << "stopped before acting is a clean end";
}

// The learner's service behind a front that a test makes misbehave: GetWeights answers with an
// injected error, or is slow, while the rest passes through.
class FlakyLearner final : public learner::LearnerServiceBase {
 public:
  explicit FlakyLearner(learner::LearnerServiceImpl* real) : real_(real) {}
  grpc::ServerWriteReactor<grpc::ByteBuffer>* GetWeights(grpc::CallbackServerContext* context,
                                                         const grpc::ByteBuffer* request) override {
    const int failures = failures_left_.fetch_sub(1);
    if (failures > 0) {
      // Alternately the transient errors a loaded or restarting server gives.
      return learner::WriteWeightsAnswer(
          {grpc::Status(failures % 2 == 0 ? grpc::StatusCode::INTERNAL
                                          : grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "injected"),
           nullptr});
    }
    if (slow_.load()) absl::SleepFor(absl::Seconds(3));
    return real_->GetWeights(context, request);
  }
  grpc::Status GetConfig(grpc::ServerContext* context, const hanabi_sad::GetConfigRequest* request,
                         hanabi_sad::GetConfigResponse* response) override {
    return real_->GetConfig(context, request, response);
  }
  grpc::Status GetStatus(grpc::ServerContext* context, const hanabi_sad::GetStatusRequest* request,
                         hanabi_sad::GetStatusResponse* response) override {
    return real_->GetStatus(context, request, response);
  }
  grpc::Status RegisterActor(grpc::ServerContext* context,
                             const hanabi_sad::RegisterActorRequest* request,
                             hanabi_sad::RegisterActorResponse* response) override {
    if (request->has_want_index()) ++renewals_;
    return real_->RegisterActor(context, request, response);
  }
  std::atomic<int> failures_left_{0};
  std::atomic<bool> slow_{false};
  std::atomic<int> renewals_{0};

 private:
  learner::LearnerServiceImpl* const real_;
};

class FlakyLearnerTest : public ActorTest {
 protected:
  void SetUp() override {
    ActorTest::SetUp();
    flaky_ = std::make_unique<FlakyLearner>(learner_.get());
    grpc::ServerBuilder builder;
    builder.RegisterService(flaky_.get());
    flaky_server_ = builder.BuildAndStart();
    options_.learner_channel = flaky_server_->InProcessChannel(
        ClientChannelArguments(config_.replay().max_message_bytes()));
  }
  void TearDown() override {
    flaky_server_->Shutdown();
    ActorTest::TearDown();
  }
  // The weights version the learner's status says the actor holds; -1 before its first poll.
  int64_t HeldVersion() {
    const hanabi_sad::LearnerStatus status = learner_->Status();
    return status.actors_size() == 0 ? -1 : status.actors(0).weights_version();
  }
  std::unique_ptr<FlakyLearner> flaky_;
  std::unique_ptr<grpc::Server> flaky_server_;
};

TEST_F(FlakyLearnerTest, TransientWeightsErrorsAreRetriedNotFatal) {
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  ASSERT_TRUE(actor.ok()) << actor.status();
  absl::Status result;
  std::thread run([&] { result = (*actor)->Run(stop); });
  // INTERNAL and RESOURCE_EXHAUSTED, then newer weights: the actor takes them and acts on.
  flaky_->failures_left_ = 5;
  R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config_));
  EXPECT_TRUE(learner_->Publish(net, 10).ok());
  PollUntil(
      absl::Seconds(30), [&] { return HeldVersion() == 10; }, absl::Milliseconds(50));
  EXPECT_EQ(HeldVersion(), 10);
  EXPECT_LE(flaky_->failures_left_, 0);
  stop = true;
  run.join();
  EXPECT_TRUE(result.ok()) << result;
}

class LeaseTest : public FlakyLearnerTest {
 protected:
  // A lease of 2 s, renewed every 0.5 s.
  std::vector<std::string> MoreConfig() const override {
    return {"actor.weights_poll_s=0.2", "actor.lease_s=2", "actor.threads=1"};
  }
};

TEST_F(LeaseTest, LeasesAreRenewedWhileAWeightsPullIsSlow) {
  options_.actor_index = -1;  // lease a slot
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  ASSERT_TRUE(actor.ok()) << actor.status();
  absl::Status result;
  std::thread run([&] { result = (*actor)->Run(stop); });
  // Every weights pull now takes 3 s, longer than the lease's first half.
  flaky_->slow_ = true;
  const int before = flaky_->renewals_;
  absl::SleepFor(absl::Seconds(4));
  EXPECT_GE(flaky_->renewals_ - before, 4) << "renewals waited behind the weights pull";
  // The slot is still leased: a newcomer finds none free.
  auto stub = hanabi_sad::LearnerService::NewStub(options_.learner_channel);
  grpc::ClientContext context;
  hanabi_sad::RegisterActorRequest request;
  request.set_actor_id("newcomer");
  hanabi_sad::RegisterActorResponse response;
  EXPECT_EQ(stub->RegisterActor(&context, request, &response).error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
  flaky_->slow_ = false;
  stop = true;
  run.join();
  EXPECT_TRUE(result.ok()) << result;
}

TEST_F(ActorTest, AReplayServingAnotherGameIsRefused) {
  auto other =
      ResolveRunConfig("", {"game.preset=Hanabi-Small", "replay.listen_address=127.0.0.1:0"});
  ASSERT_TRUE(other.ok());
  auto other_replay = replay::ReplayServer::Create(*other);
  ASSERT_TRUE(other_replay.ok());
  options_.replay_channel = (*other_replay)->InProcessChannel();
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  EXPECT_EQ(actor.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(actor.status().message().find("serves another game"), std::string::npos)
      << actor.status();
}

}  // namespace
}  // namespace hanabi::actor
