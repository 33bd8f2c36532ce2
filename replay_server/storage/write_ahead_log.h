// The replay server's write-ahead log: every inserted episode is appended (with its key and
// priority) before the server acknowledges it, so what an actor saw acknowledged survives a
// SIGKILL of the server, and with fsync a machine crash. The log is a series of segment files
// PREFIX.1, PREFIX.2, ...; a segment is closed and a new one started once it holds
// Options::segment_bytes, and at every checkpoint (Rotate) before the checkpoint snapshots the
// buffer; once the checkpoint is durable the segments before it are deleted (DeleteBefore). At
// start the remaining segments are read back over the checkpoint (ReadAll), one record at a
// time: a restart holds one record of the log in memory, whatever the log's size.
//
// A segment starts with a header: the magic "HSADWAL" and a version byte (3), the u32 length
// of the store's fingerprint (the game and the unit stored, ReplayServer::Fingerprint), the
// fingerprint, and the CRC-32 of the fingerprint; a log of another game or method is refused
// (FAILED_PRECONDITION), never read into the buffer. Then records, each
//   u32 magic "HREC", u32 length of the payload, u32 CRC-32 of the payload,
//   u32 CRC-32 of the three fields before it (the header's own checksum),
//   the payload: u64 key, f64 priority, the StoredEpisode's bytes (at most kMaxRecordBytes).
// The header's checksum is what keeps a damaged length from passing for a write a crash cut
// short: without it a length pointing past the end of the file read as a torn tail, and the
// acknowledged records after it were cut away. Segments of earlier versions are read as they
// were written: version 2 (the header, then records of u32 length, u32 CRC and the payload)
// and the version before headers (records only).
//
// What a crash can leave is only at the end of the newest segment, never acknowledged (every
// record before it was fsynced, and an fsync covers every append before it): a record or a
// header cut short by the end of the file, a last record failing its checksum that ends where
// the file ends, zeros where the file grew and its data never arrived, and after such a gap
// whole records written later (appends since the last fsync may reach the disk in any order).
// That tail is dropped and reported, and (unless read-only) moved aside to
// SEGMENT.torn-OFFSET for an operator, the segment cut to the last good record and the cut
// fsynced. Any other damage, and damage anywhere else, is DATA_LOSS: a bad record followed by
// valid ones may hide acknowledged episodes. (A flipped bit in the payload of a newest
// segment's very last record is indistinguishable from a torn last write; its bytes are kept
// aside, not destroyed.)
//
// Appends and fsyncs are a group commit (RocksDB's): Append queues the record in memory and
// returns a ticket; Sync(ticket) returns once the record is durable. The first Sync to come
// leads: it writes every record queued so far with one write(2) and makes them durable with
// one fdatasync, without the log's lock (appends go on into the next batch); the Syncs that
// came meanwhile wait for it, and are covered by it or by the next. So concurrent insert
// streams share each write and each fsync instead of queueing one each behind the lock, and no
// insert path makes a system call of the log's.
//
// A failed fsync marks the log broken: nothing appended since the last good fsync can be
// trusted to be on disk, and a later fsync that succeeds would not say otherwise (the kernel
// may have dropped the pages), so every later Append, Sync and Rotate fails and nothing more is
// acknowledged; a restart reads back what is durable. A failed append whose partial record
// cannot be cut away breaks the log too.
//
// Thread-safe.
#ifndef HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_
#define HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "common/files/file_system.h"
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
    int64_t torn_bytes = 0;      // dropped from the newest segment's end
    std::string torn_moved_to;   // where they went (kRepair); empty when none or read-only
  };
  enum class ReadMode { kRepair, kReadOnly };

  // Calls `each` for every record of the segments of `prefix` on `fs`, oldest first. A torn
  // tail of the newest segment is dropped (kRepair also moves it aside and cuts the segment).
  // FAILED_PRECONDITION for a segment of another `fingerprint`; DATA_LOSS naming the file and
  // offset for other damage; INTERNAL when the directory cannot be listed or a file read; what
  // `each` returns stops the read when not OK.
  static absl::StatusOr<ReadStats> ReadAll(const std::string& prefix,
                                           const std::string& fingerprint,
                                           const std::function<absl::Status(Record)>& each,
                                           ReadMode mode = ReadMode::kRepair,
                                           FileSystem* fs = FileSystem::Posix());

  struct Options {
    // Zero fsyncs on every Sync(); more fsyncs at most that often (a machine crash may then
    // lose what was acknowledged within it; a process crash loses nothing, the writes are in
    // the kernel).
    absl::Duration sync_interval = absl::ZeroDuration();
    // A segment is closed (fsynced) and the next started once it holds this many bytes.
    int64_t segment_bytes = int64_t{64} << 20;
  };

  // Opens a new segment after the existing ones, its header written (on a full disk: by the
  // first Append) and the directory synced. INTERNAL naming the file when it cannot be
  // created, or the directory when it cannot be listed.
  static absl::StatusOr<std::unique_ptr<WriteAheadLog>> Open(const std::string& prefix,
                                                             const std::string& fingerprint,
                                                             const Options& options,
                                                             FileSystem* fs = FileSystem::Posix());
  ~WriteAheadLog();

  // Queues one record and returns its ticket for Sync. INVALID_ARGUMENT for a record over
  // kMaxRecordBytes (nothing queued); FAILED_PRECONDITION once broken; INTERNAL when a new
  // segment cannot be made.
  absl::StatusOr<uint64_t> Append(uint64_t key, double priority, const StoredEpisode& episode);
  // Returns once the record of `ticket` (and every one before it) is written and, per the sync
  // interval, durable: one write and one fsync serve every caller waiting meanwhile. Call
  // before acknowledging. INTERNAL with errno's text (a full disk) when the write of the
  // record's batch failed: what part of it was written is cut away, and the log takes later
  // records once there is room (if even the cut fails, the log is broken); INTERNAL when the
  // fsync fails, which breaks the log; FAILED_PRECONDITION once broken.
  absl::Status Sync(uint64_t ticket);
  // Sync of everything appended so far.
  absl::Status Sync();
  // OK, or why the log takes nothing more (a failed fsync, a record cut short that could not
  // be cut away): the server must stop, and a restart reads back what is on disk.
  absl::Status broken() const;

  // Starts a new segment unless the current one holds no record yet; returns the current
  // segment's number: every record appended before the call is in an older segment. (So
  // checkpoints that keep failing leave no trail of empty segments.)
  absl::StatusOr<int64_t> Rotate();
  // Deletes the segments older than `segment`, then fsyncs the directory.
  absl::Status DeleteBefore(int64_t segment);

  // The log on disk: bytes and segments (what a restart reads, what the next checkpoint trims).
  struct Size {
    int64_t bytes = 0;
    int64_t segments = 0;
  };
  Size size() const;

  // The segment files of `prefix`, oldest first, with their numbers. INTERNAL when the
  // directory cannot be listed.
  static absl::StatusOr<std::vector<std::pair<int64_t, std::string>>> Segments(
      const std::string& prefix, FileSystem* fs = FileSystem::Posix());

 private:
  WriteAheadLog(std::string prefix, std::string fingerprint, const Options& options,
                FileSystem* fs)
      : prefix_(std::move(prefix)),
        fingerprint_(std::move(fingerprint)),
        options_(options),
        fs_(fs) {}
  // Closes the current segment (its records written and fsynced) and starts `segment`, its
  // header written and the directory synced. Waits for a group commit's leader first.
  absl::Status OpenSegmentLocked(int64_t segment) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Writes the segment's header unless it is there; a part written is cut away.
  absl::Status WriteHeaderLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status CheckUsableLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  std::string PathLocked() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void AwaitNoLeaderLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Writes what is pending now, on this thread (a rotation, the destructor).
  void FlushLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Books a batch of the records after written_ up to `through`, `bytes` of them written at
  // the file's byte `start`: written, or failed and cut away (their Syncs then fail). False
  // when it failed.
  bool WriteBatchDone(const absl::Status& written, uint64_t start, uint64_t through,
                      size_t bytes) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Why the record of `ticket` was not written, if it was not.
  absl::Status FailureOfLocked(uint64_t ticket) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const std::string prefix_;
  const std::string fingerprint_;
  const Options options_;
  FileSystem* const fs_;
  mutable absl::Mutex mu_;
  // Shared with a group commit's leader, which writes and fsyncs it outside the lock.
  std::shared_ptr<WritableFile> file_ ABSL_GUARDED_BY(mu_);
  int64_t segment_ ABSL_GUARDED_BY(mu_) = 0;
  int64_t records_in_segment_ ABSL_GUARDED_BY(mu_) = 0;
  bool header_written_ ABSL_GUARDED_BY(mu_) = false;  // the current segment's
  uint64_t file_bytes_ ABSL_GUARDED_BY(mu_) = 0;       // written to the current segment
  // Records appended and not written yet: the next leader's batch.
  std::string pending_ ABSL_GUARDED_BY(mu_);
  // Tickets: bytes of records appended since Open; how many of them were written (or failed
  // and skipped), and fsynced.
  uint64_t appended_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t written_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t synced_ ABSL_GUARDED_BY(mu_) = 0;
  bool leading_ ABSL_GUARDED_BY(mu_) = false;  // a leader writes and fsyncs outside the lock
  // Batches whose write failed: the tickets (after, through] and why (the latest 1,024).
  struct Failed {
    uint64_t after = 0;
    uint64_t through = 0;
    absl::Status status;
  };
  std::vector<Failed> failed_ ABSL_GUARDED_BY(mu_);
  absl::Status broken_ ABSL_GUARDED_BY(mu_);
  absl::Time last_sync_ ABSL_GUARDED_BY(mu_) = absl::InfinitePast();
  std::map<int64_t, uint64_t> segment_bytes_ ABSL_GUARDED_BY(mu_);  // on disk, by number
};

}  // namespace hanabi::replay

#endif  // HANABI_SAD_REPLAY_SERVER_WRITE_AHEAD_LOG_H_
