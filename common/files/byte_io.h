// Little helpers for the files the services keep (the replay's checkpoint and write-ahead log,
// the learner's checkpoints): fixed-size values in native byte order, appended to and taken
// from byte strings, a write(2) loop, and their CRC-32. The files are read back only by the
// machine kind that wrote them.
#ifndef HANABI_SAD_COMMON_FILES_BYTE_IO_H_
#define HANABI_SAD_COMMON_FILES_BYTE_IO_H_

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace hanabi {

template <typename T>
void PutValue(std::string* out, T value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(value));
}

// Reads a fixed-size value off the front of `in`; false when it ends first.
template <typename T>
bool TakeValue(absl::string_view* in, T* value) {
  if (in->size() < sizeof(T)) return false;
  std::memcpy(value, in->data(), sizeof(T));
  in->remove_prefix(sizeof(T));
  return true;
}

// zlib's CRC-32 of `data` of any length (zlib takes 32-bit lengths, so it goes in pieces),
// continued from `crc`, the CRC-32 of the bytes before it: Crc32(b, Crc32(a)) == Crc32(a + b).
inline uint32_t Crc32(absl::string_view data, uint32_t crc = 0) {
  constexpr size_t kPiece = size_t{1} << 30;
  uLong value = crc;
  for (size_t at = 0; at < data.size(); at += kPiece) {
    const size_t n = std::min(kPiece, data.size() - at);
    value = crc32(value, reinterpret_cast<const Bytef*>(data.data() + at), static_cast<uInt>(n));
  }
  return static_cast<uint32_t>(value);
}

// Whether a stored CRC-32 matches the one computed over the data read. A fuzzing build
// (tests/fuzz, which defines FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION as libFuzzer's convention
// has it) accepts any, so that mutated files reach the parsing behind the check; nothing else is
// changed there.
inline bool ChecksumMatches(uint32_t stored, uint32_t computed) {
#ifdef FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION
  (void)stored;
  (void)computed;
  return true;
#else
  return stored == computed;
#endif
}

// Writes all of `data` to `fd`; INTERNAL naming `path` and errno's text otherwise.
inline absl::Status WriteFully(int fd, absl::string_view data, const std::string& path) {
  size_t written = 0;
  while (written < data.size()) {
    const ssize_t n = ::write(fd, data.data() + written, data.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return absl::InternalError(absl::StrCat("writing ", path, ": ", strerror(errno)));
    written += static_cast<size_t>(n);
  }
  return absl::OkStatus();
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_FILES_BYTE_IO_H_
