// hanabi_conformance: replays HLE trace files and checks the engine against every step.
//
//   hanabi_conformance TRACE_OR_DIR...
//
// Exit status 0 when every trace replays exactly, 1 on the first mismatch (named by file,
// game, step, observer, element index and encoding section), 2 for bad usage.
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "tests/conformance/trace_replayer.h"

namespace {

constexpr char kUsage[] =
    "usage: hanabi_conformance TRACE_OR_DIR...\n"
    "\n"
    "Replays Hanabi Learning Environment traces (shared/conformance/README.md: .jsonl or\n"
    ".jsonl.gz files, or directories of them) through the engine, twice per file: dealing\n"
    "from the seeded random stream (RNG parity with HLE) and from each game's recorded deals.\n"
    "Every step's legal moves, every player's observation (canonical bit-exact, SAD within\n"
    "1e-6), cards, rewards, score, tokens, deck, terminal status and the final observations\n"
    "are compared. Exits 0 when all match, 1 at the first mismatch, 2 on bad usage.\n";

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> inputs;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (argv[i][0] == '-') {
      std::fprintf(stderr, "hanabi_conformance: unknown flag %s\n\n%s", argv[i], kUsage);
      return 2;
    }
    inputs.push_back(argv[i]);
  }
  if (inputs.empty()) {
    std::fputs(kUsage, stderr);
    return 2;
  }
  int files = 0, colour_shuffled = 0;
  long games = 0, steps = 0, observations = 0;
  for (const std::string& input : inputs) {
    auto list = hanabi::ListTraceFiles(input);
    if (!list.ok()) {
      std::fprintf(stderr, "hanabi_conformance: %s\n",
                   std::string(list.status().message()).c_str());
      return 1;
    }
    for (const std::string& file : *list) {
      auto summary = hanabi::ReplayTraceFile(file);
      if (!summary.ok()) {
        // FAILED_PRECONDITION is the engine disagreeing with the trace; anything else is a
        // trace that could not be read.
        const bool mismatch = summary.status().code() == absl::StatusCode::kFailedPrecondition;
        std::fprintf(stderr, "%s %s\n", mismatch ? "MISMATCH" : "ERROR",
                     std::string(summary.status().message()).c_str());
        return 1;
      }
      if (summary->colour_shuffled) {
        std::printf(
            "ok %s: %d games, %d steps, %ld observations, each in its observer's colours, %ld "
            "moves mapped into the acting player's colours (Other-Play)\n",
            file.c_str(), summary->games, summary->steps, summary->observations,
            summary->mapped_moves);
      } else {
        std::printf("ok %s: %d games, %d steps, %ld observations\n", file.c_str(), summary->games,
                    summary->steps, summary->observations);
      }
      ++files;
      colour_shuffled += summary->colour_shuffled ? 1 : 0;
      games += summary->games;
      steps += summary->steps;
      observations += summary->observations;
    }
  }
  std::printf("all %d trace files replay exactly: %ld games, %ld steps, %ld observations", files,
              games, steps, observations);
  if (colour_shuffled > 0) std::printf(" (%d of the files colour-shuffled)", colour_shuffled);
  std::printf("\n");
  return 0;
}
