// Fuzzes the replay server's write-ahead log reader. The input is the log: one segment, or,
// when its first byte is odd, two segments split at the middle of the rest (damage in the older
// one is then DATA_LOSS, not a torn tail). Segments of the store "fuzz" (their header's
// fingerprint), or of the version before headers. Records are restored into a buffer of capacity 8
// as the server does (checksums are not checked in a fuzzing build, see
// common/files/byte_io.h). After a read that succeeds the log must take an append and read
// back every record with no torn bytes: a torn tail is moved aside so that what follows it is
// whole.
#include <cstdint>
#include <filesystem>
#include <string>

#include "absl/strings/str_cat.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/write_ahead_log.h"
#include "tests/fuzz/fuzz_support.h"

namespace hanabi::fuzz {
namespace {

constexpr char kFingerprint[] = "fuzz";

void Run(const uint8_t* data, size_t size) {
  const std::string prefix = ScratchDir() + "/log";
  std::filesystem::remove_all(ScratchDir());
  std::filesystem::create_directories(ScratchDir());
  std::string bytes(reinterpret_cast<const char*>(data), size);
  if (!bytes.empty() && (bytes[0] & 1)) {
    const std::string rest = bytes.substr(1);
    WriteFile(prefix + ".1", rest.substr(0, rest.size() / 2));
    WriteFile(prefix + ".2", rest.substr(rest.size() / 2));
  } else {
    WriteFile(prefix + ".1", bytes);
  }

  replay::ReplayBufferOptions options;
  options.capacity = 8;
  replay::ReplayBuffer buffer(options);
  std::shared_ptr<const replay::StoredEpisode> last;
  auto read =
      replay::WriteAheadLog::ReadAll(prefix, kFingerprint, [&](replay::WriteAheadLog::Record r) {
        last = r.episode;
        buffer.RestoreLogged(r.key, r.priority, std::move(r.episode));
        return absl::OkStatus();
      });
  if (!read.ok()) return;
  Check(buffer.size() <= options.capacity, "a log restored more than the capacity");
  if (last == nullptr) return;

  auto log = replay::WriteAheadLog::Open(prefix, kFingerprint, {});
  CheckOk(log.status(), "opening a log after reading it");
  CheckOk((*log)->Append(1, 1.0, *last).status(), "appending to a log after reading it");
  CheckOk((*log)->Sync(), "syncing");
  log->reset();
  auto again = replay::WriteAheadLog::ReadAll(
      prefix, kFingerprint, [](replay::WriteAheadLog::Record) { return absl::OkStatus(); });
  CheckOk(again.status(), "reading a log back after an append");
  Check(again->records == read->records + 1 && again->torn_bytes == 0,
        absl::StrCat("after an append the log reads ", again->records, " records and ",
                     again->torn_bytes, " torn bytes, not ", read->records + 1, " and 0"));
}

}  // namespace
}  // namespace hanabi::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hanabi::fuzz::Run(data, size);
  return 0;
}
