// The learner's loss for a batch of sequences, as the reference computes it
// (facebookresearch/hanabi_SAD pyhanabi/r2d2.py, R2D2Agent.td_error / loss / aux_task_*, and
// rela's aggregatePriority): n-step double-DQN targets, the Huber TD loss summed over each
// sequence's valid steps, SAD + aux's card-status cross-entropy added per sequence, then the
// importance-weighted mean, and the new per-sequence priorities.
//
// A sequence holds P seats. VDN, SAD and SAD + aux train on whole episodes (P = the game's
// players) with the joint Q as the sum over seats of each seat's Q for its action (waiting
// seats took the no-op). IQL trains on seat sequences, as the reference does (every seat's
// view of an episode is its own replay entry): P = 1, the seat's own Q(s, a) predicts the team
// return. SAD differs from VDN only in its input.
//
// Pure tensor math on any device (the priorities are computed on the CPU); no state.
#ifndef HANABI_SAD_LEARNER_TD_LOSS_H_
#define HANABI_SAD_LEARNER_TD_LOSS_H_

#include <vector>

#include "absl/status/statusor.h"
#include "torch/torch.h"

namespace hanabi::learner {

struct LossOptions {
  int n_step = 3;
  double gamma = 0.999;
  // Weight of the auxiliary loss, the reference's pred_weight: 0 for no auxiliary task (IQL,
  // VDN, SAD), 0.25 for SAD + aux.
  double aux_weight = 0;
  // Each step's loss: false the reference's smooth L1 (Huber), true d^2 / 2.
  bool squared_error = false;
};

// B sequences padded to T steps; P seats (1 for IQL); A actions. Padding steps (t >= length)
// must hold zero rewards and empty aux slots; their other entries are ignored.
struct EpisodeBatch {
  torch::Tensor q_online;     // [T, B, P, A] the online network's dueled Q at every step
  torch::Tensor q_target;     // [T, B, P, A] the target network's
  torch::Tensor legal;        // [T, B, P, A] 1 = legal
  torch::Tensor actions;      // [T, B, P] int64, the executed actions
  torch::Tensor rewards;      // [T, B] the team reward of each step (not yet n-step summed)
  torch::Tensor lengths;      // [B] int64, steps of each sequence (each ends at a terminal step)
  torch::Tensor weights;      // [B] importance weights
  torch::Tensor aux_logits;   // [T, B, P, H, 3], only with aux_weight > 0
  torch::Tensor aux_targets;  // [T, B, P, H] int64: 0 playable, 1 discardable, 2 unknown, 3 empty
};

// Every quantity of the reference's learner step, under its name there (in brackets).
struct LossResult {
  torch::Tensor loss;      // scalar, what the optimizer minimises: mean_b(loss_per_sequence * w)
  torch::Tensor td_loss;   // scalar, mean_b(rl_loss * w), for the logs
  torch::Tensor aux_loss;  // scalar, mean_b(aux_per_sequence * w) (zero without aux)
  // Detached intermediates.
  torch::Tensor q_taken;            // [T, B, P] Q of the executed action (qa_online)
  torch::Tensor greedy;             // [T, B, P] int64, the online greedy action (greedy_a_online)
  torch::Tensor q_target_greedy;    // [T, B, P] target Q at it (qa_target)
  torch::Tensor n_step_reward;      // [T, B] (reward)
  torch::Tensor bootstrap;          // [T, B] 1 where step t + n is in the sequence (bootstrap)
  torch::Tensor td_target;          // [T, B] (td_target)
  torch::Tensor td_errors;          // [T, B], zero on padding (td_err)
  torch::Tensor step_loss;          // [T, B] Huber or d^2 / 2 (rl_loss_step)
  torch::Tensor rl_loss;            // [B] (rl_loss)
  torch::Tensor aux_step;           // [T, B] (aux_xent_step), undefined without aux
  torch::Tensor aux_per_sequence;   // [B] (aux_loss), undefined without aux
  torch::Tensor loss_per_sequence;  // [B] before importance weighting (loss_per_seq)
  std::vector<float> priorities;    // [B] (priority), see common/priority.h
};

// INVALID_ARGUMENT naming the tensor whose shape or type does not fit the batch.
absl::StatusOr<LossResult> ComputeLoss(const EpisodeBatch& batch, const LossOptions& options);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_TD_LOSS_H_
