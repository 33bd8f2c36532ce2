#include "replay_server/storage/replay_buffer.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <thread>

#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "common/files/byte_io.h"
#include "tests/episode_fixtures.h"

namespace hanabi::replay {
namespace {

using ::testing::HasSubstr;

// Small recorded episodes with a chosen identity and priority.
class EpisodeSource {
 public:
  EpisodeSource() {
    auto config = ResolveRunConfig("", {"game.preset=Hanabi-Very-Small"});
    env_ = *CreateEnvironment(config->game(), 5);
  }
  std::shared_ptr<const StoredEpisode> Make(const std::string& actor, uint64_t seq, float priority,
                                            uint64_t incarnation = 1) {
    hanabi_sad::Episode e = test_support::RecordRandomEpisode(env_.get(), &rng_, actor, seq);
    e.set_initial_priority(priority);
    e.set_incarnation(incarnation);
    return StoredEpisode::Compact(std::move(e));
  }

 private:
  std::unique_ptr<Environment> env_;
  std::mt19937_64 rng_{9};
};

ReplayBufferOptions Options(int64_t capacity, int64_t min_size = 1) {
  ReplayBufferOptions o;
  o.capacity = capacity;
  o.min_size_to_sample = min_size;
  o.alpha = 0.9;
  return o;
}

TEST(ReplayBufferTest, InsertGivesIncreasingKeysAndStoresResendsOnce) {
  EpisodeSource source;
  ReplayBuffer buffer(Options(8));
  EXPECT_EQ(buffer.Insert(source.Make("a", 0, 1))->key, 0u);
  EXPECT_EQ(buffer.Insert(source.Make("a", 1, 1))->key, 1u);
  EXPECT_EQ(buffer.Insert(source.Make("b", 0, 1))->key, 2u);
  const InsertOutcome again = *buffer.Insert(source.Make("a", 1, 1));
  EXPECT_TRUE(again.duplicate);
  EXPECT_EQ(again.key, 1u);
  EXPECT_EQ(buffer.size(), 3);
  const auto stats = buffer.Stats();
  EXPECT_EQ(stats.inserted(), 3);
  EXPECT_EQ(stats.duplicates(), 1);
  EXPECT_GT(stats.bytes_held(), 0);
}

TEST(ReplayBufferTest, AnActorIdStartedAgainSendsNewEpisodesNotDuplicates) {
  // A process restarted under the same actor_id (a pod's name) counts its sequences from 0
  // again; its incarnation is new, so nothing of it is taken for its predecessor's.
  EpisodeSource source;
  ReplayBuffer buffer(Options(8));
  for (uint64_t i = 0; i < 3; ++i) {
    ASSERT_FALSE(buffer.Insert(source.Make("pod-0", i, 1, /*incarnation=*/0x111))->duplicate);
  }
  for (uint64_t i = 0; i < 3; ++i) {
    EXPECT_FALSE(buffer.Insert(source.Make("pod-0", i, 1, /*incarnation=*/0x222))->duplicate);
  }
  EXPECT_EQ(buffer.size(), 6);
  EXPECT_EQ(buffer.Stats().duplicates(), 0);
  // A resend from either process is still stored once.
  EXPECT_TRUE(buffer.Insert(source.Make("pod-0", 1, 1, 0x111))->duplicate);
  EXPECT_TRUE(buffer.Insert(source.Make("pod-0", 1, 1, 0x222))->duplicate);
}

TEST(ReplayBufferTest, TheByteBudgetEvictsTheOldestFirst) {
  EpisodeSource source;
  std::vector<std::shared_ptr<const StoredEpisode>> episodes;
  int64_t largest = 0;
  for (uint64_t i = 0; i < 40; ++i) {
    episodes.push_back(source.Make("a", i, 1));
    largest = std::max(largest, episodes.back()->bytes);
  }
  ReplayBufferOptions o = Options(64);
  o.max_bytes = 5 * largest;  // room for 5 episodes at least, and never for 64
  ReplayBuffer buffer(o);
  for (const auto& e : episodes) ASSERT_TRUE(buffer.Insert(e).ok());
  const hanabi_sad::ReplayStats stats = buffer.Stats();
  EXPECT_LE(stats.bytes_held(), o.max_bytes);
  EXPECT_GE(stats.size(), 5);
  EXPECT_LT(stats.size(), 40);
  EXPECT_EQ(stats.evicted(), 40 - stats.size());
  // What is left is the newest: the keys 40 - size .. 39.
  int64_t updated = 0, ignored = 0;
  std::vector<uint64_t> keys;
  for (uint64_t k = 0; k < 40; ++k) keys.push_back(k);
  ASSERT_TRUE(buffer.UpdatePriorities(keys, std::vector<double>(40, 2.0), &updated, &ignored).ok());
  EXPECT_EQ(updated, stats.size());
  int64_t size = 0;
  auto sample = buffer.Sample(100, absl::Seconds(1), &size);
  ASSERT_TRUE(sample.ok());
  for (const SampledEpisode& s : *sample) {
    EXPECT_GE(s.key, static_cast<uint64_t>(40 - stats.size()));
  }
}

TEST(ReplayBufferTest, EveryCallerGetsAWindowOfAtLeastTenSeconds) {
  // The rates used to be measured since the last caller's snapshot, so one caller right after
  // another got a window of milliseconds: a rate of 0 or of thousands.
  EpisodeSource source;
  absl::Time now = absl::FromUnixSeconds(1000);
  ReplayBufferOptions o = Options(1000);
  o.now = [&now] { return now; };
  ReplayBuffer buffer(o);
  for (int second = 0; second < 30; ++second) {
    for (uint64_t i = 0; i < 10; ++i)
      ASSERT_TRUE(buffer.Insert(source.Make("a", second * 10 + i, 1)).ok());
    now += absl::Seconds(1);
    if (second % 5 == 4) {
      // Two callers, a millisecond apart: both see about 10 inserts per second.
      const double first = buffer.Stats().insert_rate();
      now += absl::Milliseconds(1);
      const double second_caller = buffer.Stats().insert_rate();
      if (second >= 10) {
        EXPECT_NEAR(first, 10, 1.5) << "at second " << second;
        EXPECT_NEAR(second_caller, 10, 1.5) << "at second " << second;
      }
    }
  }
}

TEST(ReplayBufferTest, EvictsTheOldestFirst) {
  EpisodeSource source;
  ReplayBuffer buffer(Options(4));
  for (uint64_t i = 0; i < 6; ++i) ASSERT_TRUE(buffer.Insert(source.Make("a", i, 1)).ok());
  EXPECT_EQ(buffer.size(), 4);
  EXPECT_EQ(buffer.Stats().evicted(), 2);
  // Keys 0 and 1 are gone: their updates are ignored; 2..5 remain.
  int64_t updated = 0, ignored = 0;
  ASSERT_TRUE(buffer.UpdatePriorities({0, 1, 2, 5}, {1, 1, 1, 1}, &updated, &ignored).ok());
  EXPECT_EQ(updated, 2);
  EXPECT_EQ(ignored, 2);
  EXPECT_EQ(buffer.Stats().ignored_priority_updates(), 2);
  // An evicted episode's identity may be stored again (as a new episode).
  EXPECT_FALSE(buffer.Insert(source.Make("a", 0, 1))->duplicate);
  int64_t size = 0;
  auto sample = buffer.Sample(64, absl::Seconds(1), &size);
  ASSERT_TRUE(sample.ok());
  for (const auto& s : *sample) EXPECT_GE(s.key, 3u);
}

TEST(ReplayBufferTest, ProbabilitiesArePriorityToTheAlphaOverTheTotal) {
  EpisodeSource source;
  ReplayBuffer buffer(Options(8));
  const double priorities[] = {1.0, 2.0, 4.0, 0.5};
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(buffer.Insert(source.Make("a", i, priorities[i])).ok());
  double total = 0;
  for (double p : priorities) total += std::pow(p, 0.9);
  std::map<uint64_t, int> counts;
  const int draws = 20000;
  int64_t size = 0;
  for (int i = 0; i < draws / 16; ++i) {
    auto sample = buffer.Sample(16, absl::Seconds(1), &size);
    ASSERT_TRUE(sample.ok());
    EXPECT_EQ(size, 4);
    for (const auto& s : *sample) {
      EXPECT_NEAR(s.probability, std::pow(priorities[s.key], 0.9) / total, 1e-12);
      ++counts[s.key];
    }
  }
  for (int k = 0; k < 4; ++k) {
    const double p = std::pow(priorities[k], 0.9) / total;
    EXPECT_NEAR(counts[k], draws * p, 4 * std::sqrt(draws * p * (1 - p))) << k;
  }
  EXPECT_EQ(buffer.Stats().sampled(), draws);
}

TEST(ReplayBufferTest, UpdatedPrioritiesChangeTheProbabilities) {
  EpisodeSource source;
  ReplayBuffer buffer(Options(8));
  ASSERT_TRUE(buffer.Insert(source.Make("a", 0, 1)).ok());
  ASSERT_TRUE(buffer.Insert(source.Make("a", 1, 1)).ok());
  ASSERT_TRUE(buffer.UpdatePriorities({1}, {3.0}, nullptr, nullptr).ok());
  auto sample = buffer.Sample(2, absl::Seconds(1), nullptr);
  ASSERT_TRUE(sample.ok());
  const double total = 1 + std::pow(3.0, 0.9);
  for (const auto& s : *sample) {
    EXPECT_NEAR(s.probability, (s.key == 1 ? std::pow(3.0, 0.9) : 1.0) / total, 1e-12);
  }
  EXPECT_THAT(buffer.UpdatePriorities({0}, {-1}, nullptr, nullptr).message(),
              HasSubstr("must be finite"));
  EXPECT_THAT(buffer.UpdatePriorities({0}, {NAN}, nullptr, nullptr).message(),
              HasSubstr("must be finite"));
  EXPECT_THAT(buffer.UpdatePriorities({0, 1}, {1}, nullptr, nullptr).message(),
              HasSubstr("2 keys but 1 priorities"));
}

TEST(ReplayBufferTest, SamplingWaitsForTheMinimumSizeAndCloseWakesIt) {
  EpisodeSource source;
  ReplayBuffer buffer(Options(16, /*min_size=*/3));
  ASSERT_TRUE(buffer.Insert(source.Make("a", 0, 1)).ok());
  EXPECT_EQ(buffer.Sample(1, absl::Milliseconds(10), nullptr).status().code(),
            absl::StatusCode::kDeadlineExceeded);
  std::thread closer([&] {
    // The sampler below is waiting (or about to): either way it must come back CANCELLED.
    buffer.Close();
  });
  const auto status = buffer.Sample(1, absl::Seconds(30), nullptr).status();
  closer.join();
  EXPECT_EQ(status.code(), absl::StatusCode::kCancelled);
}

TEST(ReplayBufferTest, SamplingResumesWhenEnoughEpisodesArrive) {
  EpisodeSource source;
  ReplayBuffer buffer(Options(16, /*min_size=*/2));
  ASSERT_TRUE(buffer.Insert(source.Make("a", 0, 1)).ok());
  std::thread inserter([&] { ASSERT_TRUE(buffer.Insert(source.Make("a", 1, 1)).ok()); });
  auto sample = buffer.Sample(4, absl::Seconds(30), nullptr);
  inserter.join();
  ASSERT_TRUE(sample.ok()) << sample.status();
  EXPECT_EQ(sample->size(), 4u);
}

TEST(ReplayBufferTest, TheRateLimiterHoldsEachSideBackAndCloseWakesBoth) {
  EpisodeSource source;
  ReplayBufferOptions o = Options(16, /*min_size=*/1);
  o.samples_per_insert = 2;
  o.samples_per_insert_tolerance = 3;  // band for 2 * inserted - sampled: [-1, 5]
  ReplayBuffer buffer(o);
  ASSERT_TRUE(buffer.Insert(source.Make("a", 0, 1)).ok());
  ASSERT_TRUE(buffer.Insert(source.Make("a", 1, 1)).ok());  // 4
  // A third insert would make it 6: it waits.
  EXPECT_EQ(buffer.Insert(source.Make("a", 2, 1), absl::Milliseconds(20)).status().code(),
            absl::StatusCode::kDeadlineExceeded);
  EXPECT_TRUE(buffer.Insert(source.Make("a", 1, 1), absl::Milliseconds(20))->duplicate)
      << "a resend of a stored episode is answered at once";
  // Sampling 3 (4 - 3 = 1) lets the waiting insert through.
  std::thread inserter(
      [&] { EXPECT_TRUE(buffer.Insert(source.Make("a", 2, 1), absl::Seconds(30)).ok()); });
  ASSERT_TRUE(buffer.Sample(3, absl::Seconds(30), nullptr).ok());
  inserter.join();                                                // now 2 * 3 - 3 = 3
  ASSERT_TRUE(buffer.Sample(3, absl::Seconds(1), nullptr).ok());  // 0
  EXPECT_EQ(buffer.Sample(2, absl::Milliseconds(20), nullptr).status().code(),
            absl::StatusCode::kDeadlineExceeded)
      << "2 more samples would leave -2, below the band";
  const hanabi_sad::ReplayStats stats = buffer.Stats();
  EXPECT_GT(stats.insert_wait_s(), 0.0);
  EXPECT_GT(stats.sample_wait_s(), 0.0);
  EXPECT_DOUBLE_EQ(stats.samples_per_insert(), 2.0);
  // Close wakes a waiting sampler and a waiting inserter alike.
  ASSERT_TRUE(buffer.Insert(source.Make("a", 3, 1)).ok());  // 2
  ASSERT_TRUE(buffer.Insert(source.Make("a", 4, 1)).ok());  // 4
  std::thread sampler([&] {
    EXPECT_EQ(buffer.Sample(6, absl::Seconds(30), nullptr).status().code(),
              absl::StatusCode::kCancelled);
  });
  std::thread blocked([&] {
    EXPECT_EQ(buffer.Insert(source.Make("a", 5, 1), absl::Seconds(30)).status().code(),
              absl::StatusCode::kCancelled);
  });
  buffer.Close();
  sampler.join();
  blocked.join();
}

TEST(ReplayBufferTest, TheRateLimiterGoesOnFromItsCheckpointedCounters) {
  // A replay restarted with a full buffer used to start the limiter from zero: sampling waited
  // for as many inserts as the buffer held, while the actors waited for the learner.
  EpisodeSource source;
  ReplayBufferOptions o = Options(8, /*min_size=*/4);
  o.samples_per_insert = 1;
  o.samples_per_insert_tolerance = 3;  // band for inserted - sampled: [1, 7]
  ReplayBuffer buffer(o);
  for (uint64_t i = 0; i < 7; ++i) ASSERT_TRUE(buffer.Insert(source.Make("a", i, 1)).ok());
  ASSERT_TRUE(buffer.Sample(2, absl::Seconds(1), nullptr).ok());  // 7 - 2 = 5
  const std::string path = ::testing::TempDir() + "/replay_limiter.ckpt";
  ASSERT_TRUE(buffer.WriteCheckpoint(path, "game-A").ok());
  ReplayBuffer restored(o);
  ASSERT_TRUE(restored.RestoreCheckpoint(path, "game-A").ok());
  EXPECT_EQ(restored.Stats().inserted(), 7);
  EXPECT_EQ(restored.Stats().sampled(), 2);
  EXPECT_TRUE(restored.Sample(2, absl::Milliseconds(100), nullptr).ok())
      << "sampling goes on at once";  // 3
  // And the other side too: inserts pass up to the band's top (7), and then wait.
  for (uint64_t i = 7; i < 11; ++i) ASSERT_TRUE(restored.Insert(source.Make("a", i, 1)).ok());
  EXPECT_EQ(restored.Insert(source.Make("a", 11, 1), absl::Milliseconds(20)).status().code(),
            absl::StatusCode::kDeadlineExceeded);
}

TEST(ReplayBufferTest, RejectionsAreCountedByReason) {
  ReplayBuffer buffer(Options(4));
  buffer.RecordRejection("num_steps");
  buffer.RecordRejection("num_steps");
  buffer.RecordRejection("actions");
  const auto stats = buffer.Stats();
  EXPECT_EQ(stats.rejected().at("num_steps"), 2);
  EXPECT_EQ(stats.rejected().at("actions"), 1);
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = ::testing::TempDir() + "/replay_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name() + ".ckpt";
    for (uint64_t i = 0; i < 7; ++i)
      ASSERT_TRUE(buffer_.Insert(source_.Make("a", i, 0.5f + i)).ok());
    ASSERT_TRUE(buffer_.UpdatePriorities({6}, {9.0}, nullptr, nullptr).ok());
    ASSERT_TRUE(buffer_.WriteCheckpoint(path_, "game-A").ok());
  }
  std::string ReadFile() {
    std::ifstream in(path_, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }
  void WriteFile(const std::string& data) {
    std::ofstream(path_, std::ios::binary | std::ios::trunc) << data;
  }

  EpisodeSource source_;
  ReplayBuffer buffer_{Options(5)};
  std::string path_;
};

TEST_F(CheckpointTest, RoundTripRestoresEpisodesKeysAndPriorities) {
  ReplayBuffer restored(Options(5));
  ASSERT_TRUE(restored.RestoreCheckpoint(path_, "game-A").ok());
  EXPECT_EQ(restored.size(), 5);
  // Keys continue where they stopped, and resends of stored episodes are still recognised.
  EXPECT_TRUE(restored.Insert(source_.Make("a", 6, 1))->duplicate);
  EXPECT_EQ(restored.Insert(source_.Make("a", 7, 1))->key, 7u);
  auto original = buffer_.Sample(200, absl::Seconds(1), nullptr);
  ASSERT_TRUE(original.ok());
  std::map<uint64_t, std::pair<double, std::string>> before;
  for (const auto& s : *original) before[s.key] = {s.probability, s.episode->Serialize()};
  ReplayBuffer again(Options(5));
  ASSERT_TRUE(again.RestoreCheckpoint(path_, "game-A").ok());
  auto sample = again.Sample(200, absl::Seconds(1), nullptr);
  ASSERT_TRUE(sample.ok());
  for (const auto& s : *sample) {
    ASSERT_TRUE(before.count(s.key)) << s.key;
    EXPECT_NEAR(s.probability, before[s.key].first, 1e-12);
    EXPECT_EQ(s.episode->Serialize(), before[s.key].second);
  }
  EXPECT_FALSE(std::ifstream(path_ + ".tmp").good()) << "no temporary file left behind";
}

TEST_F(CheckpointTest, MismatchedCorruptTruncatedAndMissingCheckpointsAreErrors) {
  ReplayBuffer other_game(Options(5));
  EXPECT_EQ(other_game.RestoreCheckpoint(path_, "game-B").code(),
            absl::StatusCode::kFailedPrecondition);
  ReplayBuffer other_capacity(Options(6));
  EXPECT_THAT(other_capacity.RestoreCheckpoint(path_, "game-A").message(), HasSubstr("capacity 5"));

  const std::string good = ReadFile();
  std::string flipped = good;
  flipped[flipped.size() / 2] ^= 0x40;
  WriteFile(flipped);
  ReplayBuffer corrupt(Options(5));
  EXPECT_EQ(corrupt.RestoreCheckpoint(path_, "game-A").code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(corrupt.size(), 0);

  WriteFile(good.substr(0, good.size() - 100));
  ReplayBuffer truncated(Options(5));
  EXPECT_EQ(truncated.RestoreCheckpoint(path_, "game-A").code(), absl::StatusCode::kDataLoss);

  WriteFile("not a checkpoint");
  EXPECT_THAT(truncated.RestoreCheckpoint(path_, "game-A").message(), HasSubstr("bad magic"));

  ReplayBuffer missing(Options(5));
  EXPECT_EQ(missing.RestoreCheckpoint(path_ + ".nope", "game-A").code(),
            absl::StatusCode::kNotFound);
}

// Found by tests/fuzz/replay_checkpoint_fuzzer (regressions/replay_checkpoint/): a count field
// of 2^62 under a valid checksum threw std::length_error from reserve(), ending the server.
TEST_F(CheckpointTest, ACountBeyondTheCapacityIsCorruptNotACrash) {
  std::string data = ReadFile();
  // magic (8), fingerprint length (4) and "game-A", capacity, next key, then the count.
  const size_t count_at = 8 + 4 + 6 + 8 + 8;
  const uint64_t huge = uint64_t{1} << 62;
  std::memcpy(&data[count_at], &huge, sizeof(huge));
  const uint32_t crc = Crc32(absl::string_view(data.data(), data.size() - 4));
  std::memcpy(&data[data.size() - 4], &crc, sizeof(crc));
  WriteFile(data);
  ReplayBuffer restored(Options(5));
  const absl::Status s = restored.RestoreCheckpoint(path_, "game-A");
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(s.message(), HasSubstr("4611686018427387904 entries for a capacity of 5"));
  EXPECT_EQ(restored.size(), 0);
}

}  // namespace
}  // namespace hanabi::replay
