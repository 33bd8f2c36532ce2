// One learner's networks and optimizer: the online and target R2D2 networks, Adam or SGD,
// gradient clipping and the periodic target sync, applied to training batches with the
// configured method's loss. Used by one thread; Step and the accessors must not run concurrently.
#ifndef HANABI_SAD_LEARNER_TRAINER_H_
#define HANABI_SAD_LEARNER_TRAINER_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "common/model/r2d2_net.h"
#include "common/wire/run_config.h"
#include "learner/td_loss.h"
#include "learner/training_batch.h"
#include "torch/torch.h"

namespace hanabi::learner {

struct StepStats {
  // False for a step skipped because its loss or gradient norm was not finite: nothing was
  // applied, and `priorities` is empty (the batch keeps the priorities it had).
  bool applied = true;
  double loss = 0;
  double td_loss = 0;
  double aux_loss = 0;
  double mean_q = 0;               // Q of the executed actions over valid steps
  double grad_norm = 0;            // before clipping
  std::vector<double> priorities;  // per sequence, in batch order
};

// The reference's learner step up to the optimizer (selfplay.py, R2D2Agent.loss): both
// networks over the batch's sequences from the zero state ([T, B*P] rows), the loss, and its
// gradient in `online`'s parameters' .grad (zeroed first; nothing is clipped or applied).
// FAILED_PRECONDITION when the batch does not fit the networks; INTERNAL for a LibTorch
// failure (with its message).
struct GradientStep {
  R2d2Output online;  // [T, B*P, ...]
  R2d2Output target;  // [T, B*P, ...], no gradient
  LossResult loss;
};
absl::StatusOr<GradientStep> ComputeGradients(R2d2Net& online, R2d2Net& target,
                                              const TrainingBatch& batch,
                                              const LossOptions& options,
                                              const torch::Device& device);

// clip_grad_norm_ over `net`'s parameters: scales the gradients to a total 2-norm of at most
// `max_norm` and returns the norm before clipping.
double ClipGradients(R2d2Net& net, double max_norm);

class Trainer {
 public:
  // INVALID_ARGUMENT for a config that does not validate; UNAVAILABLE for a device this build
  // cannot use (for example cuda on Debian's CPU LibTorch).
  static absl::StatusOr<std::unique_ptr<Trainer>> Create(const hanabi_sad::RunConfig& config);

  // One update. FAILED_PRECONDITION when the batch does not fit the network; INTERNAL for a
  // LibTorch failure (with its message). A step whose loss or gradient norm is not finite is
  // skipped (OK, stats.applied false): the optimizer does not step, the update count does not
  // move, and it is counted.
  absl::StatusOr<StepStats> Step(const TrainingBatch& batch);

  int64_t updates() const { return updates_; }
  // Steps skipped as not finite since this trainer was made, and how many of the latest steps
  // in a row were (0 after a step that was applied).
  int64_t skipped_nonfinite_steps() const { return skipped_nonfinite_; }
  int64_t consecutive_nonfinite_steps() const { return consecutive_nonfinite_; }
  // OK when every parameter of both networks is finite; FAILED_PRECONDITION naming the first
  // tensor that is not. What the learner checks before it publishes or checkpoints.
  absl::Status CheckFinite() const;

  // Everything a resumed run needs, as LibTorch's archive in memory: both networks, the
  // optimizer's moments, the update count, `fingerprint` (what the networks are for) and the
  // run config. learner/checkpoints.h writes it to files. INTERNAL for a LibTorch failure.
  absl::StatusOr<std::string> Serialize(const std::string& fingerprint);
  // Takes the state of an archive Serialize made (`source` names it in errors):
  // FAILED_PRECONDITION naming both fingerprints when they differ, DATA_LOSS for an archive
  // LibTorch cannot read or whose networks hold values that are not finite (a diverged run's);
  // the trainer is unchanged on error.
  absl::Status Restore(absl::string_view archive, const std::string& source,
                       const std::string& fingerprint);
  // Game, model, method and optimizer: what a checkpoint must match (an optimizer's state does
  // not load into another kind).
  static std::string Fingerprint(const hanabi_sad::RunConfig& config);
  const LossOptions& loss_options() const { return loss_options_; }
  // Starts both networks from `net`'s parameters (learner.init_from); FAILED_PRECONDITION
  // naming both networks when `net` is not this trainer's network.
  absl::Status InitializeFrom(R2d2Net& net);
  R2d2Net& online() { return online_; }
  const R2d2Net& online() const { return online_; }
  R2d2Net& target() { return target_; }
  const torch::Device& device() const { return device_; }
  const R2d2Options& net_options() const { return net_options_; }

 private:
  Trainer(const hanabi_sad::RunConfig& config, const R2d2Options& options, torch::Device device);
  void SyncTarget();

  const hanabi_sad::RunConfig config_;
  const R2d2Options net_options_;
  torch::Device device_;
  LossOptions loss_options_;
  R2d2Net online_;
  R2d2Net target_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  int64_t updates_ = 0;
  int64_t skipped_nonfinite_ = 0;
  int64_t consecutive_nonfinite_ = 0;
};

// OK when every parameter of `net` is finite; FAILED_PRECONDITION naming `which` and the first
// tensor that is not.
absl::Status CheckParametersFinite(const R2d2Net& net, const std::string& which);

// The loss of the config's method: its n-step return, and the auxiliary task for SAD_AUX.
LossOptions LossOptionsFor(const hanabi_sad::LearnerConfig& learner);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_TRAINER_H_
