// The learner's checkpoint directory: checkpoint-<updates>.pt files written atomically and
// durably (a temporary file fsynced, renamed into place, the directory fsynced), the newest few
// kept: an older one is deleted only once a newer one is durable, and the deletion is made
// durable too. Every file operation goes through a FileSystem (common/files/file_system.h), so
// that a test can run it over a file layer that crashes (checkpoints_test).
//
// A file is LibTorch's archive of the trainer (Trainer::Serialize), then the magic "HSADCKP1"
// and a CRC-32 of everything before it: LibTorch does not check its archive's checksums, so a
// flipped bit inside a tensor would load as other weights. A file without the magic is of the
// version before it, and is read as it is.
#ifndef HANABI_SAD_LEARNER_CHECKPOINTS_H_
#define HANABI_SAD_LEARNER_CHECKPOINTS_H_

#include <string>

#include "absl/status/statusor.h"
#include "common/files/file_system.h"
#include "learner/trainer.h"

namespace hanabi::learner {

// Writes `archive` (Trainer::Serialize's) as a checkpoint file at `path`, atomically and
// durably. INTERNAL naming the file when a write, fsync or rename fails; `path` is then as it
// was.
absl::Status WriteCheckpointFile(const std::string& path, const std::string& archive,
                                 FileSystem* fs = FileSystem::Posix());
// The archive of the checkpoint file at `path`. NOT_FOUND when there is none; DATA_LOSS when
// its checksum does not match (a flipped bit, a copy cut short); INTERNAL when it cannot be
// read.
absl::StatusOr<std::string> ReadCheckpointFile(const std::string& path,
                                               FileSystem* fs = FileSystem::Posix());

// Writes the trainer's state as checkpoint-<updates>.pt and deletes all but the newest `keep`.
absl::Status WriteCheckpoint(const std::string& dir, int keep, const std::string& fingerprint,
                             Trainer* trainer, FileSystem* fs = FileSystem::Posix());

// Loads the newest readable checkpoint in `dir`: false when there is none. A newest one that
// cannot be read (DATA_LOSS) falls back to the one before it, saying so in the log; DATA_LOSS
// when none can be read. Other errors as Trainer::Restore (FAILED_PRECONDITION for another
// run's); INTERNAL when the directory cannot be listed.
absl::StatusOr<bool> RestoreNewestCheckpoint(const std::string& dir, const std::string& fingerprint,
                                             Trainer* trainer, FileSystem* fs = FileSystem::Posix());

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
