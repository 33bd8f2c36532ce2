// Turns a sampled batch of episodes (wire form, packed observations) into the float tensors
// of one training step, with the engine's own unpacking, so the learner sees exactly what the
// actor fed its network.
#ifndef HANABI_SAD_LEARNER_TRAINING_BATCH_H_
#define HANABI_SAD_LEARNER_TRAINING_BATCH_H_

#include <cstdint>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "common/hanabi/environment.h"
#include "common/wire/run_config.h"
#include "proto/episode.pb.h"
#include "torch/torch.h"

namespace hanabi::learner {

// B sequences padded to the longest, T steps; P seats each (the game's players, or 1 for IQL's
// seat sequences: GameShape::seats_per_sequence); O floats per observation; A actions.
struct TrainingBatch {
  torch::Tensor obs;           // [T, B, P, O] float32
  torch::Tensor legal;         // [T, B, P, A] float32, 1 = legal
  torch::Tensor actions;       // [T, B, P] int64, executed
  torch::Tensor rewards;       // [T, B] float32, zero past each episode's end
  torch::Tensor lengths;       // [B] int64
  torch::Tensor weights;       // [B] float32 importance weights
  torch::Tensor aux_targets;   // [T, B, P, H] int64 (3 = empty slot), undefined without aux
  std::vector<uint64_t> keys;  // replay keys, for the priority update
};

// Reuses the two large tensors of earlier batches (observations and legal masks: 34 MB for
// 64 episodes of the paper's 2-player game) once nothing holds them any more. A fresh tensor
// of that size is mapped from the kernel at each allocation, so writing it page-faults on
// every 4 KB page, which cost the unpacker about half its time; a reused one is already
// resident. A buffer is taken again only when the pool holds the last reference to its storage
// (the trainer and every view of it have let go), so a batch in flight is never overwritten.
// Used by one thread at a time (the pipeline's unpacking).
class TrainingBatchPool {
 public:
  explicit TrainingBatchPool(const GameShape& shape) : shape_(shape) {}
  // Uninitialized [t_max, b, P, O] observations and [t_max, b, P, A] legal masks.
  std::pair<torch::Tensor, torch::Tensor> Take(int64_t t_max, int64_t b);

  // At most this many buffers are kept (the pipeline holds about three batches at once).
  static constexpr int kMaxBuffers = 6;

 private:
  struct Buffer {
    torch::Tensor obs, legal;  // flat, of their capacity
  };
  const GameShape shape_;
  std::vector<Buffer> buffers_;
};

// Where MakeTrainingBatch writes the episodes: all on the calling thread, or split across
// LibTorch's intra-op threads (at::parallel_for; the caller must be the only thread using
// them at the time, as LibTorch's pool is not made to be shared by concurrent callers).
enum class Split { kCallingThread, kIntraOpThreads };

// `env` supplies the observation unpacking of the run's game. FAILED_PRECONDITION naming the
// mismatch when an episode does not fit the game (a replay server serving another game);
// INVALID_ARGUMENT for mismatched argument lengths or bad probabilities. With a `pool` the
// large tensors come from it.
absl::StatusOr<TrainingBatch> MakeTrainingBatch(
    const Environment& env, const GameShape& shape,
    absl::Span<const hanabi_sad::Episode* const> episodes, absl::Span<const uint64_t> keys,
    absl::Span<const double> probabilities, int64_t replay_size, double beta,
    TrainingBatchPool* pool = nullptr, Split split = Split::kCallingThread);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_TRAINING_BATCH_H_
