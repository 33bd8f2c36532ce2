// The unpacker's work: MakeTrainingBatch on 64 long 2-player SAD episodes (about 60 steps
// each, padded to the longest), with fresh tensors for every batch and with a
// TrainingBatchPool that reuses them. items_per_second counts observations (steps x seats).
//
//   training_batch_benchmark [--benchmark_filter=...]
#include <random>
#include <vector>

#include "benchmark/benchmark.h"
#include "common/wire/run_config.h"
#include "learner/training_batch.h"
#include "tests/episode_fixtures.h"

namespace hanabi::learner {
namespace {

struct Fixture {
  hanabi_sad::RunConfig config;
  std::unique_ptr<Environment> env;
  GameShape shape;
  std::vector<hanabi_sad::Episode> episodes;
  std::vector<const hanabi_sad::Episode*> pointers;
  std::vector<uint64_t> keys;
  std::vector<double> probabilities;
  int64_t observations = 0;

  Fixture() {
    config = *ParseRunConfig(
        "game { kind: HANABI preset: \"Hanabi-Full\" players: 2 observation: SAD "
        "max_episode_length: 80 } learner { method: SAD }",
        "the benchmark's config");
    env = *CreateEnvironment(config.game(), 1);
    shape = *SequenceShapeOf(config);
    std::mt19937_64 rng(1);
    int64_t longest = 0;
    for (int i = 0; i < 64; ++i) {
      episodes.push_back(
          test_support::RecordLongEpisode(static_cast<HanabiEnv*>(env.get()), &rng, "bench", i));
      longest = std::max<int64_t>(longest, episodes.back().num_steps());
    }
    for (int i = 0; i < 64; ++i) {
      pointers.push_back(&episodes[i]);
      keys.push_back(i);
      probabilities.push_back(1.0 / 64);
    }
    observations = longest * 64 * shape.seats_per_sequence;
  }
};

void Run(benchmark::State& state, bool pooled) {
  static const Fixture* const f = new Fixture;
  TrainingBatchPool pool(f->shape);
  for (auto _ : state) {
    auto batch = MakeTrainingBatch(*f->env, f->shape, f->pointers, f->keys, f->probabilities, 4096,
                                   0.6, pooled ? &pool : nullptr);
    benchmark::DoNotOptimize(batch->obs.data_ptr<float>());
  }
  state.SetItemsProcessed(state.iterations() * f->observations);
}

void BM_MakeTrainingBatch(benchmark::State& state) { Run(state, false); }
void BM_MakeTrainingBatchPooled(benchmark::State& state) { Run(state, true); }
BENCHMARK(BM_MakeTrainingBatch)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MakeTrainingBatchPooled)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace hanabi::learner

BENCHMARK_MAIN();
