#include "learner/td_loss.h"

#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace hanabi::learner {
namespace {

absl::Status CheckShape(const char* name, const torch::Tensor& t, std::vector<int64_t> shape) {
  std::vector<int64_t> got(t.sizes().begin(), t.sizes().end());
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

}  // namespace

absl::StatusOr<LossResult> ComputeLoss(const EpisodeBatch& b, const LossOptions& options) {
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
    if (auto s = CheckShape(name, *tensor, shape); !s.ok()) return s;
  }
  if (options.n_step < 1) return absl::InvalidArgumentError("n_step must be at least 1");
  const bool iql = options.method == Method::kIql;
  const auto float_options = b.q_online.options();

  // valid[t, b]: step t belongs to episode b.
  const torch::Tensor steps = torch::arange(T, b.lengths.options()).unsqueeze(1);  // [T, 1]
  const torch::Tensor valid = (steps < b.lengths.unsqueeze(0)).to(float_options.dtype());

  // Q of the executed actions, and the double-DQN bootstrap value of every step: the online
  // network picks the legal greedy action, the target network evaluates it.
  const torch::Tensor q_taken = b.q_online.gather(3, b.actions.unsqueeze(3)).squeeze(3);  // [T,B,P]
  torch::Tensor bootstrap;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor greedy =
        (b.q_online.detach() - (1 - b.legal) * 1e9).argmax(3, /*keepdim=*/true);
    bootstrap = b.q_target.gather(3, greedy).squeeze(3);  // [T, B, P]
  }
  torch::Tensor prediction = iql ? q_taken : q_taken.sum(2);  // [T, B, (P)]
  torch::Tensor next_value = iql ? bootstrap : bootstrap.sum(2);

  // n-step return: sum_{k<n} gamma^k r_{t+k} + gamma^n V(t+n), where V(t+n) is 0 at and past
  // the episode's end (every episode ends at a terminal step; a cut-off one scores as lost).
  torch::Tensor target = torch::zeros({T, B}, float_options);
  double discount = 1.0;
  for (int k = 0; k < options.n_step; ++k) {
    target = target + discount * ShiftEarlier(b.rewards, k);
    discount *= options.gamma;
  }
  const torch::Tensor alive_n = ShiftEarlier(valid, options.n_step);  // t + n < length
  if (iql) {
    target = target.unsqueeze(2) +
             discount * ShiftEarlier(next_value, options.n_step) * alive_n.unsqueeze(2);
  } else {
    target = target + discount * ShiftEarlier(next_value, options.n_step) * alive_n;
  }
  target = target.detach();

  const torch::Tensor mask = iql ? valid.unsqueeze(2).expand({T, B, P}) : valid;
  const torch::Tensor delta = (target - prediction) * mask;
  const torch::Tensor huber =
      torch::nn::functional::smooth_l1_loss(
          prediction * mask, target * mask,
          torch::nn::functional::SmoothL1LossFuncOptions().reduction(torch::kNone)) *
      mask;
  // Per episode: the sum over its steps (and seats for IQL), then the importance-weighted mean.
  const torch::Tensor per_episode = iql ? huber.sum(std::vector<int64_t>{0, 2}) : huber.sum(0);
  LossResult result;
  result.td_loss = (per_episode * b.weights).mean();

  {
    torch::NoGradGuard no_grad;
    const torch::Tensor abs_delta = delta.detach().abs();
    const torch::Tensor flat = iql ? abs_delta.permute({1, 0, 2}).reshape({B, T * P})
                                   : abs_delta.transpose(0, 1);  // [B, T(*P)]
    const torch::Tensor count =
        iql ? (b.lengths * P).to(float_options.dtype()) : b.lengths.to(float_options.dtype());
    result.priorities = 0.9 * std::get<0>(flat.max(1)) + 0.1 * flat.sum(1) / count;
    result.td_errors = delta.detach();
  }

  result.aux_loss = torch::zeros({}, float_options);
  if (options.method == Method::kSadAux) {
    if (!b.aux_logits.defined() || b.aux_logits.dim() != 5 ||
        b.aux_logits.sizes().slice(0, 3) != b.q_online.sizes().slice(0, 3) ||
        b.aux_logits.size(4) != 3) {
      return absl::InvalidArgumentError("loss input 'aux_logits' must be [T, B, P, H, 3]");
    }
    const int64_t H = b.aux_logits.size(3);
    if (auto s = CheckShape("aux_targets", b.aux_targets, {T, B, P, H}); !s.ok()) return s;
    // Cross-entropy per occupied slot of a valid step, averaged over those slots.
    const torch::Tensor occupied =
        (b.aux_targets < 3).to(float_options.dtype()) * valid.view({T, B, 1, 1});
    const torch::Tensor log_p = torch::log_softmax(b.aux_logits, -1);
    const torch::Tensor picked =
        log_p.gather(4, b.aux_targets.clamp_max(2).unsqueeze(4)).squeeze(4);  // [T, B, P, H]
    result.aux_loss = -(picked * occupied).sum() / occupied.sum().clamp_min(1.0);
  }
  result.loss = result.td_loss +
                (options.method == Method::kSadAux ? options.aux_weight : 0.0) * result.aux_loss;
  return result;
}

}  // namespace hanabi::learner
