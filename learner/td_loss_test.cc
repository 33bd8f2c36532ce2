#include "learner/td_loss.h"

#include <cmath>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi::learner {
namespace {

using ::testing::HasSubstr;

// T = 4 steps, B sequences, P seats, A = 3 actions, everything zero and legal; sequence 0
// has rewards {1, 0, 2} and 3 steps.
EpisodeBatch Zeros(int64_t batch = 1, int64_t seats = 2) {
  EpisodeBatch b;
  b.q_online = torch::zeros({4, batch, seats, 3});
  b.q_target = torch::zeros({4, batch, seats, 3});
  b.legal = torch::ones({4, batch, seats, 3});
  b.actions = torch::zeros({4, batch, seats}, torch::kInt64);
  b.rewards = torch::zeros({4, batch});
  b.rewards[0][0] = 1;
  b.rewards[2][0] = 2;
  b.lengths = torch::full({batch}, 3, torch::kInt64);
  b.weights = torch::ones({batch});
  return b;
}

LossOptions Options(int n = 2, double aux_weight = 0) {
  LossOptions o;
  o.n_step = n;
  o.gamma = 0.5;
  o.aux_weight = aux_weight;
  return o;
}

double Huber(double d) { return std::abs(d) < 1 ? 0.5 * d * d : std::abs(d) - 0.5; }

TEST(TdLossTest, NStepReturnsStopAtTheTerminalStep) {
  auto r = ComputeLoss(Zeros(), Options());
  ASSERT_TRUE(r.ok()) << r.status();
  // G0 = 1 + 0.5 * 0 (+ 0.25 * V(2) = 0), G1 = 0 + 0.5 * 2 (t + 2 is past the end), G2 = 2.
  const auto d = r->td_errors.select(1, 0);
  EXPECT_FLOAT_EQ(d[0].item<float>(), 1.0f);
  EXPECT_FLOAT_EQ(d[1].item<float>(), 1.0f);
  EXPECT_FLOAT_EQ(d[2].item<float>(), 2.0f);
  EXPECT_FLOAT_EQ(d[3].item<float>(), 0.0f) << "padding";
  EXPECT_EQ(r->bootstrap.select(1, 0)[0].item<float>(), 1.0f) << "step 2 is in the sequence";
  EXPECT_EQ(r->bootstrap.select(1, 0)[1].item<float>(), 0.0f);
  EXPECT_NEAR(r->td_loss.item<float>(), Huber(1) + Huber(1) + Huber(2), 1e-6);
  EXPECT_NEAR(r->priorities[0], 0.9 * 2 + 0.1 * (1 + 1 + 2) / 3.0, 1e-6);
}

TEST(TdLossTest, SquaredErrorGrowsWithTheErrorWhereHuberIsLinear) {
  LossOptions squared = Options();
  squared.squared_error = true;
  auto r = ComputeLoss(Zeros(), squared);
  ASSERT_TRUE(r.ok()) << r.status();
  // The same errors 1, 1, 2 as above: 0.5 + 0.5 + 2 where Huber gives 0.5 + 0.5 + 1.5.
  EXPECT_NEAR(r->td_loss.item<float>(), 3.0, 1e-6);
  EXPECT_NEAR(r->step_loss[2][0].item<float>(), 2.0, 1e-6);
}

TEST(TdLossTest, ThreeStepReturnWithDoubleDqnBootstrap) {
  EpisodeBatch b = Zeros();
  b.lengths[0] = 4;  // step 3 exists, so G0 bootstraps from V(3)
  // At t = 3 the online network prefers action 1 for both seats (action 2 is illegal for seat 0
  // however large its online Q); the target network values action 1 at 3 and action 2 at 100.
  b.q_online[3][0][0][1] = 0.1;
  b.q_online[3][0][1][1] = 0.1;
  b.q_online[3][0][0][2] = 50;
  b.legal[3][0][0][2] = 0;
  b.q_online[3][0][1][2] = -1;
  b.q_target[3][0][0][1] = 3;
  b.q_target[3][0][1][1] = 3;
  b.q_target[3][0][0][2] = 100;
  b.q_target[3][0][1][2] = 100;
  auto vdn = ComputeLoss(b, Options(3));
  ASSERT_TRUE(vdn.ok());
  EXPECT_EQ(vdn->greedy[3][0][0].item<int64_t>(), 1);
  // G0 = 1 + 0.5 * 0 + 0.25 * 2 + 0.125 * (3 + 3) = 2.25; the prediction at 0 is 0.
  EXPECT_NEAR(vdn->td_errors[0][0].item<float>(), 2.25, 1e-6);
  // At t = 3, the last step, nothing is bootstrapped: G3 = 0, the prediction is Q(a = 0) = 0.
  EXPECT_NEAR(vdn->td_errors[3][0].item<float>(), 0.0, 1e-6);
}

TEST(TdLossTest, VdnSumsTheSeatsQAndSeatSequencesKeepThemApart) {
  EpisodeBatch b = Zeros();
  b.actions[0][0][0] = 1;  // seat 0 acts; seat 1 takes action 2 (its "no-op" here)
  b.actions[0][0][1] = 2;
  b.q_online[0][0][0][1] = 0.25;
  b.q_online[0][0][1][2] = 0.5;
  auto vdn = ComputeLoss(b, Options());
  ASSERT_TRUE(vdn.ok());
  EXPECT_NEAR(vdn->td_errors[0][0].item<float>(), 1 - 0.75, 1e-6);
  // IQL: the same episode as two seat sequences of one seat each.
  EpisodeBatch iql = Zeros(2, 1);
  iql.rewards[0][1] = 1;
  iql.rewards[2][1] = 2;
  iql.actions[0][0][0] = 1;
  iql.actions[0][1][0] = 2;
  iql.q_online[0][0][0][1] = 0.25;
  iql.q_online[0][1][0][2] = 0.5;
  auto seats = ComputeLoss(iql, Options());
  ASSERT_TRUE(seats.ok());
  EXPECT_NEAR(seats->td_errors[0][0].item<float>(), 1 - 0.25, 1e-6);
  EXPECT_NEAR(seats->td_errors[0][1].item<float>(), 1 - 0.5, 1e-6);
  EXPECT_EQ(seats->priorities.size(), 2u) << "one priority per seat sequence";
}

TEST(TdLossTest, ImportanceWeightsScaleEachSequencesLoss) {
  EpisodeBatch b = Zeros(2);
  b.weights[1] = 0.5;
  b.rewards[0][1] = 4;  // sequence 1: rewards {4, 0, 0}, 3 steps
  auto r = ComputeLoss(b, Options());
  ASSERT_TRUE(r.ok());
  const double e0 = Huber(1) + Huber(1) + Huber(2);
  const double e1 = Huber(4);  // G0 = 4, the rest 0
  EXPECT_NEAR(r->td_loss.item<float>(), (e0 + 0.5 * e1) / 2, 1e-6);
  EXPECT_NEAR(r->loss.item<float>(), (e0 + 0.5 * e1) / 2, 1e-6);
  EXPECT_NEAR(r->rl_loss[1].item<float>(), e1, 1e-6) << "before importance weighting";
  EXPECT_NEAR(r->priorities[1], 0.9 * 4 + 0.1 * 4 / 3.0, 1e-6);
}

TEST(TdLossTest, AuxLossIsPerStepSlotMeanSeatMeanSummedOverTimeBeforeWeighting) {
  EpisodeBatch b = Zeros(2);
  b.weights[1] = 0.5;
  b.aux_logits = torch::zeros({4, 2, 2, 2, 3});
  b.aux_targets = torch::full({4, 2, 2, 2}, 3, torch::kInt64);  // all empty...
  b.aux_targets[0][0][0][0] = 1;  // step 0, seat 0: one slot, CE log 3
  b.aux_targets[0][0][0][1] = 0;  // and a second, CE log 2: the slot mean (log 3 + log 2) / 2
  b.aux_logits[0][0][0][1][0] = std::log(2.0);  // p(target) = 2 / 4
  b.aux_targets[1][0][1][1] = 2;                // step 1, seat 1: CE log 3
  b.aux_targets[0][1][0][0] = 0;                // sequence 1, step 0, seat 0: CE log 3
  auto r = ComputeLoss(b, Options(2, 0.25));
  ASSERT_TRUE(r.ok()) << r.status();
  // Per step: the mean over the two seats (an empty hand counts 0).
  const double step0 = ((std::log(3.0) + std::log(2.0)) / 2 + 0) / 2;
  const double step1 = (0 + std::log(3.0)) / 2;
  EXPECT_NEAR(r->aux_step[0][0].item<float>(), step0, 1e-6);
  EXPECT_NEAR(r->aux_per_sequence[0].item<float>(), step0 + step1, 1e-6);
  EXPECT_NEAR(r->aux_per_sequence[1].item<float>(), std::log(3.0) / 2, 1e-6);
  // Each sequence's aux loss joins its TD loss before the importance weights.
  const torch::Tensor expected = ((r->rl_loss + 0.25 * r->aux_per_sequence) * b.weights).mean();
  EXPECT_NEAR(r->loss.item<float>(), expected.item<float>(), 1e-6);
  EXPECT_NEAR(r->loss_per_sequence[1].item<float>(),
              r->rl_loss[1].item<float>() + 0.25 * std::log(3.0) / 2, 1e-6);
}

TEST(TdLossTest, GradientsReachOnlyTheTakenActionsOfValidSteps) {
  EpisodeBatch b = Zeros();
  b.q_online = b.q_online.clone().requires_grad_(true);
  auto r = ComputeLoss(b, Options());
  ASSERT_TRUE(r.ok());
  r->loss.backward();
  const torch::Tensor g = b.q_online.grad();
  // Action 0 of every seat at the 3 valid steps; nothing else.
  EXPECT_NE(g[0][0][0][0].item<float>(), 0.0f);
  EXPECT_EQ(g[0][0][0][1].item<float>(), 0.0f);
  EXPECT_EQ(g[3].abs().sum().item<float>(), 0.0f);
}

TEST(TdLossTest, MismatchedShapesAreNamed) {
  EpisodeBatch b = Zeros();
  b.actions = torch::zeros({4, 1, 3}, torch::kInt64);
  EXPECT_THAT(ComputeLoss(b, Options()).status().message(),
              HasSubstr("'actions' has shape [4, 1, 3], expected [4, 1, 2]"));
  EpisodeBatch c = Zeros();
  EXPECT_THAT(ComputeLoss(c, Options(2, 0.25)).status().message(), HasSubstr("aux_logits"));
}

}  // namespace
}  // namespace hanabi::learner
