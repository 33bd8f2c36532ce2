#include "learner/trainer.h"

#include <cmath>
#include <random>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learner/training_batch.h"
#include "tests/episode_fixtures.h"
#include "tests/extreme_values.h"

namespace hanabi::learner {
namespace {

using ::testing::HasSubstr;

hanabi_sad::RunConfig SmallHanabi(const std::vector<std::string>& extra = {}) {
  std::vector<std::string> o = {"game.preset=Hanabi-Very-Small", "model.hidden_size=32",
                                "model.lstm_layers=1",           "replay.capacity=1000",
                                "replay.min_size_to_sample=1",   "learner.learning_rate=1e-3"};
  o.insert(o.end(), extra.begin(), extra.end());
  auto config = ResolveRunConfig("", o);
  EXPECT_TRUE(config.ok()) << config.status();
  return *config;
}

// A batch of recorded random episodes of the config's game.
struct Recorded {
  std::vector<hanabi_sad::Episode> episodes;
  std::vector<const hanabi_sad::Episode*> pointers;
  std::vector<uint64_t> keys;
  std::vector<double> probabilities;
};

Recorded Record(Environment* env, int n) {
  Recorded r;
  std::mt19937_64 rng(8);
  for (int i = 0; i < n; ++i)
    r.episodes.push_back(test_support::RecordRandomEpisode(env, &rng, "t", i));
  for (int i = 0; i < n; ++i) {
    r.pointers.push_back(&r.episodes[i]);
    r.keys.push_back(100 + i);
    r.probabilities.push_back(1.0 / (i + 2));
  }
  return r;
}

TEST(TrainingBatchTest, UnpacksEpisodesIntoPaddedTensors) {
  const auto config = SmallHanabi({"learner.method=SAD_AUX"});
  auto env = *CreateEnvironment(config.game(), 4);
  const GameShape shape = *ShapeOf(config.game());
  Recorded r = Record(env.get(), 3);
  auto batch = MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 10, 0.6);
  ASSERT_TRUE(batch.ok()) << batch.status();
  int64_t t_max = 0;
  for (const auto& e : r.episodes) t_max = std::max<int64_t>(t_max, e.num_steps());
  EXPECT_EQ(batch->obs.sizes(), (std::vector<int64_t>{t_max, 3, 2, shape.observation_size}));
  EXPECT_EQ(batch->legal.sizes(), (std::vector<int64_t>{t_max, 3, 2, shape.num_actions}));
  EXPECT_EQ(batch->aux_targets.sizes(), (std::vector<int64_t>{t_max, 3, 2, shape.aux_slots}));
  EXPECT_EQ(batch->keys, r.keys);
  // Observation (t, b, p) is the engine's expansion of the stored packed words.
  const auto& e = r.episodes[1];
  std::vector<float> expected(shape.observation_size);
  const auto* packed = reinterpret_cast<const uint64_t*>(e.observations().data().data());
  env->UnpackObservation(
      absl::MakeConstSpan(packed + (1 * 2 + 1) * shape.packed_words, shape.packed_words),
      absl::MakeSpan(expected));
  const torch::Tensor got = batch->obs[1][1][1];
  for (int64_t i = 0; i < shape.observation_size; ++i) {
    ASSERT_EQ(got[i].item<float>(), expected[i]) << i;
  }
  int padded = 0;
  for (int b = 0; b < 3; ++b) {
    const int64_t len = r.episodes[b].num_steps();
    EXPECT_EQ(batch->lengths[b].item<int64_t>(), len);
    if (len < t_max) {
      ++padded;
      EXPECT_EQ(batch->rewards[len][b].item<float>(), 0.0f) << "padding";
      // The tensors start uninitialized: the padding must be written as zeros.
      const auto after = torch::indexing::Slice(len, torch::indexing::None);
      EXPECT_EQ(batch->obs.index({after, b}).abs().sum().item<float>(), 0.0f) << "padding";
      EXPECT_EQ(batch->legal.index({after, b}).abs().sum().item<float>(), 0.0f) << "padding";
    }
    // Every step of the episode has at least one legal action.
    EXPECT_GT(batch->legal.index({torch::indexing::Slice(0, len), b}).sum().item<float>(), 0.0f);
  }
  EXPECT_GT(padded, 0) << "the recorded episodes should differ in length";
  // Importance weights: (N P)^-0.6 normalised by the largest (the smallest probability).
  EXPECT_FLOAT_EQ(batch->weights[2].item<float>(), 1.0f);
  EXPECT_NEAR(batch->weights[0].item<float>(), std::pow((1 / 2.0) / (1 / 4.0), -0.6), 1e-6);
}

TEST(TrainingBatchTest, APoolReusesOnlyTheBuffersNothingHolds) {
  const auto config = SmallHanabi();
  auto env = *CreateEnvironment(config.game(), 4);
  const GameShape shape = *ShapeOf(config.game());
  Recorded r = Record(env.get(), 3);
  TrainingBatchPool pool(shape);
  auto fresh = *MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 10, 0.6);
  auto first = *MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 10, 0.6, &pool);
  // The same tensors as without a pool.
  EXPECT_TRUE(torch::equal(first.obs, fresh.obs));
  EXPECT_TRUE(torch::equal(first.legal, fresh.legal));
  // Held (a view of it, as the training step keeps): the next batch gets other memory.
  const torch::Tensor held = first.obs.select(0, 0);
  const void* first_memory = first.obs.data_ptr();
  first = TrainingBatch();
  auto second =
      *MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 10, 0.6, &pool);
  EXPECT_NE(second.obs.data_ptr(), first_memory);
  // Let go of the second: the next batch reuses its buffer, never the held one, and writes
  // every element again.
  const void* second_memory = second.obs.data_ptr();
  second = TrainingBatch();
  auto third = *MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 10, 0.6, &pool);
  EXPECT_EQ(third.obs.data_ptr(), second_memory);
  EXPECT_TRUE(torch::equal(third.obs, fresh.obs));
  EXPECT_TRUE(torch::equal(third.legal, fresh.legal));
  EXPECT_TRUE(torch::equal(held, fresh.obs.select(0, 0))) << "the held batch is untouched";
}

TEST(TrainingBatchTest, EpisodesOfAnotherGameAreNamed) {
  const auto config = SmallHanabi();
  auto env = *CreateEnvironment(config.game(), 4);
  auto other = SmallHanabi({"game.preset=Hanabi-Small"});
  auto other_env = *CreateEnvironment(other.game(), 4);
  Recorded r = Record(other_env.get(), 2);
  auto batch = MakeTrainingBatch(*env, *ShapeOf(config.game()), r.pointers, r.keys, r.probabilities,
                                 10, 0.6);
  EXPECT_EQ(batch.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(batch.status().message(), HasSubstr("does not fit this learner's game"));
  EXPECT_EQ(
      MakeTrainingBatch(*env, *ShapeOf(config.game()), r.pointers, {1}, r.probabilities, 10, 0.6)
          .status()
          .code(),
      absl::StatusCode::kInvalidArgument);
}

TEST(TrainerTest, RepeatedStepsOnOneBatchDriveItsLossDown) {
  torch::set_num_threads(1);
  for (const char* method : {"SAD", "SAD_AUX"}) {
    const auto config = SmallHanabi({std::string("learner.method=") + method});
    auto trainer = Trainer::Create(config);
    ASSERT_TRUE(trainer.ok()) << trainer.status();
    auto env = *CreateEnvironment(config.game(), 4);
    Recorded r = Record(env.get(), 8);
    auto batch = MakeTrainingBatch(*env, *ShapeOf(config.game()), r.pointers, r.keys,
                                   r.probabilities, 8, 0.6);
    ASSERT_TRUE(batch.ok());
    auto first = (*trainer)->Step(*batch);
    ASSERT_TRUE(first.ok()) << first.status();
    EXPECT_EQ(first->priorities.size(), 8u);
    EXPECT_GT(first->grad_norm, 0.0);
    StepStats last = *first;
    for (int i = 0; i < 150; ++i) last = *(*trainer)->Step(*batch);
    EXPECT_LT(last.loss, 0.5 * first->loss) << method;
    if (std::string(method) == "SAD_AUX") {
      EXPECT_LT(last.aux_loss, first->aux_loss);
    }
    EXPECT_EQ((*trainer)->updates(), 151);
  }
}

TEST(TrainerTest, TheTargetNetworkFollowsEverySyncInterval) {
  const auto config = SmallHanabi({"learner.target_sync_interval=3"});
  auto trainer = Trainer::Create(config);
  ASSERT_TRUE(trainer.ok());
  auto env = *CreateEnvironment(config.game(), 4);
  Recorded r = Record(env.get(), 4);
  auto batch = *MakeTrainingBatch(*env, *ShapeOf(config.game()), r.pointers, r.keys,
                                  r.probabilities, 4, 0.6);
  auto same = [&] {
    auto a = (*trainer)->online()->parameters();
    auto b = (*trainer)->target()->parameters();
    for (size_t i = 0; i < a.size(); ++i) {
      if (!torch::equal(a[i], b[i])) return false;
    }
    return true;
  };
  EXPECT_TRUE(same()) << "the target starts as a copy";
  for (int i = 1; i <= 6; ++i) {
    ASSERT_TRUE((*trainer)->Step(batch).ok());
    EXPECT_EQ(same(), i % 3 == 0) << "after update " << i;
  }
}

TEST(TrainerTest, SgdMovesEachParameterByTheLearningRateTimesItsGradient) {
  const auto config = SmallHanabi({"learner.optimizer=SGD", "learner.learning_rate=0.1",
                                   "learner.td_loss=SQUARED", "learner.max_grad_norm=1e9"});
  auto trainer = Trainer::Create(config);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  auto env = *CreateEnvironment(config.game(), 4);
  Recorded r = Record(env.get(), 4);
  auto batch = *MakeTrainingBatch(*env, *ShapeOf(config.game()), r.pointers, r.keys,
                                  r.probabilities, 4, 0.6);
  std::vector<torch::Tensor> before;
  for (const auto& p : (*trainer)->online()->parameters()) before.push_back(p.detach().clone());
  ASSERT_TRUE((*trainer)->Step(batch).ok());
  const auto after = (*trainer)->online()->parameters();
  for (size_t i = 0; i < after.size(); ++i) {
    EXPECT_TRUE(torch::allclose(after[i], before[i] - 0.1 * after[i].grad(), 1e-5, 1e-6)) << i;
  }
  EXPECT_THAT(Trainer::Fingerprint(config), HasSubstr("optimizer SGD"))
      << "an Adam checkpoint does not resume an SGD run";
}

std::vector<torch::Tensor> Parameters(R2d2Net& net) {
  std::vector<torch::Tensor> out;
  for (const auto& p : net->parameters()) out.push_back(p.detach().clone());
  return out;
}

TEST(TrainerTest, ANonFiniteStepIsSkippedAndCountedAndTheWeightsStayAsTheyWere) {
  const auto config = SmallHanabi();
  auto trainer = Trainer::Create(config);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  auto env = *CreateEnvironment(config.game(), 4);
  Recorded r = Record(env.get(), 4);
  const GameShape shape = *ShapeOf(config.game());
  auto good = *MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 4, 0.6);
  ASSERT_TRUE((*trainer)->Step(good).ok());
  // Rewards no game pays (the validator refuses them; here they reach the trainer anyway): their
  // n-step return overflows, and so does the loss.
  auto poisoned = *MakeTrainingBatch(*env, shape, r.pointers, r.keys, r.probabilities, 4, 0.6);
  poisoned.rewards[0][1] = 3e38f;
  poisoned.rewards[1][1] = 3e38f;
  const std::vector<torch::Tensor> before = Parameters((*trainer)->online());
  for (int i = 1; i <= 3; ++i) {
    auto step = (*trainer)->Step(poisoned);
    ASSERT_TRUE(step.ok()) << step.status();
    EXPECT_FALSE(step->applied);
    EXPECT_FALSE(std::isfinite(step->loss) && std::isfinite(step->grad_norm));
    EXPECT_TRUE(step->priorities.empty());
    EXPECT_EQ((*trainer)->skipped_nonfinite_steps(), i);
    EXPECT_EQ((*trainer)->consecutive_nonfinite_steps(), i);
  }
  EXPECT_EQ((*trainer)->updates(), 1) << "a skipped step is no update";
  const std::vector<torch::Tensor> after = Parameters((*trainer)->online());
  for (size_t i = 0; i < after.size(); ++i) EXPECT_TRUE(torch::equal(after[i], before[i])) << i;
  EXPECT_TRUE((*trainer)->CheckFinite().ok());
  // A finite step again: applied, and the run of skipped steps is over.
  auto step = (*trainer)->Step(good);
  ASSERT_TRUE(step.ok());
  EXPECT_TRUE(step->applied);
  EXPECT_EQ((*trainer)->updates(), 2);
  EXPECT_EQ((*trainer)->consecutive_nonfinite_steps(), 0);
  EXPECT_EQ((*trainer)->skipped_nonfinite_steps(), 3);
}

TEST(TrainerTest, NonFiniteParametersAreNamedAndACheckpointHoldingThemDoesNotLoad) {
  const auto config = SmallHanabi();
  auto trainer = Trainer::Create(config);
  ASSERT_TRUE(trainer.ok());
  const std::string fingerprint = Trainer::Fingerprint(config);
  const std::string path = ::testing::TempDir() + "/nonfinite_checkpoint.pt";
  {
    torch::NoGradGuard no_grad;
    (*trainer)->online()->parameters()[1].view(-1)[0] = std::nanf("");
  }
  const absl::Status check = (*trainer)->CheckFinite();
  EXPECT_EQ(check.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(check.message(), HasSubstr("online network's tensor"));
  auto archive = (*trainer)->Serialize(fingerprint);
  ASSERT_TRUE(archive.ok()) << archive.status();
  auto fresh = *Trainer::Create(config);
  const absl::Status loaded = fresh->Restore(*archive, path, fingerprint);
  EXPECT_EQ(loaded.code(), absl::StatusCode::kDataLoss) << loaded;
  EXPECT_THAT(loaded.message(), HasSubstr("not finite"));
  EXPECT_TRUE(fresh->CheckFinite().ok()) << "unchanged on error";
}

// Every extreme value of the learner's, the model's and the game's numeric fields that the
// validator accepts builds a trainer that steps (with Adam, and for the learning rate SGD too)
// or returns an error: nothing throws. Before, learner.learning_rate=1e38 was accepted and
// Adam's step threw std::runtime_error ("value cannot be converted to type float without
// overflow"), which the trainer's catch of c10::Error let through to std::terminate.
TEST(TrainerTest, ExtremeValuesTheValidatorAcceptsTrain) {
  torch::set_num_threads(1);
  int trained = 0;
  for (const auto& [field, assignment] :
       test_support::ExtremeValues(*hanabi_sad::RunConfig::descriptor())) {
    if (field.rfind("learner.", 0) != 0 && field.rfind("model.", 0) != 0 &&
        field.rfind("game.", 0) != 0) {
      continue;
    }
    for (const char* optimizer : {"ADAM", "SGD"}) {
      if (std::string(optimizer) == "SGD" && field != "learner.learning_rate") continue;
      auto config = ResolveRunConfig(
          "", {"game.preset=Hanabi-Very-Small", "model.hidden_size=16", "model.lstm_layers=1",
               "replay.capacity=1000", "replay.min_size_to_sample=1", "learner.method=SAD_AUX",
               std::string("learner.optimizer=") + optimizer, assignment});
      if (!config.ok()) continue;  // run_config_test checks the refusal names the field
      SCOPED_TRACE(absl::StrCat(assignment, " with ", optimizer));
      EXPECT_NO_THROW({
        auto trainer = Trainer::Create(*config);
        ASSERT_TRUE(trainer.ok()) << trainer.status();
        auto env = CreateEnvironment(config->game(), 4);
        ASSERT_TRUE(env.ok()) << env.status();
        Recorded r = Record(env->get(), 4);
        auto batch = MakeTrainingBatch(**env, *ShapeOf(config->game()), r.pointers, r.keys,
                                       r.probabilities, 4, config->replay().beta());
        ASSERT_TRUE(batch.ok()) << batch.status();
        for (int i = 0; i < 3; ++i) {
          auto step = (*trainer)->Step(*batch);
          ASSERT_TRUE(step.ok()) << step.status();
        }
        // What a step left is finite (a non-finite one is skipped), so it can be published.
        EXPECT_TRUE((*trainer)->CheckFinite().ok());
        EXPECT_TRUE((*trainer)->Serialize("f").ok());
      });
      ++trained;
    }
  }
  EXPECT_GT(trained, 40);
}

TEST(TrainerTest, AnUnavailableDeviceIsAClearError) {
  if (torch::cuda::is_available()) GTEST_SKIP() << "this build has CUDA";
  auto trainer = Trainer::Create(SmallHanabi({"learner.device=cuda"}));
  EXPECT_EQ(trainer.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(trainer.status().message(), HasSubstr("no usable CUDA device"));
}

}  // namespace
}  // namespace hanabi::learner
