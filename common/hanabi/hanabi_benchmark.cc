// Speed of the engine under random legal-move play, one thread. Every benchmark reports
// environment steps per second (items_per_second):
//   Core:          legal moves + apply + deal (HanabiEnv::Step, as the actor calls it)
//   CoreCanonical: + the acting player's canonical encoding into a preallocated float buffer
//   CoreSadAll:    + every player's SAD encoding (V0 belief and greedy-action block), which is
//                  what an actor computes each step
//   CorePackedAll: + every player's packed observation (what episodes store)
//   ...Shuffled:   the same with Other-Play's colour permutations (shuffle_color): each
//                  observation rearranged into its player's colours, moves mapped back
//
//   hanabi_benchmark [--benchmark_filter=...] [--benchmark_format=json]
#include <cstdint>
#include <memory>
#include <vector>

#include "benchmark/benchmark.h"
#include "common/hanabi/hanabi_env.h"

namespace hanabi {
namespace {

// A small fast generator for the move choice, so the benchmark measures the engine.
struct XorShift {
  uint64_t s = 0x9e3779b97f4a7c15ull;
  uint32_t operator()() {
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    return static_cast<uint32_t>(s >> 32);
  }
};

// Portable popcount (the default build targets baseline x86-64, where the builtin is a call).
int PopCount64(uint64_t x) {
  x = x - ((x >> 1) & 0x5555555555555555ull);
  x = (x & 0x3333333333333333ull) + ((x >> 2) & 0x3333333333333333ull);
  x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0full;
  return static_cast<int>((x * 0x0101010101010101ull) >> 56);
}

int RandomLegal(uint64_t legal, XorShift* rng) {
  const int n = PopCount64(legal);
  int k = static_cast<int>((static_cast<uint64_t>((*rng)()) * n) >> 32);
  while (k-- > 0) legal &= legal - 1;
  return __builtin_ctzll(legal);
}

enum class Work { kCore, kCanonical, kSadAll, kPackedAll };

void Run(benchmark::State& bench, Work work, bool shuffle = false) {
  HanabiEnvOptions options;
  options.shuffle_color = shuffle;
  options.params.players = static_cast<int>(bench.range(0));
  options.params.seed = 1;
  options.observation =
      work == Work::kCanonical ? ObservationKind::kCanonical : ObservationKind::kSad;
  options.max_episode_length = 0;
  auto created = HanabiEnv::Create(options);
  if (!created.ok()) {
    bench.SkipWithError(std::string(created.status().message()).c_str());
    return;
  }
  HanabiEnv& env = **created;
  const int players = env.NumPlayers();
  std::vector<float> canonical(env.encoder().layout().canonical_len);
  std::vector<float> sad(static_cast<size_t>(players) * env.ObservationSize());
  std::vector<uint64_t> packed(static_cast<size_t>(players) * env.PackedObservationWords());
  XorShift rng;
  env.Reset();
  int64_t steps = 0;
  for (auto _ : bench) {
    if (env.Terminal()) env.Reset();
    // The acting player's moves in its own colours under shuffle_color.
    const uint64_t legal =
        shuffle ? env.LegalActions(env.CurrentPlayer()) : env.state().LegalMoves();
    const int move = RandomLegal(legal, &rng);
    if (!env.Step(move, move).ok()) bench.SkipWithError("illegal move");
    switch (work) {
      case Work::kCore:
        break;
      case Work::kCanonical:
        env.encoder().EncodeCanonical(env.state(), env.CurrentPlayer(), absl::MakeSpan(canonical));
        benchmark::DoNotOptimize(canonical.data());
        break;
      case Work::kSadAll:
        env.WriteAllObservations(absl::MakeSpan(sad));
        benchmark::DoNotOptimize(sad.data());
        break;
      case Work::kPackedAll:
        for (int p = 0; p < players; ++p) {
          env.WritePackedObservation(
              p, absl::MakeSpan(packed).subspan(p * env.PackedObservationWords(),
                                                env.PackedObservationWords()));
        }
        benchmark::DoNotOptimize(packed.data());
        break;
    }
    ++steps;
  }
  bench.SetItemsProcessed(steps);
}

void BM_Core(benchmark::State& s) { Run(s, Work::kCore); }
void BM_CoreCanonical(benchmark::State& s) { Run(s, Work::kCanonical); }
void BM_CoreSadAll(benchmark::State& s) { Run(s, Work::kSadAll); }
void BM_CorePackedAll(benchmark::State& s) { Run(s, Work::kPackedAll); }
void BM_CoreSadAllShuffled(benchmark::State& s) { Run(s, Work::kSadAll, true); }
void BM_CorePackedAllShuffled(benchmark::State& s) { Run(s, Work::kPackedAll, true); }

BENCHMARK(BM_Core)->Arg(2)->Arg(5);
BENCHMARK(BM_CoreCanonical)->Arg(2)->Arg(5);
BENCHMARK(BM_CoreSadAll)->Arg(2)->Arg(5);
BENCHMARK(BM_CorePackedAll)->Arg(2)->Arg(5);
BENCHMARK(BM_CoreSadAllShuffled)->Arg(2)->Arg(5);
BENCHMARK(BM_CorePackedAllShuffled)->Arg(2)->Arg(5);

}  // namespace
}  // namespace hanabi

BENCHMARK_MAIN();
