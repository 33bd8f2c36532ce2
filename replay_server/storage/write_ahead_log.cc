#include "replay_server/storage/write_ahead_log.h"

#include <algorithm>
#include <cstring>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/base/status_macros.h"
#include "replay_server/storage/byte_io.h"

namespace hanabi::replay {
namespace {

constexpr size_t kHeaderBytes = 8;    // a record's length and CRC
constexpr size_t kFixedPayload = 16;  // key, priority
// A segment's header: the magic, whose last byte is the format's version.
constexpr char kMagic[8] = {'H', 'S', 'A', 'D', 'W', 'A', 'L', 2};
constexpr size_t kMagicPrefix = 7;  // "HSADWAL", what every version shares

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

absl::StatusOr<std::string> ReadWhole(FileSystem* fs, const std::string& path) {
  ASSIGN_OR_RETURN(auto file, fs->OpenForRead(path));
  std::string data(file->size(), '\0');
  ASSIGN_OR_RETURN(const size_t got, file->Read(data.data(), data.size()));
  data.resize(got);
  return data;
}

// Where a segment's records start, having checked its header; `torn` is set (and the records'
// offset is the file's end) when the header itself is cut short, as a crash right after the
// segment was created leaves it. FAILED_PRECONDITION for another store's fingerprint.
absl::StatusOr<size_t> RecordsStart(const std::string& path, const std::string& data,
                                    const std::string& fingerprint, bool* torn) {
  *torn = false;
  const size_t known = std::min(data.size(), kMagicPrefix);
  if (std::memcmp(data.data(), kMagic, known) != 0) {
    // No magic: a segment of the version before headers (its first bytes are a record's
    // length, which can never spell the magic: that would be a record of a gigabyte).
    return 0;
  }
  auto cut_short = [&]() -> absl::StatusOr<size_t> {
    *torn = true;
    return data.size();
  };
  if (data.size() < sizeof(kMagic)) return cut_short();
  if (data[sizeof(kMagic) - 1] != kMagic[sizeof(kMagic) - 1]) {
    return absl::DataLossError(absl::StrCat("write-ahead log ", path, " is of an unknown version ",
                                            static_cast<int>(data[sizeof(kMagic) - 1])));
  }
  if (data.size() < sizeof(kMagic) + 4) return cut_short();
  const uint32_t length = Get<uint32_t>(data.data() + sizeof(kMagic));
  const size_t end = sizeof(kMagic) + 4 + static_cast<size_t>(length) + 4;
  if (length > (1u << 20)) {
    return absl::DataLossError(absl::StrCat("write-ahead log ", path, " has a damaged header"));
  }
  if (data.size() < end) return cut_short();
  const std::string stored(data.data() + sizeof(kMagic) + 4, length);
  if (!ChecksumMatches(Get<uint32_t>(data.data() + end - 4), Crc32(stored))) {
    // With nothing after it, the header was the last write, torn by a crash.
    if (data.size() == end) return cut_short();
    return absl::DataLossError(
        absl::StrCat("write-ahead log ", path, " has a damaged header (checksum mismatch)"));
  }
  if (stored != fingerprint) {
    return absl::FailedPreconditionError(
        absl::StrCat("write-ahead log ", path, " was written for another game or method (", stored,
                     "); this server runs ", fingerprint,
                     ": move the replay's files away or give another replay.checkpoint_path"));
  }
  return end;
}

// What is wrong with the record at `at` of `data`, if anything; `torn` says whether the damage
// is what a crash during the last write leaves (at the very end of the file), not corruption.
std::string RecordDamage(const std::string& data, size_t at, bool* torn) {
  *torn = true;
  const size_t left = data.size() - at;
  if (left < kHeaderBytes) return "a record header cut short";
  const uint32_t length = Get<uint32_t>(data.data() + at);
  if (length < kFixedPayload || length > WriteAheadLog::kMaxRecordBytes) {
    // A file extended by a crash whose data never reached the disk reads as zeros.
    *torn = std::all_of(data.begin() + at, data.end(), [](char c) { return c == '\0'; });
    return absl::StrCat("an impossible record length ", length);
  }
  if (left - kHeaderBytes < length) return "a record cut short";
  if (!ChecksumMatches(Get<uint32_t>(data.data() + at + 4),
                       Crc32(absl::string_view(data.data() + at + kHeaderBytes, length)))) {
    *torn = at + kHeaderBytes + length == data.size();  // only the last record may be torn
    return "a record failing its checksum";
  }
  return "";
}

// The record at byte `at` of `data` (whose header and checksum RecordDamage passed).
absl::StatusOr<WriteAheadLog::Record> ParseRecord(const std::string& path, const std::string& data,
                                                  size_t at) {
  const uint32_t length = Get<uint32_t>(data.data() + at);
  const char* payload = data.data() + at + kHeaderBytes;
  WriteAheadLog::Record record;
  record.key = Get<uint64_t>(payload);
  record.priority = Get<double>(payload + 8);
  auto episode = StoredEpisode::Parse(std::string(payload + kFixedPayload, length - kFixedPayload));
  if (!episode.ok()) {
    return absl::DataLossError(
        absl::StrCat("write-ahead log ", path, ": the record at byte ", at,
                     " passes its checksum but does not parse: ", episode.status().message()));
  }
  record.episode = *std::move(episode);
  return record;
}

// The records of one segment's `data` from byte `at`, each given to `each`. Damage is an
// error, except a torn tail of the newest segment: the write a crash interrupted, counted in
// `stats` and (kRepair) cut off so that appends start clean.
absl::Status ReadRecords(const std::string& path, const std::string& data, size_t at, bool newest,
                         WriteAheadLog::ReadMode mode, FileSystem* fs,
                         const std::function<absl::Status(WriteAheadLog::Record)>& each,
                         WriteAheadLog::ReadStats* stats) {
  while (at < data.size()) {
    bool torn = false;
    const std::string damage = RecordDamage(data, at, &torn);
    if (!damage.empty()) {
      if (!newest || !torn) {
        return absl::DataLossError(absl::StrCat(
            "write-ahead log ", path, " has ", damage, " at byte ", at,
            newest ? " with more after it (not a torn last write)" : " (not the newest segment)"));
      }
      stats->torn_bytes = static_cast<int64_t>(data.size() - at);
      if (mode == WriteAheadLog::ReadMode::kRepair) RETURN_IF_ERROR(fs->Truncate(path, at));
      return absl::OkStatus();
    }
    ASSIGN_OR_RETURN(WriteAheadLog::Record record, ParseRecord(path, data, at));
    RETURN_IF_ERROR(each(std::move(record)));
    ++stats->records;
    at += kHeaderBytes + Get<uint32_t>(data.data() + at);
  }
  return absl::OkStatus();
}

}  // namespace

std::vector<std::pair<int64_t, std::string>> WriteAheadLog::Segments(const std::string& prefix,
                                                                     FileSystem* fs) {
  std::vector<std::pair<int64_t, std::string>> out;
  const std::string dir = DirOf(prefix);
  const std::string stem = BaseName(prefix) + ".";
  for (const std::string& name : fs->List(dir)) {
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
  const auto segments = Segments(prefix, fs);
  for (size_t s = 0; s < segments.size(); ++s) {
    const std::string& path = segments[s].second;
    const bool newest = s + 1 == segments.size();
    auto read = ReadWhole(fs, path);
    if (!read.ok()) {
      return absl::DataLossError(
          absl::StrCat("cannot read write-ahead log ", path, ": ", read.status().message()));
    }
    const std::string& data = *read;
    ++stats.segments;
    bool torn = false;
    ASSIGN_OR_RETURN(size_t at, RecordsStart(path, data, fingerprint, &torn));
    if (torn) {
      // The header cut short: a crash right after the segment was created, before its header
      // reached the disk. Empty, it holds nothing wherever it is; a part of a header is only
      // possible at the newest segment, and nothing of it is kept.
      if (data.empty()) continue;
      if (!newest) {
        return absl::DataLossError(
            absl::StrCat("write-ahead log ", path, " has a header cut short (not the newest)"));
      }
      stats.torn_bytes = static_cast<int64_t>(data.size());
      if (mode == ReadMode::kRepair) RETURN_IF_ERROR(fs->Truncate(path, 0));
      continue;
    }
    RETURN_IF_ERROR(ReadRecords(path, data, at, newest, mode, fs, each, &stats));
  }
  return stats;
}

absl::StatusOr<std::unique_ptr<WriteAheadLog>> WriteAheadLog::Open(const std::string& prefix,
                                                                   const std::string& fingerprint,
                                                                   absl::Duration sync_interval,
                                                                   FileSystem* fs) {
  const auto segments = Segments(prefix, fs);
  std::unique_ptr<WriteAheadLog> log(new WriteAheadLog(prefix, fingerprint, sync_interval, fs));
  absl::MutexLock lock(&log->mu_);
  RETURN_IF_ERROR(log->OpenSegmentLocked(segments.empty() ? 1 : segments.back().first + 1));
  return log;
}

WriteAheadLog::~WriteAheadLog() {
  absl::MutexLock lock(&mu_);
  if (file_ != nullptr && dirty_ && broken_.ok()) (void)file_->Sync();
}

std::string WriteAheadLog::PathLocked() const { return absl::StrCat(prefix_, ".", segment_); }

absl::Status WriteAheadLog::OpenSegmentLocked(int64_t segment) {
  const std::string path = absl::StrCat(prefix_, ".", segment);
  // What the old segment holds must be on disk before the new one takes appends.
  if (file_ != nullptr && dirty_) {
    if (absl::Status s = file_->Sync(); !s.ok()) {
      broken_ = s;
      return s;
    }
    dirty_ = false;
  }
  ASSIGN_OR_RETURN(auto file, fs_->OpenForAppend(path, /*truncate=*/true));
  file_ = std::move(file);
  segment_ = segment;
  header_written_ = false;
  // The header now, if there is room (a full disk: the first Append tries again; an empty
  // segment holds nothing, and the server goes on serving what it holds).
  (void)WriteHeaderLocked();
  // The new file's directory entry must survive a crash too.
  return fs_->SyncDir(DirOf(path));
}

absl::Status WriteAheadLog::WriteHeaderLocked() {
  if (header_written_) return absl::OkStatus();
  if (absl::Status s = file_->Append(SegmentHeader(fingerprint_)); !s.ok()) {
    if (!file_->Truncate(0).ok()) cut_short_ = true;
    return s;
  }
  header_written_ = true;
  dirty_ = true;  // made durable by the next Sync, with the records after it
  return absl::OkStatus();
}

absl::Status WriteAheadLog::broken() const {
  absl::MutexLock lock(&mu_);
  return broken_;
}

absl::Status WriteAheadLog::Append(uint64_t key, double priority, const StoredEpisode& episode) {
  const std::string bytes = episode.Serialize();
  if (kFixedPayload + bytes.size() > kMaxRecordBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat("an episode of ", bytes.size(), " bytes is over the write-ahead log's ",
                     kMaxRecordBytes, "-byte record bound; it is not logged"));
  }
  std::string payload;
  payload.reserve(kFixedPayload + bytes.size());
  PutValue<uint64_t>(&payload, key);
  PutValue<double>(&payload, priority);
  payload += bytes;
  std::string record;
  record.reserve(kHeaderBytes + payload.size());
  PutValue<uint32_t>(&record, static_cast<uint32_t>(payload.size()));
  PutValue<uint32_t>(&record, Crc32(payload));
  record += payload;
  absl::MutexLock lock(&mu_);
  if (!broken_.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the write-ahead log is broken (", broken_.message(),
                     "); restart the server: it reads back what is on disk"));
  }
  if (cut_short_) {
    return absl::FailedPreconditionError(
        absl::StrCat("the write-ahead log ", PathLocked(),
                     " ends in a record cut short by an earlier failed write "
                     "that could not be cut away; restart the server (it drops that tail)"));
  }
  RETURN_IF_ERROR(WriteHeaderLocked());
  const uint64_t start = file_->size();
  if (absl::Status s = file_->Append(record); !s.ok()) {
    // A failed write (a full disk) may have written part of the record. Cut it away so that
    // later records follow whole ones: a torn record before them would be corruption.
    if (!file_->Truncate(start).ok()) cut_short_ = true;
    return s;
  }
  dirty_ = true;
  return absl::OkStatus();
}

absl::Status WriteAheadLog::Sync() {
  absl::MutexLock lock(&mu_);
  if (!broken_.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the write-ahead log is broken (", broken_.message(),
                     "); restart the server: it reads back what is on disk"));
  }
  if (!dirty_ || absl::Now() - last_sync_ < sync_interval_) return absl::OkStatus();
  if (absl::Status s = file_->Sync(); !s.ok()) {
    broken_ = s;
    return s;
  }
  dirty_ = false;
  last_sync_ = absl::Now();
  return absl::OkStatus();
}

absl::StatusOr<int64_t> WriteAheadLog::Rotate() {
  absl::MutexLock lock(&mu_);
  if (!broken_.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the write-ahead log is broken (", broken_.message(), ")"));
  }
  // A cut-short record must stay the newest segment's tail, where a restart drops it.
  if (cut_short_) {
    return absl::FailedPreconditionError(
        "the write-ahead log cannot rotate past a cut-short record");
  }
  RETURN_IF_ERROR(OpenSegmentLocked(segment_ + 1));
  return segment_;
}

absl::Status WriteAheadLog::DeleteBefore(int64_t segment) {
  for (const auto& [n, path] : Segments(prefix_, fs_)) {
    if (n >= segment) break;
    RETURN_IF_ERROR(fs_->Remove(path));
  }
  return absl::OkStatus();
}

}  // namespace hanabi::replay
