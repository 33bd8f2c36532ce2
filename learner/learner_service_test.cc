// LearnerService against an in-process gRPC server, over an in-process channel.
#include "learner/learner_service.h"

#include <limits>

#include <memory>
#include <optional>

#include "absl/strings/str_cat.h"
#include "common/model/model_weights.h"
#include "common/wire/episode_validator.h"
#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/poll_until.h"

namespace hanabi::learner {
namespace {

using test_support::PollUntil;

class LearnerServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = *ResolveRunConfig(
        "", {"game.preset=Hanabi-Very-Small", "model.hidden_size=16", "replay.capacity=100",
             "replay.min_size_to_sample=1", "actor.num_actors=2", "actor.lease_s=1",
             "actor.weights_poll_s=0.5"});
    R2d2Options o;
    o.observation_size = ShapeOf(config_.game())->observation_size;
    o.num_actions = ShapeOf(config_.game())->num_actions;
    o.hidden_size = 16;
    options_ = o;
    torch::manual_seed(1);
    net_ = *CreateR2d2Net(o);
    service_ = std::make_unique<LearnerServiceImpl>(config_, /*max_chunk_bytes=*/4096, &security_);
    grpc::ServerBuilder builder;
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    stub_ = hanabi_sad::LearnerService::NewStub(server_->InProcessChannel({}));
  }
  void TearDown() override { server_->Shutdown(); }

  // `incarnation` 0: the service's own.
  std::vector<hanabi_sad::WeightsChunk> Fetch(
      int64_t have, const std::string& actor = "a0", double steps_per_s = 0,
      uint64_t incarnation = 0, hanabi_sad::DType encoding = hanabi_sad::DTYPE_UNSPECIFIED) {
    grpc::ClientContext context;
    hanabi_sad::GetWeightsRequest request;
    request.set_encoding(encoding);
    request.set_have_version(have);
    request.set_have_incarnation(incarnation != 0 ? incarnation : service_->incarnation());
    request.set_actor_id(actor);
    request.set_steps_per_s(steps_per_s);
    auto reader = stub_->GetWeights(&context, request);
    std::vector<hanabi_sad::WeightsChunk> chunks;
    hanabi_sad::WeightsChunk chunk;
    while (reader->Read(&chunk)) chunks.push_back(chunk);
    EXPECT_TRUE(reader->Finish().ok());
    return chunks;
  }

  hanabi_sad::RunConfig config_;
  R2d2Options options_;
  R2d2Net net_{nullptr};
  std::unique_ptr<LearnerServiceImpl> service_;
  std::unique_ptr<grpc::Server> server_;
  // A new lease (no `want`), or a renewal of slot `want` with `*token`. On success `*index`
  // is the slot and `*token` (when given) the lease's token.
  grpc::Status Register(const std::string& actor, std::optional<int> want, int* index,
                        std::string* token = nullptr) {
    grpc::ClientContext context;
    hanabi_sad::RegisterActorRequest request;
    request.set_actor_id(actor);
    if (want) request.set_want_index(*want);
    if (token != nullptr) request.set_lease_token(*token);
    hanabi_sad::RegisterActorResponse response;
    const grpc::Status status = stub_->RegisterActor(&context, request, &response);
    if (status.ok()) {
      EXPECT_EQ(response.num_actors(), 2);
      EXPECT_DOUBLE_EQ(response.lease_s(), 1);
      EXPECT_EQ(response.lease_token().size(), want ? request.lease_token().size() : 32u);
      *index = response.actor_index();
      if (token != nullptr) *token = response.lease_token();
    }
    return status;
  }

  Security security_;
  std::unique_ptr<hanabi_sad::LearnerService::Stub> stub_;
};

TEST_F(LearnerServiceTest, ServesTheNewestWeightsInChunksAndNothingWhenCurrent) {
  EXPECT_TRUE(Fetch(-1).empty()) << "nothing published yet";
  EXPECT_EQ(service_->version(), -1);
  EXPECT_TRUE(service_->Publish(net_, 0).ok());
  EXPECT_EQ(service_->version(), 0);
  auto chunks = Fetch(-1);
  ASSERT_GT(chunks.size(), 1u);
  auto weights = AssembleWeights(chunks);
  ASSERT_TRUE(weights.ok());
  EXPECT_EQ(weights->version, 0);
  EXPECT_EQ(weights->incarnation, service_->incarnation());
  torch::manual_seed(2);
  R2d2Net actor = *CreateR2d2Net(options_);
  ASSERT_TRUE(ImportWeights(weights->tensors, actor).ok());
  const torch::Tensor obs = torch::randn({2, 3, options_.observation_size});
  const torch::Tensor legal = torch::ones({2, 3, options_.num_actions});
  EXPECT_TRUE(torch::equal(actor->Forward(obs, actor->InitialHidden(3), legal).q,
                           net_->Forward(obs, net_->InitialHidden(3), legal).q));
  EXPECT_TRUE(Fetch(0).empty()) << "already current";
  // The version is the update count.
  EXPECT_TRUE(service_->Publish(net_, 10).ok());
  EXPECT_EQ(AssembleWeights(Fetch(0))->version, 10);
  EXPECT_EQ(AssembleWeights(Fetch(0))->updates, 10);
  EXPECT_TRUE(Fetch(10).empty());
}

TEST_F(LearnerServiceTest, NonFiniteWeightsAreNeverPublished) {
  EXPECT_TRUE(service_->Publish(net_, 10).ok());
  {
    torch::NoGradGuard no_grad;
    net_->parameters()[0].view(-1)[0] = std::numeric_limits<float>::infinity();
  }
  const absl::Status s = service_->Publish(net_, 20);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message(), ::testing::HasSubstr("not finite"));
  EXPECT_EQ(service_->version(), 10) << "the last finite weights stay the newest";
  EXPECT_EQ(AssembleWeights(Fetch(-1))->version, 10);
}

TEST_F(LearnerServiceTest, EachVersionIsSerializedOncePerEncodingAndCounted) {
  EXPECT_TRUE(service_->Publish(net_, 10).ok());
  int64_t bytes = 0;
  const auto first = Fetch(-1);
  for (const auto& c : first) bytes += static_cast<int64_t>(c.ByteSizeLong());
  const auto second = Fetch(-1, "a1");
  ASSERT_EQ(first.size(), second.size());
  for (size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(first[i].SerializeAsString(), second[i].SerializeAsString());
  }
  EXPECT_TRUE(Fetch(10).empty()) << "nothing newer: no body, not counted";
  auto status = service_->Status();
  EXPECT_EQ(status.weights_pulls(), 2);
  EXPECT_EQ(status.weights_bytes_served(), 2 * bytes);

  // bfloat16 and float16: the same tensors in half the data bytes, which an actor imports.
  for (const auto encoding : {hanabi_sad::DTYPE_BFLOAT16, hanabi_sad::DTYPE_FLOAT16}) {
    auto weights = AssembleWeights(Fetch(-1, "a2", 0, 0, encoding));
    ASSERT_TRUE(weights.ok());
    int64_t data = 0;
    for (const auto& t : weights->tensors) {
      EXPECT_EQ(t.tensor().dtype(), encoding);
      data += static_cast<int64_t>(t.tensor().data().size());
    }
    int64_t float_data = 0;
    const auto float_weights = AssembleWeights(first);
    for (const auto& t : float_weights->tensors) float_data += t.tensor().data().size();
    EXPECT_EQ(2 * data, float_data);
    R2d2Net actor = *CreateR2d2Net(options_);
    EXPECT_TRUE(ImportWeights(weights->tensors, actor).ok());
  }
  // Another dtype is refused, naming it.
  grpc::ClientContext context;
  hanabi_sad::GetWeightsRequest request;
  request.set_encoding(hanabi_sad::DTYPE_UINT8);
  auto reader = stub_->GetWeights(&context, request);
  hanabi_sad::WeightsChunk chunk;
  EXPECT_FALSE(reader->Read(&chunk));
  const grpc::Status refused = reader->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.error_message(), ::testing::HasSubstr("DTYPE_UINT8"));
}

TEST_F(LearnerServiceTest, WeightsOfAnEarlierLearnerAreReplacedWhateverTheirVersion) {
  // A learner resumed from an older checkpoint (after a crash) publishes a lower version than
  // the actor holds; its weights are the run's now, and the actor gets them.
  EXPECT_TRUE(service_->Publish(net_, 5000).ok());
  const uint64_t earlier = service_->incarnation() + 1;
  auto chunks = Fetch(/*have=*/5300, "a0", 0, earlier);
  ASSERT_FALSE(chunks.empty());
  EXPECT_EQ(AssembleWeights(chunks)->version, 5000);
  // Until then the status says the actor holds weights of no version of this learner.
  ASSERT_EQ(service_->Status().actors_size(), 1);
  EXPECT_EQ(service_->Status().actors(0).weights_version(), -1);
  EXPECT_TRUE(Fetch(5000).empty());
  EXPECT_EQ(service_->Status().actors(0).weights_version(), 5000);
  EXPECT_FALSE(service_->Status().incarnation().empty());
  // Two services (two learner processes) never share an incarnation.
  LearnerServiceImpl other(config_, 4096, &security_);
  EXPECT_NE(other.incarnation(), service_->incarnation());
}

TEST_F(LearnerServiceTest, LeasesDistinctSlotsRenewsThemAndFreesExpiredOnes) {
  int a = -1, b = -1, c = -1;
  std::string token_a, token_b, token_c;
  ASSERT_TRUE(Register("actor-a", std::nullopt, &a, &token_a).ok());
  ASSERT_TRUE(Register("actor-b", std::nullopt, &b, &token_b).ok());
  EXPECT_EQ(a, 0);
  EXPECT_EQ(b, 1);
  EXPECT_NE(token_a, token_b);
  grpc::Status full = Register("actor-c", std::nullopt, &c, &token_c);
  EXPECT_EQ(full.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(full.error_message(), ::testing::HasSubstr("actor.num_actors"));
  // Asking again with the lease's token renews the same slot.
  int again = -1;
  ASSERT_TRUE(Register("actor-a", 0, &again, &token_a).ok());
  EXPECT_EQ(again, 0);
  EXPECT_EQ(Register("", std::nullopt, &c).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // Renewing only a: b's lease (1 s) runs out and its slot goes to c.
  grpc::Status renewed, got;
  PollUntil(
      absl::Seconds(10),
      [&] {
        renewed = Register("actor-a", 0, &again, &token_a);
        if (!renewed.ok()) return true;  // a failed renewal ends the wait (asserted below)
        got = Register("actor-c", std::nullopt, &c, &token_c);
        return got.ok();
      },
      absl::Milliseconds(100));
  ASSERT_TRUE(renewed.ok()) << renewed.error_message();
  ASSERT_TRUE(got.ok()) << got.error_message();
  EXPECT_EQ(c, 1);
  // b, back late, cannot take its old slot from c.
  const grpc::Status lost = Register("actor-b", 1, &b, &token_b);
  EXPECT_EQ(lost.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(lost.error_message(), ::testing::HasSubstr("leased to another actor (actor-c)"));
  EXPECT_EQ(Register("actor-d", 7, &c, &token_c).error_code(),
            grpc::StatusCode::FAILED_PRECONDITION);
}

TEST_F(LearnerServiceTest, ALeaseIsHeldByItsTokenNotByTheActorId) {
  int index = -1;
  std::string token;
  ASSERT_TRUE(Register("pod-0", std::nullopt, &index, &token).ok());
  ASSERT_EQ(index, 0);
  // Another process with the same actor_id (a pod started again, or anyone holding the actor
  // token) gets a lease of its own, not slot 0's.
  int other = -1;
  std::string other_token;
  ASSERT_TRUE(Register("pod-0", std::nullopt, &other, &other_token).ok());
  EXPECT_EQ(other, 1);
  EXPECT_NE(other_token, token);
  // Nor can it renew or take slot 0, with a guessed token or with none.
  std::string guessed(token.size(), '0');
  const grpc::Status stolen = Register("pod-0", 0, &other, &guessed);
  EXPECT_EQ(stolen.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(stolen.error_message(), ::testing::HasSubstr("leased to another actor"));
  EXPECT_EQ(Register("pod-0", 0, &other).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  std::string stray = token;
  EXPECT_EQ(Register("pod-0", std::nullopt, &other, &stray).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  // The holder renews as before.
  ASSERT_TRUE(Register("pod-0", 0, &index, &token).ok());
  EXPECT_EQ(index, 0);
}

TEST_F(LearnerServiceTest, AfterARestartActorsRenewIntoTheirOldSlots) {
  // A new learner process has no leases; an actor renewing slot 1 with its token gets slot 1,
  // not the lowest, and keeps its token.
  int index = -1;
  std::string token = "token-from-the-previous-learner";
  ASSERT_TRUE(Register("actor-b", 1, &index, &token).ok());
  EXPECT_EQ(index, 1);
  EXPECT_EQ(token, "token-from-the-previous-learner");
  ASSERT_TRUE(Register("actor-a", std::nullopt, &index).ok());
  EXPECT_EQ(index, 0);
}

TEST_F(LearnerServiceTest, AResumedLearnerHoldsSlotsForRenewalsFirst) {
  service_->HoldSlotsForRenewals();  // for lease_s / 2 = 0.5 s
  int index = -1;
  const grpc::Status held = Register("newcomer", std::nullopt, &index);
  EXPECT_EQ(held.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(held.error_message(), ::testing::HasSubstr("renewals"));
  std::string token = "token-from-the-previous-learner";
  ASSERT_TRUE(Register("actor-b", 0, &index, &token).ok()) << "a renewal gets its slot at once";
  EXPECT_EQ(index, 0);
  grpc::Status later;
  PollUntil(
      absl::Seconds(10),
      [&] {
        later = Register("newcomer", std::nullopt, &index);
        return later.ok();
      },
      absl::Milliseconds(50));
  ASSERT_TRUE(later.ok()) << later.error_message();
  EXPECT_EQ(index, 1);
}

TEST_F(LearnerServiceTest, KeepsABoundedListOfActors) {
  EXPECT_TRUE(service_->Publish(net_, 0).ok());
  for (size_t i = 0; i <= LearnerServiceImpl::kMaxActors; ++i) {
    Fetch(0, absl::StrCat("actor-", i));
  }
  const hanabi_sad::LearnerStatus s = service_->Status();
  EXPECT_EQ(s.actors_size(), static_cast<int>(LearnerServiceImpl::kMaxActors));
  // The oldest was forgotten for the newest.
  EXPECT_EQ(s.actors(0).actor_id(), "actor-1");
  grpc::ClientContext context;
  hanabi_sad::GetWeightsRequest request;
  request.set_actor_id(std::string(kMaxActorIdBytes + 1, 'x'));
  auto reader = stub_->GetWeights(&context, request);
  hanabi_sad::WeightsChunk chunk;
  while (reader->Read(&chunk)) {
  }
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(LearnerServiceTest, RemembersWhichActorsAskedAndServesTheConfig) {
  Fetch(-1, "actor-7");
  Fetch(-1, "actor-9");
  const hanabi_sad::LearnerStatus seen = service_->Status();
  ASSERT_EQ(seen.actors_size(), 2);
  EXPECT_EQ(seen.actors(0).actor_id(), "actor-7");
  EXPECT_EQ(seen.actors(1).actor_id(), "actor-9");
  grpc::ClientContext context;
  hanabi_sad::GetConfigResponse response;
  ASSERT_TRUE(stub_->GetConfig(&context, {}, &response).ok());
  EXPECT_EQ(response.config().game().preset(), "Hanabi-Very-Small");
  EXPECT_EQ(response.config().model().hidden_size(), 16);
}

TEST_F(LearnerServiceTest, StatusCarriesTheLoopsFiguresTheVersionAndTheActors) {
  hanabi_sad::LearnerStatus update;
  update.set_updates(42);
  update.set_loss(0.5);
  update.set_replay_size(1000);
  service_->UpdateStatus(update);
  EXPECT_TRUE(service_->Publish(net_, 0).ok());
  Fetch(-1, "actor-3", 1500);
  Fetch(0, "actor-4", 500);
  Fetch(0, "actor-3", 2000);  // the newest figure counts
  grpc::ClientContext context;
  hanabi_sad::GetStatusRequest with_actors;
  with_actors.set_include_actors(true);
  hanabi_sad::GetStatusResponse response;
  ASSERT_TRUE(stub_->GetStatus(&context, with_actors, &response).ok());
  const auto& s = response.status();
  EXPECT_EQ(s.updates(), 42);
  EXPECT_DOUBLE_EQ(s.loss(), 0.5);
  EXPECT_EQ(s.replay_size(), 1000);
  EXPECT_EQ(s.weights_version(), 0);
  EXPECT_GT(s.uptime_s(), 0.0);
  ASSERT_EQ(s.actors_size(), 2);
  EXPECT_EQ(s.actors(0).actor_id(), "actor-3");
  EXPECT_GE(s.actors(0).seconds_ago(), 0.0);
  EXPECT_DOUBLE_EQ(s.actors(0).steps_per_s(), 2000);
  EXPECT_DOUBLE_EQ(s.actor_steps_per_s(), 2500);
  // Without asking for it, no list (it is as long as the run has actors), but the same sum.
  grpc::ClientContext plain;
  ASSERT_TRUE(stub_->GetStatus(&plain, {}, &response).ok());
  EXPECT_EQ(response.status().actors_size(), 0);
  EXPECT_DOUBLE_EQ(response.status().actor_steps_per_s(), 2500);
  EXPECT_EQ(response.status().updates(), 42);
}

TEST_F(LearnerServiceTest, EveryWeightsAnswerSaysTheNewestVersion) {
  // What an actor needs of the status, from the call it makes anyway.
  EXPECT_TRUE(service_->Publish(net_, 30).ok());
  int64_t newest = -1;
  hanabi_sad::GetWeightsRequest request;
  request.set_have_version(-1);
  auto pulled = PullWeights(*stub_, request, nullptr, &newest);
  ASSERT_TRUE(pulled.ok());
  ASSERT_TRUE(pulled->has_value());
  EXPECT_EQ(newest, 30);
  request.set_have_version(30);
  request.set_have_incarnation(service_->incarnation());
  EXPECT_TRUE(service_->Publish(net_, 40).ok());
  request.set_have_version(40);
  newest = -1;
  auto nothing = PullWeights(*stub_, request, nullptr, &newest);
  ASSERT_TRUE(nothing.ok());
  EXPECT_FALSE(nothing->has_value()) << "already current";
  EXPECT_EQ(newest, 40) << "and told the newest all the same";
}

}  // namespace
}  // namespace hanabi::learner
