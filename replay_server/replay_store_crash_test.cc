// The replay's store proved the way SQLite proves its own: the store runs over an in-memory
// file layer that records every write, fsync, rename and removal; a crash is simulated at every
// boundary between two of them (a power cut: the process stops there); the file system left
// behind is built the ways a real one may leave it; the store recovers from it; and then every
// episode that was acknowledged (logged and fsynced before its acknowledgement) must be there,
// under its key, with its content, and nothing else restored may differ from what was
// inserted.
//
// What a crash leaves, after the last operation done (modelled on what POSIX promises, as in
// file_system.h: data is durable once its file was fsynced, a creation, rename or removal once
// its directory was):
//   kDurableOnly     only what was made durable: unsynced writes and directory changes lost;
//   kAllButTornLast  everything reached the disk except the last write, cut in half;
//   kTornLastZeros   the same, but the last write's second half reads as zeros (the file grew,
//                    its data did not arrive);
//   kDataNotNames    unsynced writes reached the disk (the last one torn), directory changes
//                    did not;
//   kRemovalsOnly    of the unsynced directory changes only the removals reached the disk (a
//                    file system may order them so), with the durable data.
#include <algorithm>
#include <cstring>
#include <map>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/wire/episode_digest.h"
#include "common/wire/run_config.h"
#include "gtest/gtest.h"
#include "replay_server/replay_server.h"
#include "replay_server/storage/replay_store.h"
#include "tests/episode_fixtures.h"

namespace hanabi::replay {
namespace {

// The files of one directory in memory, as a crash-prone disk holds them.
class CrashingFileSystem final : public FileSystem {
 public:
  struct Inode {
    std::string data;     // what reads see
    std::string durable;  // what a crash keeps for certain
  };
  struct State {
    std::vector<Inode> inodes;
    std::map<std::string, int> names;          // path -> inode, as the process sees them
    std::map<std::string, int> durable_names;  // as the last directory fsync left them
    std::set<std::string> removed;             // removed since that fsync
    // The last operation's append, to tear: its inode, where it started, its length.
    int last_inode = -1;
    size_t last_at = 0, last_length = 0;
  };

  // A file system that fails every operation after `budget` of them (a power cut).
  explicit CrashingFileSystem(int64_t budget = -1) : budget_(budget) {}
  explicit CrashingFileSystem(State state) : state_(std::move(state)) {}

  const State& state() const { return state_; }
  int64_t operations() const { return operations_; }
  bool crashed() const { return budget_ >= 0 && operations_ >= budget_; }

  enum class Crash { kDurableOnly, kAllButTornLast, kTornLastZeros, kDataNotNames, kRemovalsOnly };
  // What a machine that lost its power now would find on its disk.
  State AfterCrash(Crash crash) const {
    const bool tear = crash == Crash::kAllButTornLast || crash == Crash::kTornLastZeros ||
                      crash == Crash::kDataNotNames;
    std::map<std::string, int> names =
        crash == Crash::kAllButTornLast || crash == Crash::kTornLastZeros ? state_.names
                                                                          : state_.durable_names;
    if (crash == Crash::kRemovalsOnly) {
      for (const std::string& path : state_.removed) names.erase(path);
    }
    State out;
    for (const auto& [path, inode] : names) {
      const Inode& in = state_.inodes[inode];
      std::string content = tear || crash == Crash::kDataNotNames ? in.data : in.durable;
      if (tear && inode == state_.last_inode && state_.last_length > 0 &&
          content.size() >= state_.last_at + state_.last_length) {
        const size_t kept = state_.last_at + state_.last_length / 2;
        if (crash == Crash::kTornLastZeros) {
          std::fill(content.begin() + kept, content.begin() + state_.last_at + state_.last_length,
                    '\0');
        } else {
          content.resize(kept);
        }
      }
      out.names[path] = static_cast<int>(out.inodes.size());
      out.durable_names[path] = static_cast<int>(out.inodes.size());
      out.inodes.push_back({content, content});
    }
    return out;
  }

  class File final : public WritableFile {
   public:
    File(CrashingFileSystem* fs, int inode) : fs_(fs), inode_(inode) {}
    absl::Status Append(absl::string_view data) override {
      RETURN_IF_ERROR(fs_->Operation());
      Inode& in = fs_->state_.inodes[inode_];
      fs_->state_.last_inode = inode_;
      fs_->state_.last_at = in.data.size();
      fs_->state_.last_length = data.size();
      in.data.append(data.data(), data.size());
      return absl::OkStatus();
    }
    absl::Status Sync() override {
      RETURN_IF_ERROR(fs_->Operation());
      fs_->state_.inodes[inode_].durable = fs_->state_.inodes[inode_].data;
      return absl::OkStatus();
    }
    absl::Status Truncate(uint64_t size) override {
      RETURN_IF_ERROR(fs_->Operation());
      fs_->state_.inodes[inode_].data.resize(size);
      return absl::OkStatus();
    }
    uint64_t size() const override { return fs_->state_.inodes[inode_].data.size(); }

   private:
    CrashingFileSystem* const fs_;
    const int inode_;
  };

  class Reader final : public ReadableFile {
   public:
    explicit Reader(std::string data) : data_(std::move(data)) {}
    absl::StatusOr<size_t> Read(char* out, size_t n) override {
      const size_t got = std::min(n, data_.size() - at_);
      std::memcpy(out, data_.data() + at_, got);
      at_ += got;
      return got;
    }
    uint64_t size() const override { return data_.size(); }

   private:
    const std::string data_;
    size_t at_ = 0;
  };

  absl::StatusOr<std::unique_ptr<WritableFile>> OpenForAppend(const std::string& path,
                                                              bool truncate) override {
    RETURN_IF_ERROR(Operation());
    auto it = state_.names.find(path);
    int inode;
    if (it == state_.names.end()) {
      inode = static_cast<int>(state_.inodes.size());
      state_.inodes.push_back({});
      state_.names[path] = inode;
      state_.removed.erase(path);
    } else {
      inode = it->second;
      if (truncate) state_.inodes[inode].data.clear();
    }
    return std::unique_ptr<WritableFile>(new File(this, inode));
  }
  absl::StatusOr<std::unique_ptr<ReadableFile>> OpenForRead(const std::string& path) override {
    auto it = state_.names.find(path);
    if (it == state_.names.end()) return absl::NotFoundError(absl::StrCat("no file at ", path));
    return std::unique_ptr<ReadableFile>(new Reader(state_.inodes[it->second].data));
  }
  absl::Status Rename(const std::string& from, const std::string& to) override {
    RETURN_IF_ERROR(Operation());
    auto it = state_.names.find(from);
    if (it == state_.names.end()) return absl::NotFoundError(from);
    state_.names[to] = it->second;
    state_.names.erase(it);
    state_.removed.erase(to);
    return absl::OkStatus();
  }
  absl::Status Remove(const std::string& path) override {
    RETURN_IF_ERROR(Operation());
    if (state_.names.erase(path) > 0) state_.removed.insert(path);
    return absl::OkStatus();
  }
  absl::Status Truncate(const std::string& path, uint64_t size) override {
    RETURN_IF_ERROR(Operation());
    auto it = state_.names.find(path);
    if (it == state_.names.end()) return absl::NotFoundError(path);
    state_.inodes[it->second].data.resize(size);
    state_.inodes[it->second].durable = state_.inodes[it->second].data;  // ftruncate + fsync
    return absl::OkStatus();
  }
  absl::Status SyncDir(const std::string&) override {
    RETURN_IF_ERROR(Operation());
    state_.durable_names = state_.names;
    state_.removed.clear();
    return absl::OkStatus();
  }
  absl::Status CreateDirs(const std::string&) override { return absl::OkStatus(); }
  std::vector<std::string> List(const std::string& dir) override {
    std::vector<std::string> out;
    for (const auto& [path, inode] : state_.names) {
      if (DirOf(path) == dir) out.push_back(BaseName(path));
    }
    return out;
  }

 private:
  // Counts an operation that changes the disk; fails once the power is cut.
  absl::Status Operation() {
    if (crashed()) return absl::UnavailableError("power cut");
    ++operations_;
    state_.last_length = 0;  // the last operation is now this one, not an append (yet)
    return absl::OkStatus();
  }

  State state_;
  int64_t budget_ = -1;
  int64_t operations_ = 0;
};

// What the workload promised: episode identity -> (key, digest).
struct Acknowledged {
  uint64_t key = 0;
  std::string digest;
};

class ReplayStoreCrashTest : public ::testing::Test {
 protected:
  static constexpr int kEpisodes = 40;

  void SetUp() override {
    config_ = *ResolveRunConfig(
        "", {"game.preset=Hanabi-Very-Small", "replay.capacity=1000", "replay.min_size_to_sample=1",
             "replay.checkpoint_path=store/replay.ckpt"});
    auto env = CreateEnvironment(config_.game(), 3);
    std::mt19937_64 rng(4);
    for (int i = 0; i < kEpisodes; ++i) {
      hanabi_sad::Episode e = test_support::RecordRandomEpisode(env->get(), &rng, "crash", i);
      e.set_incarnation(0x5eed);
      episodes_.push_back(e);
      inserted_[Identity(e)] = EpisodeDigestHex(e);
    }
  }
  static std::string Identity(const hanabi_sad::Episode& e) {
    return absl::StrCat(e.actor_id(), "/", e.sequence());
  }
  ReplayStoreOptions Options(FileSystem* fs) const {
    ReplayStoreOptions options = *ReplayServer::StoreOptions(config_, /*read_only=*/false);
    options.fs = fs;
    options.lock = false;
    return options;
  }

  // The server's insert path over `fs` until it fails: each episode stored and logged, an
  // acknowledgement after every third (a request's Sync), a checkpoint after every tenth.
  std::map<std::string, Acknowledged> Run(FileSystem* fs) {
    std::map<std::string, Acknowledged> acknowledged;
    auto store = ReplayStore::Open(Options(fs));
    if (!store.ok()) return acknowledged;
    ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
    if (!(*store)->Restore(&buffer).ok()) return acknowledged;
    std::vector<std::pair<std::string, Acknowledged>> pending;
    for (int i = 0; i < kEpisodes; ++i) {
      auto stored = StoredEpisode::Compact(episodes_[i]);
      auto outcome = buffer.Insert(stored);
      if (!outcome.ok()) return acknowledged;
      if (!(*store)->Log(outcome->key, stored->rest.initial_priority(), *stored).ok()) break;
      pending.push_back({Identity(episodes_[i]), {outcome->key, EpisodeDigestHex(episodes_[i])}});
      if (i % 3 == 2) {
        if (!(*store)->Sync().ok()) break;
        for (auto& [identity, ack] : pending) acknowledged[identity] = ack;
        pending.clear();
      }
      if (i % 10 == 9 && !(*store)->Checkpoint(buffer).ok()) break;
    }
    return acknowledged;
  }

  hanabi_sad::RunConfig config_;
  std::vector<hanabi_sad::Episode> episodes_;
  std::map<std::string, std::string> inserted_;  // identity -> digest
};

TEST_F(ReplayStoreCrashTest, EveryAcknowledgedEpisodeSurvivesACrashAtEveryWriteBoundary) {
  CrashingFileSystem whole;
  const auto all = Run(&whole);
  ASSERT_EQ(all.size(), static_cast<size_t>(kEpisodes - kEpisodes % 3));
  const int64_t operations = whole.operations();
  ASSERT_GT(operations, 50);
  using Crash = CrashingFileSystem::Crash;
  int recoveries = 0;
  for (int64_t at = 0; at <= operations; ++at) {
    CrashingFileSystem fs(at);
    const auto acknowledged = Run(&fs);
    for (Crash crash : {Crash::kDurableOnly, Crash::kAllButTornLast, Crash::kTornLastZeros,
                        Crash::kDataNotNames, Crash::kRemovalsOnly}) {
      const std::string where = absl::StrCat("crash after operation ", at, " of ", operations,
                                             ", kind ", static_cast<int>(crash));
      CrashingFileSystem after(fs.AfterCrash(crash));
      auto store = ReplayStore::Open(Options(&after));
      ASSERT_TRUE(store.ok()) << where << ": " << store.status();
      ReplayBuffer buffer(ReplayServer::BufferOptions(config_));
      const auto restored = (*store)->Restore(&buffer);
      ASSERT_TRUE(restored.ok()) << where
                                 << ": a crash must never be DATA_LOSS: " << restored.status();
      std::map<std::string, std::pair<uint64_t, std::string>> held;
      buffer.ForEachEpisode([&](uint64_t key, double, const StoredEpisode& stored) {
        hanabi_sad::Episode e;
        stored.Expand(&e);
        held[Identity(e)] = {key, EpisodeDigestHex(e)};
      });
      for (const auto& [identity, ack] : acknowledged) {
        auto it = held.find(identity);
        ASSERT_NE(it, held.end()) << where << ": acknowledged " << identity << " is lost";
        EXPECT_EQ(it->second.first, ack.key) << where << ": " << identity;
        EXPECT_EQ(it->second.second, ack.digest) << where << ": " << identity << " changed";
      }
      for (const auto& [identity, stored] : held) {
        EXPECT_EQ(stored.second, inserted_.at(identity))
            << where << ": " << identity << " restored corrupted";
      }
      // The recovered store takes inserts and checkpoints again.
      auto stored = StoredEpisode::Compact(episodes_[0]);
      auto outcome = buffer.Insert(stored);
      ASSERT_TRUE(outcome.ok());
      EXPECT_TRUE((*store)->Log(outcome->key, 1, *stored).ok()) << where;
      EXPECT_TRUE((*store)->Sync().ok()) << where;
      EXPECT_TRUE((*store)->Checkpoint(buffer).ok()) << where;
      ++recoveries;
      if (HasFatalFailure()) return;
    }
  }
  std::printf("%d recoveries from crashes at %lld write boundaries, 5 kinds each\n", recoveries,
              static_cast<long long>(operations + 1));
}

}  // namespace
}  // namespace hanabi::replay
