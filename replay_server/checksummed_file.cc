#include "replay_server/checksummed_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "replay_server/byte_io.h"

namespace hanabi::replay {
namespace {

// Bytes gathered before each write(2) and read per read(2).
constexpr size_t kBufferBytes = size_t{1} << 20;

}  // namespace

absl::StatusOr<std::unique_ptr<ChecksummedFileWriter>> ChecksummedFileWriter::Create(
    const std::string& path) {
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0)
    return absl::InternalError(absl::StrCat("cannot create ", tmp, ": ", strerror(errno)));
  return std::unique_ptr<ChecksummedFileWriter>(new ChecksummedFileWriter(path, fd));
}

ChecksummedFileWriter::ChecksummedFileWriter(std::string path, int fd)
    : path_(std::move(path)), tmp_(path_ + ".tmp"), fd_(fd) {}

ChecksummedFileWriter::~ChecksummedFileWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (!committed_) ::unlink(tmp_.c_str());
}

absl::Status ChecksummedFileWriter::Append(absl::string_view bytes) {
  crc_ = Crc32(bytes, crc_);
  if (buffer_.size() + bytes.size() > kBufferBytes) {
    RETURN_IF_ERROR(Flush());
    // A piece larger than the buffer goes straight to the file.
    if (bytes.size() > kBufferBytes) return WriteFully(fd_, bytes, tmp_);
  }
  buffer_.append(bytes.data(), bytes.size());
  return absl::OkStatus();
}

absl::Status ChecksummedFileWriter::Flush() {
  absl::Status s = WriteFully(fd_, buffer_, tmp_);
  buffer_.clear();
  return s;
}

absl::Status ChecksummedFileWriter::Commit() {
  PutValue<uint32_t>(&buffer_, crc_);
  RETURN_IF_ERROR(Flush());
  const int fd = fd_;
  fd_ = -1;
  if (::fsync(fd) != 0) {
    const int error = errno;
    ::close(fd);
    return absl::InternalError(absl::StrCat("flushing ", tmp_, ": ", strerror(error)));
  }
  if (::close(fd) != 0)
    return absl::InternalError(absl::StrCat("closing ", tmp_, ": ", strerror(errno)));
  if (::rename(tmp_.c_str(), path_.c_str()) != 0) {
    return absl::InternalError(
        absl::StrCat("renaming ", tmp_, " to ", path_, ": ", strerror(errno)));
  }
  committed_ = true;
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ChecksummedFileReader>> ChecksummedFileReader::Open(
    const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return absl::NotFoundError(absl::StrCat("no file at ", path));
    return absl::InternalError(absl::StrCat("cannot open ", path, ": ", strerror(errno)));
  }
  struct stat st;
  if (::fstat(fd, &st) != 0) {
    const int error = errno;
    ::close(fd);
    return absl::InternalError(absl::StrCat("cannot stat ", path, ": ", strerror(error)));
  }
  const uint64_t size = static_cast<uint64_t>(st.st_size);
  const bool has_crc = size >= sizeof(uint32_t);
  return std::unique_ptr<ChecksummedFileReader>(new ChecksummedFileReader(fd, size, has_crc));
}

ChecksummedFileReader::ChecksummedFileReader(int fd, uint64_t size, bool has_crc)
    : fd_(fd),
      body_left_(has_crc ? size - sizeof(uint32_t) : 0),
      has_crc_(has_crc),
      unread_(size) {}

ChecksummedFileReader::~ChecksummedFileReader() { ::close(fd_); }

bool ChecksummedFileReader::Read(char* out, uint64_t n) {
  while (n > 0 && !failed_) {
    if (buffered_at_ == buffer_.size()) {
      // No larger than what is left of the file: a small file takes a small buffer.
      buffer_.resize(std::max<uint64_t>(1, std::min<uint64_t>(kBufferBytes, unread_)));
      ssize_t got;
      do {
        got = ::read(fd_, buffer_.data(), buffer_.size());
      } while (got < 0 && errno == EINTR);
      // A file that shrank under the reader fails like an unreadable one.
      if (got <= 0) failed_ = true;
      buffer_.resize(got > 0 ? static_cast<size_t>(got) : 0);
      unread_ -= std::min<uint64_t>(unread_, buffer_.size());
      buffered_at_ = 0;
      continue;
    }
    const size_t piece = std::min<uint64_t>(n, buffer_.size() - buffered_at_);
    std::memcpy(out, buffer_.data() + buffered_at_, piece);
    buffered_at_ += piece;
    out += piece;
    n -= piece;
  }
  return !failed_;
}

bool ChecksummedFileReader::Take(uint64_t n, std::string* out) {
  if (n > body_left_ || failed_) return false;
  out->resize(n);
  if (!Read(out->data(), n)) return false;
  body_left_ -= n;
  crc_ = Crc32(*out, crc_);
  return true;
}

bool ChecksummedFileReader::Intact() {
  if (!intact_.has_value()) {
    std::string piece;
    while (body_left_ > 0 && Take(std::min<uint64_t>(body_left_, kBufferBytes), &piece)) {
    }
    uint32_t stored;
    intact_ = body_left_ == 0 && has_crc_ &&
              Read(reinterpret_cast<char*>(&stored), sizeof(stored)) &&
              ChecksumMatches(stored, crc_);
  }
  return *intact_;
}

}  // namespace hanabi::replay
