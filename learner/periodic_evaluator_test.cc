#include "learner/periodic_evaluator.h"

#include "common/model/net_options.h"
#include "common/wire/run_config.h"
#include "gtest/gtest.h"

namespace hanabi::learner {
namespace {

TEST(PeriodicEvaluatorTest, EvaluatesTheSubmittedSnapshotOffTheCallersThread) {
  auto config = ResolveRunConfig("", {"game.kind=MATRIX", "model.tabular=true",
                                      "learner.eval_games=100", "replay.min_size_to_sample=1"});
  ASSERT_TRUE(config.ok()) << config.status();
  std::vector<hanabi_sad::Evaluation> results;
  absl::Mutex mu;
  auto evaluator = PeriodicEvaluator::Create(*config, [&](const hanabi_sad::Evaluation& e) {
    absl::MutexLock lock(&mu);
    results.push_back(e);
  });
  ASSERT_TRUE(evaluator.ok()) << evaluator.status();
  // A table whose greedy action is always the middle one: 8 points on every deal.
  R2d2Net net(*NetOptionsFor(*config));
  {
    torch::NoGradGuard no_grad;
    torch::Tensor table = net->named_parameters()["table"];
    table.fill_(0);
    table.select(1, 1).fill_(1);
  }
  (*evaluator)->Submit(net, 42);
  {
    torch::NoGradGuard no_grad;
    net->named_parameters()["table"].fill_(0);  // later changes do not touch the snapshot
  }
  (*evaluator)->WaitIdle();
  absl::MutexLock lock(&mu);
  ASSERT_EQ(results.size(), 1u);
  EXPECT_EQ(results[0].at_update(), 42);
  EXPECT_EQ(results[0].games(), 100);
  EXPECT_DOUBLE_EQ(results[0].mean_score(), 8.0);
  EXPECT_DOUBLE_EQ(results[0].perfect_rate(), 0.0);
  EXPECT_EQ(results[0].score_histogram_size(), 11);
  EXPECT_EQ(results[0].score_histogram(8), 100);
}

}  // namespace
}  // namespace hanabi::learner
