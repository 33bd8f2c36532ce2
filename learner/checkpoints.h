// The learner's checkpoint directory: checkpoint-<updates>.pt files written atomically and
// durably (a temporary file fsynced, renamed into place, the directory fsynced), the newest few
// kept: an older one is deleted only once a newer one is durable.
#ifndef HANABI_SAD_LEARNER_CHECKPOINTS_H_
#define HANABI_SAD_LEARNER_CHECKPOINTS_H_

#include <string>

#include "absl/status/statusor.h"
#include "learner/trainer.h"

namespace hanabi::learner {

// Writes the trainer's state as checkpoint-<updates>.pt and deletes all but the newest `keep`.
absl::Status WriteCheckpoint(const std::string& dir, int keep, const std::string& fingerprint,
                             Trainer* trainer);

// Loads the newest readable checkpoint in `dir`: false when there is none. A newest one that
// cannot be read (DATA_LOSS) falls back to the one before it, saying so in the log; DATA_LOSS
// when none can be read. Other errors as Trainer::Load (FAILED_PRECONDITION for another run's).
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
