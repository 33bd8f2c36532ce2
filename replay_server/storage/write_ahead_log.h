// The replay server's write-ahead log: every inserted episode is appended (with its key and
// priority) before the server acknowledges it, so what an actor saw acknowledged survives a
// SIGKILL of the server, and with fsync a machine crash. The log is a series of segment files
// PREFIX.1, PREFIX.2, ...; a checkpoint starts a new segment (Rotate) before it snapshots the
// buffer, and once the checkpoint is durable the segments before it are deleted (DeleteBefore).
// At start the remaining segments are read back over the checkpoint (ReadAll).
//
// A segment starts with a header: the magic "HSADWAL" and a version byte (2), the u32 length
// of the store's fingerprint (the game and the unit stored, ReplayServer::Fingerprint), the
// fingerprint, and the CRC-32 of the fingerprint; a log of another game or method is refused
// (FAILED_PRECONDITION), never read into the buffer. (A segment without the magic is of the
// version before headers and is read without the check; its records are still validated.)
// Then records: u32 length of the payload, u32 CRC-32 of the payload, the payload (u64 key,
// f64 priority, the StoredEpisode's bytes), at most kMaxRecordBytes, which Append enforces
// too.
//
// What a crash can leave is only at the end of the newest segment, never acknowledged, and is
// dropped, reported and (unless read-only) cut away: a header or record cut short, a last
// record failing its CRC that ends exactly where the file ends, or a zero-filled tail (a
// length field of 0 with nothing but zeros after it). Any other damage, and damage anywhere
// else, is DATA_LOSS: a bad record followed by valid ones may hide acknowledged episodes.
//
// A failed fsync marks the log broken: nothing appended since the last good fsync can be
// trusted to be on disk, and a later fsync that succeeds would not say otherwise (the kernel
// may have dropped the pages), so every later Append, Sync and Rotate fails and nothing more is
// acknowledged; a restart reads back what is durable.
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
#include "replay_server/storage/file_system.h"
#include "replay_server/storage/stored_episode.h"

namespace hanabi::replay {

class WriteAheadLog {
 public:
  // Largest record written and read (a longer length field is corruption).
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
  enum class ReadMode { kRepair, kReadOnly };

  // Calls `each` for every record of the segments of `prefix` on `fs`, oldest first. A torn
  // tail of the newest segment is dropped (kRepair also truncates it away). FAILED_PRECONDITION
  // for a segment of another `fingerprint`; DATA_LOSS naming the file and offset for other
  // damage; what `each` returns stops the read when not OK.
  static absl::StatusOr<ReadStats> ReadAll(const std::string& prefix,
                                           const std::string& fingerprint,
                                           const std::function<absl::Status(Record)>& each,
                                           ReadMode mode = ReadMode::kRepair,
                                           FileSystem* fs = FileSystem::Posix());

  // Opens a new segment after the existing ones, its header written (on a full disk: by the
  // first Append) and the directory synced.
  // `sync_interval`: zero fsyncs on every Sync(); more fsyncs at most that often (a machine
  // crash may then lose what was acknowledged within it; a process crash loses nothing, the
  // writes are in the kernel). INTERNAL naming the file when it cannot be created.
  static absl::StatusOr<std::unique_ptr<WriteAheadLog>> Open(const std::string& prefix,
                                                             const std::string& fingerprint,
                                                             absl::Duration sync_interval,
                                                             FileSystem* fs = FileSystem::Posix());
  ~WriteAheadLog();

  // Appends one record. INVALID_ARGUMENT for a record over kMaxRecordBytes (nothing written);
  // INTERNAL with errno's text (a full disk) when it cannot, and what part of the record was
  // written is truncated away, so the log takes later appends once there is room (if even that
  // fails, every later append and rotate is FAILED_PRECONDITION until a restart drops the
  // cut-short tail); FAILED_PRECONDITION once broken.
  absl::Status Append(uint64_t key, double priority, const StoredEpisode& episode);
  // Makes the appended records durable per the sync interval; call before acknowledging.
  // INTERNAL when the fsync fails, which breaks the log; FAILED_PRECONDITION once broken.
  absl::Status Sync();
  // OK, or why the log is broken (a failed fsync): then it takes nothing more.
  absl::Status broken() const;

  // Starts a new segment; returns its number: every record appended before the call is in an
  // older segment.
  absl::StatusOr<int64_t> Rotate();
  // Deletes the segments older than `segment`.
  absl::Status DeleteBefore(int64_t segment);

  // The segment files of `prefix`, oldest first, with their numbers.
  static std::vector<std::pair<int64_t, std::string>> Segments(
      const std::string& prefix, FileSystem* fs = FileSystem::Posix());

 private:
  WriteAheadLog(std::string prefix, std::string fingerprint, absl::Duration sync_interval,
                FileSystem* fs)
      : prefix_(std::move(prefix)),
        fingerprint_(std::move(fingerprint)),
        sync_interval_(sync_interval),
        fs_(fs) {}
  absl::Status OpenSegmentLocked(int64_t segment) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Writes the segment's header unless it is there; a part written is cut away.
  absl::Status WriteHeaderLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  std::string PathLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::string prefix_;
  const std::string fingerprint_;
  const absl::Duration sync_interval_;
  FileSystem* const fs_;
  mutable absl::Mutex mu_;
  std::unique_ptr<WritableFile> file_ ABSL_GUARDED_BY(mu_);
  int64_t segment_ ABSL_GUARDED_BY(mu_) = 0;
  bool dirty_ ABSL_GUARDED_BY(mu_) = false;           // appended since the last fsync
  bool header_written_ ABSL_GUARDED_BY(mu_) = false;  // the current segment's
  // A failed write left part of a record that could not be truncated away.
  bool cut_short_ ABSL_GUARDED_BY(mu_) = false;
  absl::Status broken_ ABSL_GUARDED_BY(mu_);  // a failed fsync
  absl::Time last_sync_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_
