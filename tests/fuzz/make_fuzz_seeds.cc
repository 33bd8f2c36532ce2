// Writes the fuzz targets' seed corpora (tests/fuzz/corpus/TARGET/): valid inputs of each
// format, so that fuzzing starts from inputs that reach deep. Run again after a format change:
//   build/tests/fuzz/make_fuzz_seeds tests/fuzz/corpus
// (The run-config fuzzer also reads deploy/configs itself.)
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "common/model/model_weights.h"
#include "common/model/net_options.h"
#include "common/wire/episode_recorder.h"
#include "common/wire/episode_validator.h"
#include "replay_server/storage/replay_buffer.h"
#include "replay_server/storage/stored_episode.h"
#include "replay_server/storage/write_ahead_log.h"
#include "tests/episode_fixtures.h"
#include "tests/fuzz/fuzz_support.h"

namespace hanabi::fuzz {
namespace {

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A short episode of `game` that its validator accepts.
hanabi_sad::Episode ValidEpisode(const FuzzGame& game, uint64_t sequence) {
  std::mt19937_64 rng(sequence);
  hanabi_sad::Episode episode =
      test_support::RecordRandomEpisode(game.env.get(), &rng, "seed-actor", sequence);
  if (game.shape.seats_per_sequence == 1) episode = SeatSequence(episode, 0);
  std::string reason;
  CheckOk(ValidateEpisode(episode, game.shape, &reason), game.name + " seed episode");
  return episode;
}

void Main(const std::string& out) {
  const auto dir = [&](const std::string& target) {
    const std::string d = absl::StrCat(out, "/", target);
    std::filesystem::create_directories(d);
    return d;
  };
  const std::vector<FuzzGame>& games = FuzzGames();

  for (const FuzzGame& game : games) {
    WriteFile(absl::StrCat(dir("episode"), "/", game.name),
              ValidEpisode(game, 1).SerializeAsString());
  }

  {
    replay::ReplayBufferOptions options;
    options.capacity = 8;
    replay::ReplayBuffer buffer(options);
    CheckOk(buffer.WriteCheckpoint(dir("replay_checkpoint") + "/empty", "fuzz"),
            "empty checkpoint");
    for (uint64_t i = 1; i <= 3; ++i) {
      CheckOk(buffer.Insert(replay::StoredEpisode::Compact(ValidEpisode(games[i % 2], i))).status(),
              "insert");
    }
    CheckOk(buffer.WriteCheckpoint(dir("replay_checkpoint") + "/three", "fuzz"), "checkpoint");
  }

  {
    const std::string prefix = ScratchDir() + "/log";
    // The fuzzer's store: write_ahead_log_fuzzer.cc reads segments of the fingerprint "fuzz".
    auto log = replay::WriteAheadLog::Open(prefix, "fuzz", {});
    CheckOk(log.status(), "log");
    for (uint64_t i = 1; i <= 3; ++i) {
      CheckOk((*log)->Append(i, 0.5 * i,
                             *replay::StoredEpisode::Compact(ValidEpisode(games[i % 2], i)))
                  .status(),
              "append");
    }
    CheckOk((*log)->Sync(), "sync");
    log->reset();
    WriteFile(dir("write_ahead_log") + "/three", ReadFile(prefix + ".1"));
  }

  for (const FuzzGame& game : games) {
    auto options = NetOptionsFor(game.config);
    CheckOk(options.status(), game.name);
    auto net = CreateR2d2Net(*options);
    CheckOk(net.status(), game.name);
    auto chunks = ChunkWeights(7, 70, ExportWeights(*net), int64_t{1} << 30);
    Check(chunks.size() == 1, "one chunk");
    WriteFile(absl::StrCat(dir("weights"), "/", game.name), chunks[0].SerializeAsString());
  }

  WriteFile(dir("run_config") + "/with_overrides",
            ReadFile(absl::StrCat(HANABI_SOURCE_DIR, "/deploy/configs/sad_2p_cpu.textproto")) +
                "\n%%\nreplay.capacity=64\ngame.players=3\nmodel.hidden_size=8\n");
  std::printf("seed corpora written under %s\n", out.c_str());
}

}  // namespace
}  // namespace hanabi::fuzz

int main(int argc, char** argv) {
  // A directory, not a flag: "--help" must explain, not become a corpus of that name.
  if (argc != 2 || argv[1][0] == '-') {
    std::fprintf(stderr,
                 "usage: %s CORPUS_DIR   (tests/fuzz/corpus)\n"
                 "Writes the fuzz targets' seed inputs into CORPUS_DIR/TARGET/.\n",
                 argv[0]);
    return argc == 2 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") ? 0 : 2;
  }
  hanabi::fuzz::Main(argv[1]);
  return 0;
}
