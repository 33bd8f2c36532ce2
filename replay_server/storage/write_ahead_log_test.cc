#include "replay_server/storage/write_ahead_log.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/base/status_macros.h"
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
  absl::Status SyncFile(const std::string& path) override {
    ++file_syncs[path];
    return Posix()->SyncFile(path);
  }
  absl::Status SyncDir(const std::string& dir) override {
    ++dir_syncs;
    return Posix()->SyncDir(dir);
  }
  absl::Status CreateDirs(const std::string& dir) override { return Posix()->CreateDirs(dir); }
  absl::StatusOr<std::vector<std::string>> List(const std::string& dir) override {
    if (fail_list) return absl::InternalError("cannot list the directory: injected EIO");
    return Posix()->List(dir);
  }
  bool fail_sync = false;
  bool fail_list = false;
  std::map<std::string, int> file_syncs;
  int dir_syncs = 0;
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
  std::vector<std::pair<int64_t, std::string>> Segments() {
    auto segments = WriteAheadLog::Segments(prefix_);
    EXPECT_TRUE(segments.ok()) << segments.status();
    return segments.ok() ? *segments : std::vector<std::pair<int64_t, std::string>>();
  }
  std::string Contents(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  void AppendBytes(const std::string& path, const std::string& bytes) {
    std::ofstream(path, std::ios::binary | std::ios::app) << bytes;
  }
  // Three records in one segment; the segment's path.
  std::string ThreeRecords() {
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
    EXPECT_TRUE(log.ok()) << log.status();
    for (uint64_t k = 0; k < 3; ++k) EXPECT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
    EXPECT_TRUE((*log)->Sync().ok());
    return Segments().back().second;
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
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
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
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
    for (uint64_t k = 0; k < 3; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
  }
  const std::string segment = Segments().back().second;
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
  // Moved aside, not destroyed: an operator can look at what a restart dropped.
  EXPECT_EQ(stats.torn_moved_to, absl::StrCat(segment, ".torn-", whole));
  EXPECT_EQ(Contents(stats.torn_moved_to), torn);
  EXPECT_EQ(ReadBack(&stats).size(), 3u);
  EXPECT_EQ(stats.torn_bytes, 0);
}

TEST_F(WriteAheadLogTest, ALastRecordFailingItsChecksumIsDropped) {
  {
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
    for (uint64_t k = 0; k < 3; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
  }
  const std::string segment = Segments().back().second;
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
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
    ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
    ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok());
    ASSERT_TRUE((*log)->Rotate().ok());
    ASSERT_TRUE((*log)->Append(2, 1, *Episode(2)).ok());
  }
  const std::string older = Segments().front().second;
  {
    std::fstream f(older, std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(20);
    f.put('\x55');
  }
  EXPECT_EQ(Read().status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(Read().status().message(), HasSubstr(older));
}

TEST_F(WriteAheadLogTest, RotationStartsSegmentsAndDeleteBeforeTrimsThem) {
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
  ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
  auto second = (*log)->Rotate();
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(*second, 2);
  ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok());
  EXPECT_EQ(Segments().size(), 2u);
  ASSERT_TRUE((*log)->DeleteBefore(*second).ok());
  ASSERT_EQ(Segments().size(), 1u);
  EXPECT_EQ(Segments()[0].first, 2);
  log->reset();
  WriteAheadLog::ReadStats stats;
  const auto records = ReadBack(&stats);
  ASSERT_EQ(records.size(), 1u);
  EXPECT_EQ(std::get<0>(records[0]), 1u);
  // A log opened again continues after the newest segment.
  auto again = WriteAheadLog::Open(prefix_, kFingerprint, {absl::Milliseconds(100)});
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(Segments().back().first, 3);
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
  const int64_t next = Segments().back().first + 1;
  std::ofstream(absl::StrCat(prefix_, ".", next)).flush();
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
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
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
  ASSERT_TRUE(log.ok());
  const absl::Status s = (*log)->Append(0, 1, big).status();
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
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {}, &fs);
  ASSERT_TRUE(log.ok());
  ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
  ASSERT_TRUE((*log)->Sync().ok());
  ASSERT_TRUE((*log)->Append(1, 1, *Episode(1)).ok());
  fs.fail_sync = true;
  EXPECT_EQ((*log)->Sync().code(), absl::StatusCode::kInternal);
  fs.fail_sync = false;  // the disk "recovers"
  EXPECT_EQ((*log)->Sync().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*log)->Append(2, 1, *Episode(2)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ((*log)->Rotate().status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT((*log)->broken().message(), HasSubstr("injected I/O error"));
}

TEST_F(WriteAheadLogTest, ADamagedLengthIsDataLossNeverATornTail) {
  // A length field pointing past the end of the file read as a write a crash cut short, and
  // recovery cut the record and everything after it away: acknowledged episodes lost in
  // silence. The record header's own checksum tells damage from a torn write.
  const std::string segment = ThreeRecords();
  const std::string before = Contents(segment);
  const size_t header = 8 + 4 + std::string(kFingerprint).size() + 4;
  Overwrite(segment, static_cast<std::streamoff>(header + 4 + 2), '\x7f');  // the first length
  const auto read = Read();
  EXPECT_EQ(read.status().code(), absl::StatusCode::kDataLoss) << read.status();
  EXPECT_THAT(read.status().message(), HasSubstr("a damaged record header"));
  EXPECT_EQ(Contents(segment).size(), before.size()) << "nothing was cut away";
  EXPECT_EQ(Segments().size(), 1u);
}

TEST_F(WriteAheadLogTest, AGapOfZerosThenLaterRecordsIsATornTail) {
  // Appends since the last fsync reach the disk in any order: one that did not reads as zeros
  // before one that did. None of them was acknowledged.
  std::string segment;
  uint64_t synced_end = 0;
  {
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
    for (uint64_t k = 0; k < 3; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
    ASSERT_TRUE((*log)->Sync().ok());
    segment = Segments().back().second;
    synced_end = std::filesystem::file_size(segment);
    for (uint64_t k = 3; k < 6; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
  }
  const uint64_t written_end = std::filesystem::file_size(segment);  // after the sixth
  std::string bytes = Contents(segment);
  // The fourth record never arrived (zeros); the fifth and sixth did.
  uint32_t fourth_length;
  std::memcpy(&fourth_length, bytes.data() + synced_end + 4, 4);
  std::fill(bytes.begin() + synced_end, bytes.begin() + synced_end + 16 + fourth_length, '\0');
  std::ofstream(segment, std::ios::binary | std::ios::trunc) << bytes;
  WriteAheadLog::ReadStats stats;
  const auto records = ReadBack(&stats);
  EXPECT_EQ(records.size(), 3u);
  EXPECT_EQ(stats.torn_bytes, static_cast<int64_t>(written_end - synced_end));
  EXPECT_EQ(std::filesystem::file_size(segment), synced_end);
}

TEST_F(WriteAheadLogTest, GarbageAfterAGapOfZerosIsDataLoss) {
  const std::string segment = ThreeRecords();
  AppendBytes(segment, std::string(100, '\0') + "not a record header, and long enough");
  EXPECT_EQ(Read().status().code(), absl::StatusCode::kDataLoss);
}

TEST_F(WriteAheadLogTest, CuttingATornTailIsMadeDurable) {
  // The cut of a torn tail is fsynced (a truncation is durable only then: a crash could bring
  // the tail back), and the file it was moved to is durable in its directory first.
  const std::string segment = ThreeRecords();
  AppendBytes(segment, "\x48\x52\x45\x43torn");
  FailingSyncFileSystem fs;
  auto read = WriteAheadLog::ReadAll(
      prefix_, kFingerprint, [](WriteAheadLog::Record) { return absl::OkStatus(); },
      WriteAheadLog::ReadMode::kRepair, &fs);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->torn_bytes, 8);
  EXPECT_EQ(fs.file_syncs[segment], 1);
  EXPECT_GE(fs.dir_syncs, 1);
}

TEST_F(WriteAheadLogTest, SegmentsCloseAtTheirSizeAndReadBackInOrder) {
  {
    WriteAheadLog::Options options;
    options.segment_bytes = 4000;
    auto log = WriteAheadLog::Open(prefix_, kFingerprint, options);
    ASSERT_TRUE(log.ok());
    for (uint64_t k = 0; k < 40; ++k) ASSERT_TRUE((*log)->Append(k, 1, *Episode(k)).ok());
    ASSERT_TRUE((*log)->Sync().ok());
    EXPECT_EQ((*log)->size().segments, static_cast<int64_t>(Segments().size()));
  }
  const auto segments = Segments();
  EXPECT_GT(segments.size(), 3u);
  for (const auto& [n, path] : segments) {
    // Closed at the bound: at most one record past it.
    EXPECT_LT(std::filesystem::file_size(path), 2 * 4000u) << path;
  }
  const auto records = ReadBack(nullptr);
  ASSERT_EQ(records.size(), 40u);
  for (uint64_t k = 0; k < 40; ++k) EXPECT_EQ(std::get<0>(records[k]), k);
}

TEST_F(WriteAheadLogTest, ARotationWithNothingNewLeavesNoEmptySegment) {
  // Checkpoints that keep failing each rotate first; they must not leave a trail of segments.
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {});
  ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
  const int64_t second = *(*log)->Rotate();
  EXPECT_EQ(*(*log)->Rotate(), second);
  EXPECT_EQ(*(*log)->Rotate(), second);
  EXPECT_EQ(Segments().size(), 2u);
}

TEST_F(WriteAheadLogTest, DeletingSegmentsSyncsTheDirectory) {
  FailingSyncFileSystem fs;
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {}, &fs);
  ASSERT_TRUE((*log)->Append(0, 1, *Episode(0)).ok());
  const int64_t second = *(*log)->Rotate();
  const int before = fs.dir_syncs;
  ASSERT_TRUE((*log)->DeleteBefore(second).ok());
  EXPECT_EQ(fs.dir_syncs, before + 1) << "a removal is durable only once the directory is";
  EXPECT_EQ(Segments().size(), 1u);
}

TEST_F(WriteAheadLogTest, ADirectoryThatCannotBeListedIsAnErrorNotAnEmptyLog) {
  ThreeRecords();
  FailingSyncFileSystem fs;
  fs.fail_list = true;
  const auto read = WriteAheadLog::ReadAll(
      prefix_, kFingerprint, [](WriteAheadLog::Record) { return absl::OkStatus(); },
      WriteAheadLog::ReadMode::kRepair, &fs);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(read.status().message(), HasSubstr("injected EIO"));
  EXPECT_FALSE(WriteAheadLog::Open(prefix_, kFingerprint, {}, &fs).ok());
}

// The machine's file system with a slow fsync that records how much of each file it made
// durable: several writers share fsyncs, and none is told "durable" before it is.
class SlowSyncFileSystem final : public FileSystem {
 public:
  class File final : public WritableFile {
   public:
    File(std::unique_ptr<WritableFile> real, SlowSyncFileSystem* fs)
        : real_(std::move(real)), fs_(fs) {}
    absl::Status Append(absl::string_view data) override {
      absl::MutexLock lock(&mu_);
      return real_->Append(data);
    }
    absl::Status Sync() override {
      uint64_t covered;
      {
        absl::MutexLock lock(&mu_);
        covered = real_->size();
      }
      absl::SleepFor(absl::Milliseconds(5));
      RETURN_IF_ERROR(real_->Sync());
      absl::MutexLock lock(&fs_->mu_);
      ++fs_->syncs;
      fs_->durable = std::max(fs_->durable, covered);
      return absl::OkStatus();
    }
    absl::Status Truncate(uint64_t size) override {
      absl::MutexLock lock(&mu_);
      return real_->Truncate(size);
    }
    uint64_t size() const override {
      absl::MutexLock lock(&mu_);
      return real_->size();
    }

   private:
    mutable absl::Mutex mu_;
    std::unique_ptr<WritableFile> real_;
    SlowSyncFileSystem* const fs_;
  };
  absl::StatusOr<std::unique_ptr<WritableFile>> OpenForAppend(const std::string& path,
                                                              bool truncate) override {
    auto real = Posix()->OpenForAppend(path, truncate);
    if (!real.ok()) return real.status();
    return std::unique_ptr<WritableFile>(new File(*std::move(real), this));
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
  absl::Status SyncFile(const std::string& path) override { return Posix()->SyncFile(path); }
  absl::Status SyncDir(const std::string& dir) override { return Posix()->SyncDir(dir); }
  absl::Status CreateDirs(const std::string& dir) override { return Posix()->CreateDirs(dir); }
  absl::StatusOr<std::vector<std::string>> List(const std::string& dir) override {
    return Posix()->List(dir);
  }
  absl::Mutex mu_;
  int syncs ABSL_GUARDED_BY(mu_) = 0;
  uint64_t durable ABSL_GUARDED_BY(mu_) = 0;  // bytes of the (one) segment fsynced
};

TEST_F(WriteAheadLogTest, ConcurrentWritersShareEachFsyncAndNoneIsToldTooSoon) {
  SlowSyncFileSystem fs;
  auto log = WriteAheadLog::Open(prefix_, kFingerprint, {}, &fs);
  ASSERT_TRUE(log.ok());
  const size_t header = 8 + 4 + std::string(kFingerprint).size() + 4;
  constexpr int kWriters = 8, kEach = 20;
  std::vector<std::shared_ptr<const StoredEpisode>> episodes;
  for (int i = 0; i < kWriters * kEach; ++i) episodes.push_back(Episode(i));
  std::atomic<int> early{0};
  std::vector<std::thread> writers;
  for (int w = 0; w < kWriters; ++w) {
    writers.emplace_back([&, w] {
      for (int i = 0; i < kEach; ++i) {
        auto ticket = (*log)->Append(w * kEach + i, 1, *episodes[w * kEach + i]);
        ASSERT_TRUE(ticket.ok());
        ASSERT_TRUE((*log)->Sync(*ticket).ok());
        absl::MutexLock lock(&fs.mu_);
        if (fs.durable < header + *ticket) ++early;
      }
    });
  }
  for (std::thread& t : writers) t.join();
  EXPECT_EQ(early, 0) << "a Sync returned before its record was fsynced";
  absl::MutexLock lock(&fs.mu_);
  EXPECT_LT(fs.syncs, kWriters * kEach / 2) << "each writer fsynced alone";
  std::printf("%d writers x %d records: %d fsyncs\n", kWriters, kEach, fs.syncs);
}

}  // namespace
}  // namespace hanabi::replay
