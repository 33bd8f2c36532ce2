#include "common/model/evaluation.h"

#include <algorithm>

#include "common/hanabi/matrix_game.h"
#include "common/model/net_options.h"
#include "common/wire/run_config.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

hanabi_sad::RunConfig TabularMatrix() {
  hanabi_sad::RunConfig config;
  config.mutable_game()->set_kind(hanabi_sad::GameConfig::MATRIX);
  config.mutable_model()->set_tabular(true);
  return config;
}

// Sets the table so that player 0 signals its card (0 -> action 2, 1 -> action 0) and player 1
// answers with the best response to the signal: 10 points on every deal.
void WriteSignallingPolicy(R2d2Net& net) {
  torch::NoGradGuard no_grad;
  torch::Tensor table = net->named_parameters()["table"];
  table.fill_(0);
  MatrixGameEnv env({});
  for (int c0 = 0; c0 < 2; ++c0) {
    for (int c1 = 0; c1 < 2; ++c1) {
      ASSERT_TRUE(env.ResetWithCards(c0, c1).ok());
      std::vector<float> obs(MatrixGameEnv::kObservationSize);
      auto row = [&](int p) {
        env.WriteObservation(p, absl::MakeSpan(obs));
        int64_t r = 0;
        for (int i = 0; i < MatrixGameEnv::kObservationSize; ++i) r += obs[i] > 0.5f ? 1 << i : 0;
        return r;
      };
      const int a0 = c0 == 0 ? 2 : 0;
      table[row(0)][a0] = 1;
      ASSERT_TRUE(env.Step(a0, a0).ok());
      int best = 0;
      for (int a1 = 0; a1 < 3; ++a1) {
        if (MatrixGameEnv::kPayoff[c0][c1][a0][a1] > MatrixGameEnv::kPayoff[c0][c1][a0][best]) {
          best = a1;
        }
      }
      table[row(1)][best] = 1;
    }
  }
}

TEST(EvaluationTest, SignallingTablePolicyScoresTenOnEveryDeal) {
  const hanabi_sad::RunConfig config = TabularMatrix();
  R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config));
  WriteSignallingPolicy(net);
  EvaluationOptions options;
  options.num_games = 200;
  options.parallel_games = 16;
  auto result = EvaluateGreedy(config.game(), {net}, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->games, 200);
  EXPECT_DOUBLE_EQ(result->mean_score, 10.0);
  EXPECT_DOUBLE_EQ(result->perfect_rate, 1.0);
  EXPECT_EQ(result->histogram[10], 200);
}

TEST(EvaluationTest, RecurrentNetworkPlaysHanabiAndRefusesAnotherGamesNetwork) {
  hanabi_sad::RunConfig config;
  config.mutable_game()->set_preset("Hanabi-Very-Small");
  config.mutable_model()->set_hidden_size(16);
  config.mutable_model()->set_lstm_layers(1);
  R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config));
  EvaluationOptions options;
  options.num_games = 30;
  options.parallel_games = 8;
  auto result = EvaluateGreedy(config.game(), {net, net}, options);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->games, 30);
  EXPECT_EQ(result->max_score, 5);
  int total = 0;
  for (int n : result->histogram) total += n;
  EXPECT_EQ(total, 30);

  R2d2Net matrix = *CreateR2d2Net(*NetOptionsFor(TabularMatrix()));
  auto refused = EvaluateGreedy(config.game(), {matrix}, options);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.status().message().find("seat 0"), std::string::npos);
}

TEST(EvaluationTest, PlaysWithoutAStepCapUnlessAskedWhateverTheTrainingCutOff) {
  hanabi_sad::RunConfig config;
  config.mutable_game()->set_preset("Hanabi-Very-Small");
  config.mutable_game()->set_max_episode_length(3);  // training's cut-off: not used here
  config.mutable_game()->set_max_life_tokens(3);     // so games outlive a first mistake
  config.mutable_model()->set_hidden_size(16);
  config.mutable_model()->set_lstm_layers(1);
  torch::manual_seed(5);
  R2d2Net net = *CreateR2d2Net(*NetOptionsFor(config));
  EvaluationOptions options;
  options.num_games = 20;
  options.parallel_games = 5;
  int longest = 0;
  options.on_end = [&](int, const Environment& env) {
    longest = std::max(longest, env.StepCount());
  };
  ASSERT_TRUE(EvaluateGreedy(config.game(), {net}, options).ok());
  EXPECT_GT(longest, 3) << "the games ran past the training cut-off";
  longest = 0;
  options.max_steps = 3;
  auto capped = EvaluateGreedy(config.game(), {net}, options);
  ASSERT_TRUE(capped.ok());
  EXPECT_LE(longest, 3);
  options.max_steps = -1;
  EXPECT_EQ(EvaluateGreedy(config.game(), {net}, options).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(EvaluationTest, SummaryHasMeanStandardErrorPerfectRateAndHistogram) {
  const EvaluationResult r = SummariseScores({10, 8, 10, 0}, 10);
  EXPECT_DOUBLE_EQ(r.mean_score, 7.0);
  // Sample variance: (9 + 1 + 9 + 49) / 3 = 68 / 3; sem = sqrt(68 / 3 / 4).
  EXPECT_NEAR(r.sem, std::sqrt(68.0 / 12.0), 1e-12);
  EXPECT_DOUBLE_EQ(r.perfect_rate, 0.5);
  EXPECT_EQ(r.histogram[10], 2);
  EXPECT_EQ(r.histogram[8], 1);
  EXPECT_EQ(r.histogram[0], 1);
}

}  // namespace
}  // namespace hanabi
