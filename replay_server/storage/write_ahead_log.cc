#include "replay_server/storage/write_ahead_log.h"

#include <algorithm>
#include <cstring>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/base/status_macros.h"
#include "common/files/byte_io.h"

namespace hanabi::replay {
namespace {

constexpr size_t kFixedPayload = 16;  // key, priority
// A segment's header: the magic, whose last byte is the format's version.
constexpr char kMagic[8] = {'H', 'S', 'A', 'D', 'W', 'A', 'L', 3};
constexpr size_t kMagicPrefix = 7;  // "HSADWAL", what every version shares
constexpr char kVersion2 = 2;
// A version 3 record's header: magic, length, payload CRC, header CRC. The magic's first byte
// is not zero, so a record that follows a run of zeros starts at the first byte that is not.
constexpr uint32_t kRecordMagic = 0x43455248;  // "HREC" in little-endian
constexpr size_t kRecordHeaderBytes = 16;
// Before version 3: length and payload CRC.
constexpr size_t kLegacyHeaderBytes = 8;
// Bytes read from a file at a time.
constexpr size_t kChunkBytes = size_t{1} << 20;

enum class Format { kLegacy, kV3 };

template <typename T>
T Get(const char* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));
  return value;
}

std::string SegmentHeader(const std::string& fingerprint) {
  std::string header(kMagic, sizeof(kMagic));
  PutValue<uint32_t>(&header, static_cast<uint32_t>(fingerprint.size()));
  header += fingerprint;
  PutValue<uint32_t>(&header, Crc32(fingerprint));
  return header;
}

std::string RecordBytes(uint64_t key, double priority, const std::string& episode) {
  std::string payload;
  payload.reserve(kFixedPayload + episode.size());
  PutValue<uint64_t>(&payload, key);
  PutValue<double>(&payload, priority);
  payload += episode;
  std::string record;
  record.reserve(kRecordHeaderBytes + payload.size());
  PutValue<uint32_t>(&record, kRecordMagic);
  PutValue<uint32_t>(&record, static_cast<uint32_t>(payload.size()));
  PutValue<uint32_t>(&record, Crc32(payload));
  PutValue<uint32_t>(&record, Crc32(record));
  record += payload;
  return record;
}

// A file read front to back through a buffer of at most kChunkBytes, whatever its size.
class ByteStream {
 public:
  ByteStream(std::unique_ptr<ReadableFile> file, std::string path)
      : file_(std::move(file)), path_(std::move(path)), size_(file_->size()) {}

  uint64_t position() const { return position_; }
  uint64_t remaining() const { return size_ - position_; }
  uint64_t size() const { return size_; }
  const std::string& path() const { return path_; }

  // The next `n` bytes (n <= remaining()) into `out`.
  absl::Status Read(size_t n, std::string* out) {
    out->resize(n);
    size_t got = 0;
    while (got < n) {
      RETURN_IF_ERROR(Fill());
      const size_t piece = std::min(n - got, buffer_.size() - at_);
      std::memcpy(out->data() + got, buffer_.data() + at_, piece);
      at_ += piece;
      got += piece;
    }
    position_ += n;
    return absl::OkStatus();
  }
  // Skips `n` bytes (n <= remaining()).
  absl::Status Skip(uint64_t n) {
    while (n > 0) {
      RETURN_IF_ERROR(Fill());
      const size_t piece = std::min<uint64_t>(n, buffer_.size() - at_);
      at_ += piece;
      position_ += piece;
      n -= piece;
    }
    return absl::OkStatus();
  }
  // Skips zeros: true when a byte that is not zero is next, false at the end.
  absl::StatusOr<bool> SkipZeros() {
    while (remaining() > 0) {
      RETURN_IF_ERROR(Fill());
      while (at_ < buffer_.size() && buffer_[at_] == '\0') {
        ++at_;
        ++position_;
      }
      if (at_ < buffer_.size()) return true;
    }
    return false;
  }
  // Up to kChunkBytes of what is next, consumed.
  absl::StatusOr<absl::string_view> Chunk() {
    RETURN_IF_ERROR(Fill());
    const absl::string_view piece(buffer_.data() + at_, buffer_.size() - at_);
    position_ += piece.size();
    at_ = buffer_.size();
    return piece;
  }

 private:
  // Makes the buffer hold at least one unread byte (remaining() > 0).
  absl::Status Fill() {
    if (at_ < buffer_.size()) return absl::OkStatus();
    buffer_.resize(std::min<uint64_t>(kChunkBytes, size_ - read_));
    ASSIGN_OR_RETURN(const size_t got, file_->Read(buffer_.data(), buffer_.size()));
    if (got == 0 || got < buffer_.size()) {
      // Shorter than when it was opened: another process cut it.
      return absl::DataLossError(
          absl::StrCat("write-ahead log ", path_, " shrank while it was read"));
    }
    read_ += got;
    at_ = 0;
    return absl::OkStatus();
  }

  std::unique_ptr<ReadableFile> file_;
  std::string path_;
  uint64_t size_;
  uint64_t position_ = 0;  // of the next byte given out
  uint64_t read_ = 0;      // bytes read from the file
  std::string buffer_;
  size_t at_ = 0;
};

absl::StatusOr<ByteStream> OpenStream(FileSystem* fs, const std::string& path) {
  auto file = fs->OpenForRead(path);
  if (!file.ok()) {
    return absl::DataLossError(
        absl::StrCat("cannot read write-ahead log ", path, ": ", file.status().message()));
  }
  return ByteStream(*std::move(file), path);
}

// What a segment's header said: its records' format, or that the header itself is cut short
// (a crash right after the segment was created, before its header reached the disk). A
// segment of the version before headers has none: its records start at byte 0.
struct SegmentStart {
  Format format = Format::kV3;
  bool torn = false;
  bool headerless = false;
  // It starts with zeros: its header never reached the disk although later appends did (they
  // reach it in any order until an fsync). A segment of the version before headers starts
  // with a record's length, which is never zero.
  bool header_lost = false;
};

// Reads and checks a segment's header. FAILED_PRECONDITION for another store's fingerprint.
absl::StatusOr<SegmentStart> ReadSegmentHeader(ByteStream& in, const std::string& fingerprint) {
  const std::string& path = in.path();
  SegmentStart start;
  std::string magic;
  RETURN_IF_ERROR(in.Read(std::min<uint64_t>(in.remaining(), kMagicPrefix), &magic));
  if (std::all_of(magic.begin(), magic.end(), [](char c) { return c == '\0'; })) {
    start.header_lost = true;
    return start;
  }
  if (std::memcmp(magic.data(), kMagic, magic.size()) != 0) {
    // No magic: a segment of the version before headers (its first bytes are a record's
    // length, which can never spell the magic: that would be a record of a gigabyte).
    start.format = Format::kLegacy;
    start.headerless = true;
    return start;
  }
  start.torn = true;  // until the header is read whole
  if (in.remaining() < 1 + 4) return start;
  std::string version, length_bytes;
  RETURN_IF_ERROR(in.Read(1, &version));
  if (version[0] != kMagic[sizeof(kMagic) - 1] && version[0] != kVersion2) {
    return absl::DataLossError(absl::StrCat("write-ahead log ", path, " is of an unknown version ",
                                            static_cast<int>(version[0])));
  }
  start.format = version[0] == kVersion2 ? Format::kLegacy : Format::kV3;
  RETURN_IF_ERROR(in.Read(4, &length_bytes));
  const uint32_t length = Get<uint32_t>(length_bytes.data());
  if (length > (1u << 20)) {
    return absl::DataLossError(absl::StrCat("write-ahead log ", path, " has a damaged header"));
  }
  if (in.remaining() < static_cast<uint64_t>(length) + 4) return start;
  std::string stored, crc;
  RETURN_IF_ERROR(in.Read(length, &stored));
  RETURN_IF_ERROR(in.Read(4, &crc));
  if (!ChecksumMatches(Get<uint32_t>(crc.data()), Crc32(stored))) {
    // With nothing after it, the header was the last write, torn by a crash.
    if (in.remaining() == 0) return start;
    return absl::DataLossError(
        absl::StrCat("write-ahead log ", path, " has a damaged header (checksum mismatch)"));
  }
  if (stored != fingerprint) {
    return absl::FailedPreconditionError(
        absl::StrCat("write-ahead log ", path, " was written for another game or method (", stored,
                     "); this server runs ", fingerprint,
                     ": move the replay's files away or give another replay.checkpoint_path"));
  }
  start.torn = false;
  return start;
}

// One record read from a stream, or what is wrong with it.
struct RecordRead {
  std::string damage;  // empty: `payload` is a whole record's
  // The damage is what a crash during the last write leaves (the end of the file came first),
  // when it is the newest segment's.
  bool at_end = false;
  // The header was whole and the payload failed its checksum: what a write cut short leaves
  // when only zeros follow (its part that never arrived).
  bool payload_damaged = false;
  std::string payload;
};

// Reads the record at `in`'s position into `out` (an error only when the file cannot be read).
absl::Status ReadRecord(ByteStream& in, Format format, RecordRead* out) {
  RecordRead& r = *out;
  r = RecordRead();
  const size_t header_bytes = format == Format::kV3 ? kRecordHeaderBytes : kLegacyHeaderBytes;
  if (in.remaining() < header_bytes) {
    r.damage = "a record header cut short";
    r.at_end = true;
    return absl::OkStatus();
  }
  std::string header;
  RETURN_IF_ERROR(in.Read(header_bytes, &header));
  const char* h = header.data();
  uint32_t length, crc;
  if (format == Format::kV3) {
    if (Get<uint32_t>(h) != kRecordMagic ||
        !ChecksumMatches(Get<uint32_t>(h + 12), Crc32(absl::string_view(h, 12)))) {
      r.damage = "a damaged record header";
      return absl::OkStatus();
    }
    length = Get<uint32_t>(h + 4);
    crc = Get<uint32_t>(h + 8);
  } else {
    length = Get<uint32_t>(h);
    crc = Get<uint32_t>(h + 4);
  }
  if (length < kFixedPayload || length > WriteAheadLog::kMaxRecordBytes) {
    r.damage = absl::StrCat("an impossible record length ", length);
    return absl::OkStatus();
  }
  if (in.remaining() < length) {
    r.damage = "a record cut short";
    r.at_end = true;
    return absl::OkStatus();
  }
  RETURN_IF_ERROR(in.Read(length, &r.payload));
  if (!ChecksumMatches(crc, Crc32(r.payload))) {
    r.damage = "a record failing its checksum";
    r.at_end = in.remaining() == 0;  // only the last record may be torn
    r.payload_damaged = true;
    r.payload.clear();
  }
  return absl::OkStatus();
}

// Whether what follows a damaged record of the newest segment, up to the end of the file, is
// what a crash leaves: zeros (a write whose data never arrived), whole records written after
// such a gap (appends since the last fsync reach the disk in any order), and at the very end
// one record cut short or torn (followed by nothing, or by zeros: the rest of its batch).
// `in` starts at the damaged record.
absl::StatusOr<bool> TailIsCrashDebris(ByteStream& in, Format format) {
  while (true) {
    ASSIGN_OR_RETURN(const bool more, in.SkipZeros());
    if (!more) return true;
    RecordRead r;
    RETURN_IF_ERROR(ReadRecord(in, format, &r));
    if (r.damage.empty()) continue;
    if (r.at_end) return true;
    // A record whose write was cut short in the middle of a batch reads its lost part as
    // zeros, and so does the rest of the batch after it.
    if (r.payload_damaged) {
      ASSIGN_OR_RETURN(const bool more, in.SkipZeros());
      return !more;
    }
    return false;
  }
}

std::string TornPath(const std::string& segment, uint64_t at) {
  return absl::StrCat(segment, ".torn-", at);
}

// Moves [at, end) of `segment` aside to TornPath (durably), then cuts the segment at `at` and
// fsyncs the cut: bytes dropped at a restart stay for an operator to look at, and a cut that
// did not reach the disk cannot bring them back into the log.
absl::Status MoveTailAside(FileSystem* fs, const std::string& segment, uint64_t at,
                           std::string* moved_to) {
  *moved_to = TornPath(segment, at);
  ASSIGN_OR_RETURN(ByteStream in, OpenStream(fs, segment));
  RETURN_IF_ERROR(in.Skip(at));
  ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> out,
                   fs->OpenForAppend(*moved_to, /*truncate=*/true));
  while (in.remaining() > 0) {
    ASSIGN_OR_RETURN(const absl::string_view piece, in.Chunk());
    RETURN_IF_ERROR(out->Append(piece));
  }
  RETURN_IF_ERROR(out->Sync());
  RETURN_IF_ERROR(fs->SyncDir(DirOf(*moved_to)));
  RETURN_IF_ERROR(fs->Truncate(segment, at));
  return fs->SyncFile(segment);
}

// The record whose whole payload `payload` is (its checksum passed).
absl::StatusOr<WriteAheadLog::Record> ParseRecord(const std::string& path, const std::string& payload,
                                                  uint64_t at) {
  WriteAheadLog::Record record;
  record.key = Get<uint64_t>(payload.data());
  record.priority = Get<double>(payload.data() + 8);
  auto episode = StoredEpisode::Parse(payload.substr(kFixedPayload));
  if (!episode.ok()) {
    return absl::DataLossError(
        absl::StrCat("write-ahead log ", path, ": the record at byte ", at,
                     " passes its checksum but does not parse: ", episode.status().message()));
  }
  record.episode = *std::move(episode);
  return record;
}

// The records of one segment from where `in` is, each given to `each`. Damage is an error,
// except a torn tail of the newest segment: what a crash left (TailIsCrashDebris), counted in
// `stats` and (kRepair) moved aside so that appends start clean.
absl::Status ReadRecords(FileSystem* fs, ByteStream& in, Format format, bool newest,
                         WriteAheadLog::ReadMode mode,
                         const std::function<absl::Status(WriteAheadLog::Record)>& each,
                         WriteAheadLog::ReadStats* stats) {
  const std::string& path = in.path();
  while (in.remaining() > 0) {
    const uint64_t at = in.position();
    RecordRead r;
    RETURN_IF_ERROR(ReadRecord(in, format, &r));
    if (r.damage.empty()) {
      ASSIGN_OR_RETURN(WriteAheadLog::Record record, ParseRecord(path, r.payload, at));
      RETURN_IF_ERROR(each(std::move(record)));
      ++stats->records;
      continue;
    }
    if (!newest) {
      return absl::DataLossError(absl::StrCat("write-ahead log ", path, " has ", r.damage,
                                              " at byte ", at, " (not the newest segment)"));
    }
    // Read the tail again from the damage on: is it all what a crash leaves?
    ASSIGN_OR_RETURN(ByteStream tail, OpenStream(fs, path));
    RETURN_IF_ERROR(tail.Skip(at));
    ASSIGN_OR_RETURN(const bool debris, TailIsCrashDebris(tail, format));
    if (!debris) {
      return absl::DataLossError(absl::StrCat("write-ahead log ", path, " has ", r.damage,
                                              " at byte ", at,
                                              " with more after it (not a torn last write)"));
    }
    stats->torn_bytes = static_cast<int64_t>(in.size() - at);
    if (mode == WriteAheadLog::ReadMode::kRepair) {
      RETURN_IF_ERROR(MoveTailAside(fs, path, at, &stats->torn_moved_to));
    }
    return absl::OkStatus();
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<std::pair<int64_t, std::string>>> WriteAheadLog::Segments(
    const std::string& prefix, FileSystem* fs) {
  std::vector<std::pair<int64_t, std::string>> out;
  const std::string dir = DirOf(prefix);
  const std::string stem = BaseName(prefix) + ".";
  ASSIGN_OR_RETURN(const std::vector<std::string> names, fs->List(dir));
  for (const std::string& name : names) {
    int64_t n = 0;
    if (name.rfind(stem, 0) == 0 && absl::SimpleAtoi(name.substr(stem.size()), &n) && n > 0) {
      out.emplace_back(n, dir.empty() ? name : absl::StrCat(dir, "/", name));
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

absl::StatusOr<WriteAheadLog::ReadStats> WriteAheadLog::ReadAll(
    const std::string& prefix, const std::string& fingerprint,
    const std::function<absl::Status(Record)>& each, ReadMode mode, FileSystem* fs) {
  ReadStats stats;
  ASSIGN_OR_RETURN(const auto segments, Segments(prefix, fs));
  for (size_t s = 0; s < segments.size(); ++s) {
    const std::string& path = segments[s].second;
    const bool newest = s + 1 == segments.size();
    ASSIGN_OR_RETURN(ByteStream in, OpenStream(fs, path));
    ++stats.segments;
    if (in.size() == 0) continue;  // created, nothing written yet: it holds nothing
    ASSIGN_OR_RETURN(const SegmentStart start, ReadSegmentHeader(in, fingerprint));
    if (start.headerless) {
      ASSIGN_OR_RETURN(in, OpenStream(fs, path));  // its records from byte 0
    }
    if (start.header_lost) {
      // Nothing in it was ever fsynced (an fsync would have made the header durable too), so
      // none of it was acknowledged: what follows must be what a crash leaves.
      ASSIGN_OR_RETURN(ByteStream whole, OpenStream(fs, path));
      ASSIGN_OR_RETURN(const bool debris, TailIsCrashDebris(whole, Format::kV3));
      if (!newest || !debris) {
        return absl::DataLossError(absl::StrCat(
            "write-ahead log ", path, " starts with zeros where its header should be",
            newest ? ", and more than a crash leaves follows" : " (not the newest segment)"));
      }
      stats.torn_bytes = static_cast<int64_t>(in.size());
      if (mode == ReadMode::kRepair) {
        RETURN_IF_ERROR(MoveTailAside(fs, path, 0, &stats.torn_moved_to));
      }
      continue;
    }
    if (start.torn) {
      // A part of a header is only possible at the newest segment, and nothing of it is kept.
      if (!newest) {
        return absl::DataLossError(
            absl::StrCat("write-ahead log ", path, " has a header cut short (not the newest)"));
      }
      stats.torn_bytes = static_cast<int64_t>(in.size());
      if (mode == ReadMode::kRepair) {
        RETURN_IF_ERROR(MoveTailAside(fs, path, 0, &stats.torn_moved_to));
      }
      continue;
    }
    RETURN_IF_ERROR(ReadRecords(fs, in, start.format, newest, mode, each, &stats));
  }
  return stats;
}

absl::StatusOr<std::unique_ptr<WriteAheadLog>> WriteAheadLog::Open(const std::string& prefix,
                                                                   const std::string& fingerprint,
                                                                   const Options& options,
                                                                   FileSystem* fs) {
  ASSIGN_OR_RETURN(const auto segments, Segments(prefix, fs));
  std::unique_ptr<WriteAheadLog> log(new WriteAheadLog(prefix, fingerprint, options, fs));
  absl::MutexLock lock(&log->mu_);
  for (const auto& [n, path] : segments) {
    auto file = fs->OpenForRead(path);
    log->segment_bytes_[n] = file.ok() ? (*file)->size() : 0;
  }
  RETURN_IF_ERROR(log->OpenSegmentLocked(segments.empty() ? 1 : segments.back().first + 1));
  return log;
}

WriteAheadLog::~WriteAheadLog() {
  absl::MutexLock lock(&mu_);
  AwaitNoLeaderLocked();
  if (file_ == nullptr || !broken_.ok()) return;
  FlushLocked();
  if (synced_ < written_) (void)file_->Sync();
}

std::string WriteAheadLog::PathLocked() const { return absl::StrCat(prefix_, ".", segment_); }

void WriteAheadLog::AwaitNoLeaderLocked() {
  mu_.Await(absl::Condition(+[](bool* running) { return !*running; }, &leading_));
}

bool WriteAheadLog::WriteBatchDone(const absl::Status& written, uint64_t start, uint64_t through,
                                   size_t bytes) {
  if (written.ok()) {
    written_ = through;
    file_bytes_ = start + bytes;
    segment_bytes_[segment_] = file_bytes_ + pending_.size();
    return true;
  }
  // A failed write (a full disk) may have written part of the batch. Cut it away so that later
  // records follow whole ones: a torn record before them would be corruption. Its records were
  // never acknowledged, and their Syncs report the failure; the log takes later appends once
  // there is room. If even the cut fails, the part stays the newest segment's tail, where a
  // restart drops it, and the log is broken.
  if (!file_->Truncate(start).ok()) {
    broken_ = absl::InternalError(
        absl::StrCat("the write-ahead log ", PathLocked(),
                     " ends in a record cut short by a failed write (", written.message(),
                     ") that could not be cut away"));
  }
  failed_.push_back({written_, through, written});
  if (failed_.size() > 1024) failed_.erase(failed_.begin());
  written_ = through;  // skipped: the next batch follows the last whole record
  return false;
}

void WriteAheadLog::FlushLocked() {
  if (pending_.empty()) return;
  const std::string batch = std::move(pending_);
  pending_.clear();
  WriteBatchDone(file_->Append(batch), file_bytes_, appended_, batch.size());
}

absl::Status WriteAheadLog::OpenSegmentLocked(int64_t segment) {
  const std::string path = absl::StrCat(prefix_, ".", segment);
  // What the old segment holds must be on disk before the new one takes appends.
  if (file_ != nullptr) {
    AwaitNoLeaderLocked();
    FlushLocked();
    if (synced_ < written_) {
      if (absl::Status s = file_->Sync(); !s.ok()) {
        broken_ = s;
        return s;
      }
      synced_ = written_;
      last_sync_ = absl::Now();
    }
  }
  ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> file,
                   fs_->OpenForAppend(path, /*truncate=*/true));
  file_ = std::move(file);
  segment_ = segment;
  records_in_segment_ = 0;
  header_written_ = false;
  file_bytes_ = 0;
  segment_bytes_[segment] = 0;
  // The header now, if there is room (a full disk: the first flush tries again; an empty
  // segment holds nothing, and the server goes on serving what it holds). It is made durable
  // by the first record's fsync.
  (void)WriteHeaderLocked();
  // The new file's directory entry must survive a crash too.
  return fs_->SyncDir(DirOf(path));
}

absl::Status WriteAheadLog::WriteHeaderLocked() {
  if (header_written_) return absl::OkStatus();
  if (absl::Status s = file_->Append(SegmentHeader(fingerprint_)); !s.ok()) {
    if (!file_->Truncate(0).ok()) {
      broken_ = absl::InternalError(
          absl::StrCat("the write-ahead log ", PathLocked(),
                       " holds a header cut short by a failed write that could not be cut away"));
    }
    return s;
  }
  header_written_ = true;
  file_bytes_ = file_->size();
  segment_bytes_[segment_] = file_bytes_;
  return absl::OkStatus();
}

absl::Status WriteAheadLog::CheckUsableLocked() const {
  if (!broken_.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the write-ahead log is broken (", broken_.message(),
                     "); restart the server: it reads back what is on disk"));
  }
  return absl::OkStatus();
}

absl::Status WriteAheadLog::broken() const {
  absl::MutexLock lock(&mu_);
  return broken_;
}

absl::StatusOr<uint64_t> WriteAheadLog::Append(uint64_t key, double priority,
                                               const StoredEpisode& episode) {
  const std::string bytes = episode.Serialize();
  if (kFixedPayload + bytes.size() > kMaxRecordBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("an episode of ", bytes.size(), " bytes is over the write-ahead log's ",
                     kMaxRecordBytes, "-byte record bound; it is not logged"));
  }
  std::string record = RecordBytes(key, priority, bytes);
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(CheckUsableLocked());
  // A full segment is closed first (at least one record a segment, whatever its size).
  if (records_in_segment_ > 0 && static_cast<int64_t>(file_bytes_ + pending_.size() +
                                                      record.size()) > options_.segment_bytes) {
    RETURN_IF_ERROR(OpenSegmentLocked(segment_ + 1));
  }
  if (!header_written_) {
    AwaitNoLeaderLocked();  // the header goes before any record of the segment
    RETURN_IF_ERROR(WriteHeaderLocked());
  }
  // Written by the next Sync's leader, with every record appended meanwhile: one write(2) and
  // one fdatasync for all of them.
  pending_ += record;
  ++records_in_segment_;
  appended_ += record.size();
  segment_bytes_[segment_] = file_bytes_ + pending_.size();
  return appended_;
}

absl::Status WriteAheadLog::Sync() {
  uint64_t all;
  {
    absl::MutexLock lock(&mu_);
    all = appended_;
  }
  return Sync(all);
}

absl::Status WriteAheadLog::FailureOfLocked(uint64_t ticket) const {
  for (const Failed& f : failed_) {
    if (ticket > f.after && ticket <= f.through) return f.status;
  }
  return absl::OkStatus();
}

absl::Status WriteAheadLog::Sync(uint64_t ticket) {
  mu_.Lock();
  absl::Status result;
  while (true) {
    if (result = CheckUsableLocked(); !result.ok()) break;
    if (result = FailureOfLocked(ticket); !result.ok()) break;
    if (synced_ >= ticket) break;
    // With an interval the fsync may wait (the server's background thread flushes), but the
    // record must be written, in the kernel: a process crash loses nothing acknowledged.
    const bool within_interval = absl::Now() - last_sync_ < options_.sync_interval;
    if (within_interval && written_ >= ticket) break;
    if (leading_) {
      // The leader's batch may cover this ticket; if not, the next one will.
      auto done = [this, ticket]() ABSL_SHARED_LOCKS_REQUIRED(mu_) {
        return !leading_ || synced_ >= ticket || !broken_.ok();
      };
      mu_.Await(absl::Condition(&done));
      continue;
    }
    // Lead: one write of every record appended so far and one fdatasync, outside the lock.
    // Appends go on meanwhile into the next batch; a rotation waits for this leader.
    leading_ = true;
    const std::string batch = std::move(pending_);
    pending_.clear();
    const uint64_t start = file_bytes_;
    const uint64_t through = appended_;
    const std::shared_ptr<WritableFile> file = file_;
    mu_.Unlock();
    const absl::Status written = batch.empty() ? absl::OkStatus() : file->Append(batch);
    const absl::Status synced =
        written.ok() && !within_interval ? file->Sync() : absl::OkStatus();
    mu_.Lock();
    leading_ = false;
    if (!WriteBatchDone(written, start, through, batch.size())) continue;  // reports it
    if (!synced.ok()) {
      broken_ = synced;
      result = synced;
      break;
    }
    if (!within_interval) {
      synced_ = std::max(synced_, through);
      last_sync_ = absl::Now();
    }
  }
  mu_.Unlock();
  return result;
}

absl::StatusOr<int64_t> WriteAheadLog::Rotate() {
  absl::MutexLock lock(&mu_);
  RETURN_IF_ERROR(CheckUsableLocked());
  AwaitNoLeaderLocked();
  if (records_in_segment_ > 0) RETURN_IF_ERROR(OpenSegmentLocked(segment_ + 1));
  return segment_;
}

absl::Status WriteAheadLog::DeleteBefore(int64_t segment) {
  ASSIGN_OR_RETURN(const auto segments, Segments(prefix_, fs_));
  bool removed = false;
  for (const auto& [n, path] : segments) {
    if (n >= segment) break;
    RETURN_IF_ERROR(fs_->Remove(path));
    removed = true;
    absl::MutexLock lock(&mu_);
    segment_bytes_.erase(n);
  }
  // Removals are durable only once the directory is: until then a crash may bring them back.
  if (removed) RETURN_IF_ERROR(fs_->SyncDir(DirOf(prefix_)));
  return absl::OkStatus();
}

WriteAheadLog::Size WriteAheadLog::size() const {
  absl::MutexLock lock(&mu_);
  Size size;
  for (const auto& [n, bytes] : segment_bytes_) {
    size.bytes += static_cast<int64_t>(bytes);
    ++size.segments;
  }
  return size;
}

}  // namespace hanabi::replay
