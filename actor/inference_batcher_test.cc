#include "actor/inference_batcher.h"

#include <thread>

#include "gtest/gtest.h"

namespace hanabi::actor {
namespace {

constexpr int64_t kActions = 4;

R2d2Options SmallNet() {
  R2d2Options o;
  o.observation_size = 6;
  o.num_actions = kActions;
  o.hidden_size = 8;
  o.lstm_layers = 1;
  return o;
}

TEST(InferenceBatcherTest, OnePassServesEveryThreadWithItsOwnRows) {
  torch::manual_seed(1);
  R2d2Net net = *CreateR2d2Net(SmallNet());
  R2d2Net reference = *CreateR2d2Net(SmallNet());
  ASSERT_TRUE(ImportWeights(ExportWeights(net), reference).ok());
  InferenceBatcher batcher(net, torch::kCPU, /*clients=*/2, /*weights_version=*/-1,
                           absl::Seconds(5));
  const torch::Tensor a = torch::rand({3, 6});
  const torch::Tensor b = torch::rand({5, 6});
  // Masks with illegal actions: the dueling head must see each request's own rows.
  const torch::Tensor legal_a = torch::rand({3, kActions}).round();
  const torch::Tensor legal_b = torch::rand({5, kActions}).round();
  absl::StatusOr<InferenceReply> reply_a, reply_b;
  std::thread ta([&] { reply_a = batcher.Infer({a, legal_a, batcher.InitialHidden(3)}); });
  std::thread tb([&] { reply_b = batcher.Infer({b, legal_b, batcher.InitialHidden(5)}); });
  ta.join();
  tb.join();
  ASSERT_TRUE(reply_a.ok() && reply_b.ok());
  torch::NoGradGuard no_grad;
  const R2d2Output ra =
      reference->Forward(a.unsqueeze(0), reference->InitialHidden(3), legal_a.unsqueeze(0));
  const R2d2Output rb =
      reference->Forward(b.unsqueeze(0), reference->InitialHidden(5), legal_b.unsqueeze(0));
  EXPECT_TRUE(torch::allclose(reply_a->q, ra.q.squeeze(0), 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(reply_b->q, rb.q.squeeze(0), 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(reply_b->hidden.h, rb.hidden.h, 1e-5, 1e-6));
  const InferenceBatcher::Stats stats = batcher.stats();
  EXPECT_EQ(stats.passes, 1);  // both requests went through the same forward pass
  EXPECT_EQ(stats.rows, 8);
  EXPECT_EQ(stats.requests, 2);
}

TEST(InferenceBatcherTest, SwapsWeightsBetweenPassesAndRefusesOnesThatDoNotFit) {
  torch::manual_seed(2);
  R2d2Net net = *CreateR2d2Net(SmallNet());
  R2d2Net other = *CreateR2d2Net(SmallNet());
  InferenceBatcher batcher(net, torch::kCPU, 1);
  EXPECT_EQ(batcher.weights_version(), -1);

  R2d2Options bigger = SmallNet();
  bigger.hidden_size = 16;
  R2d2Net wrong = *CreateR2d2Net(bigger);
  const absl::Status refused = batcher.SetWeights({7, 70, ExportWeights(wrong)});
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("does not fit"), std::string::npos);

  ASSERT_TRUE(batcher.SetWeights({3, 30, ExportWeights(other)}).ok());
  const torch::Tensor x = torch::rand({2, 6});
  auto reply = batcher.Infer({x, torch::ones({2, kActions}), batcher.InitialHidden(2)});
  ASSERT_TRUE(reply.ok());
  EXPECT_EQ(reply->weights_version, 3);
  EXPECT_EQ(batcher.weights_version(), 3);
  torch::NoGradGuard no_grad;
  EXPECT_TRUE(torch::allclose(
      reply->q,
      other->Forward(x.unsqueeze(0), other->InitialHidden(2), torch::ones({1, 2, kActions}))
          .q.squeeze(0),
      1e-5, 1e-6));
}

TEST(InferenceBatcherTest, CloseCancelsWaitingAndLaterRequests) {
  R2d2Net net = *CreateR2d2Net(SmallNet());
  InferenceBatcher batcher(net, torch::kCPU, 1);
  batcher.Close();
  auto reply =
      batcher.Infer({torch::rand({1, 6}), torch::ones({1, kActions}), batcher.InitialHidden(1)});
  EXPECT_EQ(reply.status().code(), absl::StatusCode::kCancelled);
}

}  // namespace
}  // namespace hanabi::actor
