// The replay checkpoint's file: a body written and read front to back through a buffer, then
// the body's CRC-32 (4 bytes). Neither side holds the whole file: a checkpoint of 2^17
// episodes passes a gigabyte. The writer writes PATH.tmp, fsyncs it, renames it over PATH and
// fsyncs the directory, so a crash leaves the old file or the new, never a part, and once
// Commit returned the new one stays (what it replaces may then be deleted). Both go through a
// FileSystem (file_system.h).
#ifndef HANABI_SAD_COMMON_FILES_CHECKSUMMED_FILE_H_
#define HANABI_SAD_COMMON_FILES_CHECKSUMMED_FILE_H_

#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/files/file_system.h"

namespace hanabi {

class ChecksummedFileWriter {
 public:
  // Creates PATH.tmp on `fs` (which must outlive the writer). INTERNAL naming the file and
  // errno's text when it cannot.
  static absl::StatusOr<std::unique_ptr<ChecksummedFileWriter>> Create(
      const std::string& path, FileSystem* fs = FileSystem::Posix());
  // Removes PATH.tmp unless committed.
  ~ChecksummedFileWriter();
  ChecksummedFileWriter(const ChecksummedFileWriter&) = delete;
  ChecksummedFileWriter& operator=(const ChecksummedFileWriter&) = delete;

  // Adds bytes to the body. INTERNAL when a write fails (a full disk).
  absl::Status Append(absl::string_view bytes);
  // Appends the body's CRC-32, writes, fsyncs and renames PATH.tmp over PATH, then fsyncs the
  // directory. INTERNAL when any step fails; PATH is then left as it was, or (a failed
  // directory fsync) holds the new file but may not after a crash.
  absl::Status Commit();

 private:
  ChecksummedFileWriter(std::string path, FileSystem* fs, std::unique_ptr<WritableFile> file);
  absl::Status Flush();

  const std::string path_;
  const std::string tmp_;
  FileSystem* const fs_;
  std::unique_ptr<WritableFile> file_;
  bool committed_ = false;
  uint32_t crc_ = 0;
  std::string buffer_;
};

class ChecksummedFileReader {
 public:
  // NOT_FOUND when there is no file at `path`; INTERNAL when it cannot be read.
  static absl::StatusOr<std::unique_ptr<ChecksummedFileReader>> Open(
      const std::string& path, FileSystem* fs = FileSystem::Posix());
  ChecksummedFileReader(const ChecksummedFileReader&) = delete;
  ChecksummedFileReader& operator=(const ChecksummedFileReader&) = delete;

  // Bytes of the body not taken yet (0 for a file too short to hold a CRC).
  uint64_t remaining() const { return body_left_; }
  // Takes the next `n` bytes of the body into `out`; false, taking nothing, when fewer remain
  // or the file cannot be read.
  bool Take(uint64_t n, std::string* out);
  // Takes a fixed-size value in native byte order.
  template <typename T>
  bool TakeValue(T* value) {
    std::string bytes;
    if (!Take(sizeof(T), &bytes)) return false;
    std::memcpy(value, bytes.data(), sizeof(T));
    return true;
  }
  // Reads what is left of the body and says whether the file is whole: long enough to hold a
  // CRC, and that CRC is the body's (byte_io.h ChecksumMatches). Later calls give the same.
  bool Intact();

 private:
  ChecksummedFileReader(std::unique_ptr<ReadableFile> file, uint64_t size, bool has_crc);
  // Copies the file's next `n` bytes to `out` through buffer_; false at a read error.
  bool Read(char* out, uint64_t n);

  const std::unique_ptr<ReadableFile> file_;
  uint64_t body_left_;
  const bool has_crc_;
  bool failed_ = false;
  uint32_t crc_ = 0;
  uint64_t unread_;             // bytes of the file not read from it yet (its size at Open)
  std::optional<bool> intact_;  // once Intact() has read the CRC
  std::string buffer_;
  size_t buffered_at_ = 0;
};

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_FILES_CHECKSUMMED_FILE_H_
