#include "learner/checkpoints.h"

#include <cmath>

#include <filesystem>
#include <fstream>
#include <random>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learner/training_batch.h"
#include "tests/episode_fixtures.h"

namespace hanabi::learner {
namespace {

using ::testing::HasSubstr;

class CheckpointsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    dir_ = ::testing::TempDir() + "/ckpt_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    config_ = Config({});
    env_ = *CreateEnvironment(config_.game(), 4);
    std::mt19937_64 rng(8);
    for (int i = 0; i < 6; ++i)
      episodes_.push_back(test_support::RecordRandomEpisode(env_.get(), &rng, "t", i));
    std::vector<const hanabi_sad::Episode*> pointers;
    std::vector<uint64_t> keys;
    std::vector<double> probabilities;
    for (int i = 0; i < 6; ++i) {
      pointers.push_back(&episodes_[i]);
      keys.push_back(i);
      probabilities.push_back(0.1);
    }
    batch_ =
        *MakeTrainingBatch(*env_, *ShapeOf(config_.game()), pointers, keys, probabilities, 10, 0.6);
  }
  static hanabi_sad::RunConfig Config(const std::vector<std::string>& extra) {
    std::vector<std::string> o = {"game.preset=Hanabi-Very-Small", "model.hidden_size=16",
                                  "model.lstm_layers=1", "replay.capacity=100",
                                  "replay.min_size_to_sample=1"};
    o.insert(o.end(), extra.begin(), extra.end());
    return *ResolveRunConfig("", o);
  }
  static bool SameParameters(R2d2Net& a, R2d2Net& b) {
    auto x = a->parameters();
    auto y = b->parameters();
    for (size_t i = 0; i < x.size(); ++i) {
      if (!torch::equal(x[i], y[i])) return false;
    }
    return true;
  }

  std::string dir_;
  hanabi_sad::RunConfig config_;
  std::unique_ptr<Environment> env_;
  std::vector<hanabi_sad::Episode> episodes_;
  TrainingBatch batch_;
};

TEST_F(CheckpointsTest, ResumingContinuesExactlyWhereTheRunStopped) {
  const std::string fp = Trainer::Fingerprint(config_);
  auto a = *Trainer::Create(config_);
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(a->Step(batch_).ok());
  ASSERT_TRUE(WriteCheckpoint(dir_, 3, fp, a.get()).ok());
  auto b = *Trainer::Create(Config({"learner.seed=99"}));  // other initial weights
  auto restored = RestoreNewestCheckpoint(dir_, fp, b.get());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_TRUE(*restored);
  EXPECT_EQ(b->updates(), 5);
  EXPECT_TRUE(SameParameters(a->online(), b->online()));
  EXPECT_TRUE(SameParameters(a->target(), b->target()));
  // Same Adam moments: the next update is identical.
  ASSERT_TRUE(a->Step(batch_).ok());
  ASSERT_TRUE(b->Step(batch_).ok());
  EXPECT_TRUE(SameParameters(a->online(), b->online()));
}

TEST_F(CheckpointsTest, KeepsTheNewestFewAndWritesNoPartialFiles) {
  const std::string fp = Trainer::Fingerprint(config_);
  auto t = *Trainer::Create(config_);
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(t->Step(batch_).ok());
    ASSERT_TRUE(WriteCheckpoint(dir_, 2, fp, t.get()).ok());
  }
  std::vector<std::string> names;
  for (const auto& e : std::filesystem::directory_iterator(dir_)) {
    names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"checkpoint-4.pt", "checkpoint-5.pt"}));
  auto fresh = *Trainer::Create(config_);
  EXPECT_FALSE(*RestoreNewestCheckpoint(dir_ + "/none", fp, fresh.get()));
}

TEST_F(CheckpointsTest, AConfigThatSpellsOutDefaultsIsTheSameRun) {
  auto t = *Trainer::Create(config_);
  ASSERT_TRUE(WriteCheckpoint(dir_, 3, Trainer::Fingerprint(config_), t.get()).ok());
  const auto spelled =
      Config({"game.hand_size=2", "game.max_information_tokens=3",
              "model.lstm_layers=" + std::to_string(config_.model().lstm_layers())});
  auto same = *Trainer::Create(spelled);
  auto restored = RestoreNewestCheckpoint(dir_, Trainer::Fingerprint(spelled), same.get());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_TRUE(*restored);
}

TEST_F(CheckpointsTest, AnotherArchitectureOrDamagedFileIsAClearError) {
  auto t = *Trainer::Create(config_);
  ASSERT_TRUE(WriteCheckpoint(dir_, 3, Trainer::Fingerprint(config_), t.get()).ok());
  const auto bigger = Config({"model.hidden_size=32"});
  auto other = *Trainer::Create(bigger);
  auto mismatch = RestoreNewestCheckpoint(dir_, Trainer::Fingerprint(bigger), other.get());
  EXPECT_EQ(mismatch.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(mismatch.status().message(), HasSubstr(" -> 32 x "));
  EXPECT_EQ(other->updates(), 0);

  std::filesystem::remove_all(dir_);
  std::filesystem::create_directories(dir_);
  std::ofstream(dir_ + "/checkpoint-9.pt") << "not a checkpoint";
  auto damaged = RestoreNewestCheckpoint(dir_, Trainer::Fingerprint(config_), t.get());
  EXPECT_EQ(damaged.status().code(), absl::StatusCode::kDataLoss);
}

TEST_F(CheckpointsTest, AnUnreadableNewestCheckpointFallsBackToThePrevious) {
  const std::string fp = Trainer::Fingerprint(config_);
  auto t = *Trainer::Create(config_);
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(t->Step(batch_).ok());
    ASSERT_TRUE(WriteCheckpoint(dir_, 2, fp, t.get()).ok());
  }
  // The newest is cut short (a disk's fault, a copy interrupted).
  const std::string newest = dir_ + "/checkpoint-2.pt";
  std::filesystem::resize_file(newest, std::filesystem::file_size(newest) / 2);
  auto resumed = *Trainer::Create(config_);
  auto restored = RestoreNewestCheckpoint(dir_, fp, resumed.get());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_TRUE(*restored);
  EXPECT_EQ(resumed->updates(), 1) << "the previous checkpoint, kept for this";
}

TEST_F(CheckpointsTest, ACheckpointOfNonFiniteWeightsIsSkippedForThePrevious) {
  const std::string fp = Trainer::Fingerprint(config_);
  auto t = *Trainer::Create(config_);
  ASSERT_TRUE(t->Step(batch_).ok());
  ASSERT_TRUE(WriteCheckpoint(dir_, 3, fp, t.get()).ok());
  ASSERT_TRUE(t->Step(batch_).ok());
  // A diverged run's weights, written by a build that did not check them.
  {
    torch::NoGradGuard no_grad;
    t->online()->parameters()[0].view(-1)[0] = std::nanf("");
  }
  ASSERT_TRUE(t->Save(dir_ + "/checkpoint-2.pt", fp).ok());
  auto resumed = *Trainer::Create(config_);
  auto restored = RestoreNewestCheckpoint(dir_, fp, resumed.get());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ(resumed->updates(), 1) << "the last checkpoint of finite weights";
  EXPECT_TRUE(resumed->CheckFinite().ok());
}

}  // namespace
}  // namespace hanabi::learner
