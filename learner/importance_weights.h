// Prioritized replay's importance-sampling weights, as the learner applies them to a sampled
// batch: w_i = (N * P(i))^-beta, normalised by the batch's largest weight (so w <= 1).
#ifndef HANABI_SAD_LEARNER_IMPORTANCE_WEIGHTS_H_
#define HANABI_SAD_LEARNER_IMPORTANCE_WEIGHTS_H_

#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace hanabi::learner {

// `probabilities` are the SampledEpisode probabilities of one batch, `replay_size` the size
// the batch was drawn from. INVALID_ARGUMENT for an empty batch, a probability outside (0, 1],
// a replay size below 1 or beta outside [0, 1].
absl::StatusOr<std::vector<double>> ImportanceWeights(absl::Span<const double> probabilities,
                                                      int64_t replay_size, double beta);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_IMPORTANCE_WEIGHTS_H_
