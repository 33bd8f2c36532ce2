// Forward passes of the paper's network on the CPU (or the device LibTorch was built for):
// acting (one step, carried hidden state, batch of B observations) and training (a whole
// 80-step episode batch from the zero state). items_per_second counts observations.
//
//   r2d2_net_benchmark [--benchmark_filter=...]
#include "benchmark/benchmark.h"
#include "common/model/r2d2_net.h"

namespace hanabi {
namespace {

R2d2Net PaperNet() {
  R2d2Options o;
  o.observation_size = 838;  // 2-player SAD
  o.num_actions = 21;
  o.aux_slots = 5;
  return *CreateR2d2Net(o);
}

void BM_ActingStep(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  R2d2Net net = PaperNet();
  const int64_t batch = state.range(0);
  const torch::Tensor obs = torch::rand({1, batch, 838});
  const torch::Tensor legal = torch::ones({1, batch, 21});
  R2d2Hidden hidden = net->InitialHidden(batch);
  for (auto _ : state) {
    auto out = net->Forward(obs, hidden, legal);
    hidden = out.hidden;
    benchmark::DoNotOptimize(out.q.data_ptr<float>());
  }
  state.SetItemsProcessed(state.iterations() * batch);
}
BENCHMARK(BM_ActingStep)->Arg(80)->Arg(160)->Unit(benchmark::kMillisecond);

void BM_TrainingUnroll(benchmark::State& state) {
  torch::NoGradGuard no_grad;
  R2d2Net net = PaperNet();
  const int64_t batch = state.range(0);
  const torch::Tensor obs = torch::rand({80, batch, 838});
  const torch::Tensor legal = torch::ones({80, batch, 21});
  for (auto _ : state) {
    auto out = net->Forward(obs, net->InitialHidden(batch), legal);
    benchmark::DoNotOptimize(out.q.data_ptr<float>());
  }
  state.SetItemsProcessed(state.iterations() * batch * 80);
}
BENCHMARK(BM_TrainingUnroll)->Arg(64)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace hanabi

BENCHMARK_MAIN();
