// The file operations of what must survive a crash (the replay's checkpoint and write-ahead log,
// the learner's checkpoints), behind an interface, so that a test can run them over a layer
// that records every write and fsync and simulates a crash after any of them
// (tests/crashing_file_system.h). FileSystem::Posix() is the real one: POSIX calls, each error
// naming the file and errno's text.
//
// The durability contract the callers rely on, and the crash tests model:
//   - bytes appended to a file are durable once Sync() of that file (or SyncFile() of its path)
//     returned OK; until then a crash may keep any of the appends since the last sync, in any
//     combination (a gap reads as zeros), the last of them cut short;
//   - a truncation is durable once the file is synced; until then a crash may undo it;
//   - a file's creation, a rename and a removal are durable once SyncDir() of its directory
//     returned OK (until then a crash may undo any of them, in any combination);
//   - a Sync() that failed leaves unknown what of the file is durable, and a later Sync() that
//     succeeds does not say otherwise (the kernel may have dropped the dirty pages: fsyncgate).
#ifndef HANABI_SAD_COMMON_FILES_FILE_SYSTEM_H_
#define HANABI_SAD_COMMON_FILES_FILE_SYSTEM_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace hanabi {

// A file open for appending. Not thread-safe; the store serializes its calls.
class WritableFile {
 public:
  virtual ~WritableFile() = default;
  // Appends all of `data`. INTERNAL (a full disk) when it cannot, and then part of it may have
  // been written.
  virtual absl::Status Append(absl::string_view data) = 0;
  // Makes what was appended durable (fdatasync). INTERNAL when it fails.
  virtual absl::Status Sync() = 0;
  // Cuts the file to `size` bytes (what a failed Append left). INTERNAL when it cannot.
  virtual absl::Status Truncate(uint64_t size) = 0;
  // The file's length: what it held when opened plus what was appended since.
  virtual uint64_t size() const = 0;
};

// A file read front to back.
class ReadableFile {
 public:
  virtual ~ReadableFile() = default;
  // Up to `n` bytes into `out`: fewer only at the end of the file. INTERNAL on a read error.
  virtual absl::StatusOr<size_t> Read(char* out, size_t n) = 0;
  // The file's length when it was opened.
  virtual uint64_t size() const = 0;
};

class FileSystem {
 public:
  virtual ~FileSystem() = default;

  // The machine's own file system (a process-wide object).
  static FileSystem* Posix();

  // Opens `path` for appending, creating it when missing; `truncate` empties it first.
  // INTERNAL naming the file when it cannot.
  virtual absl::StatusOr<std::unique_ptr<WritableFile>> OpenForAppend(const std::string& path,
                                                                      bool truncate) = 0;
  // NOT_FOUND when there is no file at `path`; INTERNAL when it cannot be opened.
  virtual absl::StatusOr<std::unique_ptr<ReadableFile>> OpenForRead(const std::string& path) = 0;
  // Renames `from` over `to` atomically (rename(2)).
  virtual absl::Status Rename(const std::string& from, const std::string& to) = 0;
  // OK also when there is nothing at `path`.
  virtual absl::Status Remove(const std::string& path) = 0;
  // Cuts the file at `path` to `size` bytes; durable once the file is synced (SyncFile).
  virtual absl::Status Truncate(const std::string& path, uint64_t size) = 0;
  // fsync of the file at `path`: makes its data and length durable (after a Truncate).
  virtual absl::Status SyncFile(const std::string& path) = 0;
  // fsync of the directory `dir` ("" is the current one): makes the creations, renames and
  // removals in it durable.
  virtual absl::Status SyncDir(const std::string& dir) = 0;
  // Creates `dir` and its parents when missing.
  virtual absl::Status CreateDirs(const std::string& dir) = 0;
  // The names (not paths) of the files in `dir` ("" is the current one); none when it does
  // not exist. INTERNAL naming the directory when it exists but cannot be listed: a caller
  // that recovers from what it holds must not take that for "nothing there".
  virtual absl::StatusOr<std::vector<std::string>> List(const std::string& dir) = 0;
};

// The directory part of `path` ("" for a bare file name) and the name part.
std::string DirOf(const std::string& path);
std::string BaseName(const std::string& path);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_FILES_FILE_SYSTEM_H_
