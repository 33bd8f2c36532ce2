#include "common/files/checksummed_file.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/files/byte_io.h"

namespace hanabi {
namespace {

// Bytes gathered before each write(2) and read per read(2).
constexpr size_t kBufferBytes = size_t{1} << 20;

}  // namespace

absl::StatusOr<std::unique_ptr<ChecksummedFileWriter>> ChecksummedFileWriter::Create(
    const std::string& path, FileSystem* fs) {
  ASSIGN_OR_RETURN(auto file, fs->OpenForAppend(path + ".tmp", /*truncate=*/true));
  return std::unique_ptr<ChecksummedFileWriter>(
      new ChecksummedFileWriter(path, fs, std::move(file)));
}

ChecksummedFileWriter::ChecksummedFileWriter(std::string path, FileSystem* fs,
                                             std::unique_ptr<WritableFile> file)
    : path_(std::move(path)), tmp_(path_ + ".tmp"), fs_(fs), file_(std::move(file)) {}

ChecksummedFileWriter::~ChecksummedFileWriter() {
  file_.reset();
  if (!committed_) (void)fs_->Remove(tmp_);
}

absl::Status ChecksummedFileWriter::Append(absl::string_view bytes) {
  crc_ = Crc32(bytes, crc_);
  if (buffer_.size() + bytes.size() > kBufferBytes) {
    RETURN_IF_ERROR(Flush());
    // A piece larger than the buffer goes straight to the file.
    if (bytes.size() > kBufferBytes) return file_->Append(bytes);
  }
  buffer_.append(bytes.data(), bytes.size());
  return absl::OkStatus();
}

absl::Status ChecksummedFileWriter::Flush() {
  absl::Status s = file_->Append(buffer_);
  buffer_.clear();
  return s;
}

absl::Status ChecksummedFileWriter::Commit() {
  PutValue<uint32_t>(&buffer_, crc_);
  RETURN_IF_ERROR(Flush());
  RETURN_IF_ERROR(file_->Sync());
  file_.reset();
  RETURN_IF_ERROR(fs_->Rename(tmp_, path_));
  committed_ = true;
  // The rename must be durable before anything it replaces (the log's older segments, an older
  // checkpoint) is deleted: without it a crash could bring back the old file after they are
  // gone.
  return fs_->SyncDir(DirOf(path_));
}

absl::StatusOr<std::unique_ptr<ChecksummedFileReader>> ChecksummedFileReader::Open(
    const std::string& path, FileSystem* fs) {
  ASSIGN_OR_RETURN(auto file, fs->OpenForRead(path));
  const uint64_t size = file->size();
  const bool has_crc = size >= sizeof(uint32_t);
  return std::unique_ptr<ChecksummedFileReader>(
      new ChecksummedFileReader(std::move(file), size, has_crc));
}

ChecksummedFileReader::ChecksummedFileReader(std::unique_ptr<ReadableFile> file, uint64_t size,
                                             bool has_crc)
    : file_(std::move(file)),
      body_left_(has_crc ? size - sizeof(uint32_t) : 0),
      has_crc_(has_crc),
      unread_(size) {}

bool ChecksummedFileReader::Read(char* out, uint64_t n) {
  while (n > 0 && !failed_) {
    if (buffered_at_ == buffer_.size()) {
      // No larger than what is left of the file: a small file takes a small buffer.
      buffer_.resize(std::max<uint64_t>(1, std::min<uint64_t>(kBufferBytes, unread_)));
      const absl::StatusOr<size_t> read = file_->Read(buffer_.data(), buffer_.size());
      const size_t got = read.ok() ? *read : 0;
      // A file that shrank under the reader fails like an unreadable one.
      if (got == 0) failed_ = true;
      buffer_.resize(got);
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

}  // namespace hanabi
