#include "common/model/r2d2_net.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "common/base/status_macros.h"

namespace hanabi {

absl::Status R2d2Options::Validate() const {
  auto positive = [](const char* name, int64_t v) -> absl::Status {
    if (v < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("network option '", name, "' is ", v, "; it must be at least 1"));
    }
    return absl::OkStatus();
  };
  for (const auto& [name, value] :
       {std::pair<const char*, int64_t>{"observation_size", observation_size},
        {"num_actions", num_actions},
        {"hidden_size", hidden_size},
        {"lstm_layers", lstm_layers}}) {
    RETURN_IF_ERROR(positive(name, value));
  }
  if (tabular && (observation_size > kMaxTabularObservation || aux_slots > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("a tabular network takes at most ", kMaxTabularObservation,
                     " binary observation values and no auxiliary head; got ", observation_size,
                     " and ", aux_slots, " aux slots"));
  }
  if (!tabular && (fc_layers < 1 || fc_layers > 2)) {
    return absl::InvalidArgumentError(absl::StrCat("network option 'fc_layers' is ", fc_layers,
                                                   "; it must be 1 or 2 (as the reference's)"));
  }
  if (aux_slots < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("network option 'aux_slots' is ", aux_slots, "; it must be >= 0"));
  }
  return absl::OkStatus();
}

int64_t R2d2Options::NumParameters() const {
  if (tabular) return (int64_t{1} << observation_size) * num_actions;
  const int64_t h = hidden_size;
  int64_t n = observation_size * h + h;              // input layer
  n += (fc_layers - 1) * (h * h + h);                // more fully connected layers
  n += lstm_layers * (4 * h * (h + h) + 2 * 4 * h);  // LSTM: W_ih, W_hh and two biases per layer
  n += h + 1;                                        // value
  n += h * num_actions + num_actions;                // advantage
  if (aux_slots > 0) n += h * aux_slots * 3 + aux_slots * 3;
  return n;
}

std::string R2d2Options::Describe() const {
  if (tabular) return absl::StrCat("table ", observation_size, " x ", num_actions);
  return absl::StrCat("r2d2 ", observation_size, " -> ", hidden_size, " x ", lstm_layers,
                      " lstm -> ", num_actions, ", fc layers ", fc_layers,
                      skip_connect ? ", skip connect" : "", ", aux slots ", aux_slots);
}

R2d2NetImpl::R2d2NetImpl(const R2d2Options& options) : options_(options) {
  if (options.tabular) {
    // Small random entries break the ties between actions, as a tabular agent's arbitrary
    // initial greedy choice would.
    table_ = register_parameter(
        "table", 0.1 * torch::randn({int64_t{1} << options.observation_size, options.num_actions}));
    powers_ = register_buffer(
        "powers", torch::pow(2, torch::arange(options.observation_size, torch::kInt64)));
    return;
  }
  const int64_t h = options.hidden_size;
  input_ = register_module("input", torch::nn::Linear(options.observation_size, h));
  for (int64_t k = 1; k < options.fc_layers; ++k) {
    more_fc_.push_back(register_module(absl::StrCat("fc", k), torch::nn::Linear(h, h)));
  }
  lstm_ = register_module(
      "lstm", torch::nn::LSTM(torch::nn::LSTMOptions(h, h).num_layers(options.lstm_layers)));
  value_ = register_module("value", torch::nn::Linear(h, 1));
  advantage_ = register_module("advantage", torch::nn::Linear(h, options.num_actions));
  if (options.aux_slots > 0) {
    aux_ = register_module("aux", torch::nn::Linear(h, options.aux_slots * 3));
  }
}

R2d2Hidden R2d2NetImpl::InitialHidden(int64_t batch) const {
  const auto tensor_options = options_.tabular ? table_.options() : input_->weight.options();
  return {torch::zeros({options_.lstm_layers, batch, options_.hidden_size}, tensor_options),
          torch::zeros({options_.lstm_layers, batch, options_.hidden_size}, tensor_options)};
}

R2d2Output R2d2NetImpl::Forward(const torch::Tensor& obs, const R2d2Hidden& hidden,
                                const torch::Tensor& legal, Pass pass) {
  if (options_.tabular) {
    const torch::Tensor row = (obs.round().to(torch::kInt64) * powers_).sum(-1);  // [T, B]
    R2d2Output result;
    result.q = table_.index_select(0, row.flatten()).view({obs.size(0), obs.size(1), -1});
    result.value = std::get<0>(result.q.max(-1));
    result.advantage = result.q;
    result.hidden = hidden;
    return result;
  }
  torch::Tensor x = torch::relu(input_->forward(obs));  // [T, B, H]
  for (auto& fc : more_fc_) x = torch::relu(fc->forward(x));
  auto [out, state] = lstm_->forward(x, std::make_tuple(hidden.h, hidden.c));
  const torch::Tensor head = options_.skip_connect && pass == Pass::kActing ? out + x : out;
  R2d2Output result;
  result.value = value_->forward(head).squeeze(-1);  // [T, B]
  result.advantage = advantage_->forward(head);      // [T, B, A]
  // R2D2Net._duel: the mean is over all A actions with illegal ones counted as 0.
  const torch::Tensor legal_advantage = result.advantage * legal;
  result.q =
      result.value.unsqueeze(-1) + legal_advantage - legal_advantage.mean(-1, /*keepdim=*/true);
  if (!aux_.is_empty()) {
    result.aux_logits = aux_->forward(out).view({obs.size(0), obs.size(1), options_.aux_slots, 3});
  }
  result.hidden = {std::get<0>(state), std::get<1>(state)};
  return result;
}

absl::StatusOr<R2d2Net> CreateR2d2Net(const R2d2Options& options) {
  RETURN_IF_ERROR(options.Validate());
  return R2d2Net(options);
}

torch::Tensor GreedyActions(const torch::Tensor& q, const torch::Tensor& legal) {
  return ((1 + q - q.min()) * legal).argmax(-1);
}

absl::Status CheckObservationShape(const R2d2Options& options, const torch::Tensor& obs) {
  if (obs.dim() != 3 || obs.size(2) != options.observation_size) {
    std::vector<int64_t> sizes(obs.sizes().begin(), obs.sizes().end());
    return absl::FailedPreconditionError(absl::StrCat(
        "observation batch of shape [", absl::StrJoin(sizes, ", "),
        "] does not fit the network, which takes [T, B, ", options.observation_size, "]"));
  }
  return absl::OkStatus();
}

}  // namespace hanabi
