#include "learner/trainer.h"

#include "absl/strings/str_cat.h"
#include "common/net_options.h"

namespace hanabi::learner {

Method MethodOf(const hanabi_sad::LearnerConfig& learner) {
  switch (learner.method()) {
    case hanabi_sad::LearnerConfig::IQL:
      return Method::kIql;
    case hanabi_sad::LearnerConfig::VDN:
      return Method::kVdn;
    case hanabi_sad::LearnerConfig::SAD_AUX:
      return Method::kSadAux;
    default:
      return Method::kSad;
  }
}

Trainer::Trainer(const hanabi_sad::RunConfig& config, const R2d2Options& options,
                 torch::Device device)
    : config_(config), net_options_(options), device_(device), online_(options), target_(options) {
  const auto& l = config.learner();
  loss_options_.method = MethodOf(l);
  loss_options_.n_step = l.n_step();
  loss_options_.gamma = l.gamma();
  loss_options_.aux_weight = l.aux_weight();
  online_->to(device_);
  target_->to(device_);
  target_->eval();
  for (auto& p : target_->parameters()) p.set_requires_grad(false);
  SyncTarget();
  optimizer_ = std::make_unique<torch::optim::Adam>(
      online_->parameters(), torch::optim::AdamOptions(l.learning_rate()).eps(l.adam_eps()));
}

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const hanabi_sad::RunConfig& config) {
  if (auto s = ValidateRunConfig(config); !s.ok()) return s;
  auto options = NetOptionsFor(config);
  if (!options.ok()) return options.status();
  auto device = DeviceFor(config.learner().device(), "learner.device");
  if (!device.ok()) return device.status();
  torch::manual_seed(config.learner().seed());
  return std::unique_ptr<Trainer>(new Trainer(config, *options, *device));
}

void Trainer::SyncTarget() {
  torch::NoGradGuard no_grad;
  auto from = online_->parameters();
  auto to = target_->parameters();
  for (size_t i = 0; i < from.size(); ++i) to[i].copy_(from[i]);
}

std::string Trainer::Fingerprint(const hanabi_sad::RunConfig& config) {
  return absl::StrCat("game {", config.game().ShortDebugString(), "} model {",
                      config.model().ShortDebugString(), "} method ",
                      hanabi_sad::LearnerConfig::Method_Name(config.learner().method()));
}

absl::Status Trainer::Save(const std::string& path, const std::string& fingerprint) {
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
    archive.save_to(path);
    return absl::OkStatus();
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("saving ", path, ": ", e.what_without_backtrace()));
  }
}

absl::Status Trainer::Load(const std::string& path, const std::string& fingerprint) {
  torch::serialize::InputArchive archive;
  c10::IValue stored_fingerprint, updates;
  try {
    archive.load_from(path, device_);
    archive.read("fingerprint", stored_fingerprint);
    archive.read("updates", updates);
  } catch (const c10::Error& e) {
    return absl::DataLossError(
        absl::StrCat("checkpoint ", path, " cannot be read: ", e.what_without_backtrace()));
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
  auto optimizer = std::make_unique<torch::optim::Adam>(
      online->parameters(), torch::optim::AdamOptions(config_.learner().learning_rate())
                                .eps(config_.learner().adam_eps()));
  try {
    torch::serialize::InputArchive a, b, c;
    archive.read("online", a);
    archive.read("target", b);
    archive.read("optimizer", c);
    online->load(a);
    target->load(b);
    optimizer->load(c);
  } catch (const c10::Error& e) {
    return absl::DataLossError(
        absl::StrCat("checkpoint ", path, " is damaged: ", e.what_without_backtrace()));
  }
  online_ = online;
  target_ = target;
  target_->eval();
  for (auto& p : target_->parameters()) p.set_requires_grad(false);
  optimizer_ = std::move(optimizer);
  updates_ = updates.toInt();
  return absl::OkStatus();
}

absl::StatusOr<StepStats> Trainer::Step(const TrainingBatch& batch) {
  const int64_t T = batch.obs.size(0), B = batch.obs.size(1), P = batch.obs.size(2);
  const torch::Tensor flat = batch.obs.view({T, B * P, batch.obs.size(3)});
  if (auto s = CheckObservationShape(net_options_, flat); !s.ok()) return s;
  try {
    const torch::Tensor obs = flat.to(device_);
    EpisodeBatch in;
    const R2d2Output online = online_->Forward(obs, online_->InitialHidden(B * P));
    in.q_online = online.q.view({T, B, P, -1});
    {
      torch::NoGradGuard no_grad;
      in.q_target = target_->Forward(obs, target_->InitialHidden(B * P)).q.view({T, B, P, -1});
    }
    in.legal = batch.legal.to(device_);
    in.actions = batch.actions.to(device_);
    in.rewards = batch.rewards.to(device_);
    in.lengths = batch.lengths.to(device_);
    in.weights = batch.weights.to(device_);
    if (loss_options_.method == Method::kSadAux) {
      in.aux_logits = online.aux_logits.view({T, B, P, -1, 3});
      in.aux_targets = batch.aux_targets.to(device_);
    }
    auto loss = ComputeLoss(in, loss_options_);
    if (!loss.ok()) return absl::FailedPreconditionError(loss.status().message());
    optimizer_->zero_grad();
    loss->loss.backward();
    const double grad_norm =
        torch::nn::utils::clip_grad_norm_(online_->parameters(), config_.learner().max_grad_norm());
    optimizer_->step();
    ++updates_;
    if (updates_ % config_.learner().target_sync_interval() == 0) SyncTarget();

    StepStats stats;
    stats.loss = loss->loss.item<double>();
    stats.td_loss = loss->td_loss.item<double>();
    stats.aux_loss = loss->aux_loss.item<double>();
    stats.grad_norm = grad_norm;
    {
      torch::NoGradGuard no_grad;
      const torch::Tensor taken = in.q_online.gather(3, in.actions.unsqueeze(3)).squeeze(3);
      const torch::Tensor valid =
          (torch::arange(T, in.lengths.options()).unsqueeze(1) < in.lengths.unsqueeze(0))
              .to(taken.dtype())
              .unsqueeze(2);
      stats.mean_q = ((taken * valid).sum() / (valid.sum() * P)).item<double>();
    }
    const torch::Tensor priorities = loss->priorities.to(torch::kCPU).to(torch::kFloat64);
    stats.priorities.assign(priorities.data_ptr<double>(), priorities.data_ptr<double>() + B);
    return stats;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("training step: ", e.what_without_backtrace()));
  }
}

}  // namespace hanabi::learner
