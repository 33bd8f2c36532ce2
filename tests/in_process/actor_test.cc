// The Actor against the real services in this process: a ReplayServer and the learner's
// LearnerService (weights published once, as a learner does when it starts), reached over
// in-process channels (ActorOptions::learner_channel, replay_channel).
#include "actor/actor.h"

#include <atomic>
#include <cstdlib>
#include <map>
#include <random>
#include <set>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "tests/simulated_actor.h"
#include "absl/time/clock.h"
#include "common/model/net_options.h"
#include "common/rpc/grpc_security.h"
#include "common/wire/run_config.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "learner/learner_service.h"
#include "replay_server/replay_server.h"
#include "tests/episode_fixtures.h"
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
    if (request->has_want_index()) {
      ++renewals_;
      // A partition of the learner for renewals only: the lease runs out at the learner.
      if (refuse_renewals_) {
        return grpc::Status(grpc::StatusCode::UNAVAILABLE, "injected partition");
      }
    }
    return real_->RegisterActor(context, request, response);
  }
  std::atomic<bool> refuse_renewals_{false};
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

// Episodes the replay took; once it stops growing for a second, the actor stopped.
int64_t Inserted(replay::ReplayServer& replay) { return replay.buffer().Stats().inserted(); }

bool StopsInserting(replay::ReplayServer& replay) {
  int64_t last = -1;
  return PollUntil(
      absl::Seconds(15),
      [&] {
        const int64_t now = Inserted(replay);
        const bool still = now == last;
        last = now;
        return still;
      },
      absl::Seconds(1));
}

// The lease is a fence: once it ends unrenewed (here the learner is cut off for renewals), the
// actor stops acting and sending, and another actor may take the slot; then the first must not
// act on it again. Before, acting went on while the renewals failed, and two actors shared the
// slot's exploration rate and deals.
TEST_F(LeaseTest, AnActorWhoseLeaseEndedNeverActsBesideTheSlotsNewHolder) {
  options_.actor_index = -1;
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  ASSERT_TRUE(actor.ok()) << actor.status();
  absl::Status result;
  std::thread run([&] { result = (*actor)->Run(stop); });
  ASSERT_TRUE(PollUntil(absl::Seconds(30), [&] { return Inserted(*replay_) > 10; },
                        absl::Milliseconds(50)));
  flaky_->refuse_renewals_ = true;
  const absl::Time cut = absl::Now();
  ASSERT_TRUE(StopsInserting(*replay_)) << "the actor acted on after its lease ended";
  EXPECT_LT(absl::Now() - cut, absl::Seconds(6)) << "it stopped at its lease's end (2 s)";
  // The learner gave the slot to a newcomer; the first actor stays stopped.
  auto stub = hanabi_sad::LearnerService::NewStub(options_.learner_channel);
  grpc::ClientContext context;
  hanabi_sad::RegisterActorRequest request;
  request.set_actor_id("newcomer");
  hanabi_sad::RegisterActorResponse response;
  ASSERT_TRUE(stub->RegisterActor(&context, request, &response).ok());
  EXPECT_EQ(response.actor_index(), 0);
  const int64_t held = Inserted(*replay_);
  flaky_->refuse_renewals_ = false;
  // Its next renewal finds the slot another's: Run ends with that, and it never acted again.
  run.join();
  EXPECT_EQ(result.code(), absl::StatusCode::kFailedPrecondition) << result;
  EXPECT_NE(result.message().find("leased to another actor"), std::string::npos) << result;
  EXPECT_EQ(Inserted(*replay_), held);
}

TEST_F(LeaseTest, AnActorWhoseLeaseEndedActsAgainOnceRenewed) {
  options_.actor_index = -1;
  std::atomic<bool> stop{false};
  auto actor = Actor::Create(options_, config_, stop);
  ASSERT_TRUE(actor.ok()) << actor.status();
  absl::Status result;
  std::thread run([&] { result = (*actor)->Run(stop); });
  ASSERT_TRUE(PollUntil(absl::Seconds(30), [&] { return Inserted(*replay_) > 10; },
                        absl::Milliseconds(50)));
  flaky_->refuse_renewals_ = true;
  ASSERT_TRUE(StopsInserting(*replay_));
  // Nobody took the slot: the renewal that gets through holds it again, and acting resumes.
  const int64_t paused = Inserted(*replay_);
  flaky_->refuse_renewals_ = false;
  EXPECT_TRUE(PollUntil(absl::Seconds(15), [&] { return Inserted(*replay_) > paused + 10; },
                        absl::Milliseconds(50)));
  stop = true;
  run.join();
  EXPECT_TRUE(result.ok()) << result;
}

// Counts the calls made on a channel, by method.
class CallCounter {
 public:
  void Count(const std::string& method) {
    absl::MutexLock lock(&mu_);
    ++calls_[method];
  }
  std::map<std::string, int> calls() const {
    absl::MutexLock lock(&mu_);
    return calls_;
  }
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> Factories() {
    std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> out;
    out.push_back(std::make_unique<Factory>(this));
    return out;
  }

 private:
  class Interceptor final : public grpc::experimental::Interceptor {
   public:
    void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
      methods->Proceed();
    }
  };
  class Factory final : public grpc::experimental::ClientInterceptorFactoryInterface {
   public:
    explicit Factory(CallCounter* counter) : counter_(counter) {}
    grpc::experimental::Interceptor* CreateClientInterceptor(
        grpc::experimental::ClientRpcInfo* info) override {
      counter_->Count(info->method());
      return new Interceptor;
    }

   private:
    CallCounter* const counter_;
  };
  mutable absl::Mutex mu_;
  std::map<std::string, int> calls_ ABSL_GUARDED_BY(mu_);
};

class CallMixTest : public ActorTest {
 protected:
  std::vector<std::string> MoreConfig() const override {
    return {"actor.weights_poll_s=0.2", "actor.lease_s=2", "actor.log_interval_s=1",
            "actor.threads=1"};
  }
  // Channels to both services that count the calls made on them into `counter`.
  std::pair<std::shared_ptr<grpc::Channel>, std::shared_ptr<grpc::Channel>> CountedChannels(
      CallCounter* counter) {
    const grpc::ChannelArguments args = ClientChannelArguments(config_.replay().max_message_bytes());
    auto learner = learner_server_->experimental().InProcessChannelWithInterceptors(
        args, counter->Factories());
    auto replay = grpc::experimental::CreateCustomChannelWithInterceptors(
        absl::StrCat("127.0.0.1:", replay_->port()), grpc::InsecureChannelCredentials(), args,
        counter->Factories());
    return {learner, replay};
  }
};

// actor_swarm's figures are what a swarm of real actors costs only if its simulated actor
// makes the calls a real one does, as often: this runs each for the same time and compares the
// calls by method. (The simulated actor lacked the status poll every real actor made each
// second, the largest cost of all; the real one no longer makes it.)
TEST_F(CallMixTest, ASimulatedActorMakesTheCallsARealActorMakes) {
  constexpr absl::Duration kFor = absl::Seconds(4);
  CallCounter real;
  {
    auto [learner, replay] = CountedChannels(&real);
    options_.learner_channel = learner;
    options_.replay_channel = replay;
    options_.actor_index = -1;  // a leased slot, as deployed
    std::atomic<bool> stop{false};
    auto config = FetchRunConfig(options_, stop);
    ASSERT_TRUE(config.ok()) << config.status();
    auto actor = Actor::Create(options_, *config, stop);
    ASSERT_TRUE(actor.ok()) << actor.status();
    std::thread stopper([&] {
      absl::SleepFor(kFor);
      stop = true;
    });
    EXPECT_TRUE((*actor)->Run(stop).ok());
    stopper.join();
  }
  CallCounter simulated;
  {
    auto [learner, replay] = CountedChannels(&simulated);
    std::vector<hanabi_sad::Episode> episodes;
    std::mt19937_64 rng(1);
    auto env = *CreateEnvironment(config_.game(), 1);
    for (int i = 0; i < 8; ++i)
      episodes.push_back(test_support::RecordRandomEpisode(env.get(), &rng, "sim", i));
    test_support::SimulatedActorCounters counters;
    test_support::SimulatedActorOptions options;
    options.config = &config_;
    options.learner = learner;
    options.replay = replay;
    options.episodes = &episodes;
    options.episodes_per_s = 20;
    options.counters = &counters;
    test_support::SimulatedActor actor(options);
    std::atomic<bool> stop{false};
    actor.Start(stop);
    absl::SleepFor(kFor);
    stop = true;
    actor.Join();
  }
  const std::map<std::string, int> a = real.calls(), b = simulated.calls();
  std::set<std::string> methods;
  for (const auto& [m, n] : a) methods.insert(m);
  for (const auto& [m, n] : b) methods.insert(m);
  for (const std::string& m : methods) {
    const int x = a.count(m) ? a.at(m) : 0, y = b.count(m) ? b.at(m) : 0;
    std::printf("%-45s real %3d simulated %3d\n", m.c_str(), x, y);
    EXPECT_TRUE(x > 0 && y > 0) << m << ": made by one of them only";
    // The recurring calls, as often (within a factor of two); the one-off ones, as many.
    if (x >= 4 || y >= 4) {
      EXPECT_LE(x, 2 * y) << m;
      EXPECT_LE(y, 2 * x) << m;
    } else {
      EXPECT_LE(std::abs(x - y), 2) << m;
    }
  }
  EXPECT_EQ(a.count("/hanabi_sad.LearnerService/GetStatus"), 0u)
      << "an actor polls no status: the weights answers say the newest version";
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
