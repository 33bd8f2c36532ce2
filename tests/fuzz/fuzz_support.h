// What the fuzz targets share: the games they try inputs against, a scratch directory for the
// targets that read files, and a check that stops the fuzzer on a broken property.
#ifndef HANABI_SAD_TESTS_FUZZ_FUZZ_SUPPORT_H_
#define HANABI_SAD_TESTS_FUZZ_FUZZ_SUPPORT_H_

#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "common/hanabi/environment.h"
#include "common/wire/run_config.h"
#include "proto/run_config.pb.h"

namespace hanabi::fuzz {

struct FuzzGame {
  std::string name;
  hanabi_sad::RunConfig config;
  GameShape shape;  // of the run's replay entries (SequenceShapeOf)
  std::unique_ptr<Environment> env;
};

// Three runs from deploy/configs: SAD with the auxiliary task (2 players), IQL (3 players,
// seat sequences) and SAD on the matrix game, each with a 16-unit network so that their
// weights are small. Built once; aborts when a config does not load (a broken fuzzer).
const std::vector<FuzzGame>& FuzzGames();

// A directory of this process's own, removed at exit.
const std::string& ScratchDir();

// Writes `bytes` to `path`, replacing it; aborts on failure.
void WriteFile(const std::string& path, const std::string& bytes);

// Aborts (a crash libFuzzer reports, with the input) when `condition` is false.
void Check(bool condition, const std::string& what);
void CheckOk(const absl::Status& status, const std::string& what);

}  // namespace hanabi::fuzz

#endif  // HANABI_SAD_TESTS_FUZZ_FUZZ_SUPPORT_H_
