// The learner's loss for a batch of whole episodes: n-step double-DQN targets, Huber TD loss
// over each episode's valid steps weighted by the importance weights, the new per-episode
// priorities, and SAD + aux's auxiliary card-status cross-entropy. The four methods differ
// only in how seats combine:
//   IQL:            every seat's own Q(s^p, a^p) is a separate prediction of the shared return;
//   VDN, SAD:       the joint Q is the sum over seats of each seat's Q for its action (waiting
//                   seats took the no-op); SAD differs from VDN only in its input;
//   SAD + aux:      SAD's loss plus aux_weight times the auxiliary loss.
// Pure tensor math on any device; no state.
#ifndef HANABI_SAD_LEARNER_TD_LOSS_H_
#define HANABI_SAD_LEARNER_TD_LOSS_H_

#include "absl/status/statusor.h"
#include "torch/torch.h"

namespace hanabi::learner {

enum class Method { kIql, kVdn, kSad, kSadAux };

struct LossOptions {
  Method method = Method::kSad;
  int n_step = 3;
  double gamma = 0.999;
  double aux_weight = 0.25;
};

// B episodes padded to T steps; P seats; A actions. Padding steps (t >= length) must hold zero
// rewards; their other entries are ignored.
struct EpisodeBatch {
  torch::Tensor q_online;     // [T, B, P, A] the online network's Q at every step
  torch::Tensor q_target;     // [T, B, P, A] the target network's Q
  torch::Tensor legal;        // [T, B, P, A] 1 = legal
  torch::Tensor actions;      // [T, B, P] int64, the executed actions
  torch::Tensor rewards;      // [T, B] the team reward of each step
  torch::Tensor lengths;      // [B] int64, steps of each episode (each ends at a terminal step)
  torch::Tensor weights;      // [B] importance weights
  torch::Tensor aux_logits;   // [T, B, P, H, 3], only for kSadAux
  torch::Tensor aux_targets;  // [T, B, P, H] int64: 0 playable, 1 discardable, 2 unknown, 3 empty
};

struct LossResult {
  torch::Tensor loss;        // scalar, what the optimizer minimises
  torch::Tensor td_loss;     // scalar
  torch::Tensor aux_loss;    // scalar (zero unless kSadAux)
  torch::Tensor priorities;  // [B], detached: 0.9 max_t |delta| + 0.1 mean_t |delta|
  torch::Tensor td_errors;   // [T, B] (VDN, SAD) or [T, B, P] (IQL), detached, zero on padding
};

// INVALID_ARGUMENT naming the tensor whose shape or type does not fit the batch.
absl::StatusOr<LossResult> ComputeLoss(const EpisodeBatch& batch, const LossOptions& options);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_TD_LOSS_H_
