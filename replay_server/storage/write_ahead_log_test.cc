#include "replay_server/storage/write_ahead_log.h"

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

constexpr char kFingerprint[] = "game-A; entries of 2 seats";

// The machine's file system, but a Sync that fails when asked to (a disk error).
class FailingSyncFileSystem final : public FileSystem {
 public:
  class File final : public WritableFile {
   public:
    File(std::unique_ptr<WritableFile> real, const bool* fail)
        : real_(std::move(real)), fail_(fail) {}
    absl::Status Append(absl::string_view data) override { return real_->Append(data); }
    absl::Status Sync() override {
      if (*fail_) return absl::InternalError("fsync: injected I/O error");
      return real_->Sync();
    }
    absl::Status Truncate(uint64_t size) override { return real_->Truncate(size); }
    uint64_t size() const override { return real_->size(); }

   private:
    std::unique_ptr<WritableFile> real_;
    const bool* fail_;
  };
  absl::StatusOr<std::unique_ptr<WritableFile>> OpenForAppend(const std::string& path,
                                                              bool truncate) override {
    auto real = Posix()->OpenForAppend(path, truncate);
    if (!real.ok()) return real.status();
    return std::unique_ptr<WritableFile>(new File(*std::move(real), &fail_sync));
  }
  absl::StatusOr<std::unique_ptr<ReadableFile>> OpenForRead(const std::string& path) override {
    return Posix()->OpenForRead(path);
  }
  absl::Status Rename(const std::string& a, const std::string& b) override {
    return Posix()->Rename(a, b);
  }
  absl::Status Remove(const std::string& path) override { return Posix()->Remove(path); }
  absl::Status Truncate(const std::string& path, uint64_t size) override {
    return Posix()->Truncate(path, size);
  }
  absl::Status SyncDir(const std::string& dir) override { return Posix()->SyncDir(dir); }
  absl::Status CreateDirs(const std::string& dir) override { return Posix()->CreateDirs(dir); }
  std::vector<std::string> List(const std::string& dir) override { return Posix()->List(dir); }
  bool fail_sync = false;
};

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
    auto read = WriteAheadLog::ReadAll(prefix_, kFingerprint, [&](WriteAheadLog::Record r) {
      out.emplace_back(r.key, r.priority, r.episode->rest.sequence());
      return absl::OkStatus();
    });
    EXPECT_TRUE(read.ok()) << read.status();
    if (read.ok() && stats != nullptr) *stats = *read;
    return out;
  }
  absl::StatusOr<WriteAheadLog::ReadStats> Read(
      const std::string& fingerprint = kFingerprint,
      WriteAheadLog::ReadMode mode = WriteAheadLog::ReadMode::kRepair) {
    return WriteAheadLog::ReadAll(
        prefix_, fingerprint, [](WriteAheadLog::Record) { return absl::OkStatus(); }, mode);
  }
  void AppendBytes(const std::string& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary | std::ios::app) << bytes;
  }
  // Three records in one segment; the segment's path.
  std::string ThreeRecords() {
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
    EXPECT_TRUE(log.ok()) << log.status();
    for (uint64_t k = 0; k < 3; ++k) EXPECT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
    EXPECT_TRUE((*log)->Sync().ok());
    return WriteAheadLog::Segments(prefix_).back().second;
  }
  void Overwrite(const std::string& path, std::streamoff at, char byte) {
    std::fstream f(path, std::ios::binary | std::ios::in | std::ios::out);
    if (at < 0) {
      f.seekp(at, std::ios::end);
    } else {
      f.seekp(at);
    }
    f.put(byte);
  }

  std::filesystem::path dir_;
  std::string prefix_;
  std::unique_ptr<Environment> env_ =
      *CreateEnvironment(ResolveRunConfig("", {"game.preset=Hanabi-Small"})->game(), 5);
  std::mt19937_64 rng_{9};
};

TEST_F(WriteAheadLogTest, ReadsBackEveryRecordInOrder) {
  {
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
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
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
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
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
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
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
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
  EXPECT_EQ(Read().status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(Read().status().message(), HasSubstr(older));
}

TEST_F(WriteAheadLogTest, RotationStartsSegmentsAndDeleteBeforeTrimsThem) {
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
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
  auto again = WriteAheadLog::Open(prefix_, kFingerprint, absl::Milliseconds(100));
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(WriteAheadLog::Segments(prefix_).back().first, 3);
}

TEST_F(WriteAheadLogTest, ABadRecordFollowedByValidOnesIsDataLossNotATornTail) {
  // Damage in the middle of the newest segment is no interrupted write: cutting the log there
  // (as it was) would drop the acknowledged records after it.
  const std::string segment = ThreeRecords();
  const auto size = std::filesystem::file_size(segment);
  Overwrite(segment, static_cast<std::streamoff>(size / 2), '\x5a');
  const auto read = Read();
  EXPECT_EQ(read.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(read.status().message(), HasSubstr("not a torn last write"));
  EXPECT_EQ(std::filesystem::file_size(segment), size) << "nothing was cut away";
}

TEST_F(WriteAheadLogTest, AZeroFilledTailIsATornWrite) {
  // A crash after the file grew but before its data reached the disk leaves zeros.
  const std::string segment = ThreeRecords();
  AppendBytes(segment, std::string(5000, '\0'));
  WriteAheadLog::ReadStats stats;
  EXPECT_EQ(ReadBack(&stats).size(), 3u);
  EXPECT_EQ(stats.torn_bytes, 5000);
}

TEST_F(WriteAheadLogTest, ALogOfAnotherGameIsRefused) {
  ThreeRecords();
  const auto read = Read("game-B; entries of 1 seats");
  EXPECT_EQ(read.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(read.status().message(), HasSubstr("written for another game or method (game-A"));
}

TEST_F(WriteAheadLogTest, ReadOnlyLeavesATornTailWhereItIs) {
  const std::string segment = ThreeRecords();
  AppendBytes(segment, "\x20\x00\x00\x00partial");
  const auto size = std::filesystem::file_size(segment);
  const auto read = Read(kFingerprint, WriteAheadLog::ReadMode::kReadOnly);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->records, 3);
  EXPECT_GT(read->torn_bytes, 0);
  EXPECT_EQ(std::filesystem::file_size(segment), size) << "an audit changes nothing";
}

TEST_F(WriteAheadLogTest, AnEmptySegmentLeftByACrashHoldsNothingWhereverItIs) {
  ThreeRecords();
  // A crash right after the next segment was created, before its header reached the disk;
  // then the restarted server opened one after it.
  const int64_t next = WriteAheadLog::Segments(prefix_).back().first + 1;
  std::ofstream(absl::StrCat(prefix_, ".", next)).flush();
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
  ASSERT_TRUE(log.ok());
  ASSERT_TRUE((*log)->Append(9, 1, *Episode(9)).ok());
  ASSERT_TRUE((*log)->Sync().ok());
  log->reset();
  EXPECT_EQ(ReadBack(nullptr).size(), 4u);
}

TEST_F(WriteAheadLogTest, ARecordOverTheBoundIsRefusedOnWrite) {
  // Written, it would be read back as an impossible length: corruption.
  StoredEpisode big = *Episode(0);
  big.observations.append(WriteAheadLog::kMaxRecordBytes, 'x');
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration());
  ASSERT_TRUE(log.ok());
  const absl::Status s = (*log)->Append(0, 1, big);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("record bound"));
  ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok()) << "the log goes on";
  ASSERT_TRUE((*log)->Sync().ok());
  log->reset();
  EXPECT_EQ(ReadBack(nullptr).size(), 1u);
}

TEST_F(WriteAheadLogTest, AFailedFsyncBreaksTheLogForGood) {
  // After a failed fsync nothing since the last good one can be trusted to be on disk, and a
  // later fsync that succeeds would not say otherwise: nothing may be acknowledged again.
  FailingSyncFileSystem fs;
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, absl::ZeroDuration(), &fs);
  ASSERT_TRUE(log.ok());
  ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
  ASSERT_TRUE((*log)->Sync().ok());
  ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok());
  fs.fail_sync = true;
  EXPECT_EQ((*log)->Sync().code(), absl::StatusCode::kInternal);
  fs.fail_sync = false;  // the disk "recovers"
  EXPECT_EQ((*log)->Sync().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*log)->Append(2, 1, *Episode(2)).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*log)->Rotate().status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT((*log)->broken().message(), HasSubstr("injected I/O error"));
}

}  // namespace
}  // namespace hanabi::replay
