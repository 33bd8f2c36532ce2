// The recurrent Q-network of the SAD paper (R2D2-style, its appendix): Linear(obs, 512) + ReLU,
// a 2-layer LSTM of 512 units, dueling heads (value Linear(512, 1), advantage Linear(512, A),
// Q = V + A - mean(A)) and, for SAD + aux, a head Linear(512, slots * 3) predicting each own
// card's status (playable / discardable / unknown). Sizes are options; the paper's are the
// defaults. Shared by the actor and the learner.
//
// One forward pass serves both: acting feeds one step ([1, B, obs]) and carries the hidden
// state; training feeds a whole episode ([T, B, obs]) from the zero state (episodes are stored
// whole, so no burn-in is needed). A module is used by one thread at a time.
//
// The tabular option replaces all of it with a lookup table of Q-values, one row per distinct
// binary observation (the paper's tabular agents for the matrix game): the same interface, no
// memory (the hidden state passes through unchanged).
#ifndef HANABI_SAD_COMMON_MODEL_R2D2_NET_H_
#define HANABI_SAD_COMMON_MODEL_R2D2_NET_H_

#include <cstdint>
#include <exception>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/wire/model_limits.h"
#include "torch/torch.h"

namespace hanabi {

struct R2d2Options {
  int64_t observation_size = 0;
  int64_t num_actions = 0;  // with the no-op
  int64_t hidden_size = 512;
  int64_t lstm_layers = 2;
  int64_t aux_slots = 0;  // 0: no auxiliary head
  // Linear + ReLU layers before the LSTM (1 or 2), and the acting-only skip connection (see
  // Pass): the shapes of the reference's R2D2Net (num_fc_layer, skip_connect).
  int64_t fc_layers = 1;
  bool skip_connect = false;
  // A Q-table over observations of at most kMaxTabularObservation binary values.
  bool tabular = false;

  // INVALID_ARGUMENT naming the bad option.
  absl::Status Validate() const;
  // Number of parameters of the network these options describe.
  int64_t NumParameters() const;
  // "r2d2 838 -> 512 x 2 lstm -> 21, fc layers 1, aux slots 0" (or the table's), for errors.
  std::string Describe() const;
  bool SameNetwork(const R2d2Options& other) const { return Describe() == other.Describe(); }
};

struct R2d2Hidden {
  torch::Tensor h;  // [layers, B, hidden]
  torch::Tensor c;  // [layers, B, hidden]
};

struct R2d2Output {
  // [T, B, A]: the dueled Q, v + a*legal - sum_A(a*legal)/A (an illegal action gets v - mean).
  torch::Tensor q;
  torch::Tensor value;       // [T, B]: the dueling value head
  torch::Tensor advantage;   // [T, B, A]: the advantage head, before dueling (tabular: q)
  torch::Tensor aux_logits;  // [T, B, slots, 3], undefined without the auxiliary head
  R2d2Hidden hidden;         // the state after the last step
};

// Which pass Forward makes. They differ only with skip_connect, which the reference applies
// when acting (R2D2Net.act feeds the advantage head the top LSTM layer's output plus the fully
// connected layers') and not in training (R2D2Net.forward, which also gives the priorities).
// Acting with it, both heads take that sum; the greedy action depends on the advantage only.
enum class Pass { kTraining, kActing };

class R2d2NetImpl : public torch::nn::Module {
 public:
  explicit R2d2NetImpl(const R2d2Options& options);

  const R2d2Options& options() const { return options_; }
  // The zero state for a batch of B sequences, on the module's device.
  R2d2Hidden InitialHidden(int64_t batch) const;
  // obs [T, B, observation_size] and legal [T, B, num_actions] (float32 0/1, the module's
  // device). The mask enters the dueling head, as in the reference: the mean of the advantage
  // counts illegal actions as 0 and divides by all A.
  R2d2Output Forward(const torch::Tensor& obs, const R2d2Hidden& hidden, const torch::Tensor& legal,
                     Pass pass = Pass::kTraining);

 private:
  R2d2Options options_;
  torch::nn::Linear input_{nullptr};
  std::vector<torch::nn::Linear> more_fc_;  // fc_layers - 1 more, registered fc1, fc2, ...
  torch::nn::LSTM lstm_{nullptr};
  torch::nn::Linear value_{nullptr};
  torch::nn::Linear advantage_{nullptr};
  torch::nn::Linear aux_{nullptr};
  torch::Tensor table_;   // tabular: [2^observation_size, num_actions]
  torch::Tensor powers_;  // tabular: [observation_size], 2^i, the row of an observation
};
TORCH_MODULE(R2d2Net);

// The network, or INVALID_ARGUMENT for bad options.
absl::StatusOr<R2d2Net> CreateR2d2Net(const R2d2Options& options);

// The reference's greedy action (R2D2Agent.greedy_act, R2D2Net.forward):
// argmax_A((1 + q - min(q)) * legal), where min(q) is one scalar over the whole tensor. Every
// legal entry is then >= 1 and every illegal one 0, so illegal actions never win; ties go to
// the first index; a row with no legal action (padding) gives 0. legal [.., A], 1 = legal.
torch::Tensor GreedyActions(const torch::Tensor& q, const torch::Tensor& legal);

// Checks an observation batch against the network: FAILED_PRECONDITION naming the shapes when
// it does not match (a batch from another game or encoding).
absl::Status CheckObservationShape(const R2d2Options& options, const torch::Tensor& obs);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_MODEL_R2D2_NET_H_
