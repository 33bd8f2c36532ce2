#include "replay_server/write_ahead_log.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "common/base/status_macros.h"
#include "replay_server/byte_io.h"

namespace hanabi::replay {
namespace {

constexpr size_t kHeaderBytes = 8;    // length, CRC
constexpr size_t kFixedPayload = 16;  // key, priority

template <typename T>
T Get(const char* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));
  return value;
}

}  // namespace

std::vector<std::pair<int64_t, std::string>> WriteAheadLog::Segments(const std::string& prefix) {
  std::vector<std::pair<int64_t, std::string>> out;
  const std::filesystem::path path(prefix);
  const std::filesystem::path dir = path.has_parent_path() ? path.parent_path() : ".";
  const std::string stem = path.filename().string() + ".";
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    int64_t n = 0;
    if (name.rfind(stem, 0) == 0 && absl::SimpleAtoi(name.substr(stem.size()), &n) && n > 0) {
      out.emplace_back(n, entry.path().string());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

absl::StatusOr<WriteAheadLog::ReadStats> WriteAheadLog::ReadAll(
    const std::string& prefix, const std::function<absl::Status(Record)>& each) {
  ReadStats stats;
  const auto segments = Segments(prefix);
  for (size_t s = 0; s < segments.size(); ++s) {
    const std::string& path = segments[s].second;
    const bool newest = s + 1 == segments.size();
    std::ifstream in(path, std::ios::binary);
    if (!in) return absl::DataLossError(absl::StrCat("cannot read write-ahead log ", path));
    std::stringstream buffer;
    buffer << in.rdbuf();
    const std::string data = buffer.str();
    ++stats.segments;
    size_t at = 0;
    while (at < data.size()) {
      // What is wrong with the record at `at`, if anything.
      std::string damage;
      uint32_t length = 0;
      if (data.size() - at < kHeaderBytes) {
        damage = "a record header cut short";
      } else {
        length = Get<uint32_t>(data.data() + at);
        if (length < kFixedPayload || length > kMaxRecordBytes) {
          damage = absl::StrCat("an impossible record length ", length);
        } else if (data.size() - at - kHeaderBytes < length) {
          damage = "a record cut short";
        } else if (!ChecksumMatches(
                       Get<uint32_t>(data.data() + at + 4),
                       Crc32(absl::string_view(data.data() + at + kHeaderBytes, length)))) {
          damage = "a record failing its checksum";
        }
      }
      if (!damage.empty()) {
        if (!newest) {
          return absl::DataLossError(absl::StrCat("write-ahead log ", path, " has ", damage,
                                                  " at byte ", at, " (not its end)"));
        }
        // A torn tail: the write a crash interrupted. Cut it off so appends start clean.
        stats.torn_bytes = static_cast<int64_t>(data.size() - at);
        std::error_code ec;
        std::filesystem::resize_file(path, at, ec);
        if (ec) {
          return absl::InternalError(
              absl::StrCat("cannot truncate the torn tail of ", path, ": ", ec.message()));
        }
        break;
      }
      const char* payload = data.data() + at + kHeaderBytes;
      Record record;
      record.key = Get<uint64_t>(payload);
      record.priority = Get<double>(payload + 8);
      auto episode =
          StoredEpisode::Parse(std::string(payload + kFixedPayload, length - kFixedPayload));
      if (!episode.ok()) {
        return absl::DataLossError(
            absl::StrCat("write-ahead log ", path, ": the record at byte ", at,
                         " passes its checksum but does not parse: ", episode.status().message()));
      }
      record.episode = *std::move(episode);
      RETURN_IF_ERROR(each(std::move(record)));
      ++stats.records;
      at += kHeaderBytes + length;
    }
  }
  return stats;
}

absl::StatusOr<std::unique_ptr<WriteAheadLog>> WriteAheadLog::Open(const std::string& prefix,
                                                                   absl::Duration sync_interval) {
  const auto segments = Segments(prefix);
  std::unique_ptr<WriteAheadLog> log(new WriteAheadLog(prefix, sync_interval));
  absl::MutexLock lock(&log->mu_);
  if (auto s = log->OpenSegmentLocked(segments.empty() ? 1 : segments.back().first + 1); !s.ok()) {
    return s;
  }
  return log;
}

WriteAheadLog::~WriteAheadLog() {
  absl::MutexLock lock(&mu_);
  if (fd_ >= 0) {
    ::fsync(fd_);
    ::close(fd_);
  }
}

absl::Status WriteAheadLog::OpenSegmentLocked(int64_t segment) {
  const std::string path = absl::StrCat(prefix_, ".", segment);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) {
    return absl::InternalError(
        absl::StrCat("cannot create the write-ahead log ", path, ": ", strerror(errno)));
  }
  if (fd_ >= 0) {
    ::fsync(fd_);
    ::close(fd_);
  }
  fd_ = fd;
  segment_ = segment;
  dirty_ = false;
  // The new file's directory entry must survive a crash too.
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  const int dir_fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dir_fd >= 0) {
    ::fsync(dir_fd);
    ::close(dir_fd);
  }
  return absl::OkStatus();
}

absl::Status WriteAheadLog::Append(uint64_t key, double priority, const StoredEpisode& episode) {
  const std::string bytes = episode.Serialize();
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
  const std::string path = absl::StrCat(prefix_, ".", segment_);
  if (broken_) {
    return absl::FailedPreconditionError(
        absl::StrCat("the write-ahead log ", path,
                     " ends in a record cut short by an earlier failed write "
                     "that could not be cut away; restart the server (it drops that tail)"));
  }
  // O_APPEND: the record goes at the end, where it starts.
  const off_t start = ::lseek(fd_, 0, SEEK_END);
  if (auto s = WriteFully(fd_, record, path); !s.ok()) {
    // A failed write (a full disk) may have written part of the record. Cut it away so that
    // later records follow whole ones: a torn record before them would end the log there.
    if (start < 0 || ::ftruncate(fd_, start) != 0) broken_ = true;
    return s;
  }
  dirty_ = true;
  return absl::OkStatus();
}

absl::Status WriteAheadLog::Sync() {
  absl::MutexLock lock(&mu_);
  if (!dirty_ || absl::Now() - last_sync_ < sync_interval_) return absl::OkStatus();
  if (::fdatasync(fd_) != 0) {
    return absl::InternalError(absl::StrCat("fsync of the write-ahead log ", prefix_, ".", segment_,
                                            ": ", strerror(errno)));
  }
  dirty_ = false;
  last_sync_ = absl::Now();
  return absl::OkStatus();
}

absl::StatusOr<int64_t> WriteAheadLog::Rotate() {
  absl::MutexLock lock(&mu_);
  // A cut-short record must stay the newest segment's tail, where a restart drops it.
  if (broken_)
    return absl::FailedPreconditionError(
        "the write-ahead log cannot rotate past a cut-short record");
  RETURN_IF_ERROR(OpenSegmentLocked(segment_ + 1));
  return segment_;
}

absl::Status WriteAheadLog::DeleteBefore(int64_t segment) {
  for (const auto& [n, path] : Segments(prefix_)) {
    if (n >= segment) break;
    std::error_code ec;
    std::filesystem::remove(path, ec);
    if (ec) return absl::InternalError(absl::StrCat("cannot delete ", path, ": ", ec.message()));
  }
  return absl::OkStatus();
}

}  // namespace hanabi::replay
