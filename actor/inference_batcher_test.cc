#include "actor/inference_batcher.h"

#include <cmath>

#include <atomic>
#include <thread>

#include "absl/synchronization/notification.h"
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
  InferenceBatcherOptions options;
  options.clients = 2;
  options.max_wait = absl::Seconds(5);
  InferenceBatcher batcher(net, torch::kCPU, options);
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
  InferenceBatcher batcher(net, torch::kCPU);
  EXPECT_EQ(batcher.weights_version(), -1);

  R2d2Options bigger = SmallNet();
  bigger.hidden_size = 16;
  R2d2Net wrong = *CreateR2d2Net(bigger);
  const absl::Status refused = batcher.SetWeights({7, 70, ExportWeights(wrong)});
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("does not fit"), std::string::npos);

  R2d2Net diverged = *CreateR2d2Net(SmallNet());
  {
    torch::NoGradGuard no_grad;
    diverged->parameters()[0].view(-1)[0] = std::nanf("");
  }
  const absl::Status nonfinite = batcher.SetWeights({5, 50, ExportWeights(diverged)});
  EXPECT_EQ(nonfinite.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(nonfinite.message().find("not finite"), std::string::npos);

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
  InferenceBatcher batcher(net, torch::kCPU);
  batcher.Close();
  auto reply =
      batcher.Infer({torch::rand({1, 6}), torch::ones({1, kActions}), batcher.InitialHidden(1)});
  EXPECT_EQ(reply.status().code(), absl::StatusCode::kCancelled);
}

// A pass that throws (LibTorch's c10::Error, as a wrong shape or a device fault would) answers
// every request in it with INTERNAL and its message; the batcher serves on.
TEST(InferenceBatcherTest, AFailingPassAnswersEveryRequestWithTheError) {
  R2d2Net net = *CreateR2d2Net(SmallNet());
  std::atomic<int> passes{0};
  InferenceBatcherOptions options;
  options.clients = 2;
  options.max_wait = absl::Seconds(5);
  options.before_pass = [&] { TORCH_CHECK(passes++ > 0, "injected fault"); };
  InferenceBatcher batcher(net, torch::kCPU, options);
  absl::StatusOr<InferenceReply> replies[2];
  std::thread ta([&] {
    replies[0] =
        batcher.Infer({torch::rand({1, 6}), torch::ones({1, kActions}), batcher.InitialHidden(1)});
  });
  std::thread tb([&] {
    replies[1] =
        batcher.Infer({torch::rand({2, 6}), torch::ones({2, kActions}), batcher.InitialHidden(2)});
  });
  ta.join();
  tb.join();
  for (const auto& reply : replies) {
    EXPECT_EQ(reply.status().code(), absl::StatusCode::kInternal);
    EXPECT_EQ(reply.status().message(), "forward pass: injected fault");
  }
  auto after =
      batcher.Infer({torch::rand({1, 6}), torch::ones({1, kActions}), batcher.InitialHidden(1)});
  EXPECT_TRUE(after.ok()) << after.status();
}

// A pass that never ends: Infer gives up at its deadline instead of waiting forever.
TEST(InferenceBatcherTest, AStuckPassEndsTheWaitAtTheDeadline) {
  R2d2Net net = *CreateR2d2Net(SmallNet());
  absl::Notification release;
  InferenceBatcherOptions options;
  options.reply_deadline = absl::Milliseconds(200);
  options.before_pass = [&] { release.WaitForNotification(); };
  InferenceBatcher batcher(net, torch::kCPU, options);
  auto reply =
      batcher.Infer({torch::rand({1, 6}), torch::ones({1, kActions}), batcher.InitialHidden(1)});
  EXPECT_EQ(reply.status().code(), absl::StatusCode::kDeadlineExceeded);
  release.Notify();  // lets the batcher thread finish, so it can be joined
}

}  // namespace
}  // namespace hanabi::actor
