// A file system in memory that loses its power on purpose: the crash tests of what must survive
// one (the replay's store, the learner's checkpoints) run their code over it, cut the power
// after any number of operations, build the disk a real machine may find after such a cut, and
// recover from it. The way SQLite proves its own.
//
// What it models is file_system.h's contract, taken at its weakest:
//   - every append, truncation, creation, rename and removal is an operation; after the
//     budget's last one every operation fails (UNAVAILABLE, "power cut");
//   - a file's appends and truncations since its last sync are pending: after the crash any
//     subset of them may have reached the disk, in order (an append that did not, with a later
//     one that did, reads as zeros), and the last append that did may be cut short, its rest
//     lost or read as zeros;
//   - a directory's creations, renames and removals since its last sync are pending the same
//     way: any subset of them may have reached the disk.
// AfterCrash builds such a disk: the fixed kinds every test should meet (only what was durable;
// everything with the last append torn, cut or zero-filled) and random subsets from a seed.
//
// Thread-safe: the crash tests run several writers (insert streams, the checkpoint thread) on
// one.
#ifndef HANABI_SAD_TESTS_CRASHING_FILE_SYSTEM_H_
#define HANABI_SAD_TESTS_CRASHING_FILE_SYSTEM_H_

#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/synchronization/mutex.h"
#include "common/files/file_system.h"

namespace hanabi::test_support {

class CrashingFileSystem final : public FileSystem {
 public:
  // What a disk may hold after the power cut.
  struct Disk {
    std::map<std::string, std::string> files;  // path -> content
  };
  enum class Crash {
    kDurableOnly,      // nothing pending reached the disk
    kAllButTornLast,   // everything did, the last append cut short
    kTornLastZeros,    // everything did, the last append's second half zeros
    kRandom,           // a random subset of each file's and the directory's pending operations
  };

  // A file system that fails every operation after `budget` of them (-1: never).
  explicit CrashingFileSystem(int64_t budget = -1);
  // The disk a crash left, to recover on: everything on it is durable.
  explicit CrashingFileSystem(const Disk& disk, int64_t budget = -1);
  ~CrashingFileSystem() override;

  int64_t operations() const;
  bool crashed() const;
  // The disk a machine that lost its power now would find. `rng` draws kRandom's subsets.
  Disk AfterCrash(Crash crash, std::mt19937_64* rng = nullptr) const;
  // What the process sees now (not what a crash keeps).
  Disk Now() const;

  absl::StatusOr<std::unique_ptr<WritableFile>> OpenForAppend(const std::string& path,
                                                              bool truncate) override;
  absl::StatusOr<std::unique_ptr<ReadableFile>> OpenForRead(const std::string& path) override;
  absl::Status Rename(const std::string& from, const std::string& to) override;
  absl::Status Remove(const std::string& path) override;
  absl::Status Truncate(const std::string& path, uint64_t size) override;
  absl::Status SyncFile(const std::string& path) override;
  absl::Status SyncDir(const std::string& dir) override;
  absl::Status CreateDirs(const std::string& dir) override;
  absl::StatusOr<std::vector<std::string>> List(const std::string& dir) override;

 private:
  class File;
  // A change to a file since its last sync.
  struct Pending {
    bool truncate = false;
    uint64_t at = 0;     // an append's offset; a truncation's size
    std::string bytes;   // an append's
  };
  struct Inode {
    std::string data;     // what reads see
    std::string durable;  // what a crash keeps for certain
    std::vector<Pending> pending;
  };
  // A directory change since the directory's last sync.
  struct NameChange {
    enum Kind { kLink, kUnlink, kRename } kind;
    std::string path;  // kRename's new name
    int inode = -1;    // kLink's and kRename's
    std::string from;  // kRename's old name
  };
  // Applies `change` to a directory's names.
  static void ApplyChange(const NameChange& change, std::map<std::string, int>* names);

  absl::Status Operation() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status AppendTo(int inode, absl::string_view data);
  absl::Status SyncInode(int inode);
  absl::Status TruncateInode(int inode, uint64_t size) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Link(const std::string& path, int inode) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Unlink(const std::string& path) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  mutable absl::Mutex mu_;
  std::vector<Inode> inodes_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int> names_ ABSL_GUARDED_BY(mu_);          // as the process sees them
  std::map<std::string, int> durable_names_ ABSL_GUARDED_BY(mu_);  // as the last SyncDir left
  std::vector<NameChange> name_changes_ ABSL_GUARDED_BY(mu_);     // since that SyncDir
  int last_append_inode_ ABSL_GUARDED_BY(mu_) = -1;  // the inode of the latest append
  const int64_t budget_;
  int64_t operations_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_CRASHING_FILE_SYSTEM_H_
