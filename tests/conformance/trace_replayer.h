// Replays HLE trace files (format: shared/conformance/README.md) through HanabiEnv and checks
// every step: legal moves, every player's observation (canonical bit-exact, SAD within 1e-6),
// the deals (from the seed, i.e. RNG parity, and from the recorded deal list), rewards, score,
// tokens, deck, terminal status and the final observations.
#ifndef HANABI_SAD_TESTS_CONFORMANCE_TRACE_REPLAYER_H_
#define HANABI_SAD_TESTS_CONFORMANCE_TRACE_REPLAYER_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace hanabi {

struct ReplaySummary {
  int games = 0;
  int steps = 0;
  long observations = 0;  // observations compared, over both replay modes
  // An Other-Play trace (colour-shuffled views): its games were checked in real colours, each
  // observation in its observer's colours, and each acting player's moves in its own colours
  // (`mapped_moves` steps, over both replay modes).
  bool colour_shuffled = false;
  long mapped_moves = 0;
};

// Replays one .jsonl or .jsonl.gz trace twice: once dealing from the seeded random stream
// (one stream for the whole file, as HLE), once from each game's recorded deal list.
// A mismatch is an error (FAILED_PRECONDITION) whose message names the file, game, step,
// observer, element index and encoding section; an unreadable or malformed file is
// INVALID_ARGUMENT or NOT_FOUND.
absl::StatusOr<ReplaySummary> ReplayTraceFile(const std::string& path);

// The trace files (*.jsonl, *.jsonl.gz) in `path` if it is a directory, else {path}.
absl::StatusOr<std::vector<std::string>> ListTraceFiles(const std::string& path);

}  // namespace hanabi

#endif  // HANABI_SAD_TESTS_CONFORMANCE_TRACE_REPLAYER_H_
