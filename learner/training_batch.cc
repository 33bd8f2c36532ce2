#include "learner/training_batch.h"

#include <algorithm>
#include <cstring>
#include <tuple>

#include "ATen/Parallel.h"
#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/hanabi/bit_fields.h"
#include "common/model/torch_error.h"
#include "common/wire/episode_validator.h"
#include "learner/importance_weights.h"

namespace hanabi::learner {

namespace {

// The number of steps of the longest episode, after checking that the three spans agree and
// that every episode fits this learner's game.
absl::StatusOr<int64_t> LongestSampledEpisode(absl::Span<const hanabi_sad::Episode* const> episodes,
                                              absl::Span<const uint64_t> keys,
                                              absl::Span<const double> probabilities,
                                              const GameShape& shape) {
  if (episodes.empty() || episodes.size() != keys.size() ||
      episodes.size() != probabilities.size()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "a training batch needs as many episodes (", episodes.size(), "), keys (", keys.size(),
        ") and probabilities (", probabilities.size(), "), at least one"));
  }
  int64_t t_max = 0;
  for (size_t i = 0; i < episodes.size(); ++i) {
    if (absl::Status s = ValidateEpisode(*episodes[i], shape, /*reason=*/nullptr); !s.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat("sampled episode ", i, " does not fit this learner's game: ", s.message()));
    }
    t_max = std::max<int64_t>(t_max, episodes[i]->num_steps());
  }
  return t_max;
}

// The tensors of a batch of `b` episodes of up to `t_max` steps. The two large ones are written
// whole by WriteEpisode (every step of an episode, zeros after its end), so they start
// uninitialized: zeroing them first was a quarter of the unpacking time.
TrainingBatch EmptyBatch(const GameShape& shape, int64_t t_max, int64_t b,
                         TrainingBatchPool* pool) {
  const int64_t P = shape.seats_per_sequence, H = shape.aux_slots;
  TrainingBatch batch;
  if (pool != nullptr) {
    std::tie(batch.obs, batch.legal) = pool->Take(t_max, b);
  } else {
    batch.obs = torch::empty({t_max, b, P, shape.observation_size});
    batch.legal = torch::empty({t_max, b, P, shape.num_actions});
  }
  batch.actions = torch::zeros({t_max, b, P}, torch::kInt64);
  batch.rewards = torch::zeros({t_max, b});
  batch.lengths = torch::zeros({b}, torch::kInt64);
  if (H > 0) batch.aux_targets = torch::full({t_max, b, P, H}, 3, torch::kInt64);
  return batch;
}

// Writes episode `e` (already validated against `shape`) as column `b` of `batch`'s
// time-major tensors.
void WriteEpisode(const Environment& env, const GameShape& shape, const hanabi_sad::Episode& e,
                  int64_t b, TrainingBatch* batch) {
  const int64_t t_max = batch->obs.size(0), B = batch->obs.size(1);
  const int64_t P = shape.seats_per_sequence, O = shape.observation_size, A = shape.num_actions;
  const int64_t W = shape.packed_words, H = shape.aux_slots;
  float* obs = batch->obs.data_ptr<float>();
  float* legal = batch->legal.data_ptr<float>();
  int64_t* actions = batch->actions.data_ptr<int64_t>();
  float* rewards = batch->rewards.data_ptr<float>();
  int64_t* aux = H > 0 ? batch->aux_targets.data_ptr<int64_t>() : nullptr;
  const int64_t T = e.num_steps();
  batch->lengths.data_ptr<int64_t>()[b] = T;
  const auto* packed = reinterpret_cast<const uint64_t*>(e.observations().data().data());
  const auto* masks = reinterpret_cast<const uint64_t*>(e.legal_masks().data().data());
  const auto* acts = reinterpret_cast<const uint8_t*>(e.actions().data().data());
  const auto* aux_in = reinterpret_cast<const uint8_t*>(e.aux_targets().data().data());
  for (int64_t t = 0; t < T; ++t) {
    float r;
    std::memcpy(&r, e.rewards().data().data() + 4 * t, sizeof(r));
    rewards[t * B + b] = r;
    for (int64_t p = 0; p < P; ++p) {
      const int64_t row = (t * B + b) * P + p;  // index into [T, B, P]
      const int64_t in = t * P + p;             // index into the episode's [T, P]
      env.UnpackObservation(absl::MakeConstSpan(packed + in * W, W),
                            absl::MakeSpan(obs + row * O, O));
      bits::ExpandBits(masks + in, 0, static_cast<int>(A), legal + row * A);
      actions[row] = acts[in];
      for (int64_t h = 0; h < H; ++h) aux[row * H + h] = aux_in[in * H + h];
    }
  }
  for (int64_t t = T; t < t_max; ++t) {  // padding after the episode's end
    const int64_t row = (t * B + b) * P;
    std::fill(obs + row * O, obs + (row + P) * O, 0.0f);
    std::fill(legal + row * A, legal + (row + P) * A, 0.0f);
  }
}

}  // namespace

std::pair<torch::Tensor, torch::Tensor> TrainingBatchPool::Take(int64_t t_max, int64_t b) {
  const int64_t P = shape_.seats_per_sequence;
  const int64_t obs_size = t_max * b * P * shape_.observation_size;
  const int64_t legal_size = t_max * b * P * shape_.num_actions;
  auto view = [&](const Buffer& buffer) {
    return std::make_pair(
        buffer.obs.narrow(0, 0, obs_size).view({t_max, b, P, shape_.observation_size}),
        buffer.legal.narrow(0, 0, legal_size).view({t_max, b, P, shape_.num_actions}));
  };
  // A free buffer (only the pool refers to its storage) that is large enough.
  for (Buffer& buffer : buffers_) {
    if (buffer.obs.storage().use_count() == 1 && buffer.legal.storage().use_count() == 1 &&
        buffer.obs.numel() >= obs_size && buffer.legal.numel() >= legal_size) {
      return view(buffer);
    }
  }
  Buffer fresh{torch::empty({obs_size}), torch::empty({legal_size})};
  if (static_cast<int>(buffers_.size()) < kMaxBuffers) {
    buffers_.push_back(fresh);
  } else {
    // Full: replace a free but too small buffer, if any, else hand this one out unpooled.
    for (Buffer& buffer : buffers_) {
      if (buffer.obs.storage().use_count() == 1 && buffer.legal.storage().use_count() == 1) {
        buffer = fresh;
        break;
      }
    }
  }
  return view(fresh);
}

namespace {

absl::StatusOr<TrainingBatch> FillTrainingBatch(
    const Environment& env, const GameShape& shape,
    absl::Span<const hanabi_sad::Episode* const> episodes, absl::Span<const uint64_t> keys,
    absl::Span<const double> probabilities, int64_t replay_size, double beta,
    TrainingBatchPool* pool, Split split) {
  ASSIGN_OR_RETURN(const int64_t t_max,
                   LongestSampledEpisode(episodes, keys, probabilities, shape));
  ASSIGN_OR_RETURN(auto weights, ImportanceWeights(probabilities, replay_size, beta));
  const int64_t B = static_cast<int64_t>(episodes.size());
  TrainingBatch batch = EmptyBatch(shape, t_max, B, pool);
  batch.weights = torch::tensor(std::vector<float>(weights.begin(), weights.end()));
  batch.keys.assign(keys.begin(), keys.end());
  auto write = [&](int64_t begin, int64_t end) {
    for (int64_t b = begin; b < end; ++b) WriteEpisode(env, shape, *episodes[b], b, &batch);
  };
  // Each episode is its own column of the tensors, so the episodes split across threads
  // without locks (the engine's unpacking is thread-safe: its belief cache is per thread).
  if (split == Split::kIntraOpThreads) {
    at::parallel_for(0, B, /*grain_size=*/1, write);
  } else {
    write(0, B);
  }
  return batch;
}

}  // namespace

absl::StatusOr<TrainingBatch> MakeTrainingBatch(
    const Environment& env, const GameShape& shape,
    absl::Span<const hanabi_sad::Episode* const> episodes, absl::Span<const uint64_t> keys,
    absl::Span<const double> probabilities, int64_t replay_size, double beta,
    TrainingBatchPool* pool, Split split) {
  // LibTorch throws where it cannot allocate a batch; the sampler's thread must get an error.
  try {
    return FillTrainingBatch(env, shape, episodes, keys, probabilities, replay_size, beta, pool,
                             split);
  } catch (const std::exception& e) {
    return TorchError("making a training batch", e);
  }
}

}  // namespace hanabi::learner
