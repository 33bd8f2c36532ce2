// The replay server's write-ahead log: every inserted episode is appended (with its key and
// priority) before the server acknowledges it, so what an actor saw acknowledged survives a
// SIGKILL of the server, and with fsync a machine crash. The log is a series of segment files
// PREFIX.1, PREFIX.2, ...; a checkpoint starts a new segment (Rotate) before it snapshots the
// buffer, and once the checkpoint is durable the segments before it are deleted (DeleteBefore).
// At start the remaining segments are read back over the checkpoint (ReadAll).
//
// A record: u32 length of the payload, u32 CRC-32 of the payload, the payload (u64 key, f64
// priority, the StoredEpisode's bytes). A record cut short or failing its CRC at the end of the
// newest segment is a torn tail (a write the crash interrupted, never acknowledged): it is
// dropped, reported and truncated away. The same anywhere else is DATA_LOSS.
//
// Thread-safe.
#ifndef HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_
#define HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "replay_server/stored_episode.h"

namespace hanabi::replay {

class WriteAheadLog {
 public:
  // Largest record accepted when reading (a longer length field is corruption).
  static constexpr uint32_t kMaxRecordBytes = 64 << 20;

  struct Record {
    uint64_t key = 0;
    double priority = 0;
    std::shared_ptr<const StoredEpisode> episode;
  };
  struct ReadStats {
    int64_t records = 0;
    int64_t segments = 0;
    int64_t torn_bytes = 0;  // dropped from the newest segment's end
  };

  // Calls `each` for every record of the segments of `prefix`, oldest first, and truncates a
  // torn tail of the newest segment. DATA_LOSS naming the file and offset for a damaged record
  // elsewhere; what `each` returns stops the read when not OK.
  static absl::StatusOr<ReadStats> ReadAll(const std::string& prefix,
                                           const std::function<absl::Status(Record)>& each);

  // Opens a new segment after the existing ones. `sync_interval`: zero fsyncs on every Sync();
  // more fsyncs at most that often (a machine crash may then lose what was acknowledged within
  // it; a process crash loses nothing, the writes are in the kernel). INTERNAL naming the file
  // when it cannot be created.
  static absl::StatusOr<std::unique_ptr<WriteAheadLog>> Open(const std::string& prefix,
                                                             absl::Duration sync_interval);
  ~WriteAheadLog();

  // Appends one record (a write(2) of the whole record). INTERNAL with errno's text (a full
  // disk) when it cannot; what part of the record was written is truncated away, so the log
  // takes later appends once there is room (if even that fails, every later append and rotate
  // is FAILED_PRECONDITION until a restart drops the cut-short tail).
  absl::Status Append(uint64_t key, double priority, const StoredEpisode& episode);
  // Makes the appended records durable per the sync interval; call before acknowledging.
  absl::Status Sync();

  // Starts a new segment; returns its number: every record appended before the call is in an
  // older segment.
  absl::StatusOr<int64_t> Rotate();
  // Deletes the segments older than `segment`.
  absl::Status DeleteBefore(int64_t segment);

  // The segment files of `prefix`, oldest first, with their numbers.
  static std::vector<std::pair<int64_t, std::string>> Segments(const std::string& prefix);

 private:
  WriteAheadLog(std::string prefix, absl::Duration sync_interval)
      : prefix_(std::move(prefix)), sync_interval_(sync_interval) {}
  absl::Status OpenSegmentLocked(int64_t segment) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::string prefix_;
  const absl::Duration sync_interval_;
  absl::Mutex mu_;
  int fd_ ABSL_GUARDED_BY(mu_) = -1;
  int64_t segment_ ABSL_GUARDED_BY(mu_) = 0;
  bool dirty_ ABSL_GUARDED_BY(mu_) = false;  // appended since the last fsync
  // A failed write left part of a record that could not be truncated away.
  bool broken_ ABSL_GUARDED_BY(mu_) = false;
  absl::Time last_sync_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_
