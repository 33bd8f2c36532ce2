// The replay's durable store: the checkpoint file at replay.checkpoint_path, the write-ahead
// log beside it (PATH.wal.N, write_ahead_log.h) and PATH.lock, which keeps a second server off
// them. What it restores is validated as an insert is (the episode validator, against the run's
// game): a store of another game or method, or a damaged one, is refused with a clear error and
// never reaches the buffer, and so never the learner.
//
// The order of a checkpoint, which a crash at any point leaves recoverable: a new log segment
// (the older ones hold only what the buffer holds), the checkpoint written to PATH.tmp, fsynced,
// renamed over PATH and the directory fsynced; only then are the older segments deleted.
//
// Thread-safe: Log and Sync from the insert streams, Checkpoint from the server's background
// thread and its shutdown.
#ifndef HANABI_SAD_REPLAY_SERVER_REPLAY_STORE_H_
#define HANABI_SAD_REPLAY_SERVER_REPLAY_STORE_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "common/wire/run_config.h"
#include "common/files/file_system.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/write_ahead_log.h"

namespace hanabi::replay {

struct ReplayStoreOptions {
  std::string path;         // the checkpoint's; the log and the lock are beside it
  std::string fingerprint;  // what the store's files were written for (ReplayServer::Fingerprint)
  GameShape shape;          // what restored episodes are validated against
  // replay.wal_sync_interval_ms: 0 fsyncs before every acknowledgement, N > 0 at most every N
  // ms, -1 keeps no log.
  int wal_sync_interval_ms = 0;
  // replay.log_segment_bytes: a log segment is closed once it holds this much.
  int64_t log_segment_bytes = int64_t{64} << 20;
  // An audit (replay_server --list_episodes): the lock taken shared, nothing repaired,
  // written or deleted, no log opened.
  bool read_only = false;
  // Take PATH.lock (the crash test's in-memory files do without).
  bool lock = true;
  FileSystem* fs = FileSystem::Posix();
};

class ReplayStore {
 public:
  // Takes the lock: FAILED_PRECONDITION naming the holder's pid when another process holds it
  // (a server; for an audit, a server holding it exclusively). INTERNAL when the lock file
  // cannot be made.
  static absl::StatusOr<std::unique_ptr<ReplayStore>> Open(const ReplayStoreOptions& options);
  ~ReplayStore();  // releases the lock
  ReplayStore(const ReplayStore&) = delete;
  ReplayStore& operator=(const ReplayStore&) = delete;

  struct Restored {
    int64_t from_checkpoint = 0;  // episodes
    int64_t from_log = 0;         // episodes the log added over the checkpoint
    WriteAheadLog::ReadStats log;
  };
  // Loads the checkpoint, then the log over it (a record at a time), into an empty `buffer`;
  // unless read-only, then moves a torn tail aside, opens a new log segment and folds the old
  // ones into a checkpoint (not fatal when that fails: the log keeps every segment until a
  // later checkpoint succeeds).
  // Errors as ReplayBuffer::RestoreCheckpoint and WriteAheadLog::ReadAll, and
  // FAILED_PRECONDITION for an episode the run's game refuses. Call once, first.
  absl::StatusOr<Restored> Restore(ReplayBuffer* buffer);

  // Appends a stored episode to the log (nothing without one) and returns its ticket for
  // Sync (0 without a log). Errors as WriteAheadLog::Append.
  absl::StatusOr<uint64_t> Log(uint64_t key, double priority, const StoredEpisode& episode);
  // Makes what was logged up to `ticket` durable per the sync interval (a group commit: one
  // fsync for every stream waiting); call before acknowledging. Without `ticket`: all of it.
  absl::Status Sync(uint64_t ticket);
  absl::Status Sync();
  // Writes `buffer` as the checkpoint and trims the log. FAILED_PRECONDITION when read-only.
  // A failure is counted in stats() (the log keeps everything until one succeeds).
  absl::Status Checkpoint(const ReplayBuffer& buffer);
  // OK, or why the store takes nothing more (its log broke): the server must stop, and a
  // restart reads back what is on disk.
  absl::Status broken() const;
  bool logging() const { return log_ != nullptr; }

  // The store's figures for the replay's stats: the log on disk, the checkpoints that failed,
  // and why the store takes nothing more (ReplayStats' log_bytes .. store_error).
  void AddStats(hanabi_sad::ReplayStats* stats) const;

 private:
  explicit ReplayStore(const ReplayStoreOptions& options) : options_(options) {}
  absl::Status TakeLock();
  // The episode validation of a restore.
  absl::Status CheckRestored(const StoredEpisode& stored) const;
  absl::Status CheckpointLocked(const ReplayBuffer& buffer)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(checkpoint_mu_);

  const ReplayStoreOptions options_;
  int lock_fd_ = -1;
  std::unique_ptr<WriteAheadLog> log_;
  absl::Mutex checkpoint_mu_;  // one checkpoint at a time
  mutable absl::Mutex stats_mu_;
  int64_t checkpoints_failed_ ABSL_GUARDED_BY(stats_mu_) = 0;
  int64_t failures_in_a_row_ ABSL_GUARDED_BY(stats_mu_) = 0;
  std::string last_checkpoint_error_ ABSL_GUARDED_BY(stats_mu_);
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_REPLAY_STORE_H_
