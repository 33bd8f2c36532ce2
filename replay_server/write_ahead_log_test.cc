#include "replay_server/write_ahead_log.h"

#include <filesystem>
#include <fstream>
#include <random>

#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "tests/episode_fixtures.h"

namespace hanabi::replay {
namespace {

using ::testing::HasSubstr;

class WriteAheadLogTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    prefix_ = (dir_ / "replay.ckpt.wal").string();
  }
  std::shared_ptr<const StoredEpisode> Episode(uint64_t sequence) {
    return StoredEpisode::Compact(
        test_support::RecordRandomEpisode(env_.get(), &rng_, "wal", sequence));
  }
  // Every record of the log, as (key, priority, sequence).
  std::vector<std::tuple<uint64_t, double, uint64_t>> ReadBack(WriteAheadLog::ReadStats* stats) {
    std::vector<std::tuple<uint64_t, double, uint64_t>> out;
    auto read = WriteAheadLog::ReadAll(prefix_, [&](WriteAheadLog::Record r) {
      out.emplace_back(r.key, r.priority, r.episode->rest.sequence());
      return absl::OkStatus();
    });
    EXPECT_TRUE(read.ok()) << read.status();
    if (read.ok() && stats != nullptr) *stats = *read;
    return out;
  }
  void AppendBytes(const std::string& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary | std::ios::app) << bytes;
  }

  std::filesystem::path dir_;
  std::string prefix_;
  std::unique_ptr<Environment> env_ =
      *CreateEnvironment(ResolveRunConfig("", {"game.preset=Hanabi-Small"})->game(), 5);
  std::mt19937_64 rng_{9};
};

TEST_F(WriteAheadLogTest, ReadsBackEveryRecordInOrder) {
  {
    auto log = WriteAheadLog::Open(prefix_, absl::ZeroDuration());
    ASSERT_TRUE(log.ok()) << log.status();
    for (uint64_t k = 0; k < 5; ++k) ASSERT_TRUE((*log)->Append(k + 10, 0.5 * k, *Episode(k)).ok());
    ASSERT_TRUE((*log)->Sync().ok());
  }
  WriteAheadLog::ReadStats stats;
  const auto records = ReadBack(&stats);
  ASSERT_EQ(records.size(), 5u);
  for (uint64_t k = 0; k < 5; ++k) {
    EXPECT_EQ(records[k], std::make_tuple(k + 10, 0.5 * k, k));
  }
  EXPECT_EQ(stats.torn_bytes, 0);
  EXPECT_EQ(stats.segments, 1);
}

TEST_F(WriteAheadLogTest, ATornTailIsDroppedAndCutOffNeverMisread) {
  {
    auto log = WriteAheadLog::Open(prefix_, absl::ZeroDuration());
    for (uint64_t k = 0; k < 3; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
  }
  const std::string segment = WriteAheadLog::Segments(prefix_).back().second;
  const auto whole = std::filesystem::file_size(segment);
  // A crash in the middle of a write: a header and part of a payload.
  std::string torn(4, '\0');
  torn[0] = 100;
  torn += "\x01\x02\x03\x04partial";
  AppendBytes(segment, torn);
  WriteAheadLog::ReadStats stats;
  EXPECT_EQ(ReadBack(&stats).size(), 3u);
  EXPECT_EQ(stats.torn_bytes, static_cast<int64_t>(torn.size()));
  EXPECT_EQ(std::filesystem::file_size(segment), whole) << "the torn tail is cut off";
  EXPECT_EQ(ReadBack(&stats).size(), 3u);
  EXPECT_EQ(stats.torn_bytes, 0);
}

TEST_F(WriteAheadLogTest, ALastRecordFailingItsChecksumIsDropped) {
  {
    auto log = WriteAheadLog::Open(prefix_, absl::ZeroDuration());
    for (uint64_t k = 0; k < 3; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
  }
  const std::string segment = WriteAheadLog::Segments(prefix_).back().second;
  {
    std::fstream f(segment, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(-3, std::ios::end);
    f.put('\x7f');
  }
  WriteAheadLog::ReadStats stats;
  const auto records = ReadBack(&stats);
  ASSERT_EQ(records.size(), 2u);
  EXPECT_GT(stats.torn_bytes, 0);
}

TEST_F(WriteAheadLogTest, DamageBeforeTheNewestSegmentsEndIsDataLoss) {
  {
    auto log = WriteAheadLog::Open(prefix_, absl::ZeroDuration());
    ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
    ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok());
    ASSERT_TRUE((*log)->Rotate().ok());
    ASSERT_TRUE((*log)->Append(2, 1, *Episode(2)).ok());
  }
  const std::string older = WriteAheadLog::Segments(prefix_).front().second;
  {
    std::fstream f(older, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(20);
    f.put('\x55');
  }
  auto read =
      WriteAheadLog::ReadAll(prefix_, [](WriteAheadLog::Record) { return absl::OkStatus(); });
  EXPECT_EQ(read.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(read.status().message(), HasSubstr(older));
}

TEST_F(WriteAheadLogTest, RotationStartsSegmentsAndDeleteBeforeTrimsThem) {
  auto log = WriteAheadLog::Open(prefix_, absl::ZeroDuration());
  ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
  auto second = (*log)->Rotate();
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(*second, 2);
  ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok());
  EXPECT_EQ(WriteAheadLog::Segments(prefix_).size(), 2u);
  ASSERT_TRUE((*log)->DeleteBefore(*second).ok());
  ASSERT_EQ(WriteAheadLog::Segments(prefix_).size(), 1u);
  EXPECT_EQ(WriteAheadLog::Segments(prefix_)[0].first, 2);
  log->reset();
  WriteAheadLog::ReadStats stats;
  const auto records = ReadBack(&stats);
  ASSERT_EQ(records.size(), 1u);
  EXPECT_EQ(std::get<0>(records[0]), 1u);
  // A log opened again continues after the newest segment.
  auto again = WriteAheadLog::Open(prefix_, absl::Milliseconds(100));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(WriteAheadLog::Segments(prefix_).back().first, 3);
}

}  // namespace
}  // namespace hanabi::replay
