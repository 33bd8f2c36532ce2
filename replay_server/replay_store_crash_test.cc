// The replay's store proved the way SQLite proves its own: the store runs over a file system in
// memory that records every write, fsync, truncation, rename and removal
// (tests/crashing_file_system.h); the power is cut after every number of them; the disk left
// behind is built the ways a real one may leave it (only what was durable; everything with the
// last write torn; random subsets of what was pending, in every file and in the directory);
// the store recovers from it, and the power is cut again at every write of that recovery
// before it recovers once more. Then every episode that was acknowledged (logged and fsynced
// before its acknowledgement) must be there, under its key, with its content, unless the
// buffer's policy evicted it (its capacity and byte budget, oldest first), and nothing else
// restored may differ from what was inserted.
//
// The workload is the server's: two insert streams appending and syncing (a group commit) and
// the checkpoint thread rotating, writing and trimming at the same time, with a buffer small
// enough to evict by count and by bytes, and log segments small enough to close by size.
#include <algorithm>
#include <atomic>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "common/wire/episode_digest.h"
#include "common/wire/run_config.h"
#include "gtest/gtest.h"
#include "replay_server/replay_server.h"
#include "replay_server/storage/replay_store.h"
#include "tests/crashing_file_system.h"
#include "tests/episode_fixtures.h"

namespace hanabi::replay {
namespace {

using test_support::CrashingFileSystem;
using Crash = CrashingFileSystem::Crash;

// What the workload promised: episode identity -> (key, digest).
struct Acknowledged {
  uint64_t key = 0;
  std::string digest;
};
using Promises = std::map<std::string, Acknowledged>;

class ReplayStoreCrashTest : public ::testing::Test {
 protected:
  static constexpr int kEpisodes = 40;
  static constexpr int kCapacity = 16;

  void SetUp() override {
    auto env = CreateEnvironment(ResolveRunConfig("", {"game.preset=Hanabi-Very-Small"})->game(), 3);
    std::mt19937_64 rng(4);
    int64_t bytes = 0;
    for (int i = 0; i < kEpisodes; ++i) {
      hanabi_sad::Episode e = test_support::RecordRandomEpisode(env->get(), &rng, "crash", i);
      e.set_incarnation(0x5eed);
      bytes += StoredEpisode::Compact(e)->bytes;
      largest_bytes_ = std::max(largest_bytes_, StoredEpisode::Compact(e)->bytes);
      episodes_.push_back(e);
      inserted_[Identity(e)] = EpisodeDigestHex(e);
    }
    extra_ = test_support::RecordRandomEpisode(env->get(), &rng, "after", 0);
    // A byte budget of about 12 episodes, below the capacity's 16: both evict.
    max_bytes_ = bytes / kEpisodes * 12;
    config_ = *ResolveRunConfig(
        "", {"game.preset=Hanabi-Very-Small", absl::StrCat("replay.capacity=", kCapacity),
             "replay.min_size_to_sample=1", "replay.checkpoint_path=store/replay.ckpt",
             "learner.batch_size=8",
             absl::StrCat("replay.max_bytes=", max_bytes_)});
  }
  static std::string Identity(const hanabi_sad::Episode& e) {
    return absl::StrCat(e.actor_id(), "/", e.sequence());
  }
  ReplayStoreOptions Options(FileSystem* fs) const {
    ReplayStoreOptions options = *ReplayServer::StoreOptions(config_, /*read_only=*/false);
    options.fs = fs;
    options.lock = false;
    options.log_segment_bytes = 6000;  // a few episodes a segment: segments close by size too
    return options;
  }

  // The server's insert path over `fs` until it fails: two streams, each episode stored and
  // logged, an acknowledgement (Sync of the latest ticket) after every second one of a stream,
  // and the checkpoint thread checkpointing meanwhile.
  Promises Run(FileSystem* fs) {
    Promises acknowledged;
    auto store = ReplayStore::Open(Options(fs));
    if (!store.ok()) return acknowledged;
    ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
    if (!(*store)->Restore(&buffer).ok()) return acknowledged;
    absl::Mutex mu;
    std::atomic<int> streams_left{2};
    auto stream = [&](int first) {
      std::vector<std::pair<std::string, Acknowledged>> pending;
      uint64_t ticket = 0;
      for (int i = first; i < kEpisodes; i += 2) {
        auto stored = StoredEpisode::Compact(episodes_[i]);
        auto outcome = buffer.Insert(stored);
        if (!outcome.ok()) break;
        auto logged = (*store)->Log(outcome->key, stored->rest.initial_priority(), *stored);
        if (!logged.ok()) break;
        ticket = *logged;
        pending.push_back({Identity(episodes_[i]), {outcome->key, EpisodeDigestHex(episodes_[i])}});
        if ((i / 2) % 2 == 1) {
          if (!(*store)->Sync(ticket).ok()) break;
          absl::MutexLock lock(&mu);
          for (auto& [identity, ack] : pending) acknowledged[identity] = ack;
          pending.clear();
        }
      }
      --streams_left;
    };
    std::thread a(stream, 0), b(stream, 1);
    std::thread checkpoints([&] {
      while (streams_left > 0) {
        if (!(*store)->Checkpoint(buffer).ok()) return;
        absl::SleepFor(absl::Microseconds(200));
      }
    });
    a.join();
    b.join();
    checkpoints.join();
    return acknowledged;
  }

  // Recovers over `fs` and checks what the buffer holds against the promises; then the store
  // must take an insert, a sync and a checkpoint. False (with a failure) when something fails.
  bool RecoverAndCheck(FileSystem* fs, const Promises& acknowledged, const std::string& where) {
    auto store = ReplayStore::Open(Options(fs));
    EXPECT_TRUE(store.ok()) << where << ": " << store.status();
    if (!store.ok()) return false;
    ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
    const auto restored = (*store)->Restore(&buffer);
    EXPECT_TRUE(restored.ok()) << where << ": a crash must never be DATA_LOSS: "
                               << restored.status();
    if (!restored.ok()) return false;
    std::map<std::string, std::pair<uint64_t, std::string>> held;
    std::map<int, uint64_t> slots;  // slot -> the key it holds
    uint64_t oldest_held = UINT64_MAX;
    buffer.ForEachEpisode([&](uint64_t key, double, const StoredEpisode& stored) {
      hanabi_sad::Episode e;
      stored.Expand(&e);
      held[Identity(e)] = {key, EpisodeDigestHex(e)};
      slots[static_cast<int>(key % kCapacity)] = key;
      oldest_held = std::min(oldest_held, key);
    });
    const int64_t slack = max_bytes_ - buffer.Stats().bytes_held();
    for (const auto& [identity, ack] : acknowledged) {
      auto it = held.find(identity);
      if (it == held.end()) {
        // Gone only by the buffer's policy: its slot taken by a newer episode (the capacity),
        // or older than all it holds with too little room left for the largest episode (the
        // byte budget, oldest first).
        auto slot = slots.find(static_cast<int>(ack.key % kCapacity));
        const bool by_count = slot != slots.end() && slot->second > ack.key;
        const bool by_bytes = ack.key < oldest_held && slack < largest_bytes_;
        EXPECT_TRUE(by_count || by_bytes)
            << where << ": acknowledged " << identity << " (key " << ack.key << ") is lost; the "
            << "buffer holds " << held.size() << " episodes from key " << oldest_held << " with "
            << slack << " bytes to spare; restored " << restored->from_checkpoint
            << " from the checkpoint, " << restored->from_log << " from the log ("
            << restored->log.records << " records, torn " << restored->log.torn_bytes << ")";
        continue;
      }
      EXPECT_EQ(it->second.first, ack.key) << where << ": " << identity;
      EXPECT_EQ(it->second.second, ack.digest) << where << ": " << identity << " changed";
    }
    for (const auto& [identity, stored] : held) {
      auto it = inserted_.find(identity);
      EXPECT_TRUE(it != inserted_.end() && it->second == stored.second)
          << where << ": " << identity << " restored corrupted, or never inserted";
    }
    EXPECT_GE(slack, 0) << where << ": the byte budget is passed";
    if (::testing::Test::HasFailure()) return false;
    // The recovered store takes inserts, syncs and checkpoints again.
    auto extra = StoredEpisode::Compact(extra_);
    auto outcome = buffer.Insert(extra);
    EXPECT_TRUE(outcome.ok()) << where;
    auto logged = (*store)->Log(outcome->key, 1, *extra);
    EXPECT_TRUE(logged.ok()) << where << ": " << logged.status();
    EXPECT_TRUE(logged.ok() && (*store)->Sync(*logged).ok()) << where;
    const absl::Status checkpoint = (*store)->Checkpoint(buffer);
    EXPECT_TRUE(checkpoint.ok()) << where << ": " << checkpoint;
    return !::testing::Test::HasFailure();
  }

  hanabi_sad::RunConfig config_;
  int64_t max_bytes_ = 0;
  int64_t largest_bytes_ = 0;  // of the stored episodes
  std::vector<hanabi_sad::Episode> episodes_;
  hanabi_sad::Episode extra_;  // inserted after a recovery
  std::map<std::string, std::string> inserted_;  // identity -> digest
};

TEST_F(ReplayStoreCrashTest, EveryAcknowledgedEpisodeSurvivesACrashAtEveryWriteBoundary) {
  CrashingFileSystem whole;
  const Promises all = Run(&whole);
  ASSERT_GE(all.size(), static_cast<size_t>(kEpisodes - 4));
  // Two streams and a checkpoint thread interleave differently in every run, so a run may
  // take more operations than this one: the crash points go past it.
  const int64_t operations = whole.operations() + 40;
  ASSERT_GT(operations, 60);
  std::mt19937_64 rng(11);
  int recoveries = 0, nested = 0;
  for (int64_t at = 0; at <= operations; ++at) {
    CrashingFileSystem fs(at);
    const Promises acknowledged = Run(&fs);
    for (Crash crash :
         {Crash::kDurableOnly, Crash::kAllButTornLast, Crash::kTornLastZeros, Crash::kRandom,
          Crash::kRandom, Crash::kRandom}) {
      const std::string where = absl::StrCat("crash after operation ", at, " of ", operations,
                                             ", kind ", static_cast<int>(crash));
      const CrashingFileSystem::Disk disk = fs.AfterCrash(crash, &rng);
      {
        CrashingFileSystem after(disk);
        if (!RecoverAndCheck(&after, acknowledged, where)) return;
        ++recoveries;
      }
      // The power cut again during the recovery itself, at each of its writes, then a
      // recovery of what that left.
      CrashingFileSystem count(disk);
      {
        auto store = ReplayStore::Open(Options(&count));
        ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
        ASSERT_TRUE((*store)->Restore(&buffer).ok()) << where;
      }
      for (int64_t again = 0; again <= count.operations(); ++again) {
        CrashingFileSystem recovering(disk, again);
        {
          auto store = ReplayStore::Open(Options(&recovering));
          ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
          (void)(*store)->Restore(&buffer);  // fails once the power is cut
        }
        for (Crash second : {Crash::kDurableOnly, Crash::kAllButTornLast, Crash::kRandom}) {
          CrashingFileSystem after(recovering.AfterCrash(second, &rng));
          if (!RecoverAndCheck(&after, acknowledged,
                               absl::StrCat(where, ", then during the recovery after operation ",
                                            again, ", kind ", static_cast<int>(second)))) {
            return;
          }
          ++nested;
        }
      }
    }
  }
  std::printf("%d recoveries from crashes at %lld write boundaries, %d from crashes during them\n",
              recoveries, static_cast<long long>(operations + 1), nested);
}

}  // namespace
}  // namespace hanabi::replay
