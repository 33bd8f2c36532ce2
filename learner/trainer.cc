#include "learner/trainer.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "common/base/status_macros.h"
#include "common/model/net_options.h"
#include "common/model/torch_error.h"

namespace hanabi::learner {

LossOptions LossOptionsFor(const hanabi_sad::LearnerConfig& learner) {
  LossOptions options;
  options.n_step = learner.n_step();
  options.gamma = learner.gamma();
  options.aux_weight =
      learner.method() == hanabi_sad::LearnerConfig::SAD_AUX ? learner.aux_weight() : 0.0;
  options.squared_error = learner.td_loss() == hanabi_sad::LearnerConfig::SQUARED;
  return options;
}

std::unique_ptr<torch::optim::Optimizer> MakeOptimizer(std::vector<torch::Tensor> parameters,
                                                       const hanabi_sad::LearnerConfig& learner) {
  if (learner.optimizer() == hanabi_sad::LearnerConfig::SGD) {
    return std::make_unique<torch::optim::SGD>(std::move(parameters),
                                               torch::optim::SGDOptions(learner.learning_rate()));
  }
  return std::make_unique<torch::optim::Adam>(
      std::move(parameters),
      torch::optim::AdamOptions(learner.learning_rate()).eps(learner.adam_eps()));
}

Trainer::Trainer(const hanabi_sad::RunConfig& config, const R2d2Options& options,
                 torch::Device device)
    : config_(config), net_options_(options), device_(device), online_(options), target_(options) {
  const auto& l = config.learner();
  loss_options_ = LossOptionsFor(l);
  online_->to(device_);
  target_->to(device_);
  target_->eval();
  for (auto& p : target_->parameters()) p.set_requires_grad(false);
  SyncTarget();
  optimizer_ = MakeOptimizer(online_->parameters(), l);
}

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const hanabi_sad::RunConfig& config) {
  RETURN_IF_ERROR(ValidateRunConfig(config));
  ASSIGN_OR_RETURN(auto options, NetOptionsFor(config));
  ASSIGN_OR_RETURN(auto device, DeviceFor(config.learner().device(), "learner.device"));
  torch::manual_seed(config.learner().seed());
  return std::unique_ptr<Trainer>(new Trainer(config, options, device));
}

void Trainer::SyncTarget() {
  torch::NoGradGuard no_grad;
  auto from = online_->parameters();
  auto to = target_->parameters();
  for (size_t i = 0; i < from.size(); ++i) to[i].copy_(from[i]);
}

absl::Status Trainer::InitializeFrom(R2d2Net& net) {
  if (!net->options().SameNetwork(net_options_)) {
    return absl::FailedPreconditionError(absl::StrCat("the initial network is ",
                                                      net->options().Describe(), "; this run's is ",
                                                      net_options_.Describe()));
  }
  torch::NoGradGuard no_grad;
  auto from = net->parameters();
  auto to = online_->parameters();
  for (size_t i = 0; i < from.size(); ++i) to[i].copy_(from[i]);
  SyncTarget();
  return absl::OkStatus();
}

std::string Trainer::Fingerprint(const hanabi_sad::RunConfig& config) {
  // By meaning: the resolved game and network, not the config's text.
  std::string network = "invalid network";
  if (auto o = NetOptionsFor(config); o.ok()) {
    network = o->tabular ? absl::StrCat("table ", o->observation_size, " x ", o->num_actions)
                         : absl::StrCat("r2d2 ", o->observation_size, " -> ", o->hidden_size, " x ",
                                        o->lstm_layers, " lstm -> ", o->num_actions, ", aux slots ",
                                        o->aux_slots);
    // Only when not the defaults, so that the checkpoints of earlier runs still resume.
    if (o->fc_layers != 1) absl::StrAppend(&network, ", fc layers ", o->fc_layers);
    if (o->skip_connect) absl::StrAppend(&network, ", skip connect");
  }
  return absl::StrCat("game {", GameIdentity(config.game()), "} network {", network, "} method ",
                      hanabi_sad::LearnerConfig::Method_Name(config.learner().method()),
                      " optimizer ",
                      hanabi_sad::LearnerConfig::Optimizer_Name(config.learner().optimizer()));
}

absl::StatusOr<std::string> Trainer::Serialize(const std::string& fingerprint) {
  try {
    torch::serialize::OutputArchive archive;
    torch::serialize::OutputArchive online, target, optimizer;
    online_->save(online);
    target_->save(target);
    optimizer_->save(optimizer);
    archive.write("online", online);
    archive.write("target", target);
    archive.write("optimizer", optimizer);
    archive.write("updates", c10::IValue(updates_));
    archive.write("fingerprint", c10::IValue(fingerprint));
    // The whole run config, so tools (evaluate) can rebuild the network and its game.
    archive.write("config", c10::IValue(config_.SerializeAsString()));
    std::string bytes;
    archive.save_to([&bytes](const void* data, size_t n) {
      bytes.append(static_cast<const char*>(data), n);
      return n;
    });
    return bytes;
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("saving the trainer: ", TorchErrorMessage(e)));
  }
}

absl::Status Trainer::Restore(absl::string_view bytes, const std::string& path,
                              const std::string& fingerprint) {
  torch::serialize::InputArchive archive;
  c10::IValue stored_fingerprint, updates;
  try {
    archive.load_from(bytes.data(), bytes.size(), device_);
    archive.read("fingerprint", stored_fingerprint);
    archive.read("updates", updates);
  } catch (const std::exception& e) {
    return absl::DataLossError(
        absl::StrCat("checkpoint ", path, " cannot be read: ", TorchErrorMessage(e)));
  }
  if (!stored_fingerprint.isString() || stored_fingerprint.toStringRef() != fingerprint) {
    return absl::FailedPreconditionError(
        absl::StrCat("checkpoint ", path, " is for ",
                     stored_fingerprint.isString() ? stored_fingerprint.toStringRef() : "?",
                     "; this learner is ", fingerprint));
  }
  // Load into copies first, so a failure leaves this trainer as it was.
  R2d2Net online(net_options_), target(net_options_);
  online->to(device_);
  target->to(device_);
  auto optimizer = MakeOptimizer(online->parameters(), config_.learner());
  try {
    torch::serialize::InputArchive a, b, c;
    archive.read("online", a);
    archive.read("target", b);
    archive.read("optimizer", c);
    online->load(a);
    target->load(b);
    optimizer->load(c);
  } catch (const std::exception& e) {
    return absl::DataLossError(
        absl::StrCat("checkpoint ", path, " is damaged: ", TorchErrorMessage(e)));
  }
  for (const auto& [net, which] : {std::pair<const R2d2Net*, const char*>{&online, "online"},
                                   {&target, "target"}}) {
    if (absl::Status s = CheckParametersFinite(*net, which); !s.ok()) {
      return absl::DataLossError(absl::StrCat("checkpoint ", path, ": ", s.message()));
    }
  }
  online_ = online;
  target_ = target;
  target_->eval();
  for (auto& p : target_->parameters()) p.set_requires_grad(false);
  optimizer_ = std::move(optimizer);
  updates_ = updates.toInt();
  return absl::OkStatus();
}

absl::StatusOr<GradientStep> ComputeGradients(R2d2Net& online, R2d2Net& target,
                                              const TrainingBatch& batch,
                                              const LossOptions& options,
                                              const torch::Device& device) {
  const int64_t T = batch.obs.size(0), B = batch.obs.size(1), P = batch.obs.size(2);
  const torch::Tensor flat = batch.obs.view({T, B * P, batch.obs.size(3)});
  RETURN_IF_ERROR(CheckObservationShape(online->options(), flat));
  try {
    const torch::Tensor obs = flat.to(device);
    const torch::Tensor legal = batch.legal.to(device);
    const torch::Tensor legal_rows = legal.view({T, B * P, -1});
    GradientStep step;
    step.online = online->Forward(obs, online->InitialHidden(B * P), legal_rows);
    {
      torch::NoGradGuard no_grad;
      step.target = target->Forward(obs, target->InitialHidden(B * P), legal_rows);
    }
    EpisodeBatch in;
    in.q_online = step.online.q.view({T, B, P, -1});
    in.q_target = step.target.q.view({T, B, P, -1});
    in.legal = legal;
    in.actions = batch.actions.to(device);
    in.rewards = batch.rewards.to(device);
    in.lengths = batch.lengths.to(device);
    in.weights = batch.weights.to(device);
    if (options.aux_weight > 0) {
      in.aux_logits = step.online.aux_logits.view({T, B, P, -1, 3});
      in.aux_targets = batch.aux_targets.to(device);
    }
    auto loss = ComputeLoss(in, options);
    if (!loss.ok()) return absl::FailedPreconditionError(loss.status().message());
    step.loss = *std::move(loss);
    for (auto& p : online->parameters()) {
      if (p.grad().defined()) p.mutable_grad().zero_();
    }
    step.loss.loss.backward();
    return step;
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("training step: ", TorchErrorMessage(e)));
  }
}

double ClipGradients(R2d2Net& net, double max_norm) {
  return torch::nn::utils::clip_grad_norm_(net->parameters(), max_norm);
}

absl::Status CheckParametersFinite(const R2d2Net& net, const std::string& which) {
  try {
    torch::NoGradGuard no_grad;
    for (const auto& item : net->named_parameters()) {
      if (!torch::isfinite(item.value()).all().item<bool>()) {
        return absl::FailedPreconditionError(absl::StrCat(
            "the ", which, " network's tensor '", item.key(),
            "' holds values that are not finite (NaN or infinite)"));
      }
    }
    return absl::OkStatus();
  } catch (const std::exception& e) {
    return absl::InternalError(
        absl::StrCat("checking the ", which, " network: ", TorchErrorMessage(e)));
  }
}

absl::Status Trainer::CheckFinite() const {
  RETURN_IF_ERROR(CheckParametersFinite(online_, "online"));
  return CheckParametersFinite(target_, "target");
}

absl::StatusOr<StepStats> Trainer::Step(const TrainingBatch& batch) {
  ASSIGN_OR_RETURN(auto step, ComputeGradients(online_, target_, batch, loss_options_, device_));
  try {
    const LossResult& loss = step.loss;
    StepStats stats;
    stats.loss = loss.loss.item<double>();
    stats.td_loss = loss.td_loss.item<double>();
    stats.aux_loss = loss.aux_loss.item<double>();
    // The norm before clipping; a non-finite one (or loss) would make every parameter NaN
    // through the optimizer, and the NaN weights would reach every actor and checkpoint.
    stats.grad_norm = ClipGradients(online_, config_.learner().max_grad_norm());
    if (!std::isfinite(stats.loss) || !std::isfinite(stats.grad_norm)) {
      ++skipped_nonfinite_;
      ++consecutive_nonfinite_;
      stats.applied = false;
      return stats;
    }
    consecutive_nonfinite_ = 0;
    optimizer_->step();
    ++updates_;
    if (updates_ % config_.learner().target_sync_interval() == 0) SyncTarget();
    {
      torch::NoGradGuard no_grad;
      const int64_t T = batch.obs.size(0), P = batch.obs.size(2);
      const torch::Tensor lengths = batch.lengths.to(loss.q_taken.device());
      const torch::Tensor valid =
          (torch::arange(T, lengths.options()).unsqueeze(1) < lengths.unsqueeze(0))
              .to(loss.q_taken.dtype())
              .unsqueeze(2);
      stats.mean_q = ((loss.q_taken * valid).sum() / (valid.sum() * P)).item<double>();
    }
    stats.priorities.assign(loss.priorities.begin(), loss.priorities.end());
    return stats;
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("training step: ", TorchErrorMessage(e)));
  }
}

}  // namespace hanabi::learner
