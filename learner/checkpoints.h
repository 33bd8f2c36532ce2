// The learner's checkpoint directory: checkpoint-<updates>.pt files written atomically (a
// temporary file renamed into place), the newest few kept.
#ifndef HANABI_SAD_LEARNER_CHECKPOINTS_H_
#define HANABI_SAD_LEARNER_CHECKPOINTS_H_

#include <string>

#include "absl/status/statusor.h"
#include "learner/trainer.h"

namespace hanabi::learner {

// Writes the trainer's state as checkpoint-<updates>.pt and deletes all but the newest `keep`.
absl::Status WriteCheckpoint(const std::string& dir, int keep, const std::string& fingerprint,
                             Trainer* trainer);

// Loads the newest checkpoint in `dir`: false when there is none. Errors as Trainer::Load.
absl::StatusOr<bool> RestoreNewestCheckpoint(const std::string& dir, const std::string& fingerprint,
                                             Trainer* trainer);

// The trained (online) network of a checkpoint with the run config it was trained with, for
// evaluation. `path` is a checkpoint file or a checkpoint directory (its newest). NOT_FOUND when
// there is none; DATA_LOSS when the file cannot be read.
struct CheckpointPolicy {
  hanabi_sad::RunConfig config;
  R2d2Net net{nullptr};
  int64_t updates = 0;
  std::string path;  // the file read
};
absl::StatusOr<CheckpointPolicy> ReadCheckpointPolicy(const std::string& path);

}  // namespace hanabi::learner

#endif  // HANABI_SAD_LEARNER_CHECKPOINTS_H_
