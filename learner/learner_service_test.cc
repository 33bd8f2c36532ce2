// LearnerService against an in-process gRPC server on 127.0.0.1 (a port picked at run time).
#include "learner/learner_service.h"

#include <memory>

#include "common/model_weights.h"
#include "common/run_config.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"

namespace hanabi::learner {
namespace {

class LearnerServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = *ResolveRunConfig("", {"game.preset=Hanabi-Very-Small", "model.hidden_size=16",
                                     "replay.capacity=100", "replay.min_size_to_sample=1"});
    R2d2Options o;
    o.observation_size = ShapeOf(config_.game())->observation_size;
    o.num_actions = ShapeOf(config_.game())->num_actions;
    o.hidden_size = 16;
    options_ = o;
    torch::manual_seed(1);
    net_ = *CreateR2d2Net(o);
    service_ = std::make_unique<LearnerServiceImpl>(config_, /*max_chunk_bytes=*/4096);
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(port_, 0);
    stub_ = hanabi_sad::LearnerService::NewStub(
        grpc::CreateChannel(absl::StrCat("127.0.0.1:", port_), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override { server_->Shutdown(); }

  std::vector<hanabi_sad::WeightsChunk> Fetch(int64_t have, const std::string& actor = "a0",
                                              double steps_per_s = 0) {
    grpc::ClientContext context;
    hanabi_sad::GetWeightsRequest request;
    request.set_have_version(have);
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
  std::unique_ptr<hanabi_sad::LearnerService::Stub> stub_;
  int port_ = 0;
};

TEST_F(LearnerServiceTest, ServesTheNewestWeightsInChunksAndNothingWhenCurrent) {
  EXPECT_TRUE(Fetch(-1).empty()) << "nothing published yet";
  EXPECT_EQ(service_->Publish(net_, 0), 0);
  auto chunks = Fetch(-1);
  ASSERT_GT(chunks.size(), 1u);
  auto weights = AssembleWeights(chunks);
  ASSERT_TRUE(weights.ok());
  EXPECT_EQ(weights->version, 0);
  torch::manual_seed(2);
  R2d2Net actor = *CreateR2d2Net(options_);
  ASSERT_TRUE(ImportWeights(weights->tensors, actor).ok());
  const torch::Tensor obs = torch::randn({2, 3, options_.observation_size});
  const torch::Tensor legal = torch::ones({2, 3, options_.num_actions});
  EXPECT_TRUE(torch::equal(actor->Forward(obs, actor->InitialHidden(3), legal).q,
                           net_->Forward(obs, net_->InitialHidden(3), legal).q));
  EXPECT_TRUE(Fetch(0).empty()) << "already current";
  EXPECT_EQ(service_->Publish(net_, 10), 1);
  EXPECT_EQ(AssembleWeights(Fetch(0))->version, 1);
  EXPECT_EQ(AssembleWeights(Fetch(0))->updates, 10);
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
  service_->Publish(net_, 0);
  Fetch(-1, "actor-3", 1500);
  Fetch(0, "actor-4", 500);
  Fetch(0, "actor-3", 2000);  // the newest figure counts
  grpc::ClientContext context;
  hanabi_sad::GetStatusResponse response;
  ASSERT_TRUE(stub_->GetStatus(&context, {}, &response).ok());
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
}

}  // namespace
}  // namespace hanabi::learner
