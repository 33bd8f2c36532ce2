# Files that must survive a crash, behind an interface a test can make crash (file_system.h):
# the POSIX file layer, fixed-size values and CRC-32s (byte_io.h), and files written to a
# temporary name, fsynced, renamed into place and closed by a CRC-32 (checksummed_file.h). The
# replay's store and the learner's checkpoints write through it. Abseil and zlib only.
add_project_library(hanabi_files
  SOURCES file_system.cc checksummed_file.cc
  HEADERS byte_io.h
  DEPS hanabi_base absl::status absl::statusor absl::strings ZLIB::ZLIB)

add_project_test(checksummed_file_test
  SOURCES checksummed_file_test.cc
  DEPS hanabi_files
  LABELS unit sanitize)

add_project_test(checksummed_file_large_test
  SOURCES checksummed_file_large_test.cc
  DEPS hanabi_files
  LABELS slow)
