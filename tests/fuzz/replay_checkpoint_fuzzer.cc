// Fuzzes the replay server's checkpoint reader: the input is a checkpoint file, restored into
// a buffer of capacity 8 under the fingerprint "fuzz" (the checksum is not checked in a fuzzing
// build, see common/files/byte_io.h). A restore either fails leaving the buffer empty, or
// succeeds with at most capacity episodes; then the checkpoint the buffer writes restores to a
// buffer that writes the same bytes again (same episodes, keys and priorities).
#include <cstdint>
#include <fstream>
#include <iterator>
#include <string>

#include "replay_server/storage/replay_buffer.h"
#include "tests/fuzz/fuzz_support.h"

namespace hanabi::fuzz {
namespace {

constexpr char kFingerprint[] = "fuzz";

replay::ReplayBufferOptions Options() {
  replay::ReplayBufferOptions options;
  options.capacity = 8;
  options.min_size_to_sample = 1;
  return options;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void Run(const uint8_t* data, size_t size) {
  const std::string path = ScratchDir() + "/checkpoint";
  WriteFile(path, std::string(reinterpret_cast<const char*>(data), size));
  replay::ReplayBuffer buffer(Options());
  if (!buffer.RestoreCheckpoint(path, kFingerprint).ok()) {
    Check(buffer.size() == 0, "a failed restore left episodes in the buffer");
    return;
  }
  Check(buffer.size() <= Options().capacity, "a restore holds more than the capacity");

  const std::string again = ScratchDir() + "/checkpoint.again";
  CheckOk(buffer.WriteCheckpoint(again, kFingerprint), "writing back a restored buffer");
  replay::ReplayBuffer copy(Options());
  CheckOk(copy.RestoreCheckpoint(again, kFingerprint), "restoring what a restored buffer wrote");
  Check(copy.size() == buffer.size(), "a checkpoint round trip changed the buffer's size");
  const std::string third = ScratchDir() + "/checkpoint.third";
  CheckOk(copy.WriteCheckpoint(third, kFingerprint), "writing back the copy");
  Check(ReadFile(third) == ReadFile(again),
        "a checkpoint round trip changed the episodes, keys or priorities");
}

}  // namespace
}  // namespace hanabi::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hanabi::fuzz::Run(data, size);
  return 0;
}
