#include "learner/checkpoints.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "learner/training_batch.h"
#include "tests/crashing_file_system.h"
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
  ASSERT_TRUE(WriteCheckpointFile(dir_ + "/checkpoint-2.pt", *t->Serialize(fp)).ok());
  auto resumed = *Trainer::Create(config_);
  auto restored = RestoreNewestCheckpoint(dir_, fp, resumed.get());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ(resumed->updates(), 1) << "the last checkpoint of finite weights";
  EXPECT_TRUE(resumed->CheckFinite().ok());
}

TEST_F(CheckpointsTest, AFlippedBitInsideATensorIsDetected) {
  // LibTorch reads its archive without checking the stored checksums: a bit flipped inside a
  // tensor loaded as other weights. The file's own CRC refuses it, and the learner falls back.
  const std::string fp = Trainer::Fingerprint(config_);
  auto t = *Trainer::Create(config_);
  ASSERT_TRUE(t->Step(batch_).ok());
  ASSERT_TRUE(WriteCheckpoint(dir_, 3, fp, t.get()).ok());
  ASSERT_TRUE(t->Step(batch_).ok());
  ASSERT_TRUE(WriteCheckpoint(dir_, 3, fp, t.get()).ok());
  const std::string newest = dir_ + "/checkpoint-2.pt";
  // The byte of one float of the online network's first weights, found in the file.
  const float value = t->online()->parameters()[0].view(-1)[5].item<float>();
  std::string bytes;
  {
    std::ifstream in(newest, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  const size_t at = bytes.find(std::string(reinterpret_cast<const char*>(&value), 4));
  ASSERT_NE(at, std::string::npos) << "the tensor's bytes are stored as they are";
  bytes[at + 1] ^= 0x10;
  std::ofstream(newest, std::ios::binary | std::ios::trunc) << bytes;
  // LibTorch alone takes it (the archive without the file's checksum):
  auto unchecked = *Trainer::Create(config_);
  EXPECT_TRUE(unchecked->Restore(absl::string_view(bytes).substr(0, bytes.size() - 12), newest, fp)
                  .ok());
  const auto read = ReadCheckpointFile(newest);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(read.status().message(), HasSubstr("checksum does not match"));
  auto resumed = *Trainer::Create(config_);
  auto restored = RestoreNewestCheckpoint(dir_, fp, resumed.get());
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_EQ(resumed->updates(), 1) << "the one before it";
  EXPECT_EQ(ReadCheckpointPolicy(newest).status().code(), absl::StatusCode::kDataLoss);
}

TEST_F(CheckpointsTest, ACheckpointOfTheVersionBeforeTheChecksumStillLoads) {
  const std::string fp = Trainer::Fingerprint(config_);
  auto t = *Trainer::Create(config_);
  ASSERT_TRUE(t->Step(batch_).ok());
  std::filesystem::create_directories(dir_);
  std::ofstream(dir_ + "/checkpoint-1.pt", std::ios::binary) << *t->Serialize(fp);
  auto resumed = *Trainer::Create(config_);
  ASSERT_TRUE(*RestoreNewestCheckpoint(dir_, fp, resumed.get()));
  EXPECT_TRUE(SameParameters(t->online(), resumed->online()));
}

// The checkpoint directory under the crash simulation the replay's store is proved with
// (tests/crashing_file_system.h): the power cut after every operation of a run of checkpoints,
// every kind of disk left behind. The learner must resume, never DATA_LOSS, from a checkpoint
// at least as new as the newest one whose write returned before the cut.
TEST_F(CheckpointsTest, EveryWrittenCheckpointSurvivesACrashAtEveryWriteBoundary) {
  using test_support::CrashingFileSystem;
  using Crash = CrashingFileSystem::Crash;
  const std::string fp = Trainer::Fingerprint(config_);
  auto run = [&](FileSystem* fs) {
    int64_t newest_written = 0;
    auto t = *Trainer::Create(config_);
    for (int i = 0; i < 5; ++i) {
      if (!t->Step(batch_).ok()) break;
      if (!WriteCheckpoint("ckpt", 2, fp, t.get(), fs).ok()) break;
      newest_written = t->updates();
    }
    return newest_written;
  };
  CrashingFileSystem whole;
  ASSERT_EQ(run(&whole), 5);
  const int64_t operations = whole.operations();
  std::mt19937_64 rng(3);
  int recoveries = 0;
  for (int64_t at = 0; at <= operations; ++at) {
    CrashingFileSystem fs(at);
    const int64_t written = run(&fs);
    for (Crash crash : {Crash::kDurableOnly, Crash::kAllButTornLast, Crash::kTornLastZeros,
                        Crash::kRandom, Crash::kRandom}) {
      CrashingFileSystem after(fs.AfterCrash(crash, &rng));
      auto resumed = *Trainer::Create(config_);
      auto restored = RestoreNewestCheckpoint("ckpt", fp, resumed.get(), &after);
      const std::string where = absl::StrCat("crash after operation ", at, " of ", operations,
                                             ", kind ", static_cast<int>(crash));
      ASSERT_TRUE(restored.ok()) << where << ": " << restored.status();
      EXPECT_EQ(*restored, written > 0 || resumed->updates() > 0) << where;
      EXPECT_GE(resumed->updates(), written) << where << ": a written checkpoint is lost";
      ++recoveries;
    }
  }
  std::printf("%d recoveries from crashes at %lld write boundaries\n", recoveries,
              static_cast<long long>(operations + 1));
}

}  // namespace
}  // namespace hanabi::learner
