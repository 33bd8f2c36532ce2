#include "learner/td_loss.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"
#include "common/model/priority.h"
#include "common/model/r2d2_net.h"

namespace hanabi::learner {
namespace {

absl::Status CheckShape(const char* name, const torch::Tensor& t, std::vector<int64_t> shape) {
  std::vector<int64_t> got;
  if (t.defined()) got.assign(t.sizes().begin(), t.sizes().end());
  if (!t.defined() || got != shape) {
    return absl::InvalidArgumentError(absl::StrCat("loss input '", name, "' has shape [",
                                                   absl::StrJoin(got, ", "), "], expected [",
                                                   absl::StrJoin(shape, ", "), "]"));
  }
  return absl::OkStatus();
}

// Shifts `x` ([T, ...]) k steps earlier along time, filling the end with zeros.
torch::Tensor ShiftEarlier(const torch::Tensor& x, int64_t k) {
  const int64_t t = x.size(0);
  if (k >= t) return torch::zeros_like(x);
  return torch::cat({x.slice(0, k, t), torch::zeros_like(x.slice(0, 0, k))}, 0);
}

// R2D2Net.cross_entropy: per step and seat, the cross-entropy of each slot holding a card,
// averaged over those slots (an empty hand gives 0); then the mean over seats. [T, B].
torch::Tensor AuxCrossEntropy(const torch::Tensor& logits, const torch::Tensor& targets) {
  const torch::Tensor occupied = (targets < 3).to(logits.dtype());  // [T, B, P, H]
  const torch::Tensor log_p = torch::log_softmax(logits, -1);
  const torch::Tensor picked = log_p.gather(4, targets.clamp_max(2).unsqueeze(4)).squeeze(4);
  const torch::Tensor per_seat =
      -(picked * occupied).sum(-1) / occupied.sum(-1).clamp_min(1e-6);  // [T, B, P]
  return per_seat.mean(2);
}

// INVALID_ARGUMENT naming the first input whose shape does not fit q_online's [T, B, P, A].
absl::Status CheckLossInputs(const EpisodeBatch& b, const LossOptions& options) {
  if (!b.q_online.defined() || b.q_online.dim() != 4) {
    return absl::InvalidArgumentError("loss input 'q_online' must be [T, B, P, A]");
  }
  const int64_t T = b.q_online.size(0), B = b.q_online.size(1), P = b.q_online.size(2),
                A = b.q_online.size(3);
  for (const auto& [name, tensor, shape] :
       {std::tuple<const char*, const torch::Tensor*, std::vector<int64_t>>{
            "q_target", &b.q_target, {T, B, P, A}},
        {"legal", &b.legal, {T, B, P, A}},
        {"actions", &b.actions, {T, B, P}},
        {"rewards", &b.rewards, {T, B}},
        {"lengths", &b.lengths, {B}},
        {"weights", &b.weights, {B}}}) {
    RETURN_IF_ERROR(CheckShape(name, *tensor, shape));
  }
  if (options.n_step < 1) return absl::InvalidArgumentError("n_step must be at least 1");
  if (options.aux_weight > 0) {
    if (!b.aux_logits.defined() || b.aux_logits.dim() != 5 ||
        b.aux_logits.sizes().slice(0, 3) != b.q_online.sizes().slice(0, 3) ||
        b.aux_logits.size(4) != 3) {
      return absl::InvalidArgumentError("loss input 'aux_logits' must be [T, B, P, H, 3]");
    }
    if (auto s = CheckShape("aux_targets", b.aux_targets, {T, B, P, b.aux_logits.size(3)});
        !s.ok()) {
      return s;
    }
  }
  return absl::OkStatus();
}

// The double-DQN n-step targets (no gradient): the online network picks each step's greedy
// action, the target network evaluates it; sets r's greedy, q_target_greedy, n_step_reward,
// bootstrap and td_target. `mask` [T, B] marks the steps inside each sequence.
void DoubleDqnTargets(const EpisodeBatch& b, const LossOptions& options, const torch::Tensor& mask,
                      LossResult* r) {
  torch::NoGradGuard no_grad;
  const int64_t T = b.q_online.size(0), B = b.q_online.size(1);
  r->greedy = GreedyActions(b.q_online.detach(), b.legal);  // [T, B, P]
  r->q_target_greedy = b.q_target.gather(3, r->greedy.unsqueeze(3)).squeeze(3);
  // rela MultiStepBuffer: the n-step reward by Horner's rule in float32, newest first (the
  // rewards past a sequence's end are zero, so the sum stops at its terminal step).
  const float gamma = static_cast<float>(options.gamma);
  r->n_step_reward = torch::zeros({T, B}, b.rewards.options());
  for (int k = options.n_step - 1; k >= 0; --k) {
    r->n_step_reward = ShiftEarlier(b.rewards, k) + gamma * r->n_step_reward;
  }
  r->bootstrap = ShiftEarlier(mask, options.n_step);  // t + n < length
  // Q_target(t + n) (0 past T), summed over the seats.
  const torch::Tensor shifted = ShiftEarlier(r->q_target_greedy.sum(2), options.n_step);
  r->td_target =
      r->n_step_reward + r->bootstrap * GammaPowN(options.gamma, options.n_step) * shifted;
}

// rela aggregatePriority over each sequence's valid steps of |td_err| ([T, B]).
std::vector<float> SequencePriorities(const torch::Tensor& td_errors,
                                      const torch::Tensor& lengths) {
  const int64_t T = td_errors.size(0), B = td_errors.size(1);
  const torch::Tensor abs_delta =
      td_errors.abs().transpose(0, 1).to(torch::kCPU, torch::kFloat32).contiguous();  // [B, T]
  const torch::Tensor cpu_lengths = lengths.to(torch::kCPU, torch::kInt64).contiguous();
  std::vector<float> priorities(B);
  for (int64_t i = 0; i < B; ++i) {
    const float* row = abs_delta.data_ptr<float>() + i * T;
    priorities[i] = AggregatePriority(
        absl::MakeConstSpan(row, static_cast<size_t>(cpu_lengths.data_ptr<int64_t>()[i])));
  }
  return priorities;
}

}  // namespace

absl::StatusOr<LossResult> ComputeLoss(const EpisodeBatch& b, const LossOptions& options) {
  RETURN_IF_ERROR(CheckLossInputs(b, options));
  const int64_t T = b.q_online.size(0);
  LossResult r;
  // mask[t, b]: step t belongs to sequence b.
  const torch::Tensor steps = torch::arange(T, b.lengths.options()).unsqueeze(1);  // [T, 1]
  const torch::Tensor mask = (steps < b.lengths.unsqueeze(0)).to(b.q_online.scalar_type());
  // Q of the executed actions against the targets.
  const torch::Tensor q_taken = b.q_online.gather(3, b.actions.unsqueeze(3)).squeeze(3);
  DoubleDqnTargets(b, options, mask, &r);
  const torch::Tensor delta = (r.td_target - q_taken.sum(2)) * mask;  // [T, B]
  const torch::Tensor step_loss =
      options.squared_error
          ? 0.5 * delta.square()
          : torch::nn::functional::smooth_l1_loss(
                delta, torch::zeros_like(delta),
                torch::nn::functional::SmoothL1LossFuncOptions().reduction(torch::kNone));
  const torch::Tensor rl_loss = step_loss.sum(0);  // [B]
  torch::Tensor loss_per_sequence = rl_loss;
  r.td_loss = (rl_loss * b.weights).mean();
  r.aux_loss = torch::zeros({}, b.q_online.options());
  if (options.aux_weight > 0) {
    const torch::Tensor aux_step = AuxCrossEntropy(b.aux_logits, b.aux_targets);  // [T, B]
    const torch::Tensor aux_per_sequence = aux_step.sum(0);
    loss_per_sequence = rl_loss + options.aux_weight * aux_per_sequence;
    r.aux_loss = (aux_per_sequence * b.weights).mean();
    r.aux_step = aux_step.detach();
    r.aux_per_sequence = aux_per_sequence.detach();
  }
  r.loss = (loss_per_sequence * b.weights).mean();
  r.q_taken = q_taken.detach();
  r.td_errors = delta.detach();
  r.step_loss = step_loss.detach();
  r.rl_loss = rl_loss.detach();
  r.loss_per_sequence = loss_per_sequence.detach();
  r.priorities = SequencePriorities(r.td_errors, b.lengths);
  return r;
}

}  // namespace hanabi::learner
