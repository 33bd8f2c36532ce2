// The replay's store on the machine's file system: its lock, its read-only audit, and the
// validation of what it restores.
#include "replay_server/storage/replay_store.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include "common/wire/run_config.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "replay_server/replay_server.h"
#include "tests/episode_fixtures.h"

namespace hanabi::replay {
namespace {

using ::testing::HasSubstr;

class ReplayStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    config_ = *ResolveRunConfig(
        "", {"game.preset=Hanabi-Very-Small", "replay.capacity=100", "replay.min_size_to_sample=1",
             "replay.checkpoint_path=" + (dir_ / "replay.ckpt").string()});
  }
  ReplayStoreOptions Options(bool read_only = false) const {
    return *ReplayServer::StoreOptions(config_, read_only);
  }
  // `n` episodes of `preset` stored, logged and synced, and a checkpoint after the first half
  // when `checkpoint`.
  void Fill(const std::string& preset, int n, bool checkpoint) {
    auto store = ReplayStore::Open(Options());
    ASSERT_TRUE(store.ok()) << store.status();
    ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
    ASSERT_TRUE((*store)->Restore(&buffer).ok());
    auto env = *CreateEnvironment(ResolveRunConfig("", {"game.preset=" + preset})->game(), 3);
    std::mt19937_64 rng(5);
    for (int i = 0; i < n; ++i) {
      auto stored =
          StoredEpisode::Compact(test_support::RecordRandomEpisode(env.get(), &rng, "s", i));
      auto outcome = buffer.Insert(stored);
      ASSERT_TRUE(outcome.ok());
      ASSERT_TRUE((*store)->Log(outcome->key, 1, *stored).ok());
      ASSERT_TRUE((*store)->Sync().ok());
      if (checkpoint && i == n / 2) {
        ASSERT_TRUE((*store)->Checkpoint(buffer).ok());
      }
    }
  }
  // Every file of the store's directory, name -> bytes.
  std::map<std::string, std::string> Files() const {
    std::map<std::string, std::string> files;
    for (const auto& entry : std::filesystem::directory_iterator(dir_)) {
      std::ifstream in(entry.path(), std::ios::binary);
      std::stringstream bytes;
      bytes << in.rdbuf();
      files[entry.path().filename().string()] = bytes.str();
    }
    return files;
  }

  std::filesystem::path dir_;
  hanabi_sad::RunConfig config_;
};

TEST_F(ReplayStoreTest, TwoServersCannotShareAStore) {
  auto first = ReplayStore::Open(Options());
  ASSERT_TRUE(first.ok()) << first.status();
  auto second = ReplayStore::Open(Options());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(second.status().message(), HasSubstr(absl::StrCat("(pid ", getpid(), ")")));
  EXPECT_THAT(second.status().message(), HasSubstr("replay.ckpt.lock"));
  // Nor can an audit read it meanwhile: what it lists would be moving.
  auto audit = ReplayStore::Open(Options(/*read_only=*/true));
  EXPECT_EQ(audit.status().code(), absl::StatusCode::kFailedPrecondition);
  first->reset();
  EXPECT_TRUE(ReplayStore::Open(Options()).ok()) << "the lock goes with its holder";
  EXPECT_TRUE(ReplayStore::Open(Options(/*read_only=*/true)).ok());
}

TEST_F(ReplayStoreTest, AnAuditChangesNothingOnDisk) {
  Fill("Hanabi-Very-Small", 6, /*checkpoint=*/true);
  // A torn tail, as a crash leaves it: the server cuts it away, an audit must not.
  auto segments = *WriteAheadLog::Segments(Options().path + ".wal");
  ASSERT_FALSE(segments.empty());
  std::ofstream(segments.back().second, std::ios::binary | std::ios::app)
      << std::string("\x30\0\0\0torn", 8);
  const auto before = Files();
  ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
  ASSERT_TRUE(ReplayServer::List(config_, &buffer).ok());
  EXPECT_EQ(buffer.size(), 6);
  EXPECT_EQ(Files(), before) << "no file written, cut, created or deleted";
}

TEST_F(ReplayStoreTest, AnAuditOfNoStoreMakesNone) {
  ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
  ASSERT_TRUE(ReplayServer::List(config_, &buffer).ok());
  EXPECT_EQ(buffer.size(), 0);
  EXPECT_TRUE(Files().empty());
}

TEST_F(ReplayStoreTest, AStoreHoldingEpisodesTheGameRefusesIsRefused) {
  // Episodes of another game under this store's own fingerprint (as a store written before
  // the log carried one could hold): validated as inserts are, they are refused, never read
  // into the buffer.
  Fill("Hanabi-Small", 4, /*checkpoint=*/false);
  ReplayBuffer from_log(ReplayServer::BufferOptions(config_));
  auto store = ReplayStore::Open(Options());
  ASSERT_TRUE(store.ok());
  const auto restored = (*store)->Restore(&from_log);
  EXPECT_EQ(restored.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(restored.status().message(), HasSubstr("write-ahead log"));
  EXPECT_THAT(restored.status().message(), HasSubstr("holds an episode this run's game refuses"));
  EXPECT_EQ(from_log.size(), 0);
  store->reset();
  std::filesystem::remove_all(dir_);
  std::filesystem::create_directories(dir_);
  Fill("Hanabi-Small", 4, /*checkpoint=*/true);
  const auto segments = *WriteAheadLog::Segments(Options().path + ".wal");
  for (const auto& [n, path] : segments) {
    std::filesystem::remove(path);  // only the checkpoint is left
  }
  ReplayBuffer from_checkpoint(ReplayServer::BufferOptions(config_));
  store = ReplayStore::Open(Options());
  const auto again = (*store)->Restore(&from_checkpoint);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(again.status().message(), HasSubstr("replay checkpoint"));
  EXPECT_EQ(from_checkpoint.size(), 0);
}

// A kill -9 leaves the checkpoint's sample count behind the log's inserts (samples are never
// logged). Taken as they are, the rate limiter read the learner as thousands of samples behind
// and held every insert back for up to a checkpoint interval; re-centred, inserts and samples
// go on at once. The CPU profile's limiter: one sample per insert, the default tolerance.
TEST_F(ReplayStoreTest, AfterACrashTheRateLimiterLetsInsertsAndSamplesGoOnAtOnce) {
  for (const char* o : {"replay.samples_per_insert=1", "replay.min_size_to_sample=20",
                        "replay.samples_per_insert_tolerance=64"}) {
    ASSERT_TRUE(ApplyOverride(o, &config_).ok());
  }
  auto env = *CreateEnvironment(config_.game(), 3);
  std::mt19937_64 rng(5);
  int sequence = 0;
  auto next = [&] {
    return StoredEpisode::Compact(
        test_support::RecordRandomEpisode(env.get(), &rng, "s", sequence++));
  };
  {
    auto store = *ReplayStore::Open(Options());
    ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
    ASSERT_TRUE(store->Restore(&buffer).ok());
    // Inserts and samples in step, as a run at one sample per insert makes them; a checkpoint
    // early on, then 400 more of each, logged, and the process killed (no final checkpoint).
    for (int i = 0; i < 440; ++i) {
      auto stored = next();
      auto outcome = buffer.Insert(stored, absl::Seconds(5));
      ASSERT_TRUE(outcome.ok()) << i << ": " << outcome.status();
      ASSERT_TRUE(store->Log(outcome->key, 1, *stored).ok());
      ASSERT_TRUE(store->Sync().ok());
      if (i >= 20) {
        ASSERT_TRUE(buffer.Sample(1, absl::Seconds(5), nullptr).ok()) << i;
      }
      if (i == 40) {
        ASSERT_TRUE(store->Checkpoint(buffer).ok());
      }
    }
  }
  auto store = *ReplayStore::Open(Options());
  ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
  auto restored = store->Restore(&buffer);
  ASSERT_TRUE(restored.ok()) << restored.status();
  EXPECT_GT(restored->from_log, 300);
  const absl::Time start = absl::Now();
  for (int i = 0; i < 32; ++i) {
    ASSERT_TRUE(buffer.Insert(next(), absl::Seconds(5)).ok()) << "insert " << i << " waited";
  }
  ASSERT_TRUE(buffer.Sample(32, absl::Seconds(5), nullptr).ok()) << "sampling waited";
  EXPECT_LT(absl::Now() - start, absl::Seconds(5));
}

}  // namespace
}  // namespace hanabi::replay
